"""Stacking N cameras' Jacobians for k points: each camera's block, the proper and the naive
stack, their ranks and kernels (paper section 2 generalised to N cameras).

For points ``p_j`` (in ``F_e``) seen by every camera of a rig:

* camera ``i`` alone: ``L_i i_M_e`` (2k x 6) has rank ``min(2k, 6)`` away from singular
  configurations: one point leaves 4 directions unseen (the three rotations about the point and
  the translation along the ray), two points 2, three or more none;
* the **proper** stack ``[L_i i_M_e]_i`` (2Nk x 6) factors through ``L_3D`` (eq. 8): with N >= 2
  cameras the images fix the points, so its kernel is the rigid motions that fix every point
  (rank 3, 5, 6 for k = 1, 2, 3+ points off one line), whatever N;
* the **naive** stack ``[L_i]_i`` reads the twist of ``F_e`` as each camera's own: its kernel is
  the intersection of the cameras' kernels *about their own centres*. One point: each camera
  leaves 4 dimensions, two cameras share 2 (rank 4, the paper's eq. 5), three or more share none
  away from special rigs (rank 6): the kernel the secondary task needs is gone.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .interaction import camera_interaction, naive_interaction, rig_interaction
from .linalg import RTOL
from .rig import Rig


@dataclass(frozen=True)
class Stacking:
    """Ranks and kernels of one rig at k points (:func:`stacking_at`).

    Attributes:
        per_camera_rank: the rank of each camera's ``L_i i_M_e`` (2k x 6).
        proper_rank: the rank of the proper stack (2Nk x 6).
        naive_rank: the rank of the naive stack (2Nk x 6).
        proper_singular_values: the proper stack's, descending, (min(2Nk, 6),).
        naive_singular_values: the naive stack's, descending, (min(2Nk, 6),).
        proper_kernel: the proper stack's kernel as orthonormal columns, (6, 6 - rank).
        naive_kernel: the naive stack's kernel as orthonormal columns, (6, 6 - rank).
    """

    per_camera_rank: tuple[int, ...]
    proper_rank: int
    naive_rank: int
    proper_singular_values: np.ndarray
    naive_singular_values: np.ndarray
    proper_kernel: np.ndarray
    naive_kernel: np.ndarray


def stacked_interactions(rig: Rig, s: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """The proper and naive stacks and each camera's block for k points.

    Args:
        rig: the rig, N cameras.
        s: the features, (..., k, 2N).
        z: the depths, m, (..., k, N).

    Returns:
        The proper stack (..., 2Nk, 6), the naive stack (..., 2Nk, 6) and N arrays (..., 2k, 6)
        (camera i's rows of every point, points stacked).
    """
    s, z = np.asarray(s, dtype=float), np.asarray(z, dtype=float)
    lead = s.shape[:-2]
    proper = rig_interaction(rig, s, z).reshape(*lead, -1, 6)
    naive = naive_interaction(rig, s, z).reshape(*lead, -1, 6)
    blocks = [camera_interaction(cam, s[..., 2 * i:2 * i + 2], z[..., i]).reshape(*lead, -1, 6)
              for i, cam in enumerate(rig.cameras)]
    return proper, naive, blocks


def _rank_and_kernel(M: np.ndarray, rtol: float) -> tuple[int, np.ndarray, np.ndarray]:
    _, sv, Vt = np.linalg.svd(M, full_matrices=True)
    r = int(np.sum(sv > rtol * sv[0])) if sv.size and sv[0] > 0 else 0
    return r, sv, Vt[r:].T


def stacking_at(rig: Rig, p_e: np.ndarray, rtol: float = RTOL) -> Stacking:
    """Ranks and kernels of the stacks at points seen at their projections through ``rig``.

    Args:
        rig: the rig; every camera must see every point in front of it.
        p_e: the points in ``F_e``, m, (k, 3).
        rtol: a singular value counts when it exceeds ``rtol * sigma_max``.
    """
    p = np.asarray(p_e, dtype=float).reshape(-1, 3)
    s = rig.project(p)  # (k, 2N)
    z = np.stack(rig.depths(p), -1)  # (k, N)
    proper, naive, blocks = stacked_interactions(rig, s, z)
    per_camera = tuple(_rank_and_kernel(B, rtol)[0] for B in blocks)
    r_p, sv_p, K_p = _rank_and_kernel(proper, rtol)
    r_n, sv_n, K_n = _rank_and_kernel(naive, rtol)
    return Stacking(per_camera_rank=per_camera, proper_rank=r_p, naive_rank=r_n, proper_singular_values=sv_p,
                    naive_singular_values=sv_n, proper_kernel=K_p, naive_kernel=K_n)


def expected_proper_rank(n_cameras: int, k: int) -> int:
    """Rank of the proper stack for k points in general position (none collinear with another
    two, no point on a camera's centre): one camera ``min(2k, 6)``; two or more 3, 5, 6."""
    if n_cameras == 1:
        return min(2 * k, 6)
    return {1: 3, 2: 5}.get(k, 6)


def expected_naive_rank(n_cameras: int, k: int) -> int:
    """Rank of the naive stack in general position: ``min(2Nk, 6)`` (the paper's 4 for two
    cameras and one point; full rank from three cameras on). Special rigs lower it, e.g. two
    points on a line parallel to a stereo baseline (5)."""
    return min(2 * n_cameras * k, 6)
