"""Interoperability: the bundled ``rerun mcap convert`` turns a run log into a recording whose
images, pinholes, transforms and text logs are Rerun archetypes (read back from the .rrd)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from collections import defaultdict

import numpy as np
import pytest

from vslog.log import McapSink
from vslog.log.synthetic import synthetic_metadata, synthetic_run

N = 30


def _rerun_cli() -> list[str]:
    exe = shutil.which("rerun", path=os.path.dirname(sys.executable) + os.pathsep + os.environ.get("PATH", ""))
    if exe is None:
        pytest.skip("the rerun CLI (rerun-sdk) is not installed")
    return [exe]


@pytest.fixture(scope="module")
def rrd(tmp_path_factory):
    pytest.importorskip("rerun")
    d = tmp_path_factory.mktemp("rerun")
    mcap_path, rrd_path = d / "run.mcap", d / "run.rrd"
    sink = McapSink(mcap_path, image_every=2)
    sink.begin(synthetic_metadata())
    obs = []
    for st, ob in synthetic_run(N, with_images=True, width=160, height=120):
        sink.write_step(st, ob)
        obs.append(ob)
    sink.event(0.5, "warning", "blob lost")
    sink.end({})
    env = {**os.environ, "RERUN_ANALYTICS": "off"}
    subprocess.run(_rerun_cli() + ["mcap", "convert", str(mcap_path), "-o", str(rrd_path), "--timeline-type",
                                   "duration"], check=True, capture_output=True, env=env)
    from rerun.chunk import RrdReader

    columns: dict[str, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for chunk in RrdReader(str(rrd_path)).store().stream():
        if chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        for name in batch.schema.names:
            if ":" not in name:  # timelines and row ids: not needed here
                continue
            columns[chunk.entity_path][name].extend(batch.column(name).to_pylist())
    return columns, obs


def test_images_arrive_as_encoded_images(rrd) -> None:
    columns, _ = rrd
    for cam, frame in (("left", "l"), ("right", "r")):
        cols = columns[f"/camera/{cam}/image"]
        assert len(cols["EncodedImage:blob"]) == N // 2
        assert set(sum(cols["EncodedImage:media_type"], [])) == {"image/jpeg"}
        assert set(sum(cols["CoordinateFrame:frame"], [])) == {f"{frame}_image_plane"}


def test_calibrations_arrive_as_pinholes(rrd) -> None:
    columns, _ = rrd
    true = columns["/camera/right/calibration_true"]
    assert set(sum(true["Pinhole:parent_frame"], [])) == {"r"}  # the image's own frame
    K = np.array(true["Pinhole:image_from_camera"][0][0]).reshape(3, 3).T  # column-major
    np.testing.assert_allclose(K, [[297, 0, 320], [0, 456, 240], [0, 0, 1]])
    nominal = columns["/camera/left/calibration"]
    assert set(sum(nominal["Pinhole:parent_frame"], [])) == {"l_nominal"}
    np.testing.assert_allclose(np.array(nominal["Pinhole:image_from_camera"][0][0]).reshape(3, 3).T,
                               [[300, 0, 320], [0, 450, 240], [0, 0, 1]])


def test_transforms_arrive_as_transform3d(rrd) -> None:
    columns, obs = rrd
    tf = columns["/tf"]
    pairs = {(p[0], c[0]) for p, c in zip(tf["Transform3D:parent_frame"], tf["Transform3D:child_frame"], strict=True)}
    assert {("world", "base"), ("base", "flange"), ("world", "e"), ("e", "l"), ("e", "r"), ("world", "object"),
            ("e", "l_nominal")} <= pairs
    frames = zip(tf["Transform3D:parent_frame"], tf["Transform3D:child_frame"], strict=True)
    k = next(i for i, (p, c) in enumerate(frames) if (p[0], c[0]) == ("world", "object"))
    np.testing.assert_allclose(tf["Transform3D:translation"][k][0], obs[0].world_T["object"][:3, 3], atol=1e-6)


def test_events_and_steps_arrive(rrd) -> None:
    columns, _ = rrd
    assert sum(columns["/events"]["TextLog:text"], []) == ["blob lost"]
    steps = columns["/servo/step"]["vslog.ServoStep:message"]
    assert len(steps) == N and steps[3][0]["iteration"] == 3
