"""Depth and 3D point from the features of two or more cameras (paper section 4.1)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from . import _validate
from .rig import Rig, StereoRig


def disparity(s: ArrayLike) -> np.ndarray:
    """``u_l - u_r`` in pixels."""
    s = _validate.as_float_array("s", s, tail=(4,))
    return s[..., 0] - s[..., 2]


def depth_from_disparity(rig: StereoRig, s: ArrayLike) -> np.ndarray | float:
    """Eq. 14: ``z = b Fu / (u_l - u_r)``, with the rig's baseline and Fu.

    Exact for a parallel rig with equal cameras.

    Args:
        rig: the stereo rig.
        s: the features ``(u_l, v_l, u_r, v_r)``, px, (..., 4).

    Raises:
        ValueError: a zero or negative disparity (the point would be at or behind infinity).
    """
    d = disparity(s)
    if np.any(d <= 0):
        raise ValueError(f"disparity u_l - u_r must be > 0, got {float(d[d <= 0].ravel()[0])!r} px")
    z = rig.baseline * rig.fu / d
    return float(z) if np.ndim(z) == 0 else z


def triangulate(rig: Rig, s: ArrayLike) -> np.ndarray:
    """The 3D point ``p_e`` (in ``F_e``) seen at features ``s``.

    Linear least squares over the 2N projection equations ``u_i Z_i = Fu_i X_i``,
    ``v_i Z_i = Fv_i Y_i`` with ``(X_i, Y_i, Z_i) = i_R_e p + i_t_e``: exact for noise-free
    features on any rig. On a parallel stereo rig with ``v_l = v_r`` its depth equals eq. 14.

    Args:
        rig: the rig, N >= 2 cameras.
        s: the features, the cameras' pixel pairs in rig order, (..., 2N).

    Returns:
        ``p_e``, m, (..., 3).

    Raises:
        ValueError: one camera, a non-positive disparity on a parallel rig, or rays that
            determine no point.
    """
    if rig.n_cameras < 2:
        raise ValueError("triangulation needs 2 or more cameras; with one camera the depth must be given "
                         "(true, desired or a constant)")
    s = _validate.as_float_array("s", s, tail=(rig.features_per_point,))
    if rig.is_parallel() and not np.all(disparity(s) > 0):
        d = disparity(s)
        raise ValueError(f"disparity u_l - u_r must be > 0, got {float(d[d <= 0].ravel()[0])!r} px")
    rows, rhs = [], []
    for i, cam in enumerate(rig.cameras):
        uv = s[..., 2 * i:2 * i + 2]
        c_T_e = cam.c_T_e
        R, t = c_T_e[:3, :3], c_T_e[:3, 3]
        for k, f in ((0, cam.fu), (1, cam.fv)):
            w = uv[..., k][..., None]
            # (w R_2 - f R_k) p = f t_k - w t_2
            rows.append(w * R[2] - f * R[k])
            rhs.append(f * t[k] - w[..., 0] * t[2])
    A = np.stack(rows, -2)  # (..., 2N, 3)
    b = np.stack(rhs, -1)  # (..., 2N)
    At = np.swapaxes(A, -1, -2)
    p = np.linalg.solve(At @ A, np.einsum("...ij,...j->...i", At, b)[..., None])[..., 0]
    if np.any(~np.isfinite(p)):
        raise ValueError("s does not determine a 3D point (degenerate rays)")
    return p
