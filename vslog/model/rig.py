"""Pinhole cameras and the stereo rig, in the end-effector frame ``F_e``.

Camera frames: x right, y down, z along the optical axis. Pixel coordinates are measured from
the principal point: ``u = Fu X / Z``, ``v = Fv Y / Z`` (docs/theory.md, section 1).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from . import _validate
from .se3 import invert, make_transform, so3_exp, transform_points, translation

#: Largest image width or height a camera may have (16k: beyond any real camera; a larger value is
#: a typo that would make a renderer allocate gigabytes).
MAX_IMAGE_SIDE_PX = 16384


@dataclass(frozen=True, eq=False)
class PinholeCamera:
    """An ideal pinhole camera: focal lengths in pixels and its pose ``e_T_c`` in ``F_e``."""

    fu: float
    fv: float
    e_T_c: np.ndarray = field(default_factory=lambda: np.eye(4))
    width: int = 640
    height: int = 480
    _c_T_e: np.ndarray = field(init=False, repr=False, compare=False)  # set in __post_init__

    def __post_init__(self) -> None:
        _validate.positive("fu", self.fu)
        _validate.positive("fv", self.fv)
        object.__setattr__(self, "width", _validate.image_side("width", self.width, MAX_IMAGE_SIDE_PX))
        object.__setattr__(self, "height", _validate.image_side("height", self.height, MAX_IMAGE_SIDE_PX))
        T = _validate.transform("e_T_c", self.e_T_c)
        if T.shape != (4, 4):
            raise ValueError(f"e_T_c must be one 4x4 transform, got shape {T.shape}")
        self._set_pose(T)

    def _set_pose(self, T: np.ndarray) -> None:
        T.setflags(write=False)
        object.__setattr__(self, "e_T_c", T)
        object.__setattr__(self, "fu", float(self.fu))
        object.__setattr__(self, "fv", float(self.fv))
        c_T_e = invert(T)
        c_T_e.setflags(write=False)
        object.__setattr__(self, "_c_T_e", c_T_e)

    def _moved(self, fu: float, fv: float, e_T_c: np.ndarray) -> PinholeCamera:
        """This (valid) camera with new focal lengths and a pose ``e_T_c`` that is a proper
        transform by construction (a rotation times this camera's, its translation moved): only
        what can still be bad is checked (the focal lengths, a non-finite pose), with the
        messages of the full check."""
        _validate.positive("fu", fu)
        _validate.positive("fv", fv)
        cam = object.__new__(type(self))
        for name, value in (("fu", fu), ("fv", fv), ("width", self.width), ("height", self.height)):
            object.__setattr__(cam, name, value)
        T = _validate.as_float_array("e_T_c", e_T_c, tail=(4, 4))
        if T.shape != (4, 4):
            raise ValueError(f"e_T_c must be one 4x4 transform, got shape {T.shape}")
        cam._set_pose(T)
        return cam

    @property
    def c_T_e(self) -> np.ndarray:
        """Pose of ``F_e`` in this camera's frame."""
        return self._c_T_e

    def to_camera(self, p_e: np.ndarray) -> np.ndarray:
        """A point given in ``F_e``, in this camera's frame; (..., 3) -> (..., 3)."""
        return transform_points(self.c_T_e, _validate.as_float_array("p_e", p_e, tail=(3,)))

    def project(self, p_e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates ``(..., 2)`` and depth ``Z`` ``(...)`` of points given in ``F_e``."""
        p_c = self.to_camera(p_e)
        z = p_c[..., 2]
        if (z <= 0).any():
            raise ValueError(f"p_e must lie in front of the camera (Z > 0), got Z = {float(z[z <= 0].ravel()[0])!r}")
        return np.stack([self.fu * p_c[..., 0] / z, self.fv * p_c[..., 1] / z], -1), z

    def in_image(self, uv: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Whether centred pixel coordinates lie inside the image (at least ``margin`` px in)."""
        uv = np.asarray(uv, dtype=float)
        return (np.abs(uv[..., 0]) <= self.width / 2 - margin) & (np.abs(uv[..., 1]) <= self.height / 2 - margin)

    def to_dict(self) -> dict:
        return {"fu": self.fu, "fv": self.fv, "width": self.width, "height": self.height,
                "e_T_c": np.asarray(self.e_T_c).tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> PinholeCamera:
        return cls(fu=d["fu"], fv=d["fv"], e_T_c=np.array(d["e_T_c"], dtype=float),
                   width=int(d.get("width", 640)), height=int(d.get("height", 480)))


@functools.lru_cache(maxsize=256)
def _moved_camera(cam: PinholeCamera, off: bytes, off_shape: tuple[int, ...], rot: bytes,
                  rot_shape: tuple[int, ...], fu: float, fv: float) -> PinholeCamera:
    """``cam`` displaced by ``off`` (m) and turned by ``rot`` (deg; both as float64 bytes: -0.0 is
    not 0.0) with focal lengths ``(fu, fv)``, made once per distinct numbers (a camera is
    immutable: the runs of a sweep that move one camera share the other)."""
    R = so3_exp(np.deg2rad(np.frombuffer(rot).reshape(rot_shape))) @ cam.e_T_c[:3, :3]
    return cam._moved(fu, fv, make_transform(R, cam.e_T_c[:3, 3] + np.frombuffer(off).reshape(off_shape)))


class StereoRig:
    """Two cameras rigidly mounted on the end effector.

    ``StereoRig(fu, fv, baseline)`` is the nominal parallel rig of the paper: identical cameras,
    ``e_T_l = Trans(-b/2, 0, 0)``, ``e_T_r = Trans(+b/2, 0, 0)``. Pass ``left`` / ``right`` to
    describe a real (perturbed) rig; :meth:`perturbed` builds one from offsets.
    """

    def __init__(self, fu: float = 300.0, fv: float = 450.0, baseline: float | None = None, *,
                 width: int = 640, height: int = 480,
                 left: PinholeCamera | None = None, right: PinholeCamera | None = None) -> None:
        if (left is None) != (right is None):
            raise ValueError("give both cameras (left and right) or neither")
        if left is None or right is None:  # neither (checked above): the nominal parallel rig
            b = float(_validate.positive("baseline", 0.118 if baseline is None else baseline))
            left = PinholeCamera(fu, fv, translation(-b / 2, 0.0, 0.0), width, height)
            right = PinholeCamera(fu, fv, translation(+b / 2, 0.0, 0.0), width, height)
        self.left, self.right = left, right
        # The baseline is the x separation of the optical centres in F_e: derived from the poses,
        # so that eq. 14 and the interaction matrices can never disagree about it.
        b_poses = float(right.e_T_c[0, 3] - left.e_T_c[0, 3])
        if b_poses <= 0:
            raise ValueError(f"baseline must be > 0 (right camera to the right of the left one), got {b_poses!r}")
        if baseline is not None and abs(float(baseline) - b_poses) > 1e-9:
            raise ValueError(f"baseline {float(baseline)!r} disagrees with the camera poses ({b_poses!r} m apart in x)")
        self.baseline = b_poses

    # The paper's notation --------------------------------------------------------------
    @property
    def fu(self) -> float:
        """Nominal Fu (the left camera's; both are equal on a nominal rig)."""
        return self.left.fu

    @property
    def fv(self) -> float:
        return self.left.fv

    @property
    def width(self) -> int:
        return self.left.width

    @property
    def height(self) -> int:
        return self.left.height

    @property
    def e_T_l(self) -> np.ndarray:
        return self.left.e_T_c

    @property
    def e_T_r(self) -> np.ndarray:
        return self.right.e_T_c

    @property
    def cameras(self) -> tuple[PinholeCamera, PinholeCamera]:
        return (self.left, self.right)

    def project(self, p_e: np.ndarray) -> np.ndarray:
        """Features ``s = (u_l, v_l, u_r, v_r)`` of points given in ``F_e``; (..., 3) -> (..., 4)."""
        (uv_l, _), (uv_r, _) = self.left.project(p_e), self.right.project(p_e)
        return np.concatenate([uv_l, uv_r], -1)

    def depths(self, p_e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Depths ``(z_l, z_r)`` of points given in ``F_e`` along each optical axis."""
        return self.left.to_camera(p_e)[..., 2], self.right.to_camera(p_e)[..., 2]

    def is_parallel(self, atol: float = 1e-12) -> bool:
        """Identity rotations and a pure x offset: the geometry eq. 14 assumes."""
        d = self.e_T_r[:3, 3] - self.e_T_l[:3, 3]
        return (np.allclose(self.e_T_l[:3, :3], np.eye(3), atol=atol)
                and np.allclose(self.e_T_r[:3, :3], np.eye(3), atol=atol)
                and abs(d[1]) < atol and abs(d[2]) < atol and d[0] > 0)

    @classmethod
    def perturbed(cls, nominal: StereoRig, *,
                  left_offset_m=(0, 0, 0), left_rotation_deg=(0, 0, 0), left_f=None,
                  right_offset_m=(0, 0, 0), right_rotation_deg=(0, 0, 0), right_f=None) -> StereoRig:
        """A real rig: each camera displaced by an offset (in ``F_e``, metres), turned by a
        rotation vector (degrees, in ``F_e`` about the camera centre) and given focal lengths
        ``(Fu, Fv)`` (default: the nominal ones)."""

        def one(cam: PinholeCamera, off, rot, f) -> PinholeCamera:
            off = _validate.as_float_array("offset_m", off, tail=(3,))
            rot = _validate.as_float_array("rotation_deg", rot, tail=(3,))
            fu, fv = (cam.fu, cam.fv) if f is None else (float(f[0]), float(f[1]))
            if off.shape == rot.shape == (3,) and not (off.any() or rot.any()) and (fu, fv) == (cam.fu, cam.fv):
                return cam  # unmoved: exp(0) R = R and t + 0 = t exactly, the camera itself (immutable)
            return _moved_camera(cam, off.tobytes(), off.shape, rot.tobytes(), rot.shape, fu, fv)

        return cls(left=one(nominal.left, left_offset_m, left_rotation_deg, left_f),
                   right=one(nominal.right, right_offset_m, right_rotation_deg, right_f))

    def to_dict(self) -> dict:
        return {"baseline": self.baseline, "left": self.left.to_dict(), "right": self.right.to_dict()}

    @classmethod
    def from_dict(cls, d: dict) -> StereoRig:
        return cls(baseline=d["baseline"], left=PinholeCamera.from_dict(d["left"]),
                   right=PinholeCamera.from_dict(d["right"]))

    def __repr__(self) -> str:
        l, r = self.left, self.right
        return (f"StereoRig(b={self.baseline:.4f} m, left=({l.fu:g}, {l.fv:g}) px at {np.round(l.e_T_c[:3, 3], 4)},"
                f" right=({r.fu:g}, {r.fv:g}) px at {np.round(r.e_T_c[:3, 3], 4)})")
