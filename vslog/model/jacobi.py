"""Stacked small-matrix SVD by one-sided (Hestenes) Jacobi, vectorised over the stack.

numpy's batched ``np.linalg.svd`` makes one LAPACK call per matrix, whose overhead outweighs the
arithmetic of a 4x6 (benchmarks/bench_sweep.py prints both per matrix); here every
numpy operation works on the whole stack at once: the matrices are held as *structure of arrays*,
the stack in the last axis (``R[i]``, shape ``(n, N)``, is row ``i`` of all ``N`` matrices).

One-sided Jacobi on the rows of ``A`` (m x n, m <= n): rotate pairs of rows ``(r_i, r_j)`` by
the plane rotation that makes them orthogonal, ``A <- J^T A`` (an orthogonal left factor, so the
singular values and right singular vectors are unchanged), until every pair is orthogonal to
working precision. Then ``A = U^T R`` with orthogonal rows ``R = Sigma V_r``: the singular values
are the row norms ``sigma_i = |r_i|`` and the right singular vectors ``v_i = r_i / sigma_i``.
Singular values come out with an error ~ eps * sigma_max (small ones too, unlike the eigenvalues
of ``A A^T``, whose square roots lose half the digits of the small ones).

The rotation of a pair: with ``a = |r_i|^2``, ``b = |r_j|^2``, ``c = r_i . r_j``, the 2x2 Gram
``[[a, c], [c, b]]`` is diagonalised by ``t = tan(theta) = c / (d + sign(d) sqrt(d^2 + c^2))``,
``d = (b - a) / 2`` (the smaller of the two roots: |theta| <= pi / 4), and
``r_i <- cs (r_i - t r_j)``, ``r_j <- cs (r_j + t r_i)``, ``cs = 1 / sqrt(1 + t^2)``; the norms
follow as ``a <- a - t c``, ``b <- b + t c``. A pair counts as orthogonal when
``|c| <= tol |r_i| |r_j|`` (the relative test, which resolves small singular values); such a pair is
not rotated (``t = 0``, the rows are left bit for bit), so a matrix stops changing at its first
sweep without a rotation, whatever the rest of the stack does: the result of a matrix does not
depend on the stack it is computed in. (A stack of one is computed as a stack of two: numpy's
``einsum`` sums a single column in another order, which would change the last bits.)
"""

from __future__ import annotations

import numpy as np

#: Relative orthogonality tolerance of a pair of rows: ``|r_i . r_j| <= TOL |r_i| |r_j|``.
TOL = 4.0 * float(np.finfo(float).eps)
#: Sweeps (every pair once) at most; the interaction matrices of a run (4x6) converge in 5-6, or 3
#: preconditioned by a typical matrix's left singular vectors (``U0`` of :func:`svd_rows`).
MAX_SWEEPS = 30


def rows_of(A: np.ndarray) -> np.ndarray:
    """(N, m, n) -> (m, n, N), contiguous: the stack in the last axis."""
    return np.ascontiguousarray(np.moveaxis(np.asarray(A, dtype=float), 0, -1))


def jacobi_rows(R: np.ndarray, tol: float = TOL, max_sweeps: int = MAX_SWEEPS,
                atol: float = 0.0) -> tuple[list[np.ndarray], int]:
    """Orthogonalise the rows of a stack of matrices by one-sided Jacobi rotations.

    Args:
        R: the stack, (m, n, N): row ``i`` of matrix ``k`` is ``R[i, :, k]`` (:func:`rows_of`);
            read, not written.
        tol: the relative orthogonality tolerance of a pair of rows.
        max_sweeps: sweeps (every pair once) at most.
        atol: > 0 loosens the test to ``(r_i . r_j)^2 <= tol^2 |r_i|^2 |r_j|^2 + atol^4``:
            singular values then carry an absolute error ~ ``atol`` (for a stack of known scale
            whose small singular values need no relative accuracy, e.g. sines of angles).

    Returns:
        The rotated rows ``[r_0, ..., r_{m-1}]`` (each (n, N)), pairwise orthogonal
        (``|r_i . r_j| <= tol |r_i| |r_j|``) and spanning the same row space with the same
        singular values, and the number of sweeps made.
    """
    if R.shape[-1] == 1:  # see the module docstring
        rows2, sweeps = jacobi_rows(np.concatenate([R, R], -1), tol, max_sweeps, atol)
        return [r[:, :1] for r in rows2], sweeps
    R = np.array(R, dtype=float, order="C")  # own copy: rotated in place
    m, n, N = R.shape
    rows = list(R)
    tol2, floor = tol * tol, atol**4  # the test: c^2 > tol^2 a b + atol^4
    X = np.empty((n, N))  # spare row: the new r_i, then the buffer of the next
    Y = np.empty((n, N))
    c, p, q, d, h, t, cs = (np.empty(N) for _ in range(7))
    act = np.empty(N, dtype=bool)
    sweeps = 0
    while sweeps < max_sweeps:
        sweeps += 1
        # the norms are maintained within a sweep but recomputed at its start: the updates
        # a - t c lose the relative accuracy of a tiny row after a few rotations
        nrm = [np.einsum("kn,kn->n", r, r) for r in rows]
        rotated = False
        for i in range(m - 1):
            for j in range(i + 1, m):
                ri, rj, a, b = rows[i], rows[j], nrm[i], nrm[j]
                np.einsum("kn,kn->n", ri, rj, out=c)
                np.multiply(a, b, out=p)
                p *= tol2
                if floor:
                    p += floor
                np.multiply(c, c, out=q)
                np.greater(q, p, out=act)  # not orthogonal yet: rotate
                if not act.any():
                    continue
                rotated = True
                np.subtract(b, a, out=d)
                d *= 0.5
                np.multiply(d, d, out=h)
                h += q
                np.sqrt(h, out=h)
                np.copysign(h, d, out=h)
                h += d  # sign(d) (|d| + sqrt(d^2 + c^2)), nonzero where act
                t.fill(0.0)  # t = 0 where the pair is orthogonal (and no 0 / 0 where c = d = 0)
                np.divide(c, h, out=t, where=act)
                np.multiply(t, t, out=cs)
                cs += 1.0
                np.sqrt(cs, out=cs)
                np.reciprocal(cs, out=cs)
                np.multiply(t, c, out=q)
                a -= q
                b += q
                np.multiply(rj, t, out=X)
                np.subtract(ri, X, out=X)
                np.multiply(ri, t, out=Y)
                rj += Y
                rj *= cs
                X *= cs
                rows[i], X = X, ri
        if not rotated:
            break
    return rows, sweeps


def _sort_desc(rows: list[np.ndarray], nrm: list[np.ndarray]) -> None:
    """Sort the rows by decreasing norm, per matrix, in place (odd-even transposition network:
    ``m (m - 1) / 2`` compare-exchanges, each skipped when no matrix needs it)."""
    m = len(rows)
    for rnd in range(m):
        for i in range(rnd % 2, m - 1, 2):
            swap = nrm[i] < nrm[i + 1]
            if not swap.any():
                continue
            nrm[i], nrm[i + 1] = np.where(swap, nrm[i + 1], nrm[i]), np.where(swap, nrm[i], nrm[i + 1])
            rows[i], rows[i + 1] = np.where(swap, rows[i + 1], rows[i]), np.where(swap, rows[i], rows[i + 1])


def svd_rows_soa(R: np.ndarray, *, U0: np.ndarray | None = None, tol: float = TOL,
                 max_sweeps: int = MAX_SWEEPS, atol: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """:func:`svd_rows` on a stack held as rows (:func:`rows_of`).

    Args:
        R: the stack as rows, (m, n, N), ``m <= n``.
        U0: the preconditioner, as in :func:`svd_rows`.
        tol: as in :func:`jacobi_rows`.
        max_sweeps: as in :func:`jacobi_rows`.
        atol: as in :func:`jacobi_rows`.

    Returns:
        The singular values (m, N), descending, and the right singular vectors as rows (m, n, N).
    """
    m, n, N = R.shape
    if m > n:
        raise ValueError(f"svd_rows needs m <= n, got {m} x {n}")
    if N == 1:  # see the module docstring
        S, V = svd_rows_soa(np.concatenate([R, R], -1), U0=U0, tol=tol, max_sweeps=max_sweeps, atol=atol)
        return S[:, :1], V[..., :1]
    if U0 is not None:  # rows U0^T A: one matrix product for the whole stack
        R = (np.asarray(U0, dtype=float).T @ R.reshape(m, n * N)).reshape(m, n, N)
    rows, _ = jacobi_rows(R, tol, max_sweeps, atol)
    sv = [np.sqrt(np.einsum("kn,kn->n", r, r)) for r in rows]
    _sort_desc(rows, sv)
    S = np.stack(sv)
    V = np.stack(rows)
    np.divide(V, S[:, None, :], out=V, where=S[:, None, :] > 0)  # a zero row (sigma = 0) stays 0
    return S, V


def svd_rows(A: np.ndarray, *, U0: np.ndarray | None = None, tol: float = TOL,
             max_sweeps: int = MAX_SWEEPS, atol: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Thin SVD of a stack of small matrices by one-sided Jacobi (see the module docstring).

    Args:
        A: the stack, (N, m, n) with ``m <= n``.
        U0: (m, m), orthogonal, optional: precondition by ``A <- U0^T A`` (the result is the
            same), e.g. the left singular vectors of a matrix typical of the stack: its rows are
            then nearly orthogonal, and fewer sweeps are needed.
        tol: as in :func:`jacobi_rows`.
        max_sweeps: as in :func:`jacobi_rows`.
        atol: as in :func:`jacobi_rows`.

    Returns:
        ``(sv, Vr)``: the singular values (N, m), largest first, and the right singular vectors of
        those values as orthonormal rows (N, m, n), so that ``A = U diag(sv) Vr`` for an
        orthogonal ``U``. A row of a singular value that is exactly 0 is 0; one of a singular
        value at rounding level (a numerically rank-deficient matrix) is a unit vector orthogonal
        to the others, but not determined by ``A``.
    """
    S, V = svd_rows_soa(rows_of(A), U0=U0, tol=tol, max_sweeps=max_sweeps, atol=atol)
    return np.moveaxis(S, -1, 0), np.moveaxis(V, -1, 0)


def complement_rows_soa(V: np.ndarray) -> np.ndarray:
    """:func:`complement_rows` on a stack held as rows.

    Args:
        V: orthonormal rows, (r, n, N).

    Returns:
        The complement's basis as rows, (n - r, n, N).
    """
    r, n, N = V.shape
    if N == 1:  # see the module docstring
        return complement_rows_soa(np.concatenate([V, V], -1))[..., :1]
    basis = np.empty((n, n, N))  # the rows, then the complement's vectors as they are found
    basis[:r] = V
    # diagonal of the projector on the complement, P = I - sum_k v_k v_k^T
    diag = 1.0 - np.einsum("kin,kin->in", V, V)
    E = np.empty((n, N))
    for k in range(r, n):
        # e_j for the column of P with the largest norm (P_jj = |P e_j|^2), the first one on a tie;
        # as a one-hot mask: cheaper than fancy indexing along a short axis
        top = diag.max(axis=0)
        hot = diag == top
        seen = hot[0].copy()
        for i in range(1, n):  # keep the first hit only (an exact tie is possible)
            hot[i] &= ~seen
            seen |= hot[i]
        np.copyto(E, hot)
        # P e_j = e_j - sum_k b_k (b_k . e_j), against the rows and the vectors found so far
        q = basis[k]
        np.subtract(E, np.einsum("kin,kn->in", basis[:k], np.einsum("kin,in->kn", basis[:k], E)), out=q)
        q /= np.sqrt(top)
        diag -= q * q
    return basis[r:]


def complement_rows(Vr: np.ndarray) -> np.ndarray:
    """Orthonormal basis of the orthogonal complement of orthonormal rows, as columns.

    ``P = I - Vr^T Vr`` is the projector on the complement; its column of largest
    diagonal ``P_jj = |P e_j|^2`` (at least ``(n - r) / n``: the trace is ``n - r``), normalised,
    is the first vector; ``P`` is deflated by it and the next picked the same way. The columns of
    ``P`` are computed as ``e_j - Vr^T (Vr e_j)`` (against the rows and the vectors found so far),
    so ``P`` is never formed. The basis is one of the complement's, not a particular one (LAPACK's
    full SVD gives another, a rotation of it within the subspace).

    Args:
        Vr: orthonormal rows, (N, r, n).

    Returns:
        (N, n, n - r): columns ``q`` with ``Vr q = 0`` and ``q^T q = I``.
    """
    Q = complement_rows_soa(rows_of(Vr))
    return np.moveaxis(Q, -1, 0).swapaxes(-1, -2)
