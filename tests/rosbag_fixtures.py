"""Runs with camera frames for the ROS bag tests: the kinematic backend's true projection painted
as a disc per marker in its colour (the kinematic simulator renders nothing), and bags written
directly with the ``rosbags`` writer (not by vslog's exporter): a stereo pair's, and those of N
cameras and k markers."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from vslog.step import Observation

#: the scene object's colour (sim/vslog_sim/robosuite/assets/scene.xml), inside vslog.vision.OBJECT_HSV
OBJECT_RGB = (255, 89, 0)
BACKGROUND_RGB = (128, 128, 128)


def paint_blob(s_uv: tuple[float, float], width: int = 640, height: int = 480, radius: float = 9.0) -> np.ndarray:
    """An RGB frame with a disc centred at the feature ``(u, v)`` (px from the image centre):
    the pixels whose centres lie within ``radius``; nothing when the disc would leave the image."""
    img = np.empty((height, width, 3), np.uint8)
    img[...] = BACKGROUND_RGB
    u, v = s_uv
    if not (np.isfinite(u) and np.isfinite(v)):
        return img
    # pixel centres in the vslog convention: u = col + 0.5 - W/2
    cu, cv = np.arange(width) + 0.5 - width / 2, np.arange(height) + 0.5 - height / 2
    inside = (cu[None, :] - u) ** 2 + (cv[:, None] - v) ** 2 <= radius**2
    img[inside] = OBJECT_RGB
    return img


def paint_markers(features: np.ndarray, colours: list[tuple[int, int, int]], width: int, height: int,
                  radius: float = 9.0) -> np.ndarray:
    """One camera's frame: a disc per marker, of its colour, at its feature ``(u, v)`` (px from
    the image centre)."""
    img = paint_blob((np.nan, np.nan), width, height, radius)
    cu, cv = np.arange(width) + 0.5 - width / 2, np.arange(height) + 0.5 - height / 2
    for (u, v), rgb in zip(np.asarray(features, dtype=float).reshape(-1, 2), colours, strict=True):
        if np.isfinite(u) and np.isfinite(v):
            img[(cu[None, :] - u) ** 2 + (cv[:, None] - v) ** 2 <= radius**2] = rgb
    return img


class PaintingBackend:
    """A backend wrapper that adds camera frames painted at the true features of each step: in
    each camera (``c0`` ..., or ``l``, ``r``), a disc per marker in the marker's colour."""

    def __init__(self, inner, radius: float = 9.0) -> None:
        self.inner, self.radius = inner, radius
        self.name, self.dt = inner.name, inner.dt
        # the run metadata records the backend's target: the wrapper shows the inner one's
        self.target = target = getattr(inner, "target", None)
        self.colours = ([OBJECT_RGB] if target is None else
                        [tuple(int(round(255 * c)) for c in m.colour.rgb) for m in target.markers])

    def _paint(self, obs: Observation) -> Observation:
        rig = self.inner.scenario.true
        n, k = rig.n_cameras, len(self.colours)
        s = np.asarray(obs.s, dtype=float).reshape(k, n, 2)
        imgs = {c: paint_markers(s[:, i], self.colours, cam.width, cam.height, self.radius)
                for i, (c, cam) in enumerate(zip(rig.frame_ids, rig.cameras, strict=True))}
        return replace(obs, images=imgs, _encoded={})

    def reset(self, seed: int) -> Observation:
        return self._paint(self.inner.reset(seed))

    def step(self, v):
        return self._paint(self.inner.step(v))

    def describe(self) -> dict:
        return self.inner.describe()

    def close(self) -> None:
        self.inner.close()


def painted_experiment(out: Path, *options: str) -> None:
    """``vslog run --backend kinematic --images jpeg OPTIONS --out OUT`` in this process, its
    kinematic backend's frames painted (:class:`PaintingBackend`): the run metadata of a real
    ``vslog run`` (experiment, target, goal points), with frames to export."""
    import pytest

    from vslog.cli import _run_laws, main

    make = _run_laws.make_backend
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(_run_laws, "make_backend", lambda *a, **kw: PaintingBackend(make(*a, **kw)))
        code = main(["run", "--no-progress", "--backend", "kinematic", "--images", "jpeg", "--out", str(out),
                     *options])
    assert code == 0


def painted_run(out: Path, law: str = "stacked_mono", positioning: int = 40, secondary: int = 30,
                scenario: str = "rough", image_format: str = "jpeg") -> Path:
    """A short kinematic run with painted frames logged to ``out/<law>.mcap``."""
    from vslog.log import McapSink
    from vslog.scenario import load_scenario
    from vslog_sim.experiment import ExperimentConfig, run_experiment
    from vslog_sim.kinematic import KinematicBackend

    sc = load_scenario(scenario)
    path = out / f"{law}.mcap"
    with McapSink(path, image_every=1, image_format=image_format) as sink:
        run_experiment(PaintingBackend(KinematicBackend(sc)), sc,
                       ExperimentConfig(law=law, positioning_steps=positioning, secondary_steps=secondary), [sink])
    return path


# -- bags written directly with the rosbags writer -------------------------------------------------
FU, FV, BASELINE, W, H = 300.0, 450.0, 0.118, 640, 480
PERIOD_NS = 33_333_333
T0_NS = 1_700_000_000_000_000_000  # a wall-clock-like epoch, as a real recording has
TOPICS = {"left_image": "/stereo/left/image", "right_image": "/stereo/right/image",
          "left_camera_info": "/stereo/left/camera_info", "right_camera_info": "/stereo/right/camera_info",
          "twist": "/arm/twist_cmd", "joint_states": "/arm/joint_states"}


def features(k: int) -> np.ndarray:
    """The feature track of the hand-written bags: (u_l, v_l, u_r, v_r) at frame k, px."""
    return np.array([60.0 - 1.5 * k, 20.0 - 0.5 * k, -30.0 - 1.0 * k, 20.0 - 0.5 * k])


def twist(k: int) -> np.ndarray:
    return np.array([0.01, -0.02, 0.003 * k, 0.001, -0.002, 0.01 * k])


def _encode(img: np.ndarray, enc: str, msg_header, T):
    import cv2

    if enc in ("jpeg", "png"):
        ok, buf = cv2.imencode(".jpg" if enc == "jpeg" else ".png", cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        assert ok
        return "sensor_msgs/msg/CompressedImage", T["sensor_msgs/msg/CompressedImage"](
            header=msg_header, format=enc, data=np.frombuffer(buf.tobytes(), np.uint8))
    if enc == "bgr8":
        px = img[..., ::-1]
    elif enc == "mono8":
        px = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    else:
        px = img
    px = np.ascontiguousarray(px)
    ch = 1 if px.ndim == 2 else 3
    return "sensor_msgs/msg/Image", T["sensor_msgs/msg/Image"](
        header=msg_header, height=H, width=W, encoding=enc, is_bigendian=0, step=W * ch,
        data=px.reshape(-1).copy())


def write_bag(path: Path, n: int = 12, *, left: str = "jpeg", right: str = "jpeg", drop_right: tuple[int, ...] = (),
              jitter_ns: np.ndarray | None = None, right_offset_ns: int = 0, tx: bool = True,
              twist_stamped: bool = True, joints: bool = True, storage: str = "mcap",
              track=features, info_size: tuple[int, int] = (W, H),
              raw: dict[tuple[str, int], bytes] | None = None) -> dict[str, str]:
    """A rosbag2 (MCAP storage) of a stereo recording written with the ``rosbags`` writer:
    ``n`` frame pairs at 30 Hz painted at ``track(k)`` (:func:`features`), one camera info per frame, a twist
    per frame stamped at the frame time (:func:`twist`), joint states. ``jitter_ns`` (n, 2) is
    added to the left/right image stamps. ``raw`` replaces the serialized message of a role
    (a key of :data:`TOPICS`) at frame ``k`` with the given bytes (a hostile bag). Returns the
    topic names."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from vslog.model import PinholeCamera
    from vslog.ros import messages as rm

    ts = rm.typestore()
    T = ts.types
    jitter = np.zeros((n, 2), dtype=np.int64) if jitter_ns is None else np.asarray(jitter_ns, dtype=np.int64)
    raw = raw or {}

    def cdr(role: str, k: int, msg) -> bytes:
        return raw[role, k] if (role, k) in raw else rm.serialize(msg)
    cam = PinholeCamera(FU, FV, width=info_size[0], height=info_size[1])
    img_types = {"left": "sensor_msgs/msg/CompressedImage" if left in ("jpeg", "png") else "sensor_msgs/msg/Image",
                 "right": "sensor_msgs/msg/CompressedImage" if right in ("jpeg", "png") else "sensor_msgs/msg/Image"}
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        c = {"left_image": w.add_connection(TOPICS["left_image"], img_types["left"], typestore=ts),
             "right_image": w.add_connection(TOPICS["right_image"], img_types["right"], typestore=ts),
             "left_camera_info": w.add_connection(TOPICS["left_camera_info"], "sensor_msgs/msg/CameraInfo",
                                                  typestore=ts),
             "right_camera_info": w.add_connection(TOPICS["right_camera_info"], "sensor_msgs/msg/CameraInfo",
                                                   typestore=ts),
             "twist": w.add_connection(TOPICS["twist"], "geometry_msgs/msg/TwistStamped" if twist_stamped
                                       else "geometry_msgs/msg/Twist", typestore=ts)}
        if joints:
            c["joint_states"] = w.add_connection(TOPICS["joint_states"], "sensor_msgs/msg/JointState", typestore=ts)
        for k in range(n):
            t = T0_NS + k * PERIOD_NS
            s = track(k)
            for j, (side, enc) in enumerate((("left", left), ("right", right))):
                if side == "right" and k in drop_right:
                    continue
                stamp = t + int(jitter[k, j]) + (right_offset_ns if side == "right" else 0)
                img = paint_blob((s[2 * j], s[2 * j + 1]), W, H, radius=10.0)
                _, msg = _encode(img, enc, rm.header(stamp, side), T)
                w.write(c[f"{side}_image"], stamp, cdr(f"{side}_image", k, msg))
                info = rm.camera_info(cam, stamp, side, (-FU * BASELINE if tx else 0.0) if side == "right" else 0.0)
                w.write(c[f"{side}_camera_info"], stamp, cdr(f"{side}_camera_info", k, info))
            v = twist(k)
            msg = rm.twist_stamped(v, t, "e") if twist_stamped else rm.twist_stamped(v, t, "e").twist
            # published just after the frame time
            w.write(c["twist"], t + 1000, cdr("twist", k, msg))
            if joints:
                w.write(c["joint_states"], t, rm.serialize(T["sensor_msgs/msg/JointState"](
                    header=rm.header(t, "base"), name=[f"j{i}" for i in range(7)], position=np.full(7, 0.1 * k),
                    velocity=np.full(7, 0.01), effort=np.zeros(0))))
    return dict(TOPICS)


def topics_file(path: Path, topics: dict[str, str], *, law: str = "real_stereo", extra: str = "") -> Path:
    """A TOPICS.toml for :func:`write_bag`'s bags."""
    text = (f'[left]\nimage = "{topics["left_image"]}"\ncamera_info = "{topics["left_camera_info"]}"\n'
            f'[right]\nimage = "{topics["right_image"]}"\ncamera_info = "{topics["right_camera_info"]}"\n'
            f'[robot]\ntwist = "{topics["twist"]}"\njoint_states = "{topics["joint_states"]}"\n'
            f'[experiment]\nlaw = "{law}"\ns_star = [40.0, 0.0, -40.0, 0.0]\npositioning_s = 0.2\n'
            f'baseline = {BASELINE}\n{extra}')
    path.write_text(text, encoding="utf-8")
    return path


# -- hostile messages (the raw CDR that write_bag's ``raw`` takes) ------------------------------------
def _png_chunk(tag: bytes, data: bytes) -> bytes:
    import struct
    import zlib

    return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))


def png_of_zeros(width: int, height: int, rows: int | None = None) -> bytes:
    """An RGB PNG of ``width`` x ``height`` black pixels, compressed row by row (never held
    whole: 16,000^2 px is 746 KB of PNG for 768 MB of pixels); ``rows`` < height writes only
    that many rows (a header that claims more than the data holds)."""
    import struct
    import zlib

    z = zlib.compressobj(9)
    row = bytes(1 + 3 * width)  # filter byte 0, then the pixels
    idat = b"".join(z.compress(row) for _ in range(height if rows is None else rows)) + z.flush()
    return (b"\x89PNG\r\n\x1a\n" + _png_chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
            + _png_chunk(b"IDAT", idat) + _png_chunk(b"IEND", b""))


def compressed_image_cdr(data: bytes, k: int, side: str = "left", fmt: str = "png") -> bytes:
    """A ``CompressedImage`` of frame ``k`` (stamped as write_bag stamps it) holding ``data``."""
    from vslog.ros import messages as rm

    T = rm.typestore().types
    return rm.serialize(T["sensor_msgs/msg/CompressedImage"](header=rm.header(T0_NS + k * PERIOD_NS, side),
                                                             format=fmt, data=np.frombuffer(data, np.uint8)))


def raw_image_cdr(width: int, height: int, data: bytes, k: int, side: str = "left") -> bytes:
    """A raw rgb8 ``Image`` of frame ``k`` claiming ``width`` x ``height`` and holding ``data``."""
    from vslog.ros import messages as rm

    T = rm.typestore().types
    return rm.serialize(T["sensor_msgs/msg/Image"](header=rm.header(T0_NS + k * PERIOD_NS, side), height=height,
                                                   width=width, encoding="rgb8", is_bigendian=0, step=3 * width,
                                                   data=np.frombuffer(data, np.uint8)))


def set_message_count(bag: Path, value: str, topic: bool = True) -> None:
    """Write ``value`` as the ``message_count`` of the first topic in ``bag/metadata.yaml``
    (``topic=False``: as the bag's own count)."""
    meta = bag / "metadata.yaml"
    text = meta.read_text()
    key = "  - message_count: " if topic else "\n  message_count: "
    i = text.index(key, text.index("topics_with_message_count") if topic else 0) + len(key)
    meta.write_text(text[:i] + value + text[text.index("\n", i):])


# -- bags of N cameras and k markers, written with the rosbags writer ---------------------------------
#: the cameras of :func:`write_camera_bag`: name, position in F_e (m), rotation vector (deg)
CAMERAS = (("front", (-0.06, 0.0, 0.0), (0.0, 0.0, 0.0)), ("side", (0.06, 0.0, 0.0), (0.0, -4.0, 0.0)),
           ("top", (0.0, -0.08, 0.0), (-5.0, 0.0, 0.0)))
#: the markers' colours (vslog.target.COLOURS) and their offsets from the tracked point, m
MARKERS = (("orange", (0.0, 0.0, 0.0)), ("green", (0.06, 0.0, 0.0)))


def camera_rig(cameras=CAMERAS):
    """The rig of ``cameras`` (FU x FV focal lengths, W x H images) at their poses."""
    from vslog.model import PinholeCamera, Rig, make_transform, so3_exp

    return Rig([PinholeCamera(FU, FV, make_transform(so3_exp(np.deg2rad(rot)), np.array(pos)), W, H)
                for _, pos, rot in cameras], [name for name, _, _ in cameras])


def marker_points(k: int, markers=MARKERS) -> np.ndarray:
    """(k markers, 3) in F_e at frame ``k`` of :func:`write_camera_bag`: a point drifting toward
    the rig, each marker at its offset from it."""
    p = np.array([0.02 - 0.002 * k, 0.01, 0.5 - 0.005 * k])
    return p + np.array([off for _, off in markers])


def write_camera_bag(path: Path, n: int = 10, *, cameras=CAMERAS, markers=MARKERS,
                     drop: tuple[tuple[int, int], ...] = (), image_type: str = "png") -> dict[str, dict[str, str]]:
    """A rosbag2 of ``n`` frames at 30 Hz from each camera of ``cameras`` (equal stamps), each a
    PNG (``image_type="raw"``: rgb8 ``Image``) with a disc per marker at its projection
    (:func:`marker_points`), a camera info per frame, a twist per frame. ``drop`` lists the
    (camera, frame) left out. Returns camera name -> {"image", "camera_info"} topics."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from vslog.ros import messages as rm
    from vslog.target import COLOURS

    ts = rm.typestore()
    T = ts.types
    rig = camera_rig(cameras)
    colours = [tuple(int(round(255 * c)) for c in COLOURS[name].rgb) for name, _ in markers]
    topics = {name: {"image": f"/{name}/image", "camera_info": f"/{name}/camera_info"} for name, _, _ in cameras}
    img_type = "sensor_msgs/msg/CompressedImage" if image_type == "png" else "sensor_msgs/msg/Image"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = {(name, role): w.add_connection(topic, img_type if role == "image" else "sensor_msgs/msg/CameraInfo",
                                            typestore=ts)
             for name, roles in topics.items() for role, topic in roles.items()}
        twist_conn = w.add_connection(TOPICS["twist"], "geometry_msgs/msg/TwistStamped", typestore=ts)
        for k in range(n):
            t = T0_NS + k * PERIOD_NS
            p = marker_points(k, markers)
            for i, (name, cam) in enumerate(zip(rig.names, rig.cameras, strict=True)):
                if (i, k) in drop:
                    continue
                uv = cam.project(p)[0]
                img = paint_markers(uv, colours, W, H, radius=10.0)
                _, msg = _encode(img, "png" if image_type == "png" else "rgb8", rm.header(t, name), T)
                w.write(c[name, "image"], t, rm.serialize(msg))
                w.write(c[name, "camera_info"], t, rm.serialize(rm.camera_info(cam, t, name)))
            w.write(twist_conn, t + 1000, rm.serialize(rm.twist_stamped(twist(k), t, "e")))
    return topics


def camera_topics_file(path: Path, topics: dict[str, dict[str, str]], *, cameras=CAMERAS, markers=MARKERS,
                       law: str = "real_stereo", experiment: str = "") -> Path:
    """A TOPICS.toml of :func:`write_camera_bag`'s bags: the [[camera]] tables, the [[marker]]
    colours, s* the projection of frame 0's markers (``experiment`` replaces the default
    ``[experiment]`` body)."""
    s_star = camera_rig(cameras).project(marker_points(0, markers)).ravel()
    lines = []
    for name, pos, rot in cameras:
        lines += ["[[camera]]", f'name = "{name}"', f'image = "{topics[name]["image"]}"',
                  f'camera_info = "{topics[name]["camera_info"]}"', f"position_m = {list(pos)}",
                  f"rotation_deg = {list(rot)}"]
    lines += ["[robot]", f'twist = "{TOPICS["twist"]}"', "[experiment]",
              experiment or f'law = "{law}"\ns_star = {s_star.tolist()}\npositioning_s = 0.2']
    for colour, _ in markers if len(markers) > 1 else ():
        lines += ["[[marker]]", f'colour = "{colour}"']
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
