"""Pinhole cameras and the rigs of 1 to 4 of them, in the end-effector frame ``F_e``.

Camera frames: x right, y down, z along the optical axis. Pixel coordinates are measured from
the principal point: ``u = Fu X / Z``, ``v = Fv Y / Z`` (docs/theory.md, section 1). A
:class:`Rig` holds N cameras in order; its features per point are the cameras' pixel pairs in
that order, ``(u_0, v_0, ..., u_{N-1}, v_{N-1})``. :class:`StereoRig` is the paper's two-camera
rig (left, right, baseline).
"""

from __future__ import annotations

import functools
import re
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from . import _validate
from .se3 import invert, make_transform, so3_exp, transform_points, translation

#: Largest image width or height a camera may have (16k: beyond any real camera; a larger value is
#: a typo that would make a renderer allocate gigabytes).
MAX_IMAGE_SIDE_PX = 16384
#: Largest number of cameras a :class:`Rig` may hold.
MAX_CAMERAS = 4
#: What a camera's name may be made of (it names log topics: ``/camera/<name>/image``).
CAMERA_NAME = re.compile(r"[A-Za-z0-9_-]{1,32}")


@dataclass(frozen=True, eq=False)
class PinholeCamera:
    """An ideal pinhole camera: focal lengths in pixels and its pose ``e_T_c`` in ``F_e``.

    Attributes:
        fu: the focal length along u, px.
        fv: the focal length along v, px.
        e_T_c: the camera's pose in ``F_e``, 4x4 (default: at ``F_e``).
        width: the image width, px.
        height: the image height, px.
        cx: the principal point's column, px from the image's top-left corner (default: the
            image centre); features are measured from it.
        cy: the principal point's row, px from the image's top-left corner (default: the image
            centre).
    """

    fu: float
    fv: float
    e_T_c: np.ndarray = field(default_factory=lambda: np.eye(4))
    width: int = 640
    height: int = 480
    cx: float | None = None
    cy: float | None = None
    _c_T_e: np.ndarray = field(init=False, repr=False, compare=False)  # set in __post_init__

    def __post_init__(self) -> None:
        _validate.positive("fu", self.fu)
        _validate.positive("fv", self.fv)
        object.__setattr__(self, "width", _validate.image_side("width", self.width, MAX_IMAGE_SIDE_PX))
        object.__setattr__(self, "height", _validate.image_side("height", self.height, MAX_IMAGE_SIDE_PX))
        for name, side in (("cx", self.width), ("cy", self.height)):
            value = getattr(self, name)
            value = side / 2 if value is None else float(_validate.as_float_array(name, value))
            if not 0 <= value <= side:
                raise ValueError(f"{name} must lie in the image (0..{side} px), got {value!r}")
            object.__setattr__(self, name, value)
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
        """This (valid) camera with new focal lengths and a new pose.

        Only what can still be bad is checked (the focal lengths, a non-finite pose), with the
        messages of the full check.

        Args:
            fu: the new focal length along u, px.
            fv: the new focal length along v, px.
            e_T_c: the new pose in ``F_e``, 4x4, a proper transform by construction (a rotation
                times this camera's, its translation moved).
        """
        _validate.positive("fu", fu)
        _validate.positive("fv", fv)
        cam = object.__new__(type(self))
        for name, value in (("fu", fu), ("fv", fv), ("width", self.width), ("height", self.height),
                            ("cx", self.cx), ("cy", self.cy)):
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

    def back_project(self, uv: ArrayLike, z: ArrayLike) -> np.ndarray:
        """The point of ``F_e`` seen at ``uv`` at depth ``z``: ``e_T_c (u z / Fu, v z / Fv, z)``.

        Args:
            uv: the centred pixels ``(u, v)`` (from the principal point), (..., 2).
            z: the depth along this camera's optical axis, m, (...).

        Returns:
            The point in ``F_e``, m, (..., 3).
        """
        uv = _validate.as_float_array("uv", uv, tail=(2,))
        z = _validate.positive("z", z)
        p_c = np.stack(np.broadcast_arrays(uv[..., 0] * z / self.fu, uv[..., 1] * z / self.fv, z), -1)
        return transform_points(self.e_T_c, p_c)

    @property
    def centred_principal_point(self) -> bool:
        """Whether the principal point is the image centre (the default)."""
        return self.cx == self.width / 2 and self.cy == self.height / 2

    def in_image(self, uv: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Whether centred pixel coordinates lie inside the image.

        Args:
            uv: the pixels from the principal point, (..., 2).
            margin: how far inside the border a point must be, px.
        """
        uv = np.asarray(uv, dtype=float)
        if self.centred_principal_point:
            return (np.abs(uv[..., 0]) <= self.width / 2 - margin) & (np.abs(uv[..., 1]) <= self.height / 2 - margin)
        u, v = uv[..., 0], uv[..., 1]
        cx, cy = float(self.cx), float(self.cy)  # type: ignore[arg-type]
        return ((u >= margin - cx) & (u <= self.width - cx - margin)
                & (v >= margin - cy) & (v <= self.height - cy - margin))

    def to_dict(self) -> dict:
        d = {"fu": self.fu, "fv": self.fv, "width": self.width, "height": self.height,
             "e_T_c": np.asarray(self.e_T_c).tolist()}
        if not self.centred_principal_point:  # a centred one is left out: the logs of such rigs stay as they were
            d["cx"], d["cy"] = self.cx, self.cy
        return d

    @classmethod
    def from_dict(cls, d: dict) -> PinholeCamera:
        return cls(fu=d["fu"], fv=d["fv"], e_T_c=np.array(d["e_T_c"], dtype=float),
                   width=int(d.get("width", 640)), height=int(d.get("height", 480)),
                   cx=d.get("cx"), cy=d.get("cy"))


@functools.lru_cache(maxsize=256)
def _moved_camera(cam: PinholeCamera, off: bytes, off_shape: tuple[int, ...], rot: bytes,
                  rot_shape: tuple[int, ...], fu: float, fv: float) -> PinholeCamera:
    """``cam`` displaced, turned and given focal lengths, made once per distinct numbers.

    A camera is immutable: the runs of a sweep that move one camera share the other. The
    vectors come as float64 bytes (hashable; -0.0 is not 0.0).

    Args:
        cam: the camera moved.
        off: the offset in ``F_e``, m, as float64 bytes.
        off_shape: the offset's shape.
        rot: the rotation vector in ``F_e`` about the camera centre, deg, as float64 bytes.
        rot_shape: the rotation vector's shape.
        fu: the focal length along u, px.
        fv: the focal length along v, px.
    """
    R = so3_exp(np.deg2rad(np.frombuffer(rot).reshape(rot_shape))) @ cam.e_T_c[:3, :3]
    return cam._moved(fu, fv, make_transform(R, cam.e_T_c[:3, 3] + np.frombuffer(off).reshape(off_shape)))


def perturb_camera(cam: PinholeCamera, offset_m: ArrayLike = (0, 0, 0), rotation_deg: ArrayLike = (0, 0, 0),
                   f: Sequence[float] | None = None) -> PinholeCamera:
    """A true camera: ``cam`` displaced, turned and given focal lengths.

    Args:
        cam: the nominal camera.
        offset_m: the displacement in ``F_e``, m, (3,).
        rotation_deg: the rotation vector, deg, in ``F_e`` about the camera centre, (3,).
        f: the focal lengths ``(Fu, Fv)``, px (None: ``cam``'s).
    """
    off = _validate.as_float_array("offset_m", offset_m, tail=(3,))
    rot = _validate.as_float_array("rotation_deg", rotation_deg, tail=(3,))
    fu, fv = (cam.fu, cam.fv) if f is None else (float(f[0]), float(f[1]))
    if off.shape == rot.shape == (3,) and not (off.any() or rot.any()) and (fu, fv) == (cam.fu, cam.fv):
        return cam  # unmoved: exp(0) R = R and t + 0 = t exactly, the camera itself (immutable)
    return _moved_camera(cam, off.tobytes(), off.shape, rot.tobytes(), rot.shape, fu, fv)


class Rig:
    """1 to :data:`MAX_CAMERAS` cameras rigidly mounted on the end effector, in order.

    The features of a point are the cameras' pixel pairs in rig order, ``(u_0, v_0, ...,
    u_{N-1}, v_{N-1})``.

    Attributes:
        names: the cameras' names (log topics ``/camera/<name>/...``).
        frame_ids: their frames on ``/tf`` (``c0``, ``c1``, ...; the stereo rig's are ``l``, ``r``).
    """

    def __init__(self, cameras: Sequence[PinholeCamera], names: Sequence[str] | None = None) -> None:
        """A rig of these cameras.

        Args:
            cameras: 1 to :data:`MAX_CAMERAS` cameras, in order; no two may sit at the same pose.
            names: the cameras' names, distinct, 1-32 letters, digits, ``_`` or ``-`` (default
                ``cam0``, ``cam1``, ...).

        Raises:
            ValueError: a count, a name or a pose that breaks these rules.
        """
        cams = tuple(cameras)
        if not 1 <= len(cams) <= MAX_CAMERAS:
            raise ValueError(f"cameras must be 1 to {MAX_CAMERAS}, got {len(cams)}")
        if not all(isinstance(c, PinholeCamera) for c in cams):
            raise ValueError("cameras must be PinholeCamera objects")
        names = tuple(f"cam{i}" for i in range(len(cams))) if names is None else tuple(str(n) for n in names)
        if len(names) != len(cams):
            raise ValueError(f"names must name each of the {len(cams)} cameras, got {len(names)}")
        for n in names:
            if not CAMERA_NAME.fullmatch(n):
                raise ValueError(f"camera name {n!r} must be 1-32 letters, digits, '_' or '-'")
        if len(set(names)) != len(names):
            raise ValueError(f"camera names must be distinct, got {list(names)}")
        for i in range(len(cams)):
            for j in range(i):
                if np.array_equal(cams[i].e_T_c, cams[j].e_T_c):
                    raise ValueError(f"cameras {names[j]!r} and {names[i]!r} are at the same pose")
        self._set_cameras(cams, names, tuple(f"c{i}" for i in range(len(cams))))

    def _set_cameras(self, cameras: tuple[PinholeCamera, ...], names: tuple[str, ...],
                     frame_ids: tuple[str, ...]) -> None:
        self._cameras, self.names, self.frame_ids = cameras, names, frame_ids

    @property
    def cameras(self) -> tuple[PinholeCamera, ...]:
        return self._cameras

    @property
    def n_cameras(self) -> int:
        return len(self._cameras)

    @property
    def features_per_point(self) -> int:
        """2N: one pixel pair per camera."""
        return 2 * len(self._cameras)

    def project(self, p_e: np.ndarray) -> np.ndarray:
        """Features ``(u_0, v_0, ..., u_{N-1}, v_{N-1})`` of points given in ``F_e``; (..., 3) -> (..., 2N)."""
        return np.concatenate([cam.project(p_e)[0] for cam in self._cameras], -1)

    def depths(self, p_e: np.ndarray) -> tuple[np.ndarray, ...]:
        """Depths of points given in ``F_e`` along each camera's optical axis, one array per camera."""
        return tuple(cam.to_camera(p_e)[..., 2] for cam in self._cameras)

    def is_parallel(self, atol: float = 1e-12) -> bool:
        """Whether eq. 14 (depth from disparity) applies: only a parallel stereo rig."""
        return False

    def perturbed_cameras(self, offsets: Sequence[dict | None]) -> Rig:
        """A real rig: each camera moved by its offsets.

        Args:
            offsets: per camera, in order, the keywords ``offset_m``, ``rotation_deg``, ``f`` of
                :func:`perturb_camera` (None: unmoved).
        """
        if len(offsets) != self.n_cameras:
            raise ValueError(f"offsets must be given for each of the {self.n_cameras} cameras, got {len(offsets)}")
        cams = [cam if o is None else perturb_camera(cam, **o) for cam, o in zip(self._cameras, offsets, strict=True)]
        return Rig(cams, self.names)

    def to_dict(self) -> dict:
        return {"cameras": [{"name": n, **c.to_dict()} for n, c in zip(self.names, self._cameras, strict=True)]}

    @classmethod
    def from_dict(cls, d: dict) -> Rig:
        """A rig from :meth:`to_dict`; a stereo rig's dict (``left``, ``right``) gives a :class:`StereoRig`."""
        if "left" in d or "right" in d:
            return StereoRig.from_dict(d)
        cams = d["cameras"]
        if not isinstance(cams, list):
            raise ValueError(f"cameras must be a list, got {cams!r}")
        return Rig([PinholeCamera.from_dict(c) for c in cams], [c["name"] for c in cams])

    def __repr__(self) -> str:
        cams = ", ".join(f"{n}=({c.fu:g}, {c.fv:g}) px at {np.round(c.e_T_c[:3, 3], 4)}"
                         for n, c in zip(self.names, self._cameras, strict=True))
        return f"Rig({cams})"


class StereoRig(Rig):
    """Two cameras rigidly mounted on the end effector.

    ``StereoRig(fu, fv, baseline)`` is the nominal parallel rig of the paper: identical cameras,
    ``e_T_l = Trans(-b/2, 0, 0)``, ``e_T_r = Trans(+b/2, 0, 0)``. Pass ``left`` / ``right`` to
    describe a real (perturbed) rig; :meth:`perturbed` builds one from offsets.
    """

    def __init__(self, fu: float = 300.0, fv: float = 450.0, baseline: float | None = None, *,
                 width: int = 640, height: int = 480,
                 left: PinholeCamera | None = None, right: PinholeCamera | None = None) -> None:
        """The nominal parallel rig, or the rig of two given cameras.

        Args:
            fu: the nominal cameras' focal length along u, px.
            fv: the nominal cameras' focal length along v, px.
            baseline: ``b``, m (None: 0.118 for the nominal rig; with ``left`` and ``right`` it
                is derived from their poses, and must agree with them when given).
            width: the nominal cameras' image width, px.
            height: the nominal cameras' image height, px.
            left: the left camera of a real rig (with ``right``).
            right: the right camera of a real rig (with ``left``), to the right of the left one.

        Raises:
            ValueError: one camera without the other, or a baseline that is not > 0 or disagrees
                with the poses.
        """
        if (left is None) != (right is None):
            raise ValueError("give both cameras (left and right) or neither")
        if left is None or right is None:  # neither (checked above): the nominal parallel rig
            b = float(_validate.positive("baseline", 0.118 if baseline is None else baseline))
            left = PinholeCamera(fu, fv, translation(-b / 2, 0.0, 0.0), width, height)
            right = PinholeCamera(fu, fv, translation(+b / 2, 0.0, 0.0), width, height)
        self.left, self.right = left, right
        self._set_cameras((left, right), ("left", "right"), ("l", "r"))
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
                  left_offset_m: ArrayLike = (0, 0, 0), left_rotation_deg: ArrayLike = (0, 0, 0),
                  left_f: Sequence[float] | None = None, right_offset_m: ArrayLike = (0, 0, 0),
                  right_rotation_deg: ArrayLike = (0, 0, 0), right_f: Sequence[float] | None = None) -> StereoRig:
        """A real rig: each camera of ``nominal`` displaced, turned and given focal lengths.

        Args:
            nominal: the nominal rig.
            left_offset_m: the left camera's displacement in ``F_e``, m, (3,).
            left_rotation_deg: its rotation vector, deg, in ``F_e`` about the camera centre, (3,).
            left_f: its focal lengths ``(Fu, Fv)``, px (None: the nominal ones).
            right_offset_m: the right camera's displacement in ``F_e``, m, (3,).
            right_rotation_deg: its rotation vector, deg, in ``F_e`` about the camera centre, (3,).
            right_f: its focal lengths ``(Fu, Fv)``, px (None: the nominal ones).
        """

        return cls(left=perturb_camera(nominal.left, left_offset_m, left_rotation_deg, left_f),
                   right=perturb_camera(nominal.right, right_offset_m, right_rotation_deg, right_f))

    def to_dict(self) -> dict:
        return {"baseline": self.baseline, "left": self.left.to_dict(), "right": self.right.to_dict()}

    def perturbed_cameras(self, offsets: Sequence[dict | None]) -> StereoRig:
        if len(offsets) != 2:
            raise ValueError(f"offsets must be given for each of the 2 cameras, got {len(offsets)}")
        left, right = (cam if o is None else perturb_camera(cam, **o)
                       for cam, o in zip(self.cameras, offsets, strict=True))
        return StereoRig(left=left, right=right)

    @classmethod
    def from_dict(cls, d: dict) -> StereoRig:
        return cls(baseline=d["baseline"], left=PinholeCamera.from_dict(d["left"]),
                   right=PinholeCamera.from_dict(d["right"]))

    def __repr__(self) -> str:
        l, r = self.left, self.right
        return (f"StereoRig(b={self.baseline:.4f} m, left=({l.fu:g}, {l.fv:g}) px at {np.round(l.e_T_c[:3, 3], 4)},"
                f" right=({r.fu:g}, {r.fv:g}) px at {np.round(r.e_T_c[:3, 3], 4)})")
