"""The live Rerun stream of a real (kinematic) run, saved to an .rrd and read back with Rerun's
own reader: entity paths, archetypes, rows per timeline, values against the run in memory."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vslog.cli._rerun_option import parse_rerun
from vslog.errors import BadInput
from vslog.log.synthetic import synthetic_image
from vslog.scenario import load_scenario
from vslog.sink import RunSink
from vslog.viewer import live_sink
from vslog.viewer.layout import TRAIL_STEPS, series_for
from vslog.viewer.live import LIVE_IMAGE_EVERY
from vslog.viewer.rrd import read_rrd
from vslog_sim.experiment import ExperimentConfig, run_experiment
from vslog_sim.kinematic import KinematicBackend

POS, SEC = 40, 33  # 73 steps: not a multiple of the live block (10), so the last block is partial


class ImageBackend(KinematicBackend):
    """The kinematic backend plus small synthetic camera frames (the live image path)."""

    def _observe(self, v_meas):
        obs = super()._observe(v_meas)
        obs.images = {"l": synthetic_image(self.sim_time, 160, 120, seed=1),
                      "r": synthetic_image(self.sim_time + 0.5, 160, 120, seed=2)}
        return obs


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    scenario = load_scenario("rough")
    cfg = ExperimentConfig(law="stacked_mono", positioning_steps=POS, secondary_steps=SEC)
    path = tmp_path_factory.mktemp("live") / "stacked_mono.rrd"
    sink = live_sink("save", path, cfg)
    assert isinstance(sink, RunSink) and LIVE_IMAGE_EVERY == 3
    result = run_experiment(ImageBackend(scenario), scenario, cfg, [sink])
    return result, read_rrd(path), path


def test_entities_archetypes_and_blueprint(live):
    result, rrd, _ = live
    e = rrd.entities
    expect = {
        "/stacked_mono/camera/left/image": "EncodedImage", "/stacked_mono/camera/right/image": "EncodedImage",
        "/stacked_mono/camera/left/centroid": "Points2D", "/stacked_mono/camera/left/desired": "Points2D",
        "/stacked_mono/camera/left/trail": "LineStrips2D", "/stacked_mono/image_plane/right": "Points2D",
        "/stacked_mono/world/rig": "Transform3D", "/stacked_mono/world/rig/left": "Pinhole",
        "/stacked_mono/world/rig/right": "Pinhole", "/stacked_mono/world/object": "Points3D",
        "/stacked_mono/world/trajectory": "LineStrips3D", "/stacked_mono/events": "TextLog",
        "/stacked_mono/series/velocity/W_z": "Scalars", "/stacked_mono/series/error": "Scalars",
    }
    for path, arch in expect.items():
        assert path in e, path
        assert arch in e[path].archetypes, (path, e[path].archetypes)
    for s in series_for("stacked_mono"):
        assert f"/stacked_mono/series/{s.path}" in e
    assert rrd.n_blueprints == 1  # the layout travels with the file
    assert len(rrd.recording_ids) == 1


def test_rows_per_timeline(live):
    result, rrd, _ = live
    n = len(result.steps)
    assert n == POS + SEC
    for path in ("/stacked_mono/series/error", "/stacked_mono/world/rig", "/stacked_mono/camera/left/trail"):
        ent = rrd[path]
        assert ent.timelines == {"step", "sim_time", "log_time"} or ent.timelines >= {"step", "sim_time"}
        assert ent.count("step") == n, path
        assert ent.count("sim_time") == n, path
    # camera frames at 10 Hz (every 3rd iteration) by default
    for side in ("left", "right"):
        k, _ = rrd[f"/stacked_mono/camera/{side}/image"].values("EncodedImage:blob")
        np.testing.assert_array_equal(k, np.arange(0, n, LIVE_IMAGE_EVERY))
    # the 3D trajectory: a row every 10th step and at the last one
    expected = len([k for k in range(n) if (k + 1) % 10 == 0 or k == n - 1])
    assert rrd["/stacked_mono/world/trajectory"].count() == expected


def test_values_match_the_run(live):
    result, rrd, _ = live
    s = result.array("s")
    s_star = result.array("s_star")
    v = result.array("v_cmd")
    k, err = rrd["/stacked_mono/series/error"].values("Scalars:scalars")
    np.testing.assert_array_equal(k, np.arange(len(s)))
    np.testing.assert_allclose(np.array(err), s - s_star, rtol=1e-12)
    _, wz = rrd["/stacked_mono/series/velocity/W_z"].values("Scalars:scalars")
    np.testing.assert_allclose(np.array(wz)[:, 0], v[:, 5], rtol=1e-12)
    rows = rrd["/stacked_mono/series/error"].rows("Scalars:scalars")
    np.testing.assert_allclose([r[1] for r in rows], result.array("sim_time"), atol=1e-9)  # sim_time in s
    # singular values of L_sm: 4 non-zero (rank 4), recomputed per step from the logged L
    _, sv = rrd["/stacked_mono/series/singular_values"].values("Scalars:scalars")
    np.testing.assert_allclose(np.array(sv), np.linalg.svd(result.array("L"), compute_uv=False), rtol=1e-9)
    _, rank = rrd["/stacked_mono/series/rank"].values("Scalars:scalars")
    assert {tuple(r) for r in rank} == {(4.0, 4.0)}


def test_image_overlays_and_events(live):
    result, rrd, _ = live
    s = result.array("s")
    w, h = 640, 480  # the true cameras of "rough"
    k, pts = rrd["/stacked_mono/camera/left/centroid"].values("Points2D:positions")
    np.testing.assert_allclose(np.array([p[0] for p in pts]), s[:, :2] + [w / 2, h / 2], rtol=1e-6)
    _, trails = rrd["/stacked_mono/camera/right/trail"].values("LineStrips2D:strips")
    lengths = [len(t[0]) for t in trails]
    assert lengths == [min(i + 1, TRAIL_STEPS) for i in range(len(s))]
    _, blobs = rrd["/stacked_mono/camera/left/image"].values("EncodedImage:blob")
    import cv2

    img = cv2.imdecode(np.frombuffer(bytes(blobs[0][0]), np.uint8), cv2.IMREAD_COLOR)
    assert img.shape == (120, 160, 3)
    ev = rrd["/stacked_mono/events"].rows("TextLog:text")
    assert [r[0] for r in ev] == [0, POS]  # phase events at the step about to be taken
    assert "phase secondary" in ev[1][2][0]
    static = rrd["/stacked_mono/world/rig/left"].static
    assert static["Pinhole:resolution"][0] == [640.0, 480.0]


def test_parse_rerun_option(tmp_path, monkeypatch):
    laws = ["stacked_mono", "real_stereo"]
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    mode, paths, port = parse_rerun([], tmp_path, laws)  # headless default: save next to the MCAP
    assert mode == "save" and paths["real_stereo"] == tmp_path / "real_stereo.rrd" and port is None
    assert parse_rerun(["save", str(tmp_path / "live")], tmp_path, laws)[1]["stacked_mono"] == \
        tmp_path / "live" / "stacked_mono.rrd"
    assert parse_rerun(["save", "x.rrd"], tmp_path, laws[:1])[1] == {"stacked_mono": Path("x.rrd")}
    assert parse_rerun(["serve", "19000"], tmp_path, laws)[2] == 19000
    for bad in (["save", "x.rrd"], ["serve", "abc"], ["bogus"], ["spawn", "x"], ["serve", "0"]):
        with pytest.raises(BadInput):
            parse_rerun(bad, tmp_path, laws)


def test_spawn_without_display_saves_and_says_where(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    scenario = load_scenario("ideal")
    cfg = ExperimentConfig(law="real_stereo", positioning_steps=5, secondary_steps=5)
    path = tmp_path / "real_stereo.rrd"
    run_experiment(KinematicBackend(scenario), scenario, cfg, [live_sink("spawn", path, cfg)])
    err = capsys.readouterr().err
    assert "no display" in err and str(path) in err
    assert read_rrd(path)["/real_stereo/series/error"].count() == 10


def test_block_boundaries_do_not_change_the_rows(tmp_path, monkeypatch):
    """The live sink sends blocks on a wall-clock schedule: what lands in the file must not
    depend on it (a block per step vs one block for the whole run)."""
    import vslog.viewer.live as live_mod

    scenario = load_scenario("rough")
    cfg = ExperimentConfig(law="real_stereo", positioning_steps=20, secondary_steps=13)
    out = {}
    for name, (min_steps, every_s) in {"per_step": (1, 0.0), "one_block": (10**9, 1e9)}.items():
        monkeypatch.setattr(live_mod, "MIN_BLOCK_STEPS", min_steps)
        monkeypatch.setattr(live_mod, "FLUSH_EVERY_S", every_s)
        path = tmp_path / f"{name}.rrd"
        run_experiment(KinematicBackend(scenario), scenario, cfg, [live_sink("save", path, cfg)])
        out[name] = read_rrd(path)
    a, b = out["per_step"], out["one_block"]
    assert set(a.entities) == set(b.entities)
    for path, comp in (("world/trajectory", "LineStrips3D:strips"), ("camera/left/trail", "LineStrips2D:strips"),
                       ("series/kernel/v_ker", "Scalars:scalars"), ("image_plane/left", "Points2D:positions")):
        ka, va = a[f"/real_stereo/{path}"].values(comp)
        kb, vb = b[f"/real_stereo/{path}"].values(comp)
        np.testing.assert_array_equal(ka, kb, err_msg=path)
        assert va == vb, path
    k, _ = a["/real_stereo/world/trajectory"].values("LineStrips3D:strips")
    assert list(k) == [9, 19, 29, 32]
