"""The laws on rigs of 1 to 4 cameras, the adaptive gain and the stop rules."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vslog.control import AdaptiveGain, IbvsLaw, RealStereoLaw, StackedMonoLaw, make_law, parse_gain
from vslog.control.stop import StopRule
from vslog.errors import InvalidValue
from vslog.model import (
    PinholeCamera,
    Rig,
    StereoRig,
    make_transform,
    naive_interaction,
    pinv,
    rig_interaction,
    so3_exp,
    stereo_interaction,
    translation,
)

from .strategies import n_rigs, points_in_front

settings.register_profile("vslog", max_examples=40, deadline=None)
settings.load_profile("vslog")


def _features(rig: Rig, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    p = np.atleast_2d(p)
    return rig.project(p).ravel(), np.stack(rig.depths(p), -1)


@given(n_rigs().filter(lambda r: r.n_cameras >= 2), points_in_front(), points_in_front())
def test_real_stereo_on_n_cameras_is_the_proper_stack_pseudo_inverse(rig, p_star, p):
    """Eq. 8 with N cameras: -lambda W+ e1 = -lambda L+ (s - s*) at s* (one point; the paper's check,
    section 3, for any N >= 2)."""
    s_star, _ = _features(rig, p_star)
    s, _ = _features(rig, p)
    law = RealStereoLaw(rig, s_star, lam=0.7, gamma=0.0)
    L = rig_interaction(rig, s_star, np.stack(rig.depths(law.p_star[0]), -1))
    expected = -0.7 * pinv(L) @ (s - s_star)
    got = law.command(s).v
    np.testing.assert_allclose(got, expected, atol=1e-7 * (1 + np.abs(expected).max()))


@given(n_rigs(), points_in_front(), points_in_front())
def test_ibvs_and_stacked_mono_use_the_proper_and_the_naive_stack(rig, p_star, p):
    s_star, z_star = _features(rig, p_star)
    s, _ = _features(rig, p)
    extra = {"p_star": p_star[None]} if rig.n_cameras == 1 else {}
    depth = "desired" if rig.n_cameras == 1 else "estimated"
    ibvs = IbvsLaw(rig, s_star, lam=0.5, gamma=0.0, depth=depth, **extra)
    mono = StackedMonoLaw(rig, s_star, lam=0.5, gamma=0.0, depth=depth, **extra)
    L = rig_interaction(rig, s_star, z_star[0])
    np.testing.assert_allclose(ibvs.command(s).W, L, rtol=1e-9, atol=1e-9 * np.abs(L).max())
    N = naive_interaction(rig, s_star, z_star[0])
    np.testing.assert_allclose(mono.command(s).W, N, rtol=1e-9, atol=1e-9 * np.abs(N).max())
    e = s - s_star
    np.testing.assert_allclose(ibvs.command(s).e1, e)
    v = ibvs.command(s).v
    np.testing.assert_allclose(v, -0.5 * pinv(L) @ e, atol=1e-9 * (1 + np.abs(v).max()))


def test_ibvs_on_the_stereo_rig_is_the_real_stereo_jacobian():
    rig = StereoRig()
    s_star = np.array([40.0, 0.0, -40.0, 0.0])
    law = make_law("ibvs", rig, s_star, interaction="desired")
    p = law.p_star[0]
    z_l, z_r = rig.depths(p)
    np.testing.assert_allclose(law.command(s_star + 1).L, stereo_interaction(rig, s_star, z_l, z_r), atol=1e-12)
    assert law.command(s_star + 1).W_rank == 3


def test_one_camera_depths():
    """With one camera: the true depth, the goal's depth at the current features, or a constant."""
    cam = PinholeCamera(800.0, 800.0, width=1000, height=1000)
    rig = Rig([cam])
    p_star = np.array([[-0.1, -0.1, 0.75], [0.1, -0.1, 0.75], [0.1, 0.1, 0.75], [-0.1, 0.1, 0.75]])
    s_star = rig.project(p_star).ravel()
    p_true = p_star + [0.02, -0.01, 0.3]
    s = rig.project(p_true).ravel()
    true = IbvsLaw(rig, s_star, interaction="current", depth="true", p_star=p_star)
    np.testing.assert_allclose(true.command(s, p_e_true=p_true.ravel()).L,
                               rig_interaction(rig, s.reshape(4, 2), np.stack(rig.depths(p_true), -1)).reshape(-1, 6))
    desired = IbvsLaw(rig, s_star, interaction="current", depth="desired", p_star=p_star)
    L_des = rig_interaction(rig, s.reshape(4, 2), np.full((4, 1), 0.75)).reshape(-1, 6)
    np.testing.assert_allclose(desired.command(s).L, L_des, atol=1e-9)
    const = IbvsLaw(rig, s_star, interaction="current", depth=0.5, p_star=p_star)
    np.testing.assert_allclose(const.command(s).L, rig_interaction(rig, s.reshape(4, 2), np.full((4, 1), 0.5))
                               .reshape(-1, 6), atol=1e-9)
    assert const.command(s).z_hat == pytest.approx(0.5) and const.describe()["depth"] == 0.5
    assert true.command(s, p_e_true=p_true.ravel()).z_hat == pytest.approx(p_true[0, 2])


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"depth": "estimated"}, r"estimated \(triangulated\) needs 2 or more cameras"),
    ({"depth": -1.0}, "a constant depth must be a finite number of metres > 0"),
    ({"depth": "far"}, "must be one of estimated, true, desired or a depth in metres"),
])
def test_one_camera_bad_depths(kwargs, message):
    rig = Rig([PinholeCamera(800.0, 800.0)])
    with pytest.raises(InvalidValue, match=message):
        IbvsLaw(rig, [10.0, 0.0], p_star=[[0.01, 0.0, 0.8]], **kwargs)


def test_laws_refuse_what_a_rig_cannot_do():
    one = Rig([PinholeCamera(800.0, 800.0)])
    with pytest.raises(InvalidValue, match="real_stereo needs 2 or more cameras, the rig has 1") as err:
        RealStereoLaw(one, [10.0, 0.0], depth="true", p_star=[[0.01, 0.0, 0.8]])
    assert err.value.name == "law"
    with pytest.raises(ValueError, match="p_star .* is needed with one camera"):
        IbvsLaw(one, [10.0, 0.0], depth="true")
    with pytest.raises(InvalidValue, match="is for one camera"):
        IbvsLaw(StereoRig(), [40.0, 0.0, -40.0, 0.0], depth="desired")


@given(st.floats(0.01, 100.0), st.floats(0.01, 10.0), st.floats(0.01, 100.0), st.floats(0.0, 10.0))
def test_the_adaptive_gain_is_vispts_formula(l0_extra, linf, slope, x):
    l0 = linf + l0_extra
    g = AdaptiveGain(l0, linf, slope)
    expected = (l0 - linf) * math.exp(-slope * x / (l0 - linf)) + linf
    assert g(x) == pytest.approx(expected, rel=1e-12)
    assert g(0.0) == pytest.approx(l0, rel=1e-12)
    h = 1e-7 * (l0 - linf) / slope
    assert (g(h) - g(0.0)) / h == pytest.approx(-slope, rel=1e-5)  # the slope at 0 is -SLOPE0 (ViSP's lambda'_0)
    assert linf <= g(x) <= l0


@pytest.mark.parametrize(("text", "message"), [
    ("adaptive:0.4,4,30", "L0 must be > LINF"),
    ("adaptive:4,4,30", "L0 must be > LINF"),
    ("adaptive:4,0.4,0", "SLOPE0 must be > 0"),
    ("adaptive:4,0.4,-1", "SLOPE0 must be > 0"),
    ("adaptive:4,0.4", "adaptive takes three numbers"),
    ("adaptive:4,x,1", "adaptive takes three numbers"),
    ("adaptive:4,0,1", r"LINF \(the gain for large errors\) must be > 0"),
    ("fast", "must be a number or adaptive:L0,LINF,SLOPE0"),
])
def test_bad_gains_name_the_problem(text, message):
    with pytest.raises(InvalidValue, match=message) as err:
        parse_gain(text)
    assert err.value.name == "gain"


def test_the_adaptive_gain_is_evaluated_at_the_task_twist():
    """ViSP evaluates the gain at |W+ e1|_inf (the twist), not at |e1|_inf."""
    rig = StereoRig()
    s_star = np.array([40.0, 0.0, -40.0, 0.0])
    gain = AdaptiveGain(4.0, 0.4, 30.0)
    law = make_law("stacked_mono", rig, s_star, lam=gain, gamma=0.0)
    s = s_star + [5.0, -3.0, 4.0, -2.0]
    c = law.command(s)
    twist = pinv(c.W) @ c.e1
    assert c.gain == pytest.approx(gain(float(np.abs(twist).max())), rel=1e-12) != gain(float(np.abs(c.e1).max()))
    np.testing.assert_allclose(c.v, -c.gain * twist, atol=1e-15)
    assert law.describe()["gain"]["kind"] == "adaptive" and law.describe()["lambda"] == 4.0


def test_stop_rules_measure_what_visp_and_mvtb_measure():
    rig = Rig([PinholeCamera(800.0, 400.0), PinholeCamera(500.0, 250.0, translation(0.1, 0, 0))])
    s_star = np.zeros(8)
    s = np.array([8.0, 4.0, 5.0, 2.5, 0.0, 0.0, 0.0, 0.0])
    assert StopRule("sumsq", 1e-3).error(rig, s, s_star) == pytest.approx(4 * 1e-4)
    assert StopRule("px", 1.0).error(rig, s, s_star) == pytest.approx(math.sqrt(64 + 16 + 25 + 6.25))
    assert StopRule("sumsq", 4.1e-4).reached(rig, s, s_star) and not StopRule("sumsq", 4e-4).reached(rig, s, s_star)
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(InvalidValue, match="must be a finite number > 0"):
            StopRule("px", bad)


@given(n_rigs(), points_in_front(), points_in_front())
def test_one_step_of_the_loop_moves_the_features_as_the_law_predicts(rig, p_star, p):
    """A finite-difference check of the law's L and the free-flying rig together: over a short
    period h, (s(h) - s(0)) / h = L v (current interaction, true depth)."""
    from vslog.model import invert, se3_exp, transform_points

    s_star, _ = _features(rig, p_star)
    s, _ = _features(rig, p)
    extra = {"p_star": p_star[None]} if rig.n_cameras == 1 else {}
    law = IbvsLaw(rig, s_star, lam=1.0, gamma=0.0, interaction="current", depth="true", **extra)
    c = law.command(s, p_e_true=p)
    h = 1e-6
    moved = rig.project(transform_points(invert(se3_exp(h * c.v)), p))
    fd = (moved - s) / h
    np.testing.assert_allclose(fd, c.L @ c.v, atol=1e-3 * (1 + np.abs(fd).max()))


def test_a_rotated_camera_rig_runs_ibvs_to_its_goal():
    """One camera turned 90 deg about the optical axis of F_e and set aside: ibvs converges (the
    screw transform carries the camera's motion to F_e's twist)."""
    from vslog.model import transform_points
    from vslog.scenario import parse_scenario
    from vslog.target import load_target
    from vslog_sim.experiment import ExperimentConfig, run_experiment
    from vslog_sim.kinematic import KinematicBackend

    sc = parse_scenario('[[camera]]\nfu = 600.0\nposition_m = [0.1, 0.0, 0.0]\nrotation_deg = [0.0, 0.0, 90.0]\n'
                        '[start]\nobject_in_e_m = [0.1, 0.0, 0.6]\n')
    target = load_target("square")
    cam = sc.nominal.cameras[0]
    c_T_o = make_transform(so3_exp(np.deg2rad([3.0, -4.0, 10.0])), np.array([0.02, 0.01, 0.55]))
    goal = make_transform(np.eye(3), np.array([0.0, 0.0, 0.45]))
    p_star = transform_points(cam.e_T_c @ goal, target.points_o())
    cfg = ExperimentConfig(law="ibvs", s_star=tuple(sc.nominal.project(p_star).ravel()), lam=1.0,
                           positioning_steps=400, secondary_steps=0, interaction="current", depth="true",
                           p_star=tuple(p_star.ravel()), stop_px=1e-3)
    result = run_experiment(KinematicBackend(sc, target=target, e_T_object=cam.e_T_c @ c_T_o), sc, cfg)
    assert result.summary["convergence"]["iteration"] is not None
    assert result.stopped_reason is None
