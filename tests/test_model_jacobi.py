"""The stacked one-sided Jacobi SVD (vslog.model.jacobi) equals LAPACK's: singular values,
numerical ranks, row spaces and kernels, over random, rank-deficient and ill-conditioned stacks
and the interaction matrices of the paper (hypothesis)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vslog.model import (
    RTOL,
    complement_rows,
    rows_of,
    stacked_mono_interaction,
    stereo_interaction,
    svd_rows,
    svd_rows_soa,
)

from .strategies import points_in_front, rigs


def _sines(Q1: np.ndarray, Q2: np.ndarray) -> np.ndarray:
    """Largest sine of the principal angles between the spans of orthonormal columns Q1, Q2
    (N, n, k) of equal dimension: |(I - Q1 Q1^T) Q2|_2."""
    R = Q2 - Q1 @ (np.swapaxes(Q1, 1, 2) @ Q2)
    return np.linalg.norm(R, ord=2, axis=(1, 2)) if R.shape[-1] else np.zeros(len(R))


@st.composite
def stacks(draw) -> tuple[np.ndarray, np.ndarray]:
    """(A, sv): N matrices m x n (m <= n) ``U diag(sv) V^T`` with random orthogonal U, V and
    singular values spread over up to 8 decades (a decade clear of the rank threshold 1e-9),
    some exactly 0 (rank-deficient), scaled by 10^(+-6); ``sv`` (N, m) descending as built."""
    m = draw(st.integers(1, 5))
    n = draw(st.integers(m, 7))
    N = draw(st.integers(1, 12))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    decades = draw(st.floats(0.0, 8.0))
    zeros = draw(st.integers(0, m - 1))
    sv = 10.0 ** -rng.uniform(0.0, decades, (N, m))
    sv[:, m - zeros:] = 0.0
    sv = -np.sort(-sv, axis=1) * 10.0 ** draw(st.floats(-6.0, 6.0))
    U = np.linalg.qr(rng.normal(size=(N, m, m)))[0]
    V = np.linalg.qr(rng.normal(size=(N, n, n)))[0][:, :, :m]
    return (U * sv[:, None, :]) @ np.swapaxes(V, 1, 2), sv


@settings(max_examples=150, deadline=None)
@given(stacks())
def test_svd_rows_equals_lapack(case) -> None:
    A, _ = case
    N, m, n = A.shape
    sv, Vr = svd_rows(A)
    _, ref, Vt = np.linalg.svd(A)
    smax = ref[:, :1]
    assert sv.shape == (N, m) and Vr.shape == (N, m, n)
    assert (np.diff(sv, axis=1) <= 0).all()  # descending
    assert (np.abs(sv - ref) <= 1e-13 * smax).all(), np.abs(sv - ref).max() / smax.max()
    # the factorisation: A Vr^T has orthogonal columns of norms sv, and A is in the row span of Vr
    AV = A @ np.swapaxes(Vr, 1, 2)
    assert (np.abs(np.linalg.norm(AV, axis=1) - sv) <= 1e-13 * smax).all()
    assert (np.abs(A - AV @ Vr) <= 1e-13 * smax[:, :, None]).all()
    # orthonormal rows (a row of a singular value that is exactly 0 is 0)
    live = sv > 0
    G = Vr @ np.swapaxes(Vr, 1, 2)
    mask = live[:, :, None] & live[:, None, :]
    assert (np.abs(G - np.eye(m))[mask] <= 1e-12).all()


@settings(max_examples=150, deadline=None)
@given(stacks())
def test_ranks_row_spaces_and_kernels_equal_lapack(case) -> None:
    A, built = case
    N, m, n = A.shape
    sv, Vr = svd_rows(A)
    _, ref, Vt = np.linalg.svd(A)
    rank = np.sum(sv > RTOL * sv[:, :1], axis=1)
    ref_rank = np.sum(ref > RTOL * ref[:, :1], axis=1)
    # the built ranks are far from the threshold (values 10^-8 of the largest at least, or 0)
    assert (rank == ref_rank).all() and (rank == np.sum(built > 0, axis=1)).all()
    for r in np.unique(rank):
        k = rank == r
        # row space of the r values above the threshold: the angle to LAPACK's is bounded by
        # eps sigma_max / gap (Wedin), the gap to the next value being at least 10^-8 sigma_max
        gap = ref[k, r - 1] - (ref[k, r] if r < m else 0.0)
        bound = 1e-13 * ref[k, 0] / gap + 1e-14
        assert (_sines(np.swapaxes(Vt[k, :r], 1, 2), np.swapaxes(Vr[k, :r], 1, 2)) <= bound).all()
        # its complement: the kernel
        K = complement_rows(Vr[k, :r])
        assert K.shape == (int(k.sum()), n, n - r)
        assert (_sines(np.swapaxes(Vt[k, r:], 1, 2), K) <= bound).all()


@settings(max_examples=150, deadline=None)
@given(st.integers(1, 7), st.integers(0, 6), st.integers(1, 12), st.integers(0, 2**32 - 1), st.booleans())
def test_complement_is_orthonormal_and_orthogonal_to_the_rows(n, r, N, seed, axes) -> None:
    r = min(r, n)
    rng = np.random.default_rng(seed)
    if axes:  # rows along coordinate axes: exact ties of the projector's diagonal
        V = np.stack([np.eye(n)[rng.permutation(n)[:r]] for _ in range(N)])
    else:
        V = np.swapaxes(np.linalg.qr(rng.normal(size=(N, n, n)))[0][:, :, :r], 1, 2)
    Q = complement_rows(V)
    assert Q.shape == (N, n, n - r)
    assert np.abs(V @ Q).max(initial=0.0) <= 1e-14
    assert np.abs(np.swapaxes(Q, 1, 2) @ Q - np.eye(n - r)).max(initial=0.0) <= 1e-14


@settings(max_examples=60, deadline=None)
@given(stacks(), st.data())
def test_a_matrix_result_does_not_depend_on_its_stack(case, data) -> None:
    """Bit for bit: what a chunked or threaded batch relies on (converged pairs are not rotated)."""
    A, _ = case
    i = data.draw(st.integers(0, len(A) - 1))
    sv, Vr = svd_rows(A)
    sv1, Vr1 = svd_rows(A[i:i + 1])
    np.testing.assert_array_equal(sv[i], sv1[0])
    np.testing.assert_array_equal(Vr[i], Vr1[0])
    np.testing.assert_array_equal(complement_rows(Vr[i:i + 1]), complement_rows(Vr1))


@settings(max_examples=60, deadline=None)
@given(rigs(), st.lists(points_in_front(), min_size=1, max_size=30), st.booleans())
def test_interaction_matrices_of_the_paper(rig, points, precondition) -> None:
    """L_st (eq. 2, rank 3) and L_sm (eq. 5, rank 4) at the nominal projection of points: ranks,
    singular values and kernels as LAPACK's; the U0 preconditioner changes nothing but the sweeps."""
    p = np.stack(points)
    s = rig.project(p)
    z_l, z_r = rig.depths(p)
    for L, r in ((stereo_interaction(rig, s, z_l, z_r), 3), (stacked_mono_interaction(rig, s, z_l, z_r), 4)):
        U0 = np.linalg.svd(L[0])[0] if precondition else None
        sv, Vr = svd_rows(L, U0=U0)
        _, ref, Vt = np.linalg.svd(L)
        smax = ref[:, :1]
        assert (np.abs(sv - ref) <= 1e-13 * smax).all()
        assert (np.sum(sv > RTOL * sv[:, :1], axis=1) == r).all()
        assert (np.sum(ref > RTOL * ref[:, :1], axis=1) == r).all()
        bound = 1e-13 * ref[:, 0] / ref[:, r - 1] + 1e-14
        K = complement_rows(Vr[:, :r])
        assert (_sines(np.swapaxes(Vt[:, r:], 1, 2), K) <= bound).all()
        assert (np.abs(L @ K) <= 1e-13 * smax[:, :, None]).all()
        sv0, _ = svd_rows(L)
        assert (np.abs(sv - sv0) <= 1e-13 * smax).all()


def test_soa_layout_and_bad_shapes() -> None:
    A = np.random.default_rng(0).normal(size=(5, 3, 4))
    S, V = svd_rows_soa(rows_of(A))
    sv, Vr = svd_rows(A)
    np.testing.assert_array_equal(S.T, sv)
    np.testing.assert_array_equal(np.moveaxis(V, -1, 0), Vr)
    with pytest.raises(ValueError, match="m <= n"):
        svd_rows(np.ones((2, 4, 3)))
    sv, Vr = svd_rows(np.zeros((2, 2, 3)))  # sigma = 0: rows 0, no NaN
    assert (sv == 0).all() and (Vr == 0).all()
