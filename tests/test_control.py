"""The control laws of section 3 (eq. 10-11), checked against the model."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vslog.control import OrbitTask, RealStereoLaw, StackedMonoLaw, make_law
from vslog.model import (
    StereoRig,
    kernel_basis_eq6,
    pinv,
    principal_angles,
    stereo_interaction,
    triangulate,
)

S_STAR = np.array([40.0, 0.0, -40.0, 0.0])
small = st.floats(-30.0, 30.0, allow_nan=False)


@given(st.lists(small, min_size=4, max_size=4).map(np.array), st.floats(0.1, 5.0))
def test_real_stereo_primary_term_is_the_pseudo_inverse_of_L_st(ds, lam):
    """-lambda W+ e1 = -lambda L_3D*+ (L_3D^st*)+ (s - s*) = -lambda L_st*+ (s - s*)  ((AB)+ = B+ A+)."""
    rig = StereoRig()
    law = RealStereoLaw(rig, S_STAR, lam=lam)
    s = S_STAR + ds
    z = triangulate(rig, S_STAR)[2]
    L_st_star = stereo_interaction(rig, S_STAR, z, z)
    np.testing.assert_allclose(law.command(s).v, -lam * pinv(L_st_star) @ (s - S_STAR), atol=1e-12)


def test_W_and_its_kernel_per_law():
    rig = StereoRig()
    rs, sm = RealStereoLaw(rig, S_STAR), StackedMonoLaw(rig, S_STAR)
    c_rs, c_sm = rs.command(S_STAR), sm.command(S_STAR)
    assert c_rs.W.shape == (3, 6) and c_rs.W_rank == 3 and c_rs.W_kernel.shape == (6, 3)
    assert c_sm.W.shape == (4, 6) and c_sm.W_rank == 4 and c_sm.W_kernel.shape == (6, 2)
    p_star = np.array([0.0, 0.0, rig.baseline * rig.fu / 80.0])
    np.testing.assert_allclose(rs.p_star[0], p_star, atol=1e-15)
    assert np.rad2deg(principal_angles(c_rs.W_kernel, kernel_basis_eq6(p_star))).max() < 1e-6


@pytest.mark.parametrize("law_name", ["real_stereo", "stacked_mono"])
def test_secondary_term_lies_in_the_kernel_and_the_twist_splits(law_name):
    rig = StereoRig()
    law = make_law(law_name, rig, S_STAR, gamma=0.2)
    s = S_STAR + np.array([3.0, -2.0, 1.0, 4.0])
    v_sec = OrbitTask()(0.7)
    c = law.command(s, v_sec)
    np.testing.assert_allclose(c.W @ (c.projector @ v_sec), 0.0, atol=1e-9)
    np.testing.assert_allclose(c.v_ker + c.v_range, c.v, atol=1e-15)
    np.testing.assert_allclose(c.W_kernel @ (c.W_kernel.T @ c.v), c.v_ker, atol=1e-12)
    # the primary term has no kernel component: v_ker is exactly the projected secondary task
    np.testing.assert_allclose(c.v_ker, 0.2 * c.projector @ v_sec, atol=1e-12)


def test_real_stereo_secondary_motion_is_v1_v2_without_roll():
    """Section 4.3: T_x, T_y produce W_y, W_x and T_z (kernel vectors v1, v2); W_z stays 0."""
    law = RealStereoLaw(StereoRig(), S_STAR, gamma=1.0)
    v = law.command(S_STAR, np.array([0.1, 0.05, 0, 0, 0, 0])).v
    z = law.p_star[0, 2]
    assert v[5] == pytest.approx(0.0, abs=1e-15)
    # in span(v1, v2): T_y = z W_x, T_x = -z W_y
    assert v[1] == pytest.approx(z * v[3]) and v[0] == pytest.approx(-z * v[4])


def test_interaction_at_current_and_mean_features():
    rig = StereoRig()
    s = S_STAR + np.array([10.0, 5.0, 8.0, 5.0])
    for name in ("real_stereo", "stacked_mono"):
        d = make_law(name, rig, S_STAR, interaction="desired").command(s)
        c = make_law(name, rig, S_STAR, interaction="current").command(s)
        m = make_law(name, rig, S_STAR, interaction="mean").command(s)
        assert not np.allclose(d.W, c.W)
        np.testing.assert_allclose(m.W, 0.5 * (d.W + c.W), atol=1e-12)
        # at s = s* all three coincide
        at_star = make_law(name, rig, S_STAR, interaction="current").command(S_STAR)
        np.testing.assert_allclose(at_star.W, make_law(name, rig, S_STAR).command(S_STAR).W, atol=1e-12)


def test_true_depth_needs_the_ground_truth_point():
    law = make_law("real_stereo", StereoRig(), S_STAR, interaction="current", depth="true")
    with pytest.raises(ValueError, match="depth='true' needs p_e_true"):
        law.command(S_STAR)
    c = law.command(S_STAR, p_e_true=np.array([0.0, 0.0, 0.5]))
    np.testing.assert_allclose(c.W[:, 3:], [[0, -0.5, 0], [0.5, 0, 0], [0, 0, 0]])


def test_two_points_leave_the_rotation_about_their_line_three_points_nothing():
    """The paper's future work: 2 points -> ker is the rotation about the joining line; 3 -> empty."""
    rig = StereoRig()
    p1, p2, p3 = np.array([0.0, 0.0, 0.5]), np.array([0.05, 0.0, 0.5]), np.array([0.0, 0.05, 0.55])
    two = np.concatenate([rig.project(p1), rig.project(p2)])
    c2 = RealStereoLaw(rig, two).command(two)
    assert c2.W_rank == 5 and c2.W_kernel.shape == (6, 1)
    k = c2.W_kernel[:, 0] / np.linalg.norm(c2.W_kernel[3:, 0])
    axis = (p2 - p1) / np.linalg.norm(p2 - p1)
    assert abs(abs(k[3:] @ axis) - 1) < 1e-9  # a rotation about the line's direction...
    np.testing.assert_allclose(k[:3], np.cross(p1, k[3:]), atol=1e-9)  # ...through p1 (L_3D(p1) k = 0)
    three = np.concatenate([two, rig.project(p3)])
    assert RealStereoLaw(rig, three).command(three).W_rank == 6


def test_bad_law_options_are_rejected():
    rig = StereoRig()
    with pytest.raises(ValueError, match=r"law mono: no such law \(laws: real_stereo, stacked_mono, ibvs"):
        make_law("mono", rig, S_STAR)
    with pytest.raises(ValueError, match=r"lam must be a finite number in \(0, 1000\]"):
        make_law("real_stereo", rig, S_STAR, lam=0.0)
    with pytest.raises(ValueError, match="s_star must be a flat vector of 4n features"):
        make_law("real_stereo", rig, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="'sideways' is not a valid InteractionAt"):
        make_law("real_stereo", rig, S_STAR, interaction="sideways")


def test_orbit_task_is_zero_before_the_secondary_phase():
    task = OrbitTask()
    np.testing.assert_array_equal(task(-0.1), np.zeros(6))
    v = task(0.0)
    assert v[0] == pytest.approx(0.6 * 0.2 * np.pi) and v[1] == 0.0
    assert task(1.25)[1] == pytest.approx(-0.6 * 0.2 * np.pi * np.sin(0.2 * np.pi * 1.25))
