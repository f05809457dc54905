"""Depth and 3D point from stereo features (paper section 4.1)."""

from __future__ import annotations

import numpy as np

from . import _validate
from .rig import StereoRig


def disparity(s) -> np.ndarray:
    """``u_l - u_r`` in pixels."""
    s = _validate.as_float_array("s", s, tail=(4,))
    return s[..., 0] - s[..., 2]


def depth_from_disparity(rig: StereoRig, s) -> np.ndarray | float:
    """Eq. 14: ``z = b Fu / (u_l - u_r)``, with the rig's baseline and Fu.

    Exact for a parallel rig with equal cameras; raises on zero or negative disparity (the point
    would be at or behind infinity).
    """
    d = disparity(s)
    if np.any(d <= 0):
        raise ValueError(f"disparity u_l - u_r must be > 0, got {float(d[d <= 0].ravel()[0])!r} px")
    z = rig.baseline * rig.fu / d
    return float(z) if np.ndim(z) == 0 else z


def triangulate(rig: StereoRig, s) -> np.ndarray:
    """The 3D point ``p_e`` (in ``F_e``) seen at features ``s``; (..., 4) -> (..., 3).

    Linear least squares over the four projection equations ``u_i Z_i = Fu_i X_i``,
    ``v_i Z_i = Fv_i Y_i`` with ``(X_i, Y_i, Z_i) = i_R_e p + i_t_e``: exact for noise-free
    features on any rig. On a parallel rig with ``v_l = v_r`` its depth equals eq. 14.
    """
    s = _validate.as_float_array("s", s, tail=(4,))
    disparity_ok = rig.is_parallel() and np.all(disparity(s) > 0)
    if rig.is_parallel() and not disparity_ok:
        d = disparity(s)
        raise ValueError(f"disparity u_l - u_r must be > 0, got {float(d[d <= 0].ravel()[0])!r} px")
    rows, rhs = [], []
    for cam, uv in ((rig.left, s[..., 0:2]), (rig.right, s[..., 2:4])):
        c_T_e = cam.c_T_e
        R, t = c_T_e[:3, :3], c_T_e[:3, 3]
        for k, f in ((0, cam.fu), (1, cam.fv)):
            w = uv[..., k][..., None]
            # (w R_2 - f R_k) p = f t_k - w t_2
            rows.append(w * R[2] - f * R[k])
            rhs.append(f * t[k] - w[..., 0] * t[2])
    A = np.stack(rows, -2)  # (..., 4, 3)
    b = np.stack(rhs, -1)  # (..., 4)
    At = np.swapaxes(A, -1, -2)
    p = np.linalg.solve(At @ A, np.einsum("...ij,...j->...i", At, b)[..., None])[..., 0]
    if np.any(~np.isfinite(p)):
        raise ValueError("s does not determine a 3D point (degenerate rays)")
    return p
