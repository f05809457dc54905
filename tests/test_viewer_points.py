"""The viewer with k markers: every marker's image point, trail, desired point and error norm,
live and replayed, read back with Rerun's reader (a real kinematic run of the square)."""

from __future__ import annotations

import numpy as np
import pytest

from vslog.log import McapSink, read_run
from vslog.scenario import load_scenario
from vslog.target import load_target
from vslog.viewer import live_sink
from vslog.viewer.replay import replay_runs
from vslog.viewer.rrd import read_rrd
from vslog_sim.experiment import ExperimentConfig, run_experiment
from vslog_sim.kinematic import KinematicBackend

LAW = "real_stereo"
N = 40


@pytest.fixture(scope="module")
def square(tmp_path_factory):
    d = tmp_path_factory.mktemp("viewer_points")
    scenario = load_scenario("rough")
    t = load_target("square")
    cfg = ExperimentConfig(law=LAW, s_star=tuple(t.desired_features(scenario.nominal, (40.0, 0.0, -40.0, 0.0))),
                           positioning_steps=30, secondary_steps=N - 30)
    mcap, live = d / f"{LAW}.mcap", d / "live.rrd"
    run_experiment(KinematicBackend(scenario, target=t), scenario, cfg, [McapSink(mcap), live_sink("save", live, cfg)])
    out = d / "replay.rrd"
    replay_runs([mcap], "save", save_path=out)
    return {"run": read_run(mcap), "replay": read_rrd(out), "live": read_rrd(live)}


def test_every_marker_is_drawn_with_its_trail(square):
    a = square["run"].arrays
    for rrd in (square["replay"], square["live"]):
        _, pts = rrd[f"/{LAW}/image_plane/left"].values("Points2D:positions")
        assert len(pts) == N and all(len(p) == 4 for p in pts)
        np.testing.assert_allclose(np.array(pts[-1]), a["s"][-1].reshape(4, 4)[:, 0:2], rtol=1e-6)
        _, strips = rrd[f"/{LAW}/camera/right/trail"].values("LineStrips2D:strips")
        assert all(len(s) == 4 for s in strips)  # one strip per marker at every step
        assert len(strips[-1][2]) > 1


def test_desired_points_and_markers_are_static(square):
    rrd = square["replay"]
    des = rrd[f"/{LAW}/image_plane/desired"].static["Points2D:positions"]
    np.testing.assert_allclose(np.array(des), square["run"].arrays["s_star"][0].reshape(-1, 2), rtol=1e-6)
    cam = rrd[f"/{LAW}/camera/left/desired"].static["Points2D:positions"]
    assert len(cam) == 4
    obj = rrd[f"/{LAW}/world/object"].static["Points3D:positions"]
    np.testing.assert_allclose(np.array(obj), load_target("square").points_o(), atol=1e-6)


def test_each_marker_error_norm_live_and_replayed(square):
    a = square["run"].arrays
    expected = np.linalg.norm((a["s"] - a["s_star"]).reshape(N, 4, 4), axis=2)
    for rrd in (square["replay"], square["live"]):
        k, err = rrd[f"/{LAW}/series/error/markers"].values("Scalars:scalars")
        np.testing.assert_array_equal(k, a["iteration"])
        np.testing.assert_allclose(np.array(err, dtype=float), expected, rtol=1e-12)
