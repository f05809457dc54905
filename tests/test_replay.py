"""``vslog replay`` (vslog.replay): the commands a law would have given at every logged step,
written as a run log every command reads, and its bulk step encoding (vslog.log.step_encoding)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader

from vslog.errors import BadInput
from vslog.log import McapSink, read_run
from vslog.log.messages import step_message
from vslog.log.step_encoding import encode_steps
from vslog.log.synthetic import synthetic_step
from vslog.replay import replay_run
from vslog.scenario import load_scenario
from vslog.step import steps_to_arrays
from vslog.target import load_target
from vslog_analysis import analyze
from vslog_sim import ExperimentConfig, KinematicBackend, run_experiment

from .conftest import one_line_exit_2, vslog

#: fields a replay takes from the law (the rest are the source's, unchanged)
LAW_OUTPUTS = ("e1", "v_cmd", "v_ker", "v_range", "L", "W", "W_singular_values", "W_rank", "z_hat", "v_sec")


def _raw_steps(path: Path) -> list[bytes]:
    with open(path, "rb") as f:
        return [m.data for _, _, m in make_reader(f).iter_messages(topics=["/servo/step"])]


def _log(path: Path, target: str = "point", **config) -> Path:
    sc = load_scenario("rough")
    t = load_target(target)
    s_star = t.desired_features(sc.nominal, (40.0, 0.0, -40.0, 0.0))
    with McapSink(path) as sink:
        run_experiment(KinematicBackend(sc, target=t), sc, ExperimentConfig(s_star=tuple(s_star), **config), [sink])
    return path


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("replay")
    return {"mono": _log(d / "stacked_mono.mcap", law="stacked_mono", secondary_steps=120),
            "current": _log(d / "real_stereo.mcap", law="real_stereo", interaction="current", secondary_steps=60),
            "square": _log(d / "square" / "stacked_mono.mcap", "square", law="stacked_mono", interaction="mean",
                           positioning_steps=60, secondary_steps=30)}


# -- the encoding --------------------------------------------------------------------------------
@pytest.mark.parametrize("which", ["mono", "current", "square"])
def test_encode_steps_gives_the_logged_bytes(runs, which):
    log = read_run(runs[which])
    assert encode_steps(log.arrays, log.law) == _raw_steps(runs[which])


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 3_000_000), st.integers(0, 3)), min_size=1, max_size=12),
       st.sampled_from(["real_stereo", "stacked_mono"]), st.booleans())
def test_encode_steps_is_step_message(rows, law, jla):
    """Iterations of every varint width, kernels of every width, lost blobs with their reasons,
    with and without a joint-limit avoidance twist."""
    rng = np.random.default_rng(len(rows))
    steps = [synthetic_step(i, law=law, rng=rng, rank=r)[0] for i, r in rows]
    for k, (i, _) in enumerate(rows):
        steps[k].iteration = i
        if jla:
            steps[k].v_jla = rng.normal(size=6)
    arrays = steps_to_arrays([replace(s, W_kernel=np.zeros((6, 6))) for s in steps])  # widths vary: below
    arrays["blob_reason"] = np.array([[b.reason for b in s.blobs] for s in steps])
    width = max(s.W_kernel.shape[1] for s in steps)
    arrays["W_kernel"] = np.full((len(steps), 6, width), np.nan)
    for k, s in enumerate(steps):
        arrays["W_kernel"][k, :, :s.W_kernel.shape[1]] = s.W_kernel
    assert encode_steps(arrays, law) == [step_message(s).SerializeToString() for s in steps]


# -- replays -------------------------------------------------------------------------------------
@pytest.mark.parametrize("which", ["mono", "current", "square"])
def test_a_replay_with_the_runs_own_law_gives_back_its_commands(runs, which, tmp_path):
    src = read_run(runs[which])
    res = replay_run(runs[which], src.law, tmp_path)
    rep = read_run(res.path)
    assert res.steps == src.n_steps == rep.n_steps and rep.law == src.law
    for k in LAW_OUTPUTS:
        np.testing.assert_allclose(rep.arrays[k], src.arrays[k], rtol=0, atol=1e-9, err_msg=k)
    for k in set(src.arrays) - set(LAW_OUTPUTS) - {"W_kernel"}:
        np.testing.assert_array_equal(rep.arrays[k], src.arrays[k], err_msg=k)
    kb, kc = src.arrays["W_kernel"], rep.arrays["W_kernel"]  # a kernel basis is unique up to a rotation
    np.testing.assert_allclose(kc @ np.swapaxes(kc, 1, 2), kb @ np.swapaxes(kb, 1, 2), atol=1e-9)
    assert rep.metadata["replay"]["source_sha256"] and rep.metadata["replay"]["source_law"] == src.law


@pytest.mark.slow
def test_a_replay_with_another_law_is_a_run_every_command_reads(runs, tmp_path):
    res = replay_run(runs["mono"], "real_stereo", tmp_path)
    rep = read_run(res.path)
    assert rep.law == "real_stereo" and rep.completeness == "complete"
    with open(res.path, "rb") as f:  # the run log's topics and schemas
        summary = make_reader(f).get_summary()
    assert summary is not None
    with open(runs["mono"], "rb") as f:
        source_summary = make_reader(f).get_summary()
    assert source_summary is not None
    schemas = {s.name for s in summary.schemas.values()}
    assert schemas <= {s.name for s in source_summary.schemas.values()} and "vslog.ServoStep" in schemas
    a = analyze(res.path)
    assert a.agreement.ok, a.agreement.summary_line()
    j = a.json
    assert j["replay"]["source"] == str(runs["mono"].resolve()) and j["replay"]["closed_loop"] is False
    # real stereo would not have rolled: its command has no W_z at the stacked-mono run's features
    assert j["phases"]["positioning"]["roll_rate_rad_s_last_100"] < 1e-12
    source = analyze(runs["mono"]).json
    assert source["phases"]["positioning"]["roll_rate_rad_s_last_100"] > 1e-3
    for key in ("phases.positioning.final_error_px", "phases.positioning.time_constant_s", "depth.rmse_m",
                "roll_angle_rad"):
        assert "replay (open loop)" in j["not_available"][key]
    assert j["phases"]["positioning"]["final_error_px"] is None and j["depth"]["rmse_m"] is None
    out = vslog("compare", runs["mono"], res.path, "--json")
    assert out.returncode == 1
    cmp = json.loads(out.stdout)
    v = next(f for f in cmp["fields"] if f["field"] == "v_cmd")
    assert v["first_violation_step"] == 0 and v["max_abs_diff"] > 1e-3
    assert {f["field"] for f in cmp["fields"] if f["max_abs_diff"] == 0} >= {"s", "iteration", "p_e_true"}
    out = vslog("check", res.path)
    assert out.returncode == 0, out.stdout
    assert "not available" in out.stdout
    own = replay_run(runs["mono"], "stacked_mono", tmp_path / "own").path  # within compare's tolerances
    out = vslog("compare", runs["mono"], own)
    assert out.returncode == 0, out.stdout


def test_a_replay_of_a_plugin_law(runs, tmp_path):
    law = tmp_path / "lazy.py"
    law.write_text("from vslog.control import RealStereoLaw\nclass Lazy(RealStereoLaw):\n    name = 'lazy'\n"
                   "    def compute_error_map(self, L3st):\n        return 0.5 * super().compute_error_map(L3st)\n")
    res = replay_run(runs["mono"], f"{law}:Lazy", tmp_path / "out")
    rep, ours = read_run(res.path), read_run(replay_run(runs["mono"], "real_stereo", tmp_path / "rs").path)
    on = rep.arrays["phase"] == 1
    np.testing.assert_allclose(rep.arrays["v_cmd"][on], 0.5 * ours.arrays["v_cmd"][on], atol=1e-12)
    assert rep.metadata["law_plugin"]["sha256"] and analyze(res.path).json["law_source"]["mode"] == "law"


@pytest.mark.slow
def test_a_replay_of_an_imported_recording(tmp_path):
    """What real stereo would have commanded on a robot's recording."""
    from vslog.ros import import_bag, load_topics

    from .rosbag_fixtures import topics_file, write_bag

    bag = tmp_path / "bag"
    topics = topics_file(tmp_path / "t.toml", write_bag(bag, n=12), law="stacked_mono")
    imported = import_bag(bag, load_topics(topics), tmp_path / "imp", images=False).path
    res = replay_run(imported, "real_stereo", tmp_path / "rep")
    rep = read_run(res.path)
    assert rep.n_steps == read_run(imported).n_steps and "imported" not in rep.metadata
    assert rep.metadata["replay"]["source_imported"] is True
    np.testing.assert_array_equal(rep.arrays["v_sec"], 0.0)  # the recording's secondary task is unknown
    a = analyze(res.path)
    assert a.agreement.ok, a.agreement.summary_line()
    assert np.abs(rep.arrays["v_cmd"][:, 5]).max() < 1e-9  # real stereo commands no roll here
    one_line_exit_2(vslog("replay", imported, "--law", "real_stereo", "--depth", "true", "--out", tmp_path / "x"),
                    "cannot replay with depth 'true': the log has no ground truth p_e_true")


@pytest.mark.slow
def test_bad_replays_are_one_line_and_write_nothing(runs, tmp_path):
    one_line_exit_2(vslog("replay", tmp_path / "none.mcap", "--law", "real_stereo", "--out", tmp_path / "o"),
                    "none.mcap: no such file")
    one_line_exit_2(vslog("replay", runs["mono"], "--law", "nosuch", "--out", tmp_path / "o"),
                    "--law nosuch: no such law")
    one_line_exit_2(vslog("replay", runs["mono"], "--law", "stacked_mono", "--out", runs["mono"].parent),
                    "the replay stacked_mono.mcap would overwrite its source")
    one_line_exit_2(vslog("replay", runs["mono"], "--law", "real_stereo", "--s-star", "1", "2", "3",
                          "--out", tmp_path / "o"), "--s-star")
    assert not (tmp_path / "o").exists()
    bare = tmp_path / "bare.mcap"
    with McapSink(bare) as sink:  # steps without a rig: the law cannot be evaluated
        sink.begin({"law": "real_stereo"})
        step, obs = synthetic_step(0)
        sink.write_step(step, obs)
        sink.end({"steps": 1, "stopped_reason": None})
    with pytest.raises(BadInput, match="the run metadata has no nominal_rig"):
        replay_run(bare, "real_stereo", tmp_path / "o")
    replay_run(runs["mono"], "real_stereo", tmp_path / "twice")
    one_line_exit_2(vslog("replay", runs["mono"], "--law", "real_stereo", "--out", tmp_path / "twice"),
                    "exists; not overwriting it (use --force)")
