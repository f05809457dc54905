"""The k-point kernels (vslog_analysis.points), over random rigs and points (hypothesis)."""

from __future__ import annotations

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from vslog.model import interaction_3d, kernel, numerical_rank, principal_angles
from vslog_analysis.points import line_rotation, nominal_case, stacked

from .strategies import finite, points_in_front, rigs

settings.register_profile("vslog", max_examples=60, deadline=None)
settings.load_profile("vslog")


def at(rig, p):
    return stacked(rig, rig.project(p), p)


def separated(p: np.ndarray, d_min: float = 0.02) -> bool:
    return all(np.linalg.norm(p[i] - p[j]) > d_min for i in range(len(p)) for j in range(i))


@given(rigs(), points_in_front(), points_in_front())
def test_two_points_leave_exactly_the_rotation_about_their_line_for_real_stereo(rig, p1, p2):
    p = np.stack([p1, p2])
    assume(separated(p))
    L_st, _, _ = at(rig, p)
    assert numerical_rank(L_st) == 5
    angle = np.degrees(principal_angles(kernel(L_st, dim=1), line_rotation(p1, p2)[:, None]))[0]
    assert angle < 1e-6, f"ker L_st is {angle:.2e} deg from the rotation about the marker line"
    # and that twist fixes both points: L_3D(p_i) t = 0
    np.testing.assert_allclose(interaction_3d(p) @ line_rotation(p1, p2), 0.0, atol=1e-12)


@given(rigs(), st.lists(points_in_front(), min_size=3, max_size=5))
def test_three_or_more_points_leave_no_kernel(rig, pts):
    p = np.stack(pts)
    assume(separated(p, 0.05))
    # off one line: the smallest singular value of the centred points' spread is not tiny
    spread = np.linalg.svd(p - p.mean(0), compute_uv=False)
    assume(spread[1] > 0.05)
    L_st, L_sm, _ = at(rig, p)
    assert numerical_rank(L_st) == 6
    assert numerical_rank(interaction_3d(p).reshape(-1, 6)) == 6  # W of real stereo: no secondary task left


@given(rigs(parallel=True), points_in_front(), st.floats(0.03, 0.3, **finite), st.floats(-0.3, 0.3, **finite),
       st.floats(-0.3, 0.3, **finite))
def test_stacked_mono_two_points_rank_5_only_for_a_line_parallel_to_the_baseline(rig, p1, dx, dy, dz):
    parallel = np.stack([p1, p1 + [dx, 0.0, 0.0]])
    L_sm = at(rig, parallel)[1]
    assert numerical_rank(L_sm) == 5
    angle = np.degrees(principal_angles(kernel(L_sm, dim=1), line_rotation(*parallel)[:, None]))[0]
    assert angle < 1e-6
    # turned out of the baseline direction by a clear amount: the kernel is gone
    assume(np.hypot(dy, dz) > 0.05)
    other = np.stack([p1, p1 + [dx, dy, dz]])
    assume(other[1, 2] > 0.2)
    sv = np.linalg.svd(at(rig, other)[1], compute_uv=False)
    assert sv[-1] > 1e-6 * sv[0]


def test_nominal_case_of_the_shipped_pair_and_square():
    from vslog.model import StereoRig
    from vslog.target import load_target

    rig = StereoRig(300.0, 450.0, 0.118)
    pair = nominal_case(rig, load_target("pair").desired_features(rig, (40.0, 0.0, -40.0, 0.0)))
    assert (pair["L_st"]["rank"], pair["L_sm"]["rank"]) == (5, 5)
    assert pair["ker_L_st_vs_line_rotation_deg"] < 1e-6 and max(pair["ker_L_sm_vs_ker_L_st_deg"]) < 1e-6
    square = nominal_case(rig, load_target("square").desired_features(rig, (40.0, 0.0, -40.0, 0.0)))
    assert (square["L_st"]["rank"], square["L_sm"]["rank"]) == (6, 6)
    assert square["L_st"]["kernel"] == [] and square["L_sm"]["kernel_dim"] == 0
    one = nominal_case(rig, np.array([40.0, 0.0, -40.0, 0.0]))
    assert (one["L_st"]["rank"], one["L_sm"]["rank"]) == (3, 4)
