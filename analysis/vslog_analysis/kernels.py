"""Closed forms about kernels that the recomputations share (:mod:`vslog_analysis.batched`, the
rig path :mod:`vslog_analysis.rigs`, the k-point path :mod:`vslog_analysis.points`).

* a twist split along a matrix's row space (the range part) and its complement (the kernel
  part, what the matrix does not see): eq. 10's projector ``I - W+ W`` seen per matrix;
* the eq. 6 basis ``K6 = [[p]x^T ; I3]`` of ``ker L_st`` for one point ``p``
  (:func:`vslog.model.kernel_basis_eq6`), batched with the stack in the last axis and no matrix
  formed: the coordinates of a twist in it, and the sines of the principal angles between it and
  a computed kernel.
"""

from __future__ import annotations

import numpy as np

from vslog.model import svd_rows_soa


def split_kernel_range(Vr: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``v`` split along the row space of a matrix: ``(kernel part, range part)``.

    Args:
        Vr: (n, r, 6) orthonormal rows spanning the row space (the leading right singular vectors).
        v: (n, 6) twists.
    """
    v_range = np.einsum("nki,nk->ni", Vr, np.einsum("nki,ni->nk", Vr, v))
    return v - v_range, v_range


def split_by_rank(Vt: np.ndarray, ranks: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`split_kernel_range` of matrices whose rank varies from step to step: the steps of
    each rank split along their ``rank`` leading right singular vectors.

    Args:
        Vt: (n, 6, 6) right singular vectors as rows, descending singular values.
        ranks: (n,) the numerical rank of each step's matrix.
        v: (n, 6) twists.
    """
    ker, rng = np.empty((len(v), 6)), np.empty((len(v), 6))
    for rank in np.unique(ranks):
        sel = ranks == rank
        ker[sel], rng[sel] = split_kernel_range(Vt[sel, :rank], v[sel])
    return ker, rng


def _eq6_rows(V: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Rows times the eq. 6 basis, ``v K6 = v_top x p + v_bot``; rows ``V`` (k, 6, c), points
    ``p`` (3, c) -> (k, 3, c)."""
    vt, M = V[:, :3], V[:, 3:].copy()
    x, y, z = p
    M[:, 0] += vt[:, 1] * z - vt[:, 2] * y
    M[:, 1] += vt[:, 2] * x - vt[:, 0] * z
    M[:, 2] += vt[:, 0] * y - vt[:, 1] * x
    return M


def _dot3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``sum_i a[..., i, :] b[..., i, :]`` over an axis of 3, the stack last: written out, so that
    the sum's order does not depend on the stack's size (``einsum`` sums a single column
    otherwise)."""
    return a[..., 0, :] * b[..., 0, :] + a[..., 1, :] * b[..., 1, :] + a[..., 2, :] * b[..., 2, :]


def eq6_sines(Vr_st: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Sines of the principal angles between ``ker L_st`` and span(eq. 6) at ``p``, ascending, (3, c).

    They are the singular values of ``Vr_st Q6`` (the sine form is accurate near 0, where arccos
    is not), ``Q6 = K6 (K6^T K6)^-1/2`` orthonormal: ``K6^T K6 = I + |p|^2 I - p p^T`` has eigenvalue 1
    along ``p`` and ``1 + |p|^2`` across it, so ``(K6^T K6)^-1/2 = (I + (s - 1) p^ p^^T) / s``,
    ``s = sqrt(1 + |p|^2)``, ``p^ = p / |p|``: no matrix is formed. Sines
    are at most 1, so an absolute accuracy of ~eps is all they need (``atol``).

    Args:
        Vr_st: (3, 6, c) orthonormal rows of the row space of ``L_st``, whose complement is the kernel.
        p: (3, c) the points, in ``F_e``.
    """
    M = _eq6_rows(Vr_st, p)
    n = np.sqrt(_dot3(p, p))
    s = np.sqrt(1.0 + n * n)
    ph = p / n
    M += ((s - 1.0) * _dot3(M, ph))[:, None] * ph
    M /= s
    return svd_rows_soa(M, atol=float(np.finfo(float).eps))[0][::-1]


def eq6_coordinates(v: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Coordinates of twists in the (non-orthogonal) eq. 6 basis, by least squares:
    ``(K6^T K6)^-1 K6^T v`` with ``(K6^T K6)^-1 = (I + p p^T) / (1 + |p|^2)``; (c, 3): the rates of
    rotation about the three axes through ``p``.

    Args:
        v: (c, 6) twists (the part of a command in ``ker L_st``).
        p: (3, c) the points the bases are at, in ``F_e``.
    """
    w = _eq6_rows(v.T[None], p)[0]  # K6^T v, (3, c)
    w += _dot3(w, p) * p
    w /= 1.0 + _dot3(p, p)
    return w.T


def split_twists(out: dict[str, np.ndarray], rows: np.ndarray, v: np.ndarray,
                 stacks: list[tuple[str, np.ndarray, np.ndarray]], p0: np.ndarray | None) -> None:
    """The command ``v`` of ``rows`` split along each stack's kernel and row space (their ranks
    vary from step to step), into ``out``'s ``v_ker_<name>`` and ``v_range_<name>``; with ``p0``
    (the first point of each row, (c, 3)), ``v_ker_L_st`` in its eq. 6 basis (``v_eq6``).

    Args:
        out: the per-step outputs, written at ``rows``.
        rows: the analysable rows.
        v: (c, 6) their commands.
        stacks: ``(name, Vt, ranks)`` per stack: the right singular vectors (c, 6, 6) and ranks (c,).
        p0: (c, 3) the point whose eq. 6 basis ``v_eq6`` uses, or None to leave ``v_eq6`` as it is.
    """
    for name, Vt, ranks in stacks:
        out[f"v_ker_{name}"][rows], out[f"v_range_{name}"][rows] = split_by_rank(Vt, ranks, v)
    if p0 is not None:
        out["v_eq6"][rows] = eq6_coordinates(out["v_ker_L_st"][rows], np.ascontiguousarray(p0.T))
