"""The paper's section 2, checked over random rigs and points (hypothesis)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings

from vslog.model import (
    StereoRig,
    depth_from_disparity,
    interaction_3d,
    invert,
    kernel,
    kernel_basis_eq6,
    numerical_rank,
    point_interaction,
    principal_angles,
    screw_transform,
    se3_exp,
    stacked_mono_interaction,
    stereo_interaction,
    stereo_point_jacobian,
    transform_points,
    triangulate,
)

from .strategies import points_in_front, rigs, twists

settings.register_profile("vslog", max_examples=60, deadline=None)
settings.load_profile("vslog")


def features(rig: StereoRig, p: np.ndarray):
    s = rig.project(p)
    z_l, z_r = rig.depths(p)
    return s, z_l, z_r


@given(rigs(), points_in_front())
def test_real_stereo_has_rank_3_and_the_eq6_kernel(rig, p):
    s, z_l, z_r = features(rig, p)
    L_st = stereo_interaction(rig, s, z_l, z_r)
    assert numerical_rank(L_st) == 3
    angles = np.rad2deg(principal_angles(kernel(L_st, dim=3), kernel_basis_eq6(p)))
    assert angles.max() < 1e-5, f"ker L_st is {angles.max():.2e} deg away from the eq. 6 span"


@given(rigs(parallel=True), points_in_front())
def test_stacked_mono_has_rank_4(rig, p):
    s, z_l, z_r = features(rig, p)
    L_sm = stacked_mono_interaction(rig, s, z_l, z_r)
    sv = np.linalg.svd(L_sm, compute_uv=False)
    assert numerical_rank(L_sm) == 4, f"singular values {sv}"


def test_stacked_mono_kernel_differs_from_real_stereo_kernel():
    rig = StereoRig()
    p = np.array([0.0, 0.0, 0.4425])
    s, z_l, z_r = features(rig, p)
    K_sm = kernel(stacked_mono_interaction(rig, s, z_l, z_r), dim=2)
    K_st = kernel(stereo_interaction(rig, s, z_l, z_r), dim=3)
    # ker L_sm is 2-D and, even at the equilibrium, not inside ker L_st (0.38 deg off here):
    # the 3D relation between the two image points is lost
    angles = np.rad2deg(principal_angles(K_sm, K_st))
    assert angles[0] < 1e-9 and angles[1] > 0.1, angles


@given(rigs(), points_in_front())
def test_eq8_L_st_factors_through_L_3D(rig, p):
    s, z_l, z_r = features(rig, p)
    L_st = stereo_interaction(rig, s, z_l, z_r)
    L3st = stereo_point_jacobian(rig, s, z_l, z_r)
    assert numerical_rank(L3st) == 3
    np.testing.assert_allclose(L3st @ interaction_3d(p), L_st, atol=1e-9 * np.abs(L_st).max())


@given(rigs(), points_in_front(), twists)
def test_L_st_matches_a_finite_difference_of_the_projection(rig, p, v):
    """Move F_e by exp(v h) and re-project the fixed point: (s(h) - s(-h)) / 2h = L_st v."""
    s, z_l, z_r = features(rig, p)
    h = 1e-6
    moved = [rig.project(transform_points(invert(se3_exp(sign * h * v)), p)) for sign in (+1, -1)]
    fd = (moved[0] - moved[1]) / (2 * h)
    L_st = stereo_interaction(rig, s, z_l, z_r)
    np.testing.assert_allclose(L_st @ v, fd, atol=1e-4 * (1 + np.abs(fd).max()), rtol=1e-5)


@given(points_in_front(), twists)
def test_L_3D_matches_a_finite_difference_of_the_point(p, v):
    h = 1e-6
    fd = (transform_points(invert(se3_exp(h * v)), p) - transform_points(invert(se3_exp(-h * v)), p)) / (2 * h)
    np.testing.assert_allclose(interaction_3d(p) @ v, fd, atol=1e-7)


@given(rigs(), points_in_front(), twists)
def test_point_interaction_matches_a_finite_difference_in_the_camera(rig, p, v):
    cam = rig.right
    p_c = cam.to_camera(p)
    uv = np.array([cam.fu * p_c[0] / p_c[2], cam.fv * p_c[1] / p_c[2]])
    h = 1e-6

    def proj(q):
        return np.array([cam.fu * q[0] / q[2], cam.fv * q[1] / q[2]])

    fd = (proj(transform_points(invert(se3_exp(h * v)), p_c))
          - proj(transform_points(invert(se3_exp(-h * v)), p_c))) / (2 * h)
    L = point_interaction(uv[0], uv[1], p_c[2], cam.fu, cam.fv)
    np.testing.assert_allclose(L @ v, fd, atol=1e-4 * (1 + np.abs(fd).max()), rtol=1e-5)


@given(rigs(), twists)
def test_screw_transform_maps_the_end_effector_twist_to_the_camera_twist(rig, v):
    """eq. 3: the camera's motion over h is c_T_e exp(v h) e_T_c = exp(c_M_e v h)."""
    h = 1e-6
    e_T_c = rig.left.e_T_c
    c_M_e = screw_transform(e_T_c)
    moved = invert(e_T_c) @ se3_exp(h * v) @ e_T_c
    back = invert(e_T_c) @ se3_exp(-h * v) @ e_T_c
    fd_t = (moved[:3, 3] - back[:3, 3]) / (2 * h)
    fd_w = np.array([moved[2, 1] - back[2, 1], moved[0, 2] - back[0, 2], moved[1, 0] - back[1, 0]]) / (2 * h)
    np.testing.assert_allclose(c_M_e @ v, np.concatenate([fd_t, fd_w]), atol=1e-6)


@given(rigs(parallel=True), points_in_front())
def test_disparity_depth_is_exact_on_the_ideal_rig(rig, p):
    s = rig.project(p)
    assert depth_from_disparity(rig, s) == pytest.approx(p[2], rel=1e-9)
    np.testing.assert_allclose(triangulate(rig, s), p, atol=1e-9 * (1 + np.abs(p).max()))


@given(rigs(), points_in_front())
def test_triangulation_is_exact_on_any_rig_without_noise(rig, p):
    np.testing.assert_allclose(triangulate(rig, rig.project(p)), p, atol=1e-7 * (1 + p[2]))


def test_functions_broadcast_over_a_batch():
    rig = StereoRig()
    rng = np.random.default_rng(1)
    P = np.column_stack([rng.uniform(-0.2, 0.2, 50), rng.uniform(-0.2, 0.2, 50), rng.uniform(0.3, 2, 50)])
    S = rig.project(P)
    z_l, z_r = rig.depths(P)
    batched = stereo_interaction(rig, S, z_l, z_r)
    assert batched.shape == (50, 4, 6)
    for k in (0, 17, 49):
        np.testing.assert_array_equal(batched[k], stereo_interaction(rig, S[k], z_l[k], z_r[k]))
    assert numerical_rank(batched).tolist() == [3] * 50
    np.testing.assert_allclose(triangulate(rig, S), P, atol=1e-9)
    assert depth_from_disparity(rig, S).shape == (50,)


def test_principal_angles_of_known_subspaces():
    e = np.eye(6)
    theta = 1e-7
    B = np.column_stack([e[:, 0], np.cos(theta) * e[:, 1] + np.sin(theta) * e[:, 2]])
    np.testing.assert_allclose(principal_angles(e[:, :2], B), [0.0, theta], atol=1e-12)
    np.testing.assert_allclose(principal_angles(e[:, :1], e[:, 1:2]), [np.pi / 2])


@given(twists.map(lambda v: v * 3.0))
def test_the_kinematic_backend_scalar_exponential_equals_se3_exp(v):
    from vslog_sim.kinematic import _se3_exp_one

    np.testing.assert_allclose(_se3_exp_one(v), se3_exp(v), atol=1e-12)
    np.testing.assert_allclose(_se3_exp_one(v * 1e-9), se3_exp(v * 1e-9), atol=1e-15)
