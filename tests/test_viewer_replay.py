"""Replay of logged runs (``vslog view``): both laws of a real (kinematic) run logged to MCAP,
sent to one .rrd, read back with Rerun's reader and checked against the MCAP (read_run), the
analysis (vslog_analysis.recompute) and the live stream of the same run."""

from __future__ import annotations

import numpy as np
import pytest

from vslog.log import McapSink, read_run
from vslog.log.synthetic import synthetic_image
from vslog.scenario import load_scenario
from vslog.viewer import live_sink
from vslog.viewer.layout import series_for
from vslog.viewer.replay import ANALYSIS_SERIES, replay_runs
from vslog.viewer.rrd import read_rrd
from vslog_analysis import RunData, recompute
from vslog_sim.experiment import ExperimentConfig, run_experiment
from vslog_sim.kinematic import KinematicBackend

POS, SEC = 30, 45
LAWS = ("stacked_mono", "real_stereo")


class ImageBackend(KinematicBackend):
    def _observe(self, v_meas):
        obs = super()._observe(v_meas)
        obs.images = {"l": synthetic_image(self.sim_time, 160, 120, seed=3),
                      "r": synthetic_image(self.sim_time + 1.0, 160, 120, seed=4)}
        return obs


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """Both laws: an MCAP each (JPEG every 2nd frame for stacked mono, PNG for real stereo), the
    live .rrd of each, and the replay of the two MCAPs into one .rrd."""
    d = tmp_path_factory.mktemp("replay")
    scenario = load_scenario("rough")
    mcaps, lives = {}, {}
    for law, fmt, every in (("stacked_mono", "jpeg", 2), ("real_stereo", "png", 1)):
        cfg = ExperimentConfig(law=law, positioning_steps=POS, secondary_steps=SEC)
        mcaps[law], lives[law] = d / f"{law}.mcap", d / f"{law}.rrd"
        run_experiment(ImageBackend(scenario), scenario, cfg,
                       [McapSink(mcaps[law], image_format=fmt, image_every=every), live_sink("save", lives[law], cfg)])
    out = d / "both.rrd"
    opened = replay_runs([mcaps[law] for law in LAWS], "save", save_path=out)
    assert opened.path == out
    return {"mcap": mcaps, "live": lives, "rrd": read_rrd(out)}


@pytest.mark.slow
def test_two_runs_side_by_side_in_one_recording(runs):
    rrd = runs["rrd"]
    assert len(rrd.recording_ids) == 1 and rrd.n_blueprints == 1
    roots = {p.split("/")[1] for p in rrd.entities}
    assert roots == set(LAWS)
    for law in LAWS:
        for s in series_for(law):
            assert "Scalars" in rrd[f"/{law}/series/{s.path}"].archetypes
        for a in ANALYSIS_SERIES:
            assert rrd[f"/{law}/series/analysis/{a.path}"].count() == POS + SEC
        assert "Pinhole" in rrd[f"/{law}/world/rig/left"].archetypes


def test_values_against_the_mcap(runs):
    for law in LAWS:
        run = read_run(runs["mcap"][law])
        a, rrd = run.arrays, runs["rrd"]
        n = run.n_steps
        for path in ("series/error", "series/velocity/translation", "camera/left/centroid", "image_plane/right",
                     "world/rig", "camera/right/trail"):
            ent = rrd[f"/{law}/{path}"]
            assert ent.count("step") == n and ent.count("sim_time") == n, path
        k, err = rrd[f"/{law}/series/error"].values("Scalars:scalars")
        np.testing.assert_array_equal(k, a["iteration"])
        np.testing.assert_allclose(np.array(err), a["s"] - a["s_star"], rtol=1e-12)
        _, tr = rrd[f"/{law}/series/velocity/translation"].values("Scalars:scalars")
        np.testing.assert_allclose(np.array(tr), a["v_cmd"][:, :3], rtol=1e-12)
        _, rig = rrd[f"/{law}/world/rig"].values("Transform3D:translation")
        np.testing.assert_allclose(np.array([r[0] for r in rig]), run.frames["e"][:, :3, 3], rtol=1e-6, atol=1e-7)
        times = [r[1] for r in rrd[f"/{law}/series/error"].rows("Scalars:scalars")]
        np.testing.assert_allclose(times, a["sim_time"], atol=1e-9)
        ev = rrd[f"/{law}/events"].rows("TextLog:text")
        assert [e[2][0] for e in ev] == [m for _, _, m in run.events]
        assert [e[0] for e in ev] == [0, POS]


def test_images_pass_through_unchanged(runs):
    for law, media in (("stacked_mono", "image/jpeg"), ("real_stereo", "image/png")):
        run = read_run(runs["mcap"][law])
        for side, cam in (("left", "l"), ("right", "r")):
            ent = runs["rrd"][f"/{law}/camera/{side}/image"]
            k, blobs = ent.values("EncodedImage:blob")
            steps = run.image_steps(cam)
            assert len(k) == run.n_images(cam) == len(steps)
            np.testing.assert_array_equal(k, run.arrays["iteration"][steps])
            for i in (0, len(k) - 1):
                assert bytes(blobs[i][0]) == run.encoded_image(cam, i).data  # the logged bytes, not re-encoded
            _, types = ent.values("EncodedImage:media_type")
            assert {t[0] for t in types} == {media}
    assert runs["rrd"]["/stacked_mono/camera/left/image"].count() == (POS + SEC + 1) // 2


def test_analysis_series_are_the_recomputed_ones(runs):
    for law in LAWS:
        rc = recompute(RunData.from_log(runs["mcap"][law]))
        _, sv = runs["rrd"][f"/{law}/series/analysis/sv_L_st"].values("Scalars:scalars")
        np.testing.assert_allclose(np.array(sv), rc.sv_L_st, rtol=1e-12)
        _, rank = runs["rrd"][f"/{law}/series/analysis/rank"].values("Scalars:scalars")
        assert {tuple(r) for r in rank} == {(3.0, 4.0)}  # the paper: rank L_st = 3, rank L_sm = 4
        _, eq6 = runs["rrd"][f"/{law}/series/analysis/kernel_eq6"].values("Scalars:scalars")
        np.testing.assert_allclose(np.array(eq6), rc.v_eq6, rtol=1e-12)


def test_live_and_replay_agree(runs):
    """The same series at the same paths, whether streamed live or replayed from the MCAP."""
    for law in LAWS:
        live = read_rrd(runs["live"][law])
        for s in series_for(law):
            path = f"/{law}/series/{s.path}"
            kl, vl = live[path].values("Scalars:scalars")
            kr, vr = runs["rrd"][path].values("Scalars:scalars")
            np.testing.assert_array_equal(kl, kr)
            np.testing.assert_allclose(np.array(vl, dtype=float), np.array(vr, dtype=float), rtol=1e-12,
                                       err_msg=path)
        for path in ("camera/left/trail", "world/trajectory", "events"):
            assert live[f"/{law}/{path}"].count() == runs["rrd"][f"/{law}/{path}"].count(), path
        _, tl = live[f"/{law}/camera/left/trail"].values("LineStrips2D:strips")
        _, tr = runs["rrd"][f"/{law}/camera/left/trail"].values("LineStrips2D:strips")
        np.testing.assert_allclose(np.array(tl[-1][0]), np.array(tr[-1][0]), rtol=1e-6)
