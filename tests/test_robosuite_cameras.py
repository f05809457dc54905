"""Rigs of 1 and 3 cameras on the PA-10's end effector (robosuite): experiment runs through the
command line, every camera rendered and its markers found, the law converging."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytestmark = [pytest.mark.robosuite, pytest.mark.slow]

pytest.importorskip("vslog_sim.robosuite")  # sets MUJOCO_GL=egl before mujoco is imported

from vslog.log import read_run  # noqa: E402

from .conftest import vslog  # noqa: E402

#: one camera at F_e looking at the shipped square, turned to face it (the object frame of the
#: shipped targets has x along the optical axis: theta-u (69.28, -69.28, 69.28) deg); 30 Hz
ONE_CAMERA = """
name = "one-camera-square"
target = "square"

[run]
law = "ibvs"
interaction = "current"
depth = "true"
gain = 1.0

[scenario]
name = "one-camera"
[[scenario.camera]]
name = "cam"
fu = 450.0
fv = 450.0

[start]
object_in_camera = [0.04, -0.02, 0.6, 69.2820323, -69.2820323, 69.2820323]

[goal]
object_in_camera = [0.0, 0.0, 0.45, 69.2820323, -69.2820323, 69.2820323]
"""


def _run(tmp_path: Path, name: str, *argv) -> Path:
    out = tmp_path / name
    r = vslog("run", "--backend", "robosuite", "--no-progress", "--images", "jpeg", "--image-every", "30",
              "--out", out, *argv)
    assert r.returncode == 0, r.stderr
    return out


def test_one_camera_on_the_arm(tmp_path):
    exp = tmp_path / "one.toml"
    exp.write_text(ONE_CAMERA)
    log = read_run(_run(tmp_path, "one", "--experiment", exp, "--positioning-steps", "150",
                        "--secondary-steps", "0") / "ibvs.mcap")
    a = log.arrays
    assert log.cameras == ("c0",) and a["s"].shape[1] == 8 and a["blob_valid"].all()
    err = np.linalg.norm(a["s"] - a["s_star"], axis=1)
    assert err[-1] < 0.05 * err[0]  # ibvs drives the four markers to their goal
    assert log.n_images("c0") == 5 and log.image("c0", 0).shape == (480, 640, 3)


def test_three_cameras_on_the_arm(tmp_path):
    out = _run(tmp_path, "three", "--experiment", "three-cameras", "--law", "real_stereo",
               "--positioning-steps", "150", "--secondary-steps", "0")
    log = read_run(out / "real_stereo.mcap")
    a = log.arrays
    assert log.cameras == ("c0", "c1", "c2") and a["blob_valid"].shape == (150, 3) and a["blob_valid"].all()
    err = np.linalg.norm(a["s"] - a["s_star"], axis=1)
    assert err[-1] < 0.5 * err[0]
    assert np.abs(a["v_cmd"][-30:, 5]).max() < 1e-3  # real stereo: no persistent roll with three cameras either
    assert all(log.n_images(c) == 5 for c in log.cameras)
