"""The report of k-point runs: the stacked model, the k-point command (agreement with what the
controller logged), the secondary task per k, per-marker errors and figures; real kinematic runs."""

from __future__ import annotations

import json
import subprocess
import sys
from functools import cache

import numpy as np
import pytest

from vslog.scenario import load_scenario
from vslog.target import load_target
from vslog_analysis import analyze
from vslog_analysis.rundata import RunData
from vslog_sim.experiment import ExperimentConfig, run_experiment
from vslog_sim.kinematic import KinematicBackend

from .conftest import SUBPROCESS_TIMEOUT_S


@cache
def _result(target: str, law: str, calibration: str = "rough", interaction: str = "desired", depth: str = "estimated"):
    scenario = load_scenario(calibration)
    t = load_target(target)
    cfg = ExperimentConfig(law=law, s_star=tuple(t.desired_features(scenario.nominal, (40.0, 0.0, -40.0, 0.0))),
                           positioning_steps=300, secondary_steps=120, interaction=interaction, depth=depth)
    return run_experiment(KinematicBackend(scenario, target=t), scenario, cfg)


def analysed(target: str, law: str, **kw):
    return analyze(RunData.from_result(_result(target, law, **kw)))


@pytest.mark.parametrize("target", ["pair", "triangle", "square"])
@pytest.mark.parametrize("law", ["stacked_mono", "real_stereo"])
def test_k_point_command_agrees_with_the_controller(target, law):
    a = analysed(target, law)
    assert a.agreement.ok, a.agreement.summary_line()
    assert a.json["points"]["k"] == load_target(target).k


@pytest.mark.parametrize("interaction, depth", [("current", "estimated"), ("mean", "true")])
def test_k_point_agreement_at_other_evaluation_points(interaction, depth):
    for law in ("stacked_mono", "real_stereo"):
        a = analysed("square", law, interaction=interaction, depth=depth)
        assert a.agreement.ok, (law, a.agreement.summary_line())


def test_pair_report_kernels_and_the_secondary_task():
    j = analysed("pair", "real_stereo").json["points"]
    nom = j["nominal"]
    assert (nom["L_st"]["rank"], nom["L_sm"]["rank"]) == (5, 5)
    assert nom["ker_L_st_vs_line_rotation_deg"] < 1e-6
    assert j["ker_L_st_vs_line_rotation_max_deg"] < 1e-6  # at every step, at the current points
    assert j["rank"]["L_st"] == {"min": 5, "max": 5, "expected": 5, "steps_not_expected": 0}
    assert j["secondary_task"]["acts"] and j["secondary_task"]["kernel_dim_W"] == 1
    # the only free motion is the rotation about the marker line: the secondary task drives it
    sec = j["phases"]["secondary"]["line_rotation_rate_rad_s"]["rms"]
    assert sec > 1e-3


def test_square_leaves_the_secondary_task_nothing_to_act_on():
    for law in ("stacked_mono", "real_stereo"):
        a = analysed("square", law)
        j = a.json["points"]
        assert j["nominal"]["L_st"]["kernel_dim"] == 0 and j["nominal"]["L_sm"]["kernel_dim"] == 0
        assert j["secondary_task"] == {**j["secondary_task"], "acts": False, "kernel_dim_W": 0}
        assert "nothing to act on" in j["secondary_task"]["note"]
        assert j["secondary_task"]["v_ker_W_max_norm"] < 1e-12
        # the rig holds still in the secondary phase: the command is the primary task's alone
        sec = a.rec.phase == 2
        np.testing.assert_allclose(a.rec.v_ker_W[sec], 0.0, atol=1e-12)


def test_per_marker_errors_are_the_errors_of_each_marker():
    a = analysed("triangle", "real_stereo", calibration="ideal")
    err = a.error_px.reshape(a.run.n_steps, 3, 4)
    pos = a.rec.phase == 1
    final = np.linalg.norm(err[pos][-1], axis=1)
    np.testing.assert_allclose(a.json["points"]["phases"]["positioning"]["marker_final_error_norm_px"], final)
    assert final.max() < 0.02  # the ideal rig converges on every marker (e^-10 of ~100 px after 10 s)


def test_one_point_report_has_no_points_section():
    from tests.test_analysis_claims import kinematic_run

    assert "points" not in analyze(kinematic_run("real_stereo")).json


@pytest.mark.slow
def test_report_cli_on_a_pair_writes_the_per_marker_figures(tmp_path):
    run = subprocess.run([sys.executable, "-m", "vslog", "run", "--backend", "kinematic", "--target", "pair",
                          "--positioning-steps", "60", "--secondary-steps", "30", "--out", str(tmp_path),
                          "--no-progress"],
                         capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT_S)
    assert run.returncode == 0, run.stderr
    rep = subprocess.run([sys.executable, "-m", "vslog", "report", str(tmp_path / "stacked_mono.mcap"),
                          str(tmp_path / "real_stereo.mcap"), "--out", str(tmp_path / "rep")],
                         capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT_S)
    assert rep.returncode == 0, rep.stderr
    names = {p.name for p in (tmp_path / "rep" / "figures").glob("*.png")}
    assert {"points_marker0_errors.png", "points_marker1_errors.png", "points_trajectories.png",
            "points_unwanted_rotation.png"} <= names
    j = json.loads((tmp_path / "rep" / "report.json").read_text())
    runs = j if isinstance(j, list) else j["runs"]
    assert all(r["points"]["k"] == 2 for r in runs)
    assert "angle ker L_st vs rotation about the marker line" in (tmp_path / "rep" / "report.md").read_text()


# -- the shipped k-point rules --------------------------------------------------------------------
@pytest.mark.parametrize("target", ["pair", "square"])
def test_the_shipped_points_rules_hold_on_kinematic_runs(target):
    from vslog.checks.rules import evaluate, load_rules

    rules = load_rules("points")
    for law in ("stacked_mono", "real_stereo"):
        results = evaluate(rules, analysed(target, law).json)
        failed = [(r.rule.title, r.value, r.message) for r in results if r.status == "fail"]
        assert not failed, failed
        assert sum(r.status == "pass" for r in results) >= 6


def test_points_rules_skip_runs_on_another_number_of_points():
    from tests.test_analysis_claims import kinematic_run
    from vslog.checks.rules import evaluate, load_rules

    results = evaluate(load_rules("points"), analyze(kinematic_run("real_stereo")).json)
    assert {r.status for r in results} == {"skip"}
    assert "points" in results[0].message
    pair = evaluate(load_rules("points"), analysed("pair", "real_stereo").json)
    assert all(r.status == "skip" for r in pair if r.rule.points and 2 not in r.rule.points)


def test_a_points_rule_catches_a_violation():
    """A rule that cannot fail is a defect: the square's report breaks the pair's kernel rule when relabelled."""
    from vslog.checks.rules import evaluate_rule, load_rules

    rule = next(r for r in load_rules("points") if r.key == "points.nominal.L_st.rank" and r.points == (2,))
    j = json.loads(json.dumps(analysed("square", "real_stereo").json))
    j["points"]["k"] = 2
    assert evaluate_rule(rule, j).status == "fail"


@pytest.mark.parametrize("value", ["2", 0, [], [2, "x"], True])
def test_bad_points_filter_is_a_rule_error(value):
    from vslog.checks.rules import RuleError, parse_rules

    text = f'[[rule]]\nkey = "points.k"\nop = "=="\nvalue = 2\npoints = {json.dumps(value)}\n'
    with pytest.raises(RuleError, match="'points' must be"):
        parse_rules(text)
