"""ViSP's task options: the large projection operator of the secondary task (Marey & Chaumette
2010), the pseudo-inverse threshold and joint-limit avoidance (vpServo's), as law and run options."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from vslog import defaults
from vslog.control import StackedMonoLaw
from vslog.control.joint_limits import JointLimitAvoidance
from vslog.control.projector import Projector
from vslog.errors import InvalidValue
from vslog.model import (
    RTOL,
    StereoRig,
    large_projection_operator,
    null_projector,
    projection_switch,
    stereo_interaction,
)
from vslog.model.projection import E0, E1
from vslog.scenario import load_scenario
from vslog_analysis import RunData, analyze
from vslog_sim import ExperimentConfig, KinematicBackend, run_experiment

from .conftest import one_line_exit_2, vslog

finite = st.floats(-3, 3, allow_nan=False)


def test_the_defaults_are_the_model_s():
    assert defaults.PROJECTOR_SWITCH == (E0, E1) and defaults.PINV_THRESHOLD == RTOL


def test_the_switch_is_visps():
    n = np.array([0.0, E0 - 1e-12, E0, 0.4, E1, E1 + 1e-12, 5.0])
    sig = projection_switch(n)
    assert sig[0] == sig[1] == 0.0 and sig[-1] == sig[-2] == 1.0
    np.testing.assert_allclose(sig[2:5], [1 / (1 + math.exp(6)), 0.5, 1 / (1 + math.exp(-6))], rtol=1e-12)
    assert np.all(np.diff(projection_switch(np.linspace(0, 1, 101))) >= 0)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 5), st.lists(finite, min_size=36, max_size=36), st.lists(finite, min_size=6, max_size=6),
       st.floats(0.8, 50.0))
def test_the_large_operator_keeps_the_error_norm_and_five_dofs(m, J_flat, e_flat, scale):
    J = np.array(J_flat[:6 * m]).reshape(m, 6)
    e = np.array(e_flat[:m])
    u = J.T @ e
    assume(np.linalg.norm(u) > 1e-3 and np.linalg.svd(J, compute_uv=False)[0] > 1e-3)
    e = e / np.linalg.norm(e) * scale  # |e| > e1: the large operator alone
    P = large_projection_operator(J, e, null_projector(J))
    np.testing.assert_allclose(P, P.T, atol=1e-12)
    np.testing.assert_allclose(P @ P, P, atol=1e-10)
    assert np.linalg.matrix_rank(P, tol=1e-8) == 5  # whatever the rank of J
    np.testing.assert_allclose(e @ J @ P, 0.0, atol=1e-9 * scale * np.abs(J).max())
    # below e0 it is the classic operator; between, a blend of the two
    small = large_projection_operator(J, e / scale * 0.05, null_projector(J))
    np.testing.assert_allclose(small, null_projector(J), atol=1e-12)


def test_at_the_goal_the_large_operator_is_the_classic_one():
    J = np.random.default_rng(0).normal(size=(3, 6))
    np.testing.assert_array_equal(large_projection_operator(J, np.zeros(3), null_projector(J)), null_projector(J))
    batch = large_projection_operator(np.stack([J, J]), np.array([[0.0, 0, 0], [1.0, 2, 3]]),
                                      np.stack([null_projector(J)] * 2))
    np.testing.assert_array_equal(batch[0], null_projector(J))
    np.testing.assert_allclose(batch[1], large_projection_operator(J, np.array([1.0, 2, 3]), null_projector(J)))


def _move(p: np.ndarray, v: np.ndarray, dt: float) -> np.ndarray:
    """The point in F_e after the rig moves with twist v for dt (first order: p' = p - (v + w x p) dt)."""
    return p - dt * (v[:3] + np.cross(v[3:], p))


class _FeatureStereo(StackedMonoLaw):
    """W = L_st(s), e1 = s - s*: W is the true Jacobian of e1 (eq. 2), unlike stacked mono's L_sm."""

    name = "feature_stereo_test"

    def compute_jacobian(self, s, p):
        z_l, z_r = self.rig.depths(p)
        L = stereo_interaction(self.rig, s, z_l, z_r).reshape(-1, 6)
        return L, L


def test_finite_differences_the_large_projection_keeps_the_image_error():
    """At the current features with W = L_st(s), the large operator's secondary motion leaves
    |e1| unchanged to first order: |e1(p + dp)|^2 - |e1|^2 = O(dt^2) on the real projection,
    while an unprojected motion changes it at first order."""
    rig = StereoRig()
    s_star = (40.0, 0.0, -40.0, 0.0)
    law = _FeatureStereo(rig, s_star, interaction="current", projector=Projector("large", 0.1, 0.7))
    p = np.array([0.06, -0.04, 0.55])
    s = rig.project(p)
    v_sec = np.array([0.3, -0.2, 0.1, 0.05, 0.1, -0.2])
    cmd = law.command(s, v_sec)
    P = law.projector.matrix(cmd.W, cmd.e1, cmd.projector)
    e0 = np.sum((s - np.array(s_star)) ** 2)
    rates = {}
    for name, v in (("projected", P @ v_sec), ("raw", v_sec)):
        rates[name] = [(np.sum((rig.project(_move(p, v, dt)) - np.array(s_star)) ** 2) - e0) / dt
                       for dt in (1e-3, 1e-4, 1e-5)]
    assert abs(rates["raw"][-1]) > 1.0  # px^2/s: a first-order change
    assert abs(rates["projected"][-1]) < 1e-3 * abs(rates["raw"][-1])
    assert abs(rates["projected"][-1]) < abs(rates["projected"][0]) / 50  # O(dt): two decades over two


def test_a_law_with_the_large_operator():
    rig = StereoRig()
    classic = StackedMonoLaw(rig, defaults.S_STAR_PX)
    large = StackedMonoLaw(rig, defaults.S_STAR_PX, projector="large")
    s = np.array([60.0, 20.0, -25.0, 21.0])  # |e1| ~ 30 px: the large operator alone
    v_sec = np.array([0.1, -0.2, 0.05, 0.0, 0.0, 0.0])
    a, b = classic.command(s, v_sec), large.command(s, v_sec)
    np.testing.assert_allclose(a.W, b.W)
    P = large_projection_operator(b.W, b.e1, b.projector)
    np.testing.assert_allclose(b.v, -large.lam * np.linalg.pinv(b.W) @ b.e1 + large.gamma * P @ v_sec, atol=1e-12)
    assert np.linalg.norm(b.v - a.v) > 1e-3
    assert "projector" not in classic.describe() and large.describe()["projector"] == {"kind": "large", "e0": 0.1,
                                                                                       "e1": 0.7}
    with pytest.raises(InvalidValue, match="projector must be one of classic, large"):
        StackedMonoLaw(rig, defaults.S_STAR_PX, projector="huge")
    with pytest.raises(InvalidValue, match="projector_switch must be two numbers 0 <= e0 < e1"):
        Projector("large", 0.7, 0.1)


# -- joint-limit avoidance (vpServo::secondaryTaskJointLimitAvoidance) -------------------------
LIMITS = np.array([[-1.0, 1.0]] * 3)  # span 2: rho 0.1 -> safe within +-0.8, rho1 0.3 -> C1 beyond +-0.86


def test_no_correction_inside_the_safe_range():
    jla = JointLimitAvoidance()
    np.testing.assert_array_equal(jla.joint_velocity([0.79, -0.79, 0.0], [1.0, 1.0, 1.0], LIMITS, np.eye(3)), 0.0)


def test_beyond_the_band_the_correction_cancels_and_reverses_the_motion():
    """Zone C1 with P = I: q2_i = -(1 + lambda_tune) |dq_i| sign(q_i): the joint moves away."""
    jla = JointLimitAvoidance(lambda_tune=0.7)
    q2 = jla.joint_velocity([0.95, -0.95, 0.0], [0.4, -0.3, 0.2], LIMITS, np.eye(3))
    np.testing.assert_allclose(q2, [-1.7 * 0.4, 1.7 * 0.3, 0.0], rtol=1e-12)


def test_the_onset_is_visps_logistic_with_a_clamped_size():
    jla = JointLimitAvoidance(rho=0.1, rho1=0.3, lambda_tune=0.5)
    l0, l1 = 0.8, 0.8 + 0.1 * 0.3 * 2  # the band's two ends above
    mid = 0.5 * (l0 + l1)  # the logistic is 1/2 there
    q2 = jla.joint_velocity([mid, 0.0, 0.0], [3.0, 0.0, 0.0], LIMITS, np.eye(3))  # b = 3 clamped to 1
    np.testing.assert_allclose(q2, [-0.5 * 1.5, 0.0, 0.0], rtol=1e-12)
    P = np.array([[0.5, 0.5, 0], [0.5, 0.5, 0], [0, 0, 1.0]])  # another joint shares the correction
    q2 = jla.joint_velocity([mid, 0.0, 0.0], [0.2, 0.0, 0.0], LIMITS, P)  # b = 0.2 / 0.5
    np.testing.assert_allclose(q2, -0.5 * 1.5 * 0.4 * P[:, 0], rtol=1e-12)


@pytest.mark.parametrize("kw, name", [({"rho": 0.5}, "rho"), ({"rho1": 0.0}, "rho1"),
                                      ({"lambda_tune": -1}, "lambda_tune")])
def test_bad_joint_limit_options_name_themselves(kw, name):
    with pytest.raises(InvalidValue) as exc:
        JointLimitAvoidance(**kw)
    assert exc.value.name == name


# -- as run options --------------------------------------------------------------------------------
def test_a_default_config_records_no_task_option():
    d = ExperimentConfig().to_dict()
    assert not {"projector", "projector_switch", "pinv_threshold", "joint_limit_avoidance"} & set(d)
    d = ExperimentConfig(projector="large", pinv_threshold=1e-6, joint_limit_avoidance=(0.1, 0.3, 0.7)).to_dict()
    assert (d["projector"], d["pinv_threshold"], d["joint_limit_avoidance"]) == ("large", 1e-6, (0.1, 0.3, 0.7))
    for kw, name in (({"projector": "x"}, "projector"), ({"pinv_threshold": 1.5}, "pinv_threshold"),
                     ({"joint_limit_avoidance": (0.7, 0.3, 0.7)}, "rho")):
        with pytest.raises(InvalidValue) as exc:
            ExperimentConfig(**kw)
        assert exc.value.name == name


@pytest.mark.parametrize("law, switch", [("stacked_mono", (0.01, 0.05)), ("real_stereo", (1e-5, 1e-4))])
@pytest.mark.parametrize("interaction", ["desired", "current"])
def test_the_analysis_rebuilds_the_task_options(law, switch, interaction):
    """The switch below the persistent error of the rough rig (px, m): the large operator acts."""
    sc = load_scenario("rough")
    cfg = ExperimentConfig(law=law, interaction=interaction, projector="large", projector_switch=switch,
                           pinv_threshold=1e-6, positioning_steps=120, secondary_steps=120)
    a = analyze(RunData.from_result(run_experiment(KinematicBackend(sc), sc, cfg)))
    assert a.agreement.ok, a.agreement.summary_line()
    assert a.json["config"]["projector"] == "large" and a.json["config"]["pinv_threshold"] == 1e-6
    plain = analyze(RunData.from_result(run_experiment(KinematicBackend(sc), sc, ExperimentConfig(
        law=law, interaction=interaction, positioning_steps=120, secondary_steps=120))))
    assert "projector" not in plain.json["config"]
    assert a.json["phases"]["secondary"]["final_twist"] != plain.json["phases"]["secondary"]["final_twist"]


def test_the_sweep_keys_run_and_leave_default_ids_alone():
    """The task options are absent from a run's options unless set, as every option of
    vslog.run_options with no sweep default: the ids of sweeps that do not set them stay as they were."""
    from vslog.run_options import RUN_OPTIONS
    from vslog.sweep import parse_sweep
    from vslog_sim.sweep_tasks import command_line, experiment_config

    task = ("projector", "projector_switch", "pinv_threshold", "joint_limit_avoidance", "jla_rho", "jla_rho1",
            "jla_lambda_tune")
    assert all(RUN_OPTIONS[k][2] is None for k in task)
    plain = next(parse_sweep('[run]\nlaw = "real_stereo"\n').runs())
    assert not set(task) & set(plain.options)
    cfg = experiment_config(plain)
    assert (cfg.projector, cfg.pinv_threshold, cfg.joint_limit_avoidance) == ("classic", 1e-9, None)
    spec = next(parse_sweep('[run]\nlaw = "real_stereo"\nprojector = "large"\npinv_threshold = 1e-6\n'
                            'joint_limit_avoidance = true\njla_rho = 0.2\nbackend = "robosuite"\n').runs())
    cfg = experiment_config(spec)
    assert (cfg.projector, cfg.pinv_threshold, cfg.joint_limit_avoidance) == ("large", 1e-6, (0.2, 0.3, 0.7))
    assert spec.run_id != plain.run_id
    line = command_line(spec)
    assert line[line.index("--projector") + 1] == "large" and "--joint-limit-avoidance" in line


def test_joint_limit_avoidance_needs_joints(tmp_path):
    one_line_exit_2(vslog("run", "--backend", "kinematic", "--joint-limit-avoidance", "--out", tmp_path),
                    "--joint-limit-avoidance needs the robosuite backend (the kinematic one has no joints)")
    one_line_exit_2(vslog("run", "--backend", "kinematic", "--projector-switch", "0.7", "0.1", "--out", tmp_path),
                    "--projector-switch must be two numbers 0 <= e0 < e1")
    assert not list(tmp_path.iterdir())


@pytest.mark.slow
def test_joint_limit_avoidance_on_the_robosuite_arm(tmp_path):
    """rho 0.2: the elbow (E1) starts within 20 % of its range, so the avoidance acts from the
    start; its twist is logged, the analysis adds it and agrees, the margins are reported."""
    from mcap.reader import make_reader

    from vslog.log import read_run
    from vslog.log.step_encoding import encode_steps

    common = ["run", "--backend", "robosuite", "--law", "real_stereo", "--positioning-steps", "30",
              "--secondary-steps", "30", "--images", "none", "--no-progress"]
    out = vslog(*common, "--joint-limit-avoidance", "--jla-rho", "0.2", "--out", tmp_path / "on")
    assert out.returncode == 0, out.stderr
    assert vslog(*common, "--out", tmp_path / "off").returncode == 0
    on, off = read_run(tmp_path / "on" / "real_stereo.mcap"), read_run(tmp_path / "off" / "real_stereo.mcap")
    assert on.arrays["v_jla"].shape == (60, 6) and np.abs(on.arrays["v_jla"]).max() > 1e-4
    assert "v_jla" not in off.arrays
    np.testing.assert_allclose(on.arrays["v_ker"] + on.arrays["v_range"], on.arrays["v_cmd"], atol=1e-12)
    with open(tmp_path / "on" / "real_stereo.mcap", "rb") as f:
        raw = [m.data for _, _, m in make_reader(f).iter_messages(topics=["/servo/step"])]
    assert encode_steps(on.arrays, on.law) == raw
    a, b = analyze(tmp_path / "on" / "real_stereo.mcap"), analyze(tmp_path / "off" / "real_stereo.mcap")
    assert a.agreement.ok, a.agreement.summary_line()
    assert a.json["config"]["joint_limit_avoidance"] == [0.2, 0.3, 0.7] and "joint_limit_avoidance" not in b.json[
        "config"]
    assert a.json["joint_limits"]["available"] and b.json["joint_limits"]["available"]
    again = vslog("run", "--from", tmp_path / "on" / "real_stereo.mcap", "--out", tmp_path / "again", "--no-progress")
    assert again.returncode == 0, again.stderr
    assert vslog("compare", tmp_path / "on" / "real_stereo.mcap", tmp_path / "again" / "real_stereo.mcap",
                 "--exact").returncode == 0
