"""The viewer with rigs of 1 and 3 cameras: every camera's image-plane points, centroids and
desired points, live and replayed, read back with Rerun's reader (real kinematic runs)."""

from __future__ import annotations

import numpy as np
import pytest

from vslog.cli import main
from vslog.log import read_run
from vslog.viewer.replay import replay_runs
from vslog.viewer.rrd import read_rrd


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("viewer_cameras")
    out = {}
    for name, argv in (("three", ["--experiment", "three-cameras", "--law", "real_stereo", "--positioning-steps", "20",
                                  "--secondary-steps", "10"]),
                       ("visp", ["--experiment", "visp-4pts", "--positioning-steps", "25"])):
        live = d / f"{name}_live.rrd"
        assert main(["run", "--no-progress", "--out", str(d / name), "--rerun", "save", str(live), *argv]) == 0
        law = "real_stereo" if name == "three" else "ibvs"
        mcap = d / name / f"{law}.mcap"
        replay = d / f"{name}.rrd"
        replay_runs([mcap], "save", save_path=replay)
        out[name] = {"law": law, "run": read_run(mcap), "replay": read_rrd(replay), "live": read_rrd(live)}
    return out


@pytest.mark.parametrize(("name", "cameras"), [("three", ("left", "right", "top")), ("visp", ("cam",))])
def test_every_camera_has_its_points(runs, name, cameras):
    r = runs[name]
    a, law = r["run"].arrays, r["law"]
    per = 2 * len(cameras)
    k = a["s"].shape[1] // per
    for rrd in (r["replay"], r["live"]):
        for i, cam in enumerate(cameras):
            _, pts = rrd[f"/{law}/image_plane/{cam}"].values("Points2D:positions")
            assert len(pts) == a["s"].shape[0] and all(len(p) == k for p in pts)
            uv = a["s"].reshape(len(a["s"]), k, per)[:, :, 2 * i:2 * i + 2]
            np.testing.assert_allclose(np.stack([np.asarray(p) for p in pts]), uv, rtol=1e-6)
            desired = rrd[f"/{law}/camera/{cam}/desired"].static["Points2D:positions"]
            assert len(desired) == k
        features = rrd[f"/{law}/series/features"]
        assert features is not None


def test_the_rig_frustums_are_the_true_cameras(runs):
    rrd, meta = runs["three"]["replay"], runs["three"]["run"].metadata
    true = meta["true_rig"]["cameras"]
    for cam in true:
        t = rrd[f"/real_stereo/world/rig/{cam['name']}"].static["Transform3D:translation"]
        np.testing.assert_allclose(np.asarray(t).ravel(), np.asarray(cam["e_T_c"])[:3, 3], atol=1e-6)
