"""ROS 2 messages <-> vslog values, through the ``rosbags`` type store (no hand-written CDR).

Pixel conventions: ROS ``CameraInfo`` follows OpenCV, where the centre of pixel column ``col``
is at ``x = col``; vslog puts it at ``col + 0.5`` and measures features from the principal
point at ``(W/2, H/2)`` (``docs/log-format.md``). So a vslog camera is written with
``cx = W/2 - 0.5``, ``cy = H/2 - 0.5``, and a feature of a recorded image is
``u = col_centroid - cx`` (:func:`principal_offset`).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np

from vslog.errors import BadInput
from vslog.image_codec import encoded_size

#: Raw ``sensor_msgs/msg/Image`` encodings the importer reads -> channels.
RAW_ENCODINGS = {"rgb8": 3, "bgr8": 3, "mono8": 1, "rgba8": 4, "bgra8": 4}


@lru_cache(maxsize=1)
def typestore():
    """The ROS 2 Humble type store of ``rosbags`` (standard messages)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def deserialize(data: bytes | memoryview, msgtype: str) -> Any:
    return typestore().deserialize_cdr(data, msgtype)


def serialize(msg: Any) -> bytes:
    return bytes(typestore().serialize_cdr(msg, msg.__msgtype__))


def stamp_ns(header: Any) -> int:
    """A header's stamp in integer nanoseconds."""
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def header(t_ns: int, frame_id: str) -> Any:
    T = typestore().types
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame_id)


def image_size(msg: Any, msgtype: str) -> tuple[int, int] | None:
    """``(width, height)`` that a ``CompressedImage`` (its PNG or JPEG header) or a raw ``Image``
    (its fields) claims, read before any pixel is decoded; None for a frame without pixels (no
    data, a zero width or height) or a compressed one that is neither PNG nor JPEG."""
    if msgtype.endswith("CompressedImage"):
        size = encoded_size(np.asarray(msg.data, dtype=np.uint8))
    else:
        size = (int(msg.width), int(msg.height))
    return None if size is None or 0 in size else size


def image_rgb(msg: Any, msgtype: str) -> np.ndarray:
    """A ``CompressedImage`` (JPEG/PNG) or raw ``Image`` (rgb8, bgr8, mono8, rgba8, bgra8) as RGB
    uint8 (H, W, 3); ValueError for what cannot be decoded. Check :func:`image_size` first: this
    allocates the whole frame the header claims."""
    import cv2

    if msgtype.endswith("CompressedImage"):
        data = np.asarray(msg.data, dtype=np.uint8)
        # the raster as the camera wrote it (its camera info describes that one): an EXIF
        # orientation would turn the frame; OpenCV raises (rather than returning None) for an
        # empty buffer or a size beyond its limit
        try:
            bgr = cv2.imdecode(data, cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION) if data.size else None
        except cv2.error:
            bgr = None
        if bgr is None:
            raise ValueError(f"a {msg.format or 'compressed'} image that does not decode")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    enc = str(msg.encoding).lower()
    ch = RAW_ENCODINGS.get(enc)
    if ch is None:
        raise ValueError(f"raw image encoding {msg.encoding!r} (supported: {', '.join(RAW_ENCODINGS)})")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    px = np.asarray(msg.data, dtype=np.uint8)
    if h <= 0 or w <= 0 or step < w * ch or px.size < step * h:
        raise ValueError(f"a {w}x{h} {enc} image with step {step} and {px.size} bytes")
    img = px[: step * h].reshape(h, step)[:, : w * ch].reshape(h, w, ch)
    if enc.startswith("bgr"):
        img = img[..., 2::-1]
    elif ch == 1:
        img = np.repeat(img, 3, axis=2)
    return np.ascontiguousarray(img[..., :3])


def twist_vector(msg: Any) -> np.ndarray:
    """``(T_x, T_y, T_z, W_x, W_y, W_z)`` of a ``Twist`` or ``TwistStamped``."""
    tw = getattr(msg, "twist", msg)
    return np.array([tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.x, tw.angular.y, tw.angular.z], dtype=float)


def twist_stamped(v: np.ndarray, t_ns: int, frame_id: str) -> Any:
    T = typestore().types
    V3 = T["geometry_msgs/msg/Vector3"]
    v = np.asarray(v, dtype=float)
    return T["geometry_msgs/msg/TwistStamped"](
        header=header(t_ns, frame_id),
        twist=T["geometry_msgs/msg/Twist"](linear=V3(x=v[0], y=v[1], z=v[2]), angular=V3(x=v[3], y=v[4], z=v[5])))


def principal_offset(info: Any) -> tuple[float, float]:
    """What to add to a vslog-vision feature (from the image centre) to measure it from the
    camera info's principal point: ``(W/2 - 0.5 - cx, H/2 - 0.5 - cy)`` (module docstring)."""
    k = np.asarray(info.k, dtype=float)
    return float(info.width / 2 - 0.5 - k[2]), float(info.height / 2 - 0.5 - k[5])


def camera_info(cam: Any, t_ns: int, frame_id: str, tx: float = 0.0) -> Any:
    """``sensor_msgs/msg/CameraInfo`` of a vslog pinhole camera (no distortion): ``K`` with the
    camera's principal point in the ROS convention (``cx - 0.5``, ``cy - 0.5``); ``tx`` is
    ``P[0, 3] = -fx * baseline`` for the right camera of a stereo pair (ROS convention)."""
    T = typestore().types
    fx, fy = float(cam.fu), float(cam.fv)
    cx, cy = float(cam.cx) - 0.5, float(cam.cy) - 0.5
    return T["sensor_msgs/msg/CameraInfo"](
        header=header(t_ns, frame_id), height=int(cam.height), width=int(cam.width), distortion_model="plumb_bob",
        d=np.zeros(5), k=np.array([fx, 0, cx, 0, fy, cy, 0, 0, 1], dtype=float), r=np.eye(3).ravel(),
        p=np.array([fx, 0, cx, tx, 0, fy, cy, 0, 0, 0, 1, 0], dtype=float), binning_x=0, binning_y=0,
        roi=T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))


def camera_from_info(info: Any, e_T_c: np.ndarray, where: str):
    """The ``vslog.model.PinholeCamera`` of a camera info at pose ``e_T_c``: focal lengths from
    ``K``, the image size, the principal point ``(K[2] + 0.5, K[5] + 0.5)`` in vslog's pixel
    convention (module docstring); BadInput naming ``where`` for a camera info that is none."""
    from vslog.model import PinholeCamera

    k = np.asarray(info.k, dtype=float)
    if k.size != 9 or not (k[0] > 0 and k[4] > 0) or not (info.width > 0 and info.height > 0):
        raise BadInput(f"{where}: a camera info without a usable K ({k.tolist()}) or size "
                       f"({info.width}x{info.height})")
    try:  # the camera checks its own numbers (finite focal lengths, image sides up to 16384 px)
        return PinholeCamera(float(k[0]), float(k[4]), e_T_c, int(info.width), int(info.height),
                             cx=float(k[2]) + 0.5, cy=float(k[5]) + 0.5)
    except ValueError as exc:
        raise BadInput(f"{where}: a camera info that is not a usable camera: {exc}") from None


def rig_from_camera_list(infos: list[Any], poses: list[np.ndarray], names: list[str], where: str):
    """The ``vslog.model.Rig`` of 1 to 4 camera infos, each at its pose in ``F_e`` (the topics
    file's ``[[camera]]`` keys), in rig order."""
    from vslog.model import Rig

    cams = [camera_from_info(info, e_T_c, where) for info, e_T_c in zip(infos, poses, strict=True)]
    try:
        return Rig(cams, names)
    except ValueError as exc:
        raise BadInput(f"{where}: {exc}") from None


def rig_from_camera_infos(left: Any, right: Any, baseline: float | None, where: str):
    """The nominal parallel rig (``vslog.model.StereoRig``) of two camera infos
    (:func:`camera_from_info`); the baseline from the right ``P``'s ``Tx = -fx b`` when it is
    not 0, else ``baseline`` (the TOPICS.toml value)."""
    from vslog.model import StereoRig
    from vslog.model.se3 import translation

    p_r = np.asarray(right.p, dtype=float)
    b = None
    if p_r.size == 12 and p_r[0] > 0 and p_r[3] != 0:
        b = -float(p_r[3]) / float(p_r[0])
        if not b > 0:
            raise BadInput(f"{where}: the right camera info's P gives a baseline of {b:g} m (Tx = {p_r[3]:g}): "
                           "the right camera must be to the right of the left one")
        if baseline is not None and abs(baseline - b) > 1e-6 * max(1.0, b):
            raise BadInput(f"{where}: [experiment] baseline = {baseline:g} m disagrees with the right camera info's "
                           f"P (Tx gives {b:g} m)")
    b = b if b is not None else baseline
    if b is None:
        raise BadInput(f"{where}: the right camera info's P has Tx = 0: "
                       "give [experiment] baseline (m) in the topics file")
    cams = [camera_from_info(info, translation(x, 0.0, 0.0), where) for info, x in ((left, -b / 2), (right, +b / 2))]
    return StereoRig(left=cams[0], right=cams[1])
