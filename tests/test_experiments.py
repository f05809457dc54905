"""Experiment files (``vslog run --experiment``): the shipped ones, the field's reference runs
(ViSP's 191 and 91 iterations, MVTB's example), overrides and bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vslog.cli import main
from vslog.experiment_file import SHIPPED, ExperimentError, load_experiment, parse_experiment
from vslog.log import read_run

from .conftest import one_line_exit_2, vslog


def run_in_process(capsys, *argv: str) -> tuple[int, list[str]]:
    code = main(list(argv))
    return code, capsys.readouterr().err.strip().splitlines()


def _run(capsys, tmp_path: Path, *argv: str) -> Path:
    out = tmp_path / "out"
    code, err = run_in_process(capsys, "run", "--no-progress", "--out", str(out), *argv)
    assert code == 0, err
    return out


def _converged(log) -> int | None:
    return log.summary["convergence"]["iteration"]


@pytest.mark.parametrize("name", SHIPPED)
def test_every_shipped_experiment_loads(name):
    exp = load_experiment(name)
    assert exp.name == name and exp.description
    assert exp.scenario is not None


@pytest.mark.parametrize(("name", "gain", "iterations"), [
    ("visp-4pts", None, 191),
    ("visp-4pts-adaptive", None, 91),
    ("visp-4pts", "adaptive:4,0.4,30", 91),
])
def test_visp_tutorial_counts_reproduced_exactly(capsys, tmp_path, name, gain, iterations):
    """ViSP's tutorial-boost-vs: 191 iterations with the gain 0.5, 91 with vpAdaptiveGain(4, 0.4, 30)."""
    out = _run(capsys, tmp_path, "--experiment", name, *(["--gain", gain] if gain else []))
    log = read_run(out / "ibvs.mcap")
    assert _converged(log) == iterations
    assert log.n_steps == iterations + 1  # the converged step is logged, positioning ends there
    assert log.completeness == "complete"
    assert log.metadata["experiment"]["name"] == name
    cfg = log.metadata["config"]
    assert cfg["stop_sumsq"] == 1e-4 and cfg["dt"] == 0.04 and cfg["interaction"] == "current"
    # the error at the converged step is below the threshold and the one before it is not
    e = (log.arrays["s"] - log.arrays["s_star"]) / 800.0
    sumsq = np.sum(e**2, axis=1)
    assert sumsq[-1] < 1e-4 <= sumsq[-2]


def test_mvtb_example_count_and_final_pose(capsys, tmp_path):
    """MVTB's IBVS example ends after 85 steps (its history counts the converged step) with the
    camera at (0, 0, 2): vslog converges at iteration 84, 1 m from the grid."""
    out = _run(capsys, tmp_path, "--experiment", "mvtb-ibvs")
    log = read_run(out / "ibvs.mcap")
    assert _converged(log) == 84 and log.n_steps == 85
    assert abs(_converged(log) + 1 - 85) <= 2
    e = np.linalg.norm(log.arrays["s"] - log.arrays["s_star"], axis=1)
    assert e[-1] < 0.5 <= e[-2]
    # the object (the grid centre) 1 m in front of the camera, aligned: the camera at (0, 0, 2) in MVTB's world
    c_T_o = np.linalg.inv(log.frames["c0"][-1]) @ log.frames["object"][-1]
    np.testing.assert_allclose(c_T_o[:3, 3], [0.0, 0.0, 1.0], atol=2e-3)
    np.testing.assert_allclose(c_T_o[:3, :3], np.eye(3), atol=2e-3)


def test_paper_experiment_is_the_default_run(capsys, tmp_path):
    """``--experiment paper`` logs what a plain ``vslog run`` logs (the experiment is recorded in the metadata)."""
    a = _run(capsys, tmp_path / "a", "--experiment", "paper", "--backend", "kinematic", "--positioning-steps", "30",
             "--secondary-steps", "20")
    b = _run(capsys, tmp_path / "b", "--backend", "kinematic", "--positioning-steps", "30", "--secondary-steps", "20")
    for law in ("real_stereo", "stacked_mono"):
        la, lb = read_run(a / f"{law}.mcap"), read_run(b / f"{law}.mcap")
        for k in ("s", "v_cmd", "W", "e1"):
            np.testing.assert_array_equal(la.arrays[k], lb.arrays[k])
        assert la.metadata["experiment"]["name"] == "paper" and "experiment" not in lb.metadata
        assert la.metadata["config"] == lb.metadata["config"]


def test_command_line_options_override_the_file(capsys, tmp_path):
    out = _run(capsys, tmp_path, "--experiment", "visp-4pts", "--positioning-steps", "50", "--stop-sumsq", "1e-9",
               "--start-pose", "0.1", "0.0", "1.0", "0", "0", "20")
    log = read_run(out / "ibvs.mcap")
    assert log.n_steps == 50 and _converged(log) is None  # never converged within 50 steps
    assert log.metadata["config"]["positioning_steps"] == 50
    start = np.linalg.inv(log.frames["c0"][0]) @ log.frames["object"][0]
    np.testing.assert_allclose(start[:3, 3], [0.1, 0.0, 1.0], atol=1e-12)


def test_the_three_camera_experiment_logs_three_cameras(capsys, tmp_path):
    out = _run(capsys, tmp_path, "--experiment", "three-cameras", "--law", "stacked_mono", "--positioning-steps", "40",
               "--secondary-steps", "10")
    log = read_run(out / "stacked_mono.mcap")
    assert log.arrays["s"].shape == (50, 6) and log.arrays["blob_valid"].shape == (50, 3)
    assert log.cameras == ("c0", "c1", "c2") and log.arrays["W_rank"].max() == 6
    assert set(log.frames) >= {"e", "c0", "c1", "c2", "object"}


def test_unknown_keys_are_refused():
    with pytest.raises(ExperimentError, match=r"unknown key\(s\) \['stat'\]"):
        parse_experiment("stat = 1\n", "x.toml")
    with pytest.raises(ExperimentError, match="unknown key 'run.gian'"):
        parse_experiment("[run]\ngian = 0.5\n", "x.toml")
    with pytest.raises(ExperimentError, match=r"\[start\] takes object_in_camera"):
        parse_experiment("[start]\nobject_in_e = [0, 0, 1, 0, 0, 0]\n", "x.toml")
    with pytest.raises(ExperimentError, match="goal.object_in_camera must be 6 finite numbers"):
        parse_experiment("[goal]\nobject_in_camera = [0, 0, 1]\n", "x.toml")
    with pytest.raises(ExperimentError, match="run.stop_px must be a number > 0"):
        parse_experiment("[run]\nstop_px = 0\n", "x.toml")


def _file(tmp_path: Path, text: str, name: str) -> Path:
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return path


@pytest.mark.slow
def test_bad_input_is_one_line_naming_the_key_or_value(tmp_path):
    """The issue's bad input, through the command line: one line, exit 2, nothing written."""
    visp = (Path(__file__).resolve().parents[1] / "vslog" / "data" / "experiments" / "visp-4pts.toml").read_text()
    out = tmp_path / "out"
    cases = [
        (["--experiment", "visp-4pts", "--gain", "adaptive:0.4,4,30"], "--gain adaptive L0 must be > LINF"),
        (["--experiment", "visp-4pts", "--gain", "adaptive:4,0.4,0"], "--gain adaptive SLOPE0 must be > 0"),
        (["--experiment", "visp-4pts", "--law", "real_stereo"], "--law real_stereo needs 2 or more cameras"),
        (["--experiment", "visp-4pts", "--stop-sumsq", "0"], "--stop-sumsq must be a finite number > 0"),
        (["--experiment", "mvtb-ibvs", "--stop-px", "-1"], "--stop-px must be a finite number > 0"),
        (["--experiment", "visp-4pts", "--start-pose", "0", "0", "-1", "0", "0", "0"],
         "is behind camera 'cam' at the start"),
        (["--experiment", _file(tmp_path, visp.replace("[0.0, 0.0, 0.75, 0.0, 0.0, 0.0]", "[0.0, 0.0, -0.5, 0, 0, 0]"),
                                "goal")],
         "is behind camera 'cam' at the goal"),
        (["--experiment", _file(tmp_path, visp + "\n[extra]\n", "extra")], "unknown key(s) ['extra']"),
        (["--experiment", "nosuch"], "experiment 'nosuch': not one of"),
        (["--backend", "kinematic", "--period", "0"], "--period must be a finite number of seconds in (0, 10]"),
        (["--backend", "kinematic", "--depth", "desired"], "--depth 'desired' is for one camera"),
    ]
    for argv, message in cases:
        r = vslog("run", "--no-progress", "--out", out, *argv)
        one_line_exit_2(r, message)
        assert not out.exists()
    bad_rig = _file(tmp_path, visp.replace('name = "cam"\n', 'name = "cam"\n[[scenario.camera]]\n', 1), "rig")
    one_line_exit_2(vslog("run", "--no-progress", "--out", out, "--experiment", bad_rig), "are at the same pose")


def test_mvtb_first_order_step_converges_at_the_same_step(capsys, tmp_path):
    """MVTB's SE3.Delta update lags the exponential by a few per cent of the error: on its example
    both cross 0.5 px between iterations 83 and 84 (docs/experiments.md)."""
    exact = read_run(_run(capsys, tmp_path / "exact", "--experiment", "mvtb-ibvs") / "ibvs.mcap")
    delta = read_run(_run(capsys, tmp_path / "delta", "--experiment", "mvtb-ibvs", "--integration", "first_order")
                     / "ibvs.mcap")
    assert _converged(exact) == _converged(delta) == 84
    ne, nd = (np.linalg.norm(r.arrays["s"] - r.arrays["s_star"], axis=1) for r in (exact, delta))
    assert np.all(nd[1:] > ne[1:])  # the first-order step is slower from the first command on
    assert ne[83] == pytest.approx(0.5216, abs=1e-3) and nd[83] == pytest.approx(0.5420, abs=1e-3)


def test_the_reference_rules_pass_on_the_reference_runs_and_fail_on_others(capsys, tmp_path):
    """``vslog check --rules references`` (CI's gate): the three reference runs pass; the ViSP run
    with another gain is still the visp-4pts experiment, and its count fails the rule."""
    logs = [_run(capsys, tmp_path / e, "--experiment", e) / "ibvs.mcap"
            for e in ("visp-4pts", "visp-4pts-adaptive", "mvtb-ibvs")]
    code, err = run_in_process(capsys, "check", "--rules", "references", *map(str, logs))
    assert code == 0, err
    other = _run(capsys, tmp_path / "other", "--experiment", "visp-4pts", "--gain", "0.6") / "ibvs.mcap"
    code, _ = run_in_process(capsys, "check", "--rules", "references", str(other))
    assert code == 1
