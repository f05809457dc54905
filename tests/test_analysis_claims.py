"""Real kinematic runs reproduce the paper's claims (docs/theory.md, section 5), as the report computes
them from the logs; values are computed, not hard-coded results."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from vslog.scenario import load_scenario
from vslog_analysis import RunData, analyze, discrete_time_constant
from vslog_sim.experiment import ExperimentConfig, run_experiment
from vslog_sim.kinematic import KinematicBackend


@functools.cache
def _result(law: str, calibration: str = "rough", **options):
    sc = load_scenario(calibration)
    return run_experiment(KinematicBackend(sc), sc, ExperimentConfig(law=law, **options))


def kinematic_run(law: str, calibration: str = "rough", **options) -> RunData:
    """A fresh RunData of a real kinematic run (the run itself is cached; arrays are copies)."""
    return RunData.from_result(_result(law, calibration, **dict(sorted(options.items()))))


@pytest.fixture(scope="module")
def rough():
    return {law: analyze(kinematic_run(law)) for law in ("stacked_mono", "real_stereo")}


@pytest.mark.parametrize("law", ["stacked_mono", "real_stereo"])
def test_claim1_ranks_and_kernels(rough, law) -> None:
    j = rough[law].json
    assert j["rank"]["L_st"] == {"min": 3, "max": 3, "expected": 3, "steps_not_expected": 0}
    assert j["rank"]["L_sm"]["min"] == j["rank"]["L_sm"]["max"] == 4
    assert j["kernel_vs_eq6_max_angle_deg"] < 1e-8
    assert j["eq8_max_residual_rel"] < 1e-12
    # rough calibration: the measured features are not the nominal image of any point
    assert j["feature_residual_px"]["rms"] > 1.0
    # the law's W: L_3D (rank 3) for real stereo, L_sm (rank 4) for stacked mono
    assert j["rank"]["W"]["max"] == {"real_stereo": 3, "stacked_mono": 4}[law]


def test_claim2_positioning(rough) -> None:
    sm, st = (rough[k].json["phases"]["positioning"] for k in ("stacked_mono", "real_stereo"))
    for p in (sm, st):
        assert 0.5 < p["time_constant_s"] < 2.0 and p["error_fit_r2"] > 0.99
        assert 1.0 < max(abs(x) for x in p["final_error_px"]) < 10.0  # the persistent offset
        np.testing.assert_allclose(p["offset_px"], p["final_error_px"], atol=0.5)
    assert sm["roll_rate_rad_s_last_100"] > 0.02
    assert st["roll_rate_rad_s_last_100"] < 1e-9
    assert abs(sm["roll_angle_rad"]) > 0.1 and abs(st["roll_angle_rad"]) < 1e-9


def test_claim2_ideal_calibration_reaches_s_star() -> None:
    for law in ("stacked_mono", "real_stereo"):
        j = analyze(kinematic_run(law, "ideal")).json
        assert max(abs(x) for x in j["phases"]["positioning"]["final_error_px"]) < 1.0
        assert j["feature_residual_px"]["max"] < 1e-6


@pytest.mark.parametrize("lam", [1.0, 2.0])
def test_time_constant_follows_lambda_with_current_interaction(lam) -> None:
    """Evaluated at the current features the loop is e_dot ~ -lambda e: tau ~ 1/lambda (sampled)."""
    j = analyze(kinematic_run("real_stereo", "ideal", lam=lam, interaction="current")).json
    p = j["phases"]["positioning"]
    assert p["time_constant_s"] == pytest.approx(discrete_time_constant(lam, 1 / 30), rel=0.05)
    assert p["time_constant_expected_s"] == 1 / lam


def test_claim3_secondary(rough) -> None:
    sm, st = (rough[k] for k in ("stacked_mono", "real_stereo"))
    assert st.json["phases"]["secondary"]["roll_rate_rad_s_rms"] < 1e-9
    assert sm.json["phases"]["secondary"]["roll_rate_rad_s_rms"] > 0.02
    for a in (sm, st):
        sec = a.json["phases"]["secondary"]
        assert sec["twist_kernel_fraction_L_st"] > 0.99  # the orbit lies in ker L_st
        d = sec["object_distance_m"]
        assert d["max"] - d["min"] < 0.01  # keeps the object at its distance
        # T_x, T_y produce W_y, W_x (kernel vectors v1, v2 of eq. 6): rotation rates about x and y
        sel = a.rec.phase_mask(2)
        assert np.abs(a.rec.v_eq6[sel, :2]).max() > 0.01


@pytest.mark.parametrize("law", ["stacked_mono", "real_stereo"])
def test_claim4_depth(rough, law) -> None:
    assert rough[law].json["depth"]["rmse_m"] < 0.01


@pytest.mark.parametrize("law", ["stacked_mono", "real_stereo"])
@pytest.mark.parametrize("interaction", ["desired", "current", "mean"])
@pytest.mark.parametrize("depth", ["estimated", "true"])
def test_agreement_on_every_law_option(law, interaction, depth) -> None:
    a = analyze(kinematic_run(law, interaction=interaction, depth=depth, secondary_steps=60))
    assert a.agreement.ok, a.agreement.summary_line()
    assert a.agreement.not_logged == []
    assert a.json["agreement"]["steps_compared"] == 360


def test_lost_feature_steps_are_excluded_and_said_so() -> None:
    run = kinematic_run("stacked_mono")
    a = run.arrays
    lost = np.arange(120, 135)
    # as the loop records a lost step: invalid, no features, the rig held still
    a["valid"][lost] = False
    a["s"][lost] = np.nan
    for k in ("v_cmd", "v_ker", "v_range"):
        a[k][lost] = 0.0
    a["e1"][lost] = np.nan
    res = analyze(run)
    j = res.json
    assert j["excluded_steps"]["lost_features"] == 15 and j["excluded_steps"]["iterations"] == "120-134"
    assert j["phases"]["positioning"]["analysable_steps"] == 285
    assert j["phases"]["positioning"]["error_fit_points"] == 285
    assert any("15 steps with lost features (iterations 120-134)" in n for n in j["notes"])
    assert res.agreement.ok
    assert np.isnan(res.rec.sv_L_st[lost]).all() and (res.rec.rank_L_st[lost] == -1).all()


def test_report_json_is_strict_json() -> None:
    import json

    a = analyze(kinematic_run("real_stereo", secondary_steps=0))
    text = json.dumps(a.json, allow_nan=False)  # NaN would be invalid JSON
    j = json.loads(text)
    assert j["phases"]["secondary"]["steps"] == 0 and j["phases"]["secondary"]["roll_rate_rad_s_rms"] is None


def test_joint_limit_margin_from_logged_joints_and_metadata_limits() -> None:
    """As the robosuite backend logs them: q per step, limits in metadata backend.joint_limits_rad."""
    run = kinematic_run("stacked_mono", secondary_steps=60)
    n = run.n_steps
    q = np.zeros((n, 2))
    q[:, 1] = np.linspace(0.0, 0.9, n)  # joint 1 creeps toward its upper limit of 1.0
    run.arrays["q"] = q
    run.metadata = {**run.metadata, "backend": {**run.metadata["backend"], "joint_limits_rad": [[-2, 2], [-1, 1]]}}
    from vslog_analysis.rundata import _q_limits_from_metadata

    run.q_limits = _q_limits_from_metadata(run.metadata)
    a = analyze(run)
    jl = a.json["joint_limits"]
    assert jl["available"] and jl["joint"] == 1 and jl["iteration"] == n - 1
    assert jl["min_margin_rad"] == pytest.approx(0.1) and jl["min_margin_fraction"] == pytest.approx(0.05)
    phases = a.json["phases"]
    assert phases["positioning"]["joint_margin_min_rad"] > phases["secondary"]["joint_margin_min_rad"]
    from vslog_analysis.figures import render_figures

    assert "joint_margin" in [f.spec.name for f in render_figures([a])]


def test_measured_roll_follows_the_commanded_roll_on_the_kinematic_backend(rough) -> None:
    """The kinematic rig moves exactly as commanded: v_meas at step k is v_cmd of step k - 1, so the
    measured statistics equal the commanded ones one step earlier."""
    for _law, a in rough.items():
        p = a.json["phases"]["positioning"]
        wz = np.asarray(a.run.arrays["v_cmd"])[:, 5]
        n = p["steps"]
        assert p["measured_roll_rate_rad_s_last_100"] == pytest.approx(np.mean(np.abs(wz[n - 101:n - 1])), abs=1e-15)
    sm = rough["stacked_mono"].json["phases"]["positioning"]["measured_roll_rate_rad_s_last_100"]
    st = rough["real_stereo"].json["phases"]["positioning"]["measured_roll_rate_rad_s_last_100"]
    assert sm > 0.02 and st < 1e-9
