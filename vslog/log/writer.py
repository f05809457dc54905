"""``McapSink``: the run log writer (a :class:`vslog.sink.RunSink`).

The control thread pays for encoding the ``/servo/step`` message (tens of microseconds); a
background thread encodes the images (JPEG/PNG, through ``Observation.encoded_image``, so a live
Rerun stream reuses the same bytes), builds the transforms and writes the MCAP. A bounded queue between them keeps memory flat and bounds
what a crash can lose: at most ``queue_size`` queued steps plus the open chunks, which are
closed and flushed to the OS every ``flush_interval`` seconds of sim time.
"""

from __future__ import annotations

import json
import os
import platform
import queue
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vslog.step import BlobStats, Observation, ServoStep

from . import _mcapio
from .errors import RunExists
from .schemas import (
    CALIBRATION_TOPICS,
    CALIBRATION_TRUE_TOPICS,
    CAMERAS,
    EVENTS_TOPIC,
    FORMAT_VERSION,
    FRAME_PARENTS,
    IMAGE_TOPICS,
    LOG_LEVELS,
    NOMINAL_FRAMES,
    RUN_METADATA,
    STEP_TOPIC,
    SUMMARY_METADATA,
    TF_TOPIC,
    CameraCalibration,
    CompressedImage,
    FrameTransforms,
    Log,
    RawImage,
    ServoStepMsg,
    file_descriptor_set,
)

IMAGE_FORMATS = ("jpeg", "png", "raw", "none")
_VECTORS = ("s", "s_star", "e1", "v_cmd", "v_meas", "v_sec", "W_singular_values", "v_ker", "v_range",
            "q", "qdot", "p_e_true")
_MATRICES = ("L", "W")  # fixed shape per run; W_kernel's column count follows the rank


def ns(t: float) -> int:
    """Sim time in seconds -> integer nanoseconds (the MCAP log time of that step)."""
    return int(round(float(t) * 1e9))


def _vec(x: Any) -> list[float]:
    return np.asarray(x, dtype=float).ravel().tolist()


def _set_blob(msg: Any, b: BlobStats) -> None:
    msg.valid = bool(b.valid)
    msg.u = float(b.u)
    msg.v = float(b.v)
    msg.area = float(b.area)
    msg.aspect_ratio = float(b.aspect_ratio)
    msg.orientation = float(b.orientation)
    msg.reason = b.reason


def _set_matrix(msg: Any, a: Any) -> tuple[int, int]:
    a = np.asarray(a, dtype=float)
    if a.ndim != 2:
        raise ValueError(f"expected a matrix, got shape {a.shape}")
    msg.rows, msg.cols = a.shape
    msg.data.extend(a.ravel().tolist())
    return a.shape


def step_message(step: ServoStep) -> Any:
    """The ``vslog.ServoStep`` protobuf message of one step."""
    m = ServoStepMsg()
    m.iteration = int(step.iteration)
    m.sim_time = float(step.sim_time)
    m.phase = int(step.phase)
    m.law = str(step.law)
    m.valid = bool(step.valid)
    m.z_hat = float(step.z_hat)
    m.z_true = float(step.z_true)
    m.W_rank = int(step.W_rank)
    for name in _VECTORS:
        getattr(m, name).extend(_vec(getattr(step, name)))
    _set_blob(m.blob_left, step.blobs[0])
    _set_blob(m.blob_right, step.blobs[1])
    for b_l, b_r in step.extra_blobs:  # markers 1..k-1
        _set_blob(m.blobs_left.add(), b_l)
        _set_blob(m.blobs_right.add(), b_r)
    _set_matrix(m.L, step.L)
    _set_matrix(m.W, step.W)
    kernel = np.asarray(step.W_kernel, dtype=float).reshape(6, -1)
    _set_matrix(m.W_kernel, kernel)
    return m


def _shape_signature(step: ServoStep) -> tuple:
    """Sizes that must stay fixed over a run (the reader stacks steps into arrays)."""
    return (tuple(np.size(getattr(step, n)) for n in _VECTORS)
            + tuple(np.shape(getattr(step, n)) for n in _MATRICES) + (str(step.law), len(step.extra_blobs)))


def _quaternion(R: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of a rotation matrix (Shepperd's method: stable everywhere)."""
    t = np.trace(R)
    if t > 0:
        s = 2.0 * np.sqrt(1.0 + t)
        w, x, y, z = s / 4, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        w, x, y, z = (R[2, 1] - R[1, 2]) / s, s / 4, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        w, x, y, z = (R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, s / 4, (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        w, x, y, z = (R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, s / 4
    q = np.array([x, y, z, w])
    q /= np.linalg.norm(q)
    return tuple(float(v) for v in q)


def _inv(T: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    R = T[:3, :3]
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ T[:3, 3]
    return out


def frame_parent(name: str, present: set[str] | dict) -> str:
    """Parent of a frame on /tf: its parent in the tree if that frame is logged, else the world."""
    parent = FRAME_PARENTS.get(name, "world")
    if parent != "world" and parent not in present:
        return frame_parent(parent, present)
    return parent


def tf_message(world_T: dict[str, np.ndarray], t_ns: int,
               e_T_nominal: dict[str, np.ndarray] | None = None) -> Any:
    """``foxglove.FrameTransforms`` of the world poses of one step, as a tree of relative poses;
    ``e_T_nominal`` adds the nominal camera frames under ``e`` (when ``e`` is logged)."""
    msg = FrameTransforms()
    sec, nsec = divmod(t_ns, 1_000_000_000)
    rels = []
    for name, T in world_T.items():
        parent = frame_parent(name, world_T)
        rels.append((parent, name, T if parent == "world" else _inv(world_T[parent]) @ T))
    if e_T_nominal and "e" in world_T:
        rels.extend(("e", name, T) for name, T in e_T_nominal.items())
    for parent, name, rel in rels:
        tr = msg.transforms.add()
        tr.timestamp.seconds, tr.timestamp.nanos = sec, nsec
        tr.parent_frame_id = parent
        tr.child_frame_id = name
        tr.translation.x, tr.translation.y, tr.translation.z = (float(v) for v in rel[:3, 3])
        q = _quaternion(rel[:3, :3])
        tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w = q
    return msg


def calibration_message(camera: Any, frame_id: str, t_ns: int) -> Any:
    """``foxglove.CameraCalibration`` of a pinhole camera (no distortion). Our pixel coordinates
    are centred, so the principal point is the image centre: cx = W/2, cy = H/2."""
    fx, fy, cx, cy = camera.fu, camera.fv, camera.width / 2, camera.height / 2
    m = CameraCalibration(frame_id=frame_id, width=int(camera.width), height=int(camera.height),
                          distortion_model="plumb_bob", D=[0.0] * 5,
                          K=[fx, 0, cx, 0, fy, cy, 0, 0, 1], R=[1, 0, 0, 0, 1, 0, 0, 0, 1],
                          P=[fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0])
    m.timestamp.seconds, m.timestamp.nanos = divmod(t_ns, 1_000_000_000)
    return m


def _json_default(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, (Path, os.PathLike)):
        return os.fspath(x)
    if hasattr(x, "to_dict"):
        return x.to_dict()
    raise TypeError(f"metadata value of type {type(x).__name__} is not JSON-serializable")


def encode_metadata(d: dict) -> dict[str, str]:
    """MCAP metadata is string -> string: one key per top-level entry, values JSON-encoded."""
    return {str(k): json.dumps(v, default=_json_default, allow_nan=True) for k, v in d.items()}


def versions() -> dict[str, str]:
    """Versions of the packages that wrote the log."""
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version(), "platform": platform.platform()}
    for pkg in ("vslog", "numpy", "mcap", "mcap-protobuf-support", "foxglove-schemas-protobuf", "protobuf",
                "opencv-python-headless"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "not installed"
    return out


@dataclass
class _StepItem:
    t_ns: int
    step_bytes: bytes
    world_T: dict[str, np.ndarray]
    images: dict[str, Observation] | None  # camera -> the observation holding its frame
    calibrations: bool


@dataclass
class _EventItem:
    t_ns: int
    level: str
    message: str


@dataclass
class _EndItem:
    summary: dict | None


@dataclass
class WriterStats:
    """What the writer did (for benchmarks and the run summary)."""

    steps: int = 0
    images: int = 0
    events: int = 0
    flushes: int = 0
    max_queue: int = 0
    encode_s: float = 0.0  # time spent encoding images on the writer thread
    image_bytes: int = 0
    extra: dict = field(default_factory=dict)


class McapSink:
    """Log a run to one MCAP file (protobuf; Foxglove schemas for images, calibrations,
    transforms and events; ``vslog.ServoStep`` on ``/servo/step``).

    ``image_every``: log the camera frames of every Nth step (0, N, 2N, ...);
    ``image_format``: "jpeg" (``foxglove.CompressedImage``), "png" (same schema), "raw"
    (``foxglove.RawImage``, rgb8) or "none"; ``chunk_size`` in bytes (per chunk lane);
    ``flush_interval``: sim seconds between flushes to the OS (bounds what a crash loses).
    Writes straight to ``path``; refuses an existing file unless ``force``.
    """

    def __init__(self, path: str | os.PathLike, *, force: bool = False, image_every: int = 1,
                 image_format: str = "jpeg", jpeg_quality: int = 90, chunk_size: int = 1 << 20,
                 flush_interval: float = 0.5, queue_size: int = 8, png_compression: int = 1) -> None:
        from vslog.errors import BadInput

        self.path = Path(path)
        if image_format not in IMAGE_FORMATS:
            raise BadInput(f"image format must be one of {', '.join(IMAGE_FORMATS)}, got {image_format!r}")
        if int(image_every) < 1:
            raise BadInput(f"image_every must be >= 1, got {image_every!r}")
        if not 1 <= int(jpeg_quality) <= 100:
            raise BadInput(f"jpeg quality must be in 1..100, got {jpeg_quality!r}")
        if int(chunk_size) < 1024:
            raise BadInput(f"chunk size must be >= 1024 bytes, got {chunk_size!r}")
        if not float(flush_interval) > 0 or int(queue_size) < 1:
            raise BadInput("flush_interval must be > 0 and queue_size >= 1")
        if self.path.exists() and not force:
            raise RunExists(f"{self.path} exists; not overwriting it (use --force)")
        if self.path.is_dir():
            raise BadInput(f"{self.path} is a directory")
        self.force = bool(force)
        self.image_every = int(image_every)
        self.image_format = image_format
        self.jpeg_quality = int(jpeg_quality)
        self.png_compression = int(png_compression)
        self.chunk_size = int(chunk_size)
        self.flush_interval = float(flush_interval)
        self.stats = WriterStats()
        self._queue: queue.Queue = queue.Queue(maxsize=int(queue_size))
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None
        self._file = None
        self._writer: _mcapio.LaneWriter | None = None
        self._channels: dict[str, int] = {}
        self._rigs: dict[str, Any] = {}
        self._e_T_nominal: dict[str, np.ndarray] = {}
        self._n = 0
        self._signature: tuple | None = None
        self._closed = False
        self._last_flush_ns: int | None = None

    # -- RunSink --------------------------------------------------------------------------
    def begin(self, metadata: dict) -> None:
        """Open the file, write the header, schemas, channels and the ``vslog.run`` metadata."""
        if self._writer is not None:
            raise RuntimeError("McapSink.begin() called twice")
        meta = dict(metadata)
        meta.setdefault("versions", versions())
        meta.setdefault("command_line", list(sys.argv))
        meta["log"] = {"format_version": FORMAT_VERSION, "image_every": self.image_every,
                       "image_format": self.image_format, "jpeg_quality": self.jpeg_quality,
                       "chunk_size": self.chunk_size, "flush_interval_s": self.flush_interval}
        encoded = encode_metadata(meta)  # fail on bad metadata before touching the disk
        self._rigs = self._rigs_from(meta)
        nominal = self._rigs.get("nominal")
        self._e_T_nominal = ({NOMINAL_FRAMES[c]: np.asarray(cam.e_T_c, dtype=float) for c, cam in zip(CAMERAS, nominal.cameras)}
                             if nominal is not None else {})
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._file = open(self.path, "wb" if self.force else "xb")
        except FileExistsError:
            raise RunExists(f"{self.path} exists; not overwriting it (use --force)") from None
        w = self._writer = _mcapio.LaneWriter(self._file, chunk_size=self.chunk_size)
        w.start(library=f"vslog {_vslog_version()}")
        sid = {}
        classes = [ServoStepMsg, FrameTransforms, Log, CameraCalibration]
        if self.image_format in ("jpeg", "png"):
            classes.append(CompressedImage)
        elif self.image_format == "raw":
            classes.append(RawImage)
        for cls in classes:
            sid[cls] = w.add_schema(cls.DESCRIPTOR.full_name, "protobuf", file_descriptor_set(cls))
        self._channels[STEP_TOPIC] = w.add_channel(STEP_TOPIC, sid[ServoStepMsg])
        self._channels[TF_TOPIC] = w.add_channel(TF_TOPIC, sid[FrameTransforms])
        self._channels[EVENTS_TOPIC] = w.add_channel(EVENTS_TOPIC, sid[Log])
        if self.image_format != "none":
            for c in CAMERAS:
                self._channels[IMAGE_TOPICS[c]] = w.add_channel(IMAGE_TOPICS[c], sid[classes[-1]])
        for kind, topics in (("nominal", CALIBRATION_TOPICS), ("true", CALIBRATION_TRUE_TOPICS)):
            if kind in self._rigs:
                for c in CAMERAS:
                    self._channels[topics[c]] = w.add_channel(topics[c], sid[CameraCalibration])
        w.add_metadata(RUN_METADATA, encoded)
        w.flush()
        self._thread = threading.Thread(target=self._run, name=f"McapSink({self.path.name})", daemon=True)
        self._thread.start()

    def write_step(self, step: ServoStep, obs: Observation) -> None:
        """Queue one step: its message is encoded here, its images on the writer thread."""
        self._check_open()
        sig = _shape_signature(step)
        if self._signature is None:
            self._signature = sig
        elif sig != self._signature:
            raise ValueError(f"step {step.iteration}: vector/matrix sizes or law changed within the run")
        t_ns = ns(step.sim_time)
        data = step_message(step).SerializeToString()
        world_T = {k: np.array(v, dtype=float) for k, v in (obs.world_T or {}).items()}
        images = None
        if self.image_format != "none" and obs.images and self._n % self.image_every == 0:
            # no copy: a backend never modifies an image it returned, and the writer thread
            # encodes through obs.encoded_image, which shares the bytes with other sinks
            images = {c: obs for c in CAMERAS if c in obs.images}
            for c in images:
                img = obs.images[c]
                if img.dtype != np.uint8 or not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 3)):
                    raise ValueError(f"image {c!r} must be uint8 (H, W, 3) RGB or (H, W), "
                                     f"got {img.dtype} {img.shape}")
        calib = self._n == 0 or images is not None
        self._n += 1
        self._put(_StepItem(t_ns, data, world_T, images, calib))

    def event(self, sim_time: float, level: str, message: str) -> None:
        self._check_open()
        self._put(_EventItem(ns(sim_time), str(level), str(message)))

    def end(self, summary: dict) -> None:
        """Write the ``vslog.summary`` metadata, the MCAP summary and footer; close the file."""
        self._finish(summary)

    # -- lifecycle ------------------------------------------------------------------------
    def close(self) -> None:
        """Finish the file without a run summary (idempotent; ``end`` is the normal way)."""
        if self._writer is not None and not self._closed:
            self._finish(None)

    def __enter__(self) -> McapSink:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def _finish(self, summary: dict | None) -> None:
        self._check_open()
        self._put(_EndItem(summary))
        assert self._thread is not None
        self._thread.join()
        self._closed = True
        if self._error is not None:
            raise self._error

    def _check_open(self) -> None:
        if self._writer is None:
            raise RuntimeError("McapSink: begin() first")
        if self._closed:
            raise RuntimeError("McapSink: the log is closed")
        if self._error is not None:
            raise RuntimeError(f"McapSink: the writer thread failed: {self._error}") from self._error

    def _put(self, item: Any) -> None:
        while True:
            try:
                self._queue.put(item, timeout=0.2)
                break
            except queue.Full:
                if self._error is not None or not (self._thread and self._thread.is_alive()):
                    self._check_open()
                    raise RuntimeError("McapSink: the writer thread stopped")
        self.stats.max_queue = max(self.stats.max_queue, self._queue.qsize())

    @staticmethod
    def _rigs_from(meta: dict) -> dict[str, Any]:
        from vslog.model import StereoRig

        rigs = {}
        for kind, key in (("nominal", "nominal_rig"), ("true", "true_rig")):
            d = meta.get(key)
            if isinstance(d, dict):
                rigs[kind] = StereoRig.from_dict(d)
            elif d is not None and hasattr(d, "to_dict"):
                rigs[kind] = d
        return rigs

    # -- writer thread --------------------------------------------------------------------
    def _run(self) -> None:
        w = self._writer
        assert w is not None
        try:
            while True:
                item = self._queue.get()
                if isinstance(item, _StepItem):
                    self._write_step(w, item)
                elif isinstance(item, _EventItem):
                    msg = Log(level=LOG_LEVELS.get(item.level.lower(), Log.UNKNOWN), message=item.message,
                              name="vslog")
                    msg.timestamp.seconds, msg.timestamp.nanos = divmod(item.t_ns, 1_000_000_000)
                    w.add_message("state", self._channels[EVENTS_TOPIC], item.t_ns, msg.SerializeToString())
                    self.stats.events += 1
                elif isinstance(item, _EndItem):
                    if item.summary is not None:
                        w.add_metadata(SUMMARY_METADATA, encode_metadata(item.summary))
                    w.finish()
                    self._file.close()
                    return
        except BaseException as exc:  # surfaced to the control thread on its next call
            self._error = exc
            try:
                w.flush()
                self._file.close()
            except Exception:
                pass

    def _write_step(self, w: _mcapio.LaneWriter, item: _StepItem) -> None:
        import time

        t = item.t_ns
        w.add_message("state", self._channels[STEP_TOPIC], t, item.step_bytes)
        if item.world_T:
            w.add_message("state", self._channels[TF_TOPIC], t,
                          tf_message(item.world_T, t, self._e_T_nominal).SerializeToString())
        if item.calibrations:
            for kind, topics in (("nominal", CALIBRATION_TOPICS), ("true", CALIBRATION_TRUE_TOPICS)):
                rig = self._rigs.get(kind)
                if rig is not None:
                    # the true calibration sits in the image's frame; the nominal one in the
                    # frame the controller believed the camera to be in
                    for c, cam in zip(CAMERAS, rig.cameras):
                        frame = c if kind == "true" else NOMINAL_FRAMES[c]
                        w.add_message("state", self._channels[topics[c]], t,
                                      calibration_message(cam, frame, t).SerializeToString())
        if item.images:
            t0 = time.perf_counter()
            for c, obs in item.images.items():
                data = self._encode_image(obs, c, t)
                self.stats.image_bytes += len(data)
                w.add_message("images", self._channels[IMAGE_TOPICS[c]], t, data)
                self.stats.images += 1
            self.stats.encode_s += time.perf_counter() - t0
        self.stats.steps += 1
        if self._last_flush_ns is None:
            self._last_flush_ns = t
        elif t - self._last_flush_ns >= self.flush_interval * 1e9:
            w.flush()
            self._last_flush_ns = t
            self.stats.flushes += 1

    def _encode_image(self, obs: Observation, frame_id: str, t_ns: int) -> bytes:
        sec, nsec = divmod(t_ns, 1_000_000_000)
        if self.image_format == "raw":
            img = obs.images[frame_id]
            enc = "rgb8" if img.ndim == 3 else "mono8"
            msg = RawImage(frame_id=frame_id, width=img.shape[1], height=img.shape[0], encoding=enc,
                           step=img.shape[1] * (3 if img.ndim == 3 else 1), data=np.ascontiguousarray(img).tobytes())
        else:
            param = self.jpeg_quality if self.image_format == "jpeg" else self.png_compression
            msg = CompressedImage(frame_id=frame_id, format=self.image_format,
                                  data=obs.encoded_image(frame_id, self.image_format, param))
        msg.timestamp.seconds, msg.timestamp.nanos = sec, nsec
        return msg.SerializeToString()


def _vslog_version() -> str:
    from vslog import __version__

    return __version__
