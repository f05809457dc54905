"""k-point targets on the robosuite backend: coloured discs on the object, found by colour."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

pytestmark = pytest.mark.robosuite

pytest.importorskip("vslog_sim.robosuite")  # sets MUJOCO_GL=egl before mujoco is imported

from vslog.log import read_run  # noqa: E402
from vslog.scenario import load_scenario  # noqa: E402
from vslog.target import load_target  # noqa: E402
from vslog_sim.robosuite.backend import RobosuiteBackend  # noqa: E402

from .conftest import SUBPROCESS_TIMEOUT_S  # noqa: E402


@pytest.fixture(scope="module")
def square():
    b = RobosuiteBackend(load_scenario("rough"), target=load_target("square"))
    yield b
    b.close()


def test_every_marker_is_seen_where_the_true_cameras_project_it(square):
    scenario = square.scenario
    obs = square.reset(0)
    assert obs.valid and len(obs.marker_blobs) == 4
    p = obs.p_e_true.reshape(-1, 3)
    # the markers sit where the target says, around the scenario's object point
    np.testing.assert_allclose(p, load_target("square").points_e(scenario.object_in_e), atol=1e-9)
    err = np.abs(obs.s - scenario.true.project(p).reshape(-1))
    assert err.max() < 0.5, err  # rendered disc centroids against the pinhole model, px


def test_the_orange_object_is_parked_out_of_view(square):
    obs = square.reset(0)
    # marker 0 is orange: its blob is the 15 mm disc (~250 px at 0.6 m), not the object's cluster
    assert obs.blobs[0].area < 600
    assert square.data.xpos[square._obj_body][2] < -1.0  # under the floor
    assert abs(obs.world_T["object"][:3, :3] - np.eye(3)).max() < 1e-12  # the object frame is world-aligned


def test_a_short_square_run_logs_every_marker(tmp_path):
    out = subprocess.run([sys.executable, "-m", "vslog", "run", "--target", "square", "--law", "real_stereo",
                          "--positioning-steps", "20", "--secondary-steps", "0", "--images", "none",
                          "--out", str(tmp_path), "--no-progress"], capture_output=True, text=True,
                         timeout=SUBPROCESS_TIMEOUT_S)
    assert out.returncode == 0, out.stderr
    run = read_run(tmp_path / "real_stereo.mcap")
    assert run.arrays["s"].shape == (20, 16) and run.arrays["markers_valid"].all()
    assert run.metadata["target"]["k"] == 4
