"""The shipped paper rules on real kinematic runs, through the real analysis: they hold on the
paper's experiment (both lengths CI uses, both calibrations) and fail when a claim breaks."""

from __future__ import annotations

import pytest

from vslog.checks import evaluate, load_rules
from vslog.scenario import load_scenario
from vslog_analysis import RunData, report_json
from vslog_sim.experiment import ExperimentConfig, run_experiment
from vslog_sim.kinematic import KinematicBackend

RULES = load_rules()


def report(law: str, calibration: str = "rough", noise: float = 0.0, **cfg) -> dict:
    scenario = load_scenario(calibration)
    result = run_experiment(KinematicBackend(scenario, feature_noise_px=noise), scenario,
                            ExperimentConfig(law=law, **cfg))
    return report_json(RunData.from_result(result))


def failures(rep: dict) -> list[str]:
    return [f"{r.rule.title}: {r.message}" for r in evaluate(RULES, rep) if not r.passed]


@pytest.mark.parametrize("law", ["stacked_mono", "real_stereo"])
@pytest.mark.parametrize("calibration, cfg", [
    ("rough", {}),                                                    # the paper's experiment, default length
    ("rough", {"positioning_steps": 300, "secondary_steps": 60}),     # the CI length
    ("ideal", {}),
])
def test_the_paper_rules_hold_on_the_paper_experiment(law, calibration, cfg):
    rep = report(law, calibration, **cfg)
    assert failures(rep) == []
    applied = [r for r in evaluate(RULES, rep) if r.status != "skip"]
    assert len(applied) >= 18  # most rules judge every run: the law and calibration filters are few


def test_they_hold_with_pixel_noise_too():
    for law in ("stacked_mono", "real_stereo"):
        assert failures(report(law, noise=0.5, positioning_steps=300, secondary_steps=60)) == []


def test_the_roll_rules_have_margin_on_the_numbers_our_runs_give():
    sm, rs = report("stacked_mono"), report("real_stereo")
    pos_sm = sm["phases"]["positioning"]["roll_rate_rad_s_last_100"]
    assert pos_sm == pytest.approx(0.066, abs=0.002)  # the persistent roll, well above the 0.02 bound
    assert rs["phases"]["positioning"]["roll_rate_rad_s_last_100"] < 1e-9
    assert rs["phases"]["secondary"]["roll_rate_rad_s_rms"] < 1e-9


def test_the_decay_rule_follows_the_gain_and_an_unconverged_run_fails():
    # lambda = 0.3: the time constant is 1/0.3 s, the rule's bound is relative to 1/lambda: still passes
    assert failures(report("real_stereo", lam=0.3, positioning_steps=300, secondary_steps=60)) == []
    # a run whose positioning stops long before convergence has no persistent offset to speak of:
    # it is still far from s*, which the "offset, not a divergence" rule catches
    short = report("real_stereo", positioning_steps=20, secondary_steps=0)
    assert any("offset, not a divergence" in f for f in failures(short)), failures(short)
