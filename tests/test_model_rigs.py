"""Rigs of 1 to 4 cameras: projection, the proper and naive stacks, their ranks and kernels,
triangulation, checked over random rigs and points (hypothesis) and by finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vslog.model import (
    PinholeCamera,
    Rig,
    StereoRig,
    expected_naive_rank,
    expected_proper_rank,
    interaction_3d,
    invert,
    kernel_basis_eq6,
    naive_interaction,
    numerical_rank,
    principal_angles,
    rig_interaction,
    rig_point_jacobian,
    se3_exp,
    stacked_interactions,
    stacked_mono_interaction,
    stacking_at,
    stereo_interaction,
    stereo_point_jacobian,
    transform_points,
    translation,
    triangulate,
)

from .strategies import n_rigs, points_in_front, rigs, twists

settings.register_profile("vslog", max_examples=60, deadline=None)
settings.load_profile("vslog")


def _depths(rig: Rig, p: np.ndarray) -> np.ndarray:
    return np.stack(rig.depths(p), -1)


def _points(draw_points: list[np.ndarray], k: int) -> np.ndarray:
    return np.stack(draw_points[:k])


@given(n_rigs(), points_in_front(), twists)
def test_the_proper_stack_matches_a_finite_difference_of_the_projection(rig, p, v):
    """Move F_e by exp(v h), re-project the fixed point through every camera: (s(h) - s(-h)) / 2h = L v."""
    h = 1e-6
    moved = [rig.project(transform_points(invert(se3_exp(sign * h * v)), p)) for sign in (+1, -1)]
    fd = (moved[0] - moved[1]) / (2 * h)
    L = rig_interaction(rig, rig.project(p), _depths(rig, p))
    assert L.shape == (2 * rig.n_cameras, 6)
    np.testing.assert_allclose(L @ v, fd, atol=1e-4 * (1 + np.abs(fd).max()), rtol=1e-5)


@given(n_rigs(), points_in_front(), twists)
def test_the_naive_stack_is_each_camera_moved_by_the_twist_as_its_own(rig, p, v):
    """Block i of the naive stack: camera i moved by exp(v h) in its own frame (its own twist)."""
    h = 1e-6
    L = naive_interaction(rig, rig.project(p), _depths(rig, p))
    for i, cam in enumerate(rig.cameras):
        p_c = cam.to_camera(p)

        def proj(q, cam=cam):
            return np.array([cam.fu * q[0] / q[2], cam.fv * q[1] / q[2]])

        fd = (proj(transform_points(invert(se3_exp(h * v)), p_c))
              - proj(transform_points(invert(se3_exp(-h * v)), p_c))) / (2 * h)
        np.testing.assert_allclose(L[2 * i:2 * i + 2] @ v, fd, atol=1e-4 * (1 + np.abs(fd).max()), rtol=1e-5)


@given(n_rigs(), points_in_front(), st.lists(st.floats(-1, 1), min_size=3, max_size=3).map(np.array))
def test_the_point_jacobian_matches_a_finite_difference_and_factors_the_proper_stack(rig, p, dp):
    """d s / d p by central differences, and eq. 8: L = L_3D^st L_3D for any N."""
    h = 1e-7
    fd = (rig.project(p + h * dp) - rig.project(p - h * dp)) / (2 * h)
    s, z = rig.project(p), _depths(rig, p)
    J = rig_point_jacobian(rig, s, z)
    np.testing.assert_allclose(J @ dp, fd, atol=1e-4 * (1 + np.abs(fd).max()), rtol=1e-5)
    L = rig_interaction(rig, s, z)
    np.testing.assert_allclose(J @ interaction_3d(p), L, atol=1e-9 * np.abs(L).max())
    assert numerical_rank(J) == min(3, 2 * rig.n_cameras)


@given(n_rigs(), points_in_front())
def test_one_point_ranks_and_kernels(rig, p):
    """Proper: rank 3 and the eq. 6 kernel for N >= 2, rank 2 with eq. 6 inside its kernel for one
    camera; naive: rank 2, 4, 6, 6 for N = 1..4."""
    st_ = stacking_at(rig, p)
    n = rig.n_cameras
    assert st_.per_camera_rank == (2,) * n
    assert st_.proper_rank == expected_proper_rank(n, 1) == (2 if n == 1 else 3)
    assert st_.naive_rank == expected_naive_rank(n, 1) == min(2 * n, 6)
    eq6 = kernel_basis_eq6(p)
    angles = np.rad2deg(principal_angles(st_.proper_kernel, eq6))
    assert angles.max() < 1e-5, angles  # eq. 6 inside ker (equal to it for N >= 2: same dimension)
    assert st_.proper_kernel.shape[1] == 6 - st_.proper_rank
    assert st_.naive_kernel.shape[1] == 6 - st_.naive_rank


@given(n_rigs(), st.lists(points_in_front(), min_size=3, max_size=3))
def test_k_points_ranks(rig, pts):
    """Two and three points: proper 5 and 6 with N >= 2 (4 and 6 with one camera), and with two
    points the kernel is the rotation about their line, whatever N."""
    P = np.stack(pts)
    if min(np.linalg.norm(P[1] - P[0]), np.linalg.norm(P[2] - P[0]), np.linalg.norm(P[2] - P[1])) < 0.05:
        return  # nearly coincident points: a degenerate configuration, not the general position stated
    d1, d2 = P[1] - P[0], P[2] - P[0]
    if np.linalg.norm(np.cross(d1, d2)) < 0.05 * np.linalg.norm(d1) * np.linalg.norm(d2):
        return  # nearly collinear
    n = rig.n_cameras
    for k in (2, 3):
        st_ = stacking_at(rig, P[:k])
        assert st_.proper_rank == expected_proper_rank(n, k), (k, st_.proper_singular_values)
    two = stacking_at(rig, P[:2])
    if n >= 2:
        d = (P[1] - P[0]) / np.linalg.norm(P[1] - P[0])
        line = np.concatenate([np.cross(P[0], d), d])[:, None]
        assert np.rad2deg(principal_angles(two.proper_kernel, line)).max() < 1e-4


def test_three_cameras_leave_the_naive_stack_no_kernel():
    """The centre of the N-camera story: at one point the naive stack of three cameras is full
    rank (no secondary task possible), the proper one keeps the three rotations about the point."""
    cams = [PinholeCamera(300.0, 300.0, translation(*c)) for c in ((-0.06, 0, 0), (0.06, 0, 0), (0, -0.06, 0))]
    p = np.array([0.02, 0.01, 0.5])
    st3 = stacking_at(Rig(cams), p)
    assert (st3.proper_rank, st3.naive_rank) == (3, 6)
    assert st3.naive_kernel.shape == (6, 0)
    st2 = stacking_at(Rig(cams[:2]), p)
    assert (st2.proper_rank, st2.naive_rank) == (3, 4)


@given(rigs(), points_in_front())
def test_the_stereo_functions_are_the_two_camera_case(rig, p):
    """``stereo_interaction`` and friends are the N-camera functions of a stereo rig, bit for bit."""
    s = rig.project(p)
    z_l, z_r = rig.depths(p)
    z = np.stack([z_l, z_r], -1)
    np.testing.assert_array_equal(stereo_interaction(rig, s, z_l, z_r), rig_interaction(rig, s, z))
    np.testing.assert_array_equal(stacked_mono_interaction(rig, s, z_l, z_r), naive_interaction(rig, s, z))
    np.testing.assert_array_equal(stereo_point_jacobian(rig, s, z_l, z_r), rig_point_jacobian(rig, s, z))
    generic = Rig(rig.cameras)
    np.testing.assert_array_equal(generic.project(p), s)
    np.testing.assert_allclose(triangulate(generic, s), triangulate(rig, s), atol=1e-12 * (1 + p[2]))


@given(n_rigs().filter(lambda r: r.n_cameras >= 2), points_in_front())
def test_triangulation_from_n_cameras_is_exact_without_noise(rig, p):
    np.testing.assert_allclose(triangulate(rig, rig.project(p)), p, atol=1e-7 * (1 + p[2]))


@given(n_rigs(), points_in_front())
def test_back_projection_inverts_the_projection(rig, p):
    for cam in rig.cameras:
        uv, z = cam.project(p)
        np.testing.assert_allclose(cam.back_project(uv, z), p, atol=1e-12 * (1 + p[2]))


def test_stacks_of_k_points_are_the_per_point_stacks_in_order():
    rig = Rig([PinholeCamera(500.0, 400.0, translation(0.05 * i, -0.02 * i, 0.0)) for i in range(3)])
    P = np.array([[0.0, 0.0, 0.7], [0.1, -0.05, 0.8]])
    s, z = rig.project(P), _depths(rig, P)
    proper, naive, blocks = stacked_interactions(rig, s, z)
    assert proper.shape == naive.shape == (12, 6) and [b.shape for b in blocks] == [(4, 6)] * 3
    np.testing.assert_array_equal(proper[6:], rig_interaction(rig, s[1], z[1]))
    np.testing.assert_array_equal(blocks[1][2:], proper[8:10])


def test_a_rig_refuses_bad_cameras():
    cam = PinholeCamera(300.0, 300.0)
    with pytest.raises(ValueError, match="1 to 4"):
        Rig([])
    with pytest.raises(ValueError, match="1 to 4"):
        Rig([PinholeCamera(300.0, 300.0, translation(0.01 * i, 0, 0)) for i in range(5)])
    with pytest.raises(ValueError, match="same pose"):
        Rig([cam, PinholeCamera(310.0, 290.0)])
    with pytest.raises(ValueError, match="distinct"):
        Rig([cam, PinholeCamera(300.0, 300.0, translation(0.1, 0, 0))], ["a", "a"])
    with pytest.raises(ValueError, match="camera name"):
        Rig([cam], ["front camera"])
    with pytest.raises(ValueError, match="2 or more cameras"):
        triangulate(Rig([cam]), [1.0, 2.0])
    with pytest.raises(ValueError, match="cx must lie in the image"):
        PinholeCamera(300.0, 300.0, width=100, height=100, cx=120.0)


def test_rigs_round_trip_through_their_dicts():
    rig = Rig([PinholeCamera(800.0, 800.0, width=1000, height=1000, cx=500.0, cy=480.0),
               PinholeCamera(300.0, 450.0, translation(0.1, 0, 0))], ["front", "side"])
    back = Rig.from_dict(rig.to_dict())
    assert type(back) is Rig and back.names == ("front", "side") and back.frame_ids == ("c0", "c1")
    assert back.cameras[0].cy == 480.0 and "cx" not in back.to_dict()["cameras"][1]
    stereo = Rig.from_dict(StereoRig().to_dict())
    assert type(stereo) is StereoRig and stereo.frame_ids == ("l", "r")
    assert StereoRig().to_dict() == {"baseline": 0.118, "left": StereoRig().left.to_dict(),
                                     "right": StereoRig().right.to_dict()}
    assert "cx" not in StereoRig().left.to_dict()  # a centred principal point is not logged: stereo logs as before


def test_in_image_with_an_off_centre_principal_point():
    cam = PinholeCamera(800.0, 800.0, width=1000, height=800, cx=600.0, cy=300.0)
    inside = cam.in_image(np.array([[-599.0, -299.0], [399.0, 499.0], [-601.0, 0.0], [0.0, 501.0]]))
    assert inside.tolist() == [True, True, False, False]


_pixels = st.one_of(st.floats(-2000.0, 2000.0, allow_nan=False), st.sampled_from([0.0, -0.0]))


@given(st.lists(st.tuples(_pixels, _pixels, st.floats(1e-3, 1e3)), min_size=1, max_size=16),
       st.floats(100.0, 1500.0), st.floats(100.0, 1500.0))
def test_a_few_points_interaction_in_floats_is_the_arrays_bit_for_bit(points, fu, fv):
    """A law's few points go through scalar arithmetic (:func:`_point_interaction_rows`): the
    bits of the vectorised form, signed zeros included (a 2-D batch takes the vectorised form)."""
    from vslog.model.interaction import SCALAR_POINTS, _point_interaction

    u, v, z = (np.array(c) for c in zip(*points, strict=True))
    assert u.size <= SCALAR_POINTS
    fast, general = _point_interaction(u, v, z, fu, fv), _point_interaction(u[None], v[None], z[None], fu, fv)[0]
    assert fast.shape == general.shape == (u.size, 2, 6)
    assert fast.tobytes() == general.tobytes()
