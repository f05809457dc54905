"""Interaction matrices of a point seen by a rig of N cameras (paper section 2).

Twists are ``v = (T_x, T_y, T_z, W_x, W_y, W_z)`` of ``F_e``, expressed in ``F_e``. Features of
a point are the cameras' pixel pairs in rig order (2N numbers); depths are one per camera. Two
stackings of the cameras' blocks: **proper** (each block through its camera's screw transform
``i_M_e``, eq. 2 for two cameras) and **naive** (as if every camera sat at ``F_e``, eq. 5). All
functions broadcast over leading batch dimensions.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from typing import TypeAlias

import numpy as np
from numpy.typing import ArrayLike

from . import _validate
from .rig import PinholeCamera, Rig, StereoRig
from .se3 import invert, skew

#: Depths of a point, one per camera: a sequence of N, or an array (..., N).
PerCamera: TypeAlias = ArrayLike | Sequence[ArrayLike]


def point_interaction(u: ArrayLike, v: ArrayLike, z: ArrayLike, fu: ArrayLike, fv: ArrayLike) -> np.ndarray:
    """Interaction matrix ``L_i`` of an image point in pixels (the 2x6 matrix under eq. 2).

    ``s_i_dot = L_i  i_v`` with ``i_v`` the twist of the camera in its own frame.

    Args:
        u: the point's column, px from the principal point.
        v: the point's row, px from the principal point.
        z: its depth along the optical axis, m (> 0).
        fu: the focal length along u, px (> 0).
        fv: the focal length along v, px (> 0).

    Returns:
        ``L_i``, (..., 2, 6) over the broadcast shape of the arguments.
    """
    u, v = _validate.as_float_array("u", u), _validate.as_float_array("v", v)
    z, fu, fv = _validate.positive("z", z), _validate.positive("fu", fu), _validate.positive("fv", fv)
    return _point_interaction(*np.broadcast_arrays(u, v, z, fu, fv))


#: Largest number of points whose interaction matrices are built in scalar arithmetic (a
#: law's few points, every step); larger batches (a whole log) are vectorised.
SCALAR_POINTS = 16


def _point_interaction(u: np.ndarray | float, v: np.ndarray | float, z: np.ndarray | float, fu: np.ndarray | float,
                       fv: np.ndarray | float) -> np.ndarray:
    """:func:`point_interaction` of checked arguments (broadcastable; the same arithmetic).

    A few points, one per row of equal 1-D ``u``, ``v``, ``z``, with scalar focal lengths, go
    through :func:`_point_interaction_rows`: the same operations on Python floats, so the same
    bits, without numpy's per-call cost on tiny arrays."""
    if (type(fu) is float and type(fv) is float and type(u) is np.ndarray and type(v) is np.ndarray
            and type(z) is np.ndarray and u.ndim == 1 and u.size <= SCALAR_POINTS and u.shape == v.shape == z.shape
            and u.dtype == v.dtype == z.dtype == np.float64):
        return _point_interaction_rows(u.tolist(), v.tolist(), z.tolist(), fu, fv)
    L = np.zeros(np.broadcast_shapes(np.shape(u), np.shape(v), np.shape(z), np.shape(fu), np.shape(fv)) + (2, 6))
    L[..., 0, 0] = -fu / z
    L[..., 0, 2] = u / z
    L[..., 0, 3] = u * v / fv
    L[..., 0, 4] = -fu - u**2 / fu
    L[..., 0, 5] = v * fu / fv
    L[..., 1, 1] = -fv / z
    L[..., 1, 2] = v / z
    L[..., 1, 3] = fv + v**2 / fv
    L[..., 1, 4] = -u * v / fu
    L[..., 1, 5] = -u * fv / fu
    return L


def _point_interaction_rows(u: list[float], v: list[float], z: list[float], fu: float, fv: float) -> np.ndarray:
    """:func:`_point_interaction` of n points given as floats, (n, 2, 6): each entry by the
    vectorised form's operations in its order (``u**2`` is numpy's ``u * u``), so the same bits
    (tested), signed zeros included."""
    rows: list[float] = []
    for ui, vi, zi in zip(u, v, z, strict=True):
        rows += (-fu / zi, 0.0, ui / zi, ui * vi / fv, -fu - ui * ui / fu, vi * fu / fv,
                 0.0, -fv / zi, vi / zi, fv + vi * vi / fv, -ui * vi / fu, -ui * fv / fu)
    return np.array(rows, dtype=np.float64).reshape(len(u), 2, 6)


def screw_transform(e_T_i: ArrayLike) -> np.ndarray:
    """Eq. 4: ``i_M_e = [[i_R_e, [i_t_e]x i_R_e], [0, i_R_e]]``.

    It maps a twist of ``F_e`` (in ``F_e``) to the twist of frame i (in ``F_i``), eq. 3.

    Args:
        e_T_i: the pose of frame i in ``F_e``, (..., 4, 4).

    Returns:
        ``i_M_e``, (..., 6, 6).
    """
    i_T_e = invert(_validate.transform("e_T_i", e_T_i))
    R, t = i_T_e[..., :3, :3], i_T_e[..., :3, 3]
    M = np.zeros(R.shape[:-2] + (6, 6))
    M[..., :3, :3] = R
    M[..., :3, 3:] = skew(t) @ R
    M[..., 3:, 3:] = R
    return M


def _as_features(s: ArrayLike, rig: Rig) -> np.ndarray:
    return _validate.as_float_array("s", s, tail=(rig.features_per_point,))


def _per_camera(rig: Rig, z: PerCamera) -> tuple[ArrayLike, ...]:
    """The depths as one entry per camera.

    Args:
        rig: the rig, N cameras.
        z: the depths, a sequence of N or an array (..., N).
    """
    if isinstance(z, (tuple, list)):
        if len(z) != rig.n_cameras:
            raise ValueError(f"z must hold one depth per camera ({rig.n_cameras}), got {len(z)}")
        return tuple(z)
    z = np.asarray(z, dtype=float)
    if z.shape[-1:] != (rig.n_cameras,):
        raise ValueError(f"z must have trailing shape ({rig.n_cameras},), one depth per camera, got {z.shape}")
    return tuple(z[..., i] for i in range(rig.n_cameras))


@functools.lru_cache(maxsize=256)
def camera_screw(cam: PinholeCamera) -> np.ndarray:
    """``i_M_e`` of a camera (:func:`screw_transform` of its pose), made once per camera (a camera
    is immutable; the same numbers as computing it each time); read-only, (6, 6)."""
    M = screw_transform(cam.e_T_c)
    M.setflags(write=False)
    return M


def camera_interaction(cam: PinholeCamera, uv: ArrayLike, z: ArrayLike) -> np.ndarray:
    """``L_i  i_M_e``: interaction of one camera's point with the twist of ``F_e``.

    Args:
        cam: the camera.
        uv: the point's pixels from the principal point, (..., 2).
        z: its depth along the camera's optical axis, m.

    Returns:
        (..., 2, 6).
    """
    uv = _validate.as_float_array("uv", uv, tail=(2,))
    return _camera_block(cam, uv[..., 0], uv[..., 1], z)


def _camera_block(cam: PinholeCamera, u: np.ndarray, v: np.ndarray, z: ArrayLike) -> np.ndarray:
    """:func:`camera_interaction` of checked pixels ``u``, ``v`` (the depth still checked)."""
    return _point_interaction(u, v, _validate.positive("z", z), cam.fu, cam.fv) @ camera_screw(cam)


def rig_interaction(rig: Rig, s: ArrayLike, z: PerCamera) -> np.ndarray:
    """Proper stacking: ``L = [L_0 0_M_e ; ... ; L_{N-1} (N-1)_M_e]`` (eq. 2 for N = 2).

    Each camera's block goes through its own screw transform.

    Args:
        rig: the rig, N cameras.
        s: the features, the cameras' pixel pairs in rig order, (..., 2N).
        z: one depth per camera, m (a sequence of N, or an array (..., N)).

    Returns:
        ``L``, (..., 2N, 6).
    """
    s = _as_features(s, rig)
    zs = _per_camera(rig, z)
    blocks = [_camera_block(cam, s[..., 2 * i], s[..., 2 * i + 1], zs[i]) for i, cam in enumerate(rig.cameras)]
    return blocks[0] if len(blocks) == 1 else np.concatenate(blocks, -2)


def naive_interaction(rig: Rig, s: ArrayLike, z: PerCamera) -> np.ndarray:
    """Naive stacking: ``[L_0 ; ... ; L_{N-1}]`` (eq. 5 for N = 2).

    The arguments are :func:`rig_interaction`'s; the screw transforms are neglected, as if every
    camera sat at ``F_e``.

    Returns:
        (..., 2N, 6).
    """
    s = _as_features(s, rig)
    zs = _per_camera(rig, z)
    blocks = [_point_interaction(s[..., 2 * i], s[..., 2 * i + 1], _validate.positive("z", zs[i]), cam.fu, cam.fv)
              for i, cam in enumerate(rig.cameras)]
    return blocks[0] if len(blocks) == 1 else np.concatenate(blocks, -2)


def stereo_interaction(rig: StereoRig, s: ArrayLike, z_l: ArrayLike, z_r: ArrayLike) -> np.ndarray:
    """Eq. 2, real stereo: ``L_st = [L_l l_M_e ; L_r r_M_e]``, rank 3.

    :func:`rig_interaction` of the stereo rig, its depths given one by one.

    Args:
        rig: the stereo rig.
        s: the features ``(u_l, v_l, u_r, v_r)``, px, (..., 4).
        z_l: the depth in the left camera, m.
        z_r: the depth in the right camera, m.

    Returns:
        ``L_st``, (..., 4, 6).
    """
    return rig_interaction(rig, s, (z_l, z_r))


def stacked_mono_interaction(rig: StereoRig, s: ArrayLike, z_l: ArrayLike, z_r: ArrayLike) -> np.ndarray:
    """Eq. 5, stacked mono: ``L_sm = [L_l ; L_r]``, rank 4 away from singular cases.

    The arguments are :func:`stereo_interaction`'s; the screw transforms are neglected
    (:func:`naive_interaction` of the stereo rig).

    Returns:
        ``L_sm``, (..., 4, 6).
    """
    return naive_interaction(rig, s, (z_l, z_r))


def interaction_3d(p_e: ArrayLike) -> np.ndarray:
    """Eq. 7: ``L_3D(p) = [-I_3, [p]x]``, with ``p_dot = L_3D v``.

    The motion of a fixed point ``p`` seen from the moving ``F_e``.

    Args:
        p_e: the point ``p`` in ``F_e``, m, (..., 3).

    Returns:
        ``L_3D``, (..., 3, 6).
    """
    p = _validate.as_float_array("p_e", p_e, tail=(3,))
    L = np.zeros(p.shape[:-1] + (3, 6))
    L[..., :, :3] = -np.eye(3)
    L[..., :, 3:] = skew(p)
    return L


def projection_jacobian(uv: ArrayLike, z: ArrayLike, fu: ArrayLike, fv: ArrayLike) -> np.ndarray:
    """``ds_i / dp_i = [[Fu/z, 0, -u/z], [0, Fv/z, -v/z]]``.

    The derivative of the pixel point with respect to the 3D point in camera frame i.

    Args:
        uv: the pixel point ``(u, v)``, px from the principal point, (..., 2).
        z: its depth, m (> 0).
        fu: the focal length along u, px.
        fv: the focal length along v, px.

    Returns:
        (..., 2, 3).
    """
    uv = _validate.as_float_array("uv", uv, tail=(2,))
    z = _validate.positive("z", z)
    u, v, z, fu, fv = np.broadcast_arrays(uv[..., 0], uv[..., 1], z, fu, fv)
    J = np.zeros(u.shape + (2, 3))
    J[..., 0, 0] = fu / z
    J[..., 0, 2] = -u / z
    J[..., 1, 1] = fv / z
    J[..., 1, 2] = -v / z
    return J


def rig_point_jacobian(rig: Rig, s: ArrayLike, z: PerCamera) -> np.ndarray:
    """``L_3D^st = [ds_0/dp_0 0_R_e ; ... ; ds_{N-1}/dp_{N-1} (N-1)_R_e]`` (eq. 9 for N = 2).

    How the features move with the point ``p`` of ``F_e``, so that the properly stacked ``L`` is
    ``L_3D^st L_3D`` (eq. 8). The arguments are :func:`rig_interaction`'s.

    Returns:
        ``L_3D^st``, (..., 2N, 3): rank 3 for N >= 2, 2 for one camera.
    """
    s = _as_features(s, rig)
    zs = _per_camera(rig, z)
    blocks = []
    for i, cam in enumerate(rig.cameras):
        i_R_e = np.swapaxes(cam.e_T_c[:3, :3], -1, -2)
        blocks.append(projection_jacobian(s[..., 2 * i:2 * i + 2], zs[i], cam.fu, cam.fv) @ i_R_e)
    return np.concatenate(blocks, -2)


def stereo_point_jacobian(rig: StereoRig, s: ArrayLike, z_l: ArrayLike, z_r: ArrayLike) -> np.ndarray:
    """Eq. 9: ``L_3D^st = [ds_l/dp_l l_R_e ; ds_r/dp_r r_R_e]``, so that ``L_st = L_3D^st L_3D`` (eq. 8).

    The arguments are :func:`stereo_interaction`'s (:func:`rig_point_jacobian` of the stereo rig).

    Returns:
        ``L_3D^st``, (..., 4, 3), rank 3.
    """
    return rig_point_jacobian(rig, s, (z_l, z_r))


def kernel_basis_eq6(p_e: ArrayLike) -> np.ndarray:
    """The three vectors of eq. 6: rotations about axes through ``p``.

    Args:
        p_e: the point ``p`` in ``F_e``, m, (..., 3).

    Returns:
        The vectors as columns, (..., 6, 3).
    """
    p = _validate.as_float_array("p_e", p_e, tail=(3,))
    K = np.zeros(p.shape[:-1] + (6, 3))
    K[..., :3, :] = -skew(p).swapaxes(-1, -2)  # [p]x^T: columns (0,z,-y), (-z,0,x), (y,-x,0)
    K[..., 3:, :] = np.eye(3)
    return K
