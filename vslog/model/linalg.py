"""Rank, kernel, projector and subspace-angle helpers with an explicit tolerance, batched."""

from __future__ import annotations

import numpy as np

#: Default relative tolerance: a singular value counts when it exceeds ``RTOL * sigma_max``.
RTOL = 1e-9


def singular_values(M: np.ndarray) -> np.ndarray:
    """Singular values, largest first; (..., m, n) -> (..., min(m, n))."""
    return np.linalg.svd(np.asarray(M, dtype=float), compute_uv=False)


def numerical_rank(M: np.ndarray, rtol: float = RTOL) -> np.ndarray:
    """Number of singular values above ``rtol * sigma_max`` (per matrix of the batch)."""
    sv = singular_values(M)
    return np.sum(sv > rtol * sv[..., :1], axis=-1)


def kernel(M: np.ndarray, dim: int | None = None, rtol: float = RTOL) -> np.ndarray:
    """Orthonormal basis of the kernel as columns, (..., n, n - r).

    Args:
        M: the matrices, (..., m, n).
        dim: the kernel dimension for the whole batch (needed to stack a batch); None: from the
            numerical rank, which must then be the same for every matrix of the batch.
        rtol: a singular value counts when it exceeds ``rtol * sigma_max``.
    """
    M = np.asarray(M, dtype=float)
    n = M.shape[-1]
    _, sv, Vt = np.linalg.svd(M, full_matrices=True)
    if dim is None:
        ranks = np.unique(np.sum(sv > rtol * sv[..., :1], axis=-1))
        if ranks.size != 1:
            raise ValueError(f"kernel dimension varies over the batch (ranks {ranks.tolist()}); pass dim=")
        dim = n - int(ranks[0])
    return np.swapaxes(Vt[..., n - dim:, :], -1, -2)


def pinv(M: np.ndarray, rtol: float = RTOL) -> np.ndarray:
    """Moore-Penrose pseudo-inverse (singular values below ``rtol * sigma_max`` dropped)."""
    return np.linalg.pinv(np.asarray(M, dtype=float), rcond=rtol)


def null_projector(M: np.ndarray, rtol: float = RTOL) -> np.ndarray:
    """``I - M+ M``: orthogonal projector onto ``ker M`` (the secondary-task projector, eq. 10)."""
    M = np.asarray(M, dtype=float)
    return np.eye(M.shape[-1]) - pinv(M, rtol) @ M


def orthonormalize(B: np.ndarray) -> np.ndarray:
    """An orthonormal basis (columns) of the span of ``B``'s columns (full column rank assumed)."""
    Q, _ = np.linalg.qr(np.asarray(B, dtype=float))
    return Q


def principal_angles(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Principal angles between the column spans of ``A`` and ``B``.

    Uses the sine formulation for small angles (accurate near 0, where ``arccos`` is not);
    batched over leading dimensions.

    Args:
        A: (..., n, a).
        B: (..., n, b).

    Returns:
        The angles, radians, ascending, (..., min(a, b)).
    """
    QA, QB = orthonormalize(A), orthonormalize(B)
    if QA.shape[-1] < QB.shape[-1]:
        QA, QB = QB, QA
    C = np.swapaxes(QA, -1, -2) @ QB
    cos_desc = np.clip(np.linalg.svd(C, compute_uv=False), 0.0, 1.0)
    sin_asc = np.clip(np.linalg.svd(QB - QA @ C, compute_uv=False), 0.0, 1.0)[..., ::-1]
    return np.where(cos_desc > np.sqrt(0.5), np.arcsin(sin_asc), np.arccos(cos_desc))
