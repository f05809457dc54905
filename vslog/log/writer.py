"""``McapSink``: the run log writer (a :class:`vslog.sink.RunSink`).

The control thread pays for encoding the ``/servo/step`` message (tens of microseconds); a
background thread encodes the images (JPEG/PNG, through ``Observation.encoded_image``, so a live
Rerun stream reuses the same bytes), builds the transforms and writes the MCAP. A bounded queue
between them keeps memory flat and bounds what a crash can lose: at most ``queue_size`` queued
steps plus the open chunks, which are closed and flushed to the OS every ``flush_interval``
seconds of sim time.

With ``background=False`` the same work is done on the caller's thread, step by step: for a
simulator that holds the GIL (the kinematic backend, pure Python and numpy), a writer thread
only competes with the loop for the GIL and adds thread hand-offs; the file is the same.
"""

from __future__ import annotations

import errno
import os
import platform
import queue
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from vslog.run_metadata import RunMetadata
from vslog.step import VECTOR_FIELDS, Observation, ServoStep

from ._lane_writer import LaneWriter
from .errors import LogWriteError, RunExists
from .messages import TfEncoder, calibration_message, encode_metadata, ns, step_message
from .schemas import (
    EVENTS_TOPIC,
    FORMAT_VERSION,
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
    calibration_topic,
    file_descriptor_set,
    image_topic,
    rig_cameras,
)

__all__ = ["IMAGE_FORMATS", "McapSink", "WriterStats", "step_message"]

IMAGE_FORMATS = ("jpeg", "png", "raw", "none")
_FIXED_MATRICES = ("L", "W")  # fixed shape per run; W_kernel's column count follows the rank


def _shape_signature(step: ServoStep) -> tuple:
    """Sizes that must stay fixed over a run (the reader stacks steps into arrays)."""
    # an array's own size and shape (every step's are arrays): np.size and np.shape only for the rest
    values = [getattr(step, n) for n in VECTOR_FIELDS]
    matrices = [getattr(step, n) for n in _FIXED_MATRICES]
    return (tuple(x.size if type(x) is np.ndarray else np.size(x) for x in values)
            + tuple(x.shape if type(x) is np.ndarray else np.shape(x) for x in matrices)
            + (str(step.law), len(step.extra_blobs), len(step.blobs)))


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
    step_s: float = 0.0  # encoding the /servo/step messages (the caller's thread)
    tf_s: float = 0.0  # encoding the /tf messages (the writer's thread)
    chunks_s: float = 0.0  # closing chunks: compressing, indexing, writing them out (the writer's thread)
    image_bytes: int = 0
    extra: dict = field(default_factory=dict)


class McapSink:
    """Log a run to one MCAP file (protobuf; Foxglove schemas for images, calibrations,
    transforms and events; ``vslog.ServoStep`` on ``/servo/step``).

    ``image_every``: log the camera frames of every Nth step (0, N, 2N, ...);
    ``image_format``: "jpeg" (``foxglove.CompressedImage``), "png" (same schema), "raw"
    (``foxglove.RawImage``, rgb8) or "none"; ``chunk_size`` in bytes (per chunk lane);
    ``flush_interval``: sim seconds between flushes to the OS (bounds what a crash loses).
    ``background``: encode and write on a writer thread (the default) or on the caller's thread.
    Writes straight to ``path``; refuses an existing file unless ``force``.
    """

    def __init__(self, path: str | os.PathLike, *, force: bool = False, image_every: int = 1,
                 image_format: str = "jpeg", jpeg_quality: int = 90, chunk_size: int = 1 << 20,
                 flush_interval: float = 0.5, queue_size: int = 8, png_compression: int = 1,
                 background: bool = True) -> None:
        self.path = Path(path)
        _validate(image_format=image_format, image_every=image_every, jpeg_quality=jpeg_quality,
                  chunk_size=chunk_size, flush_interval=flush_interval, queue_size=queue_size,
                  png_compression=png_compression)
        if self.path.is_dir():
            raise ValueError(f"{self.path} is a directory")
        if self.path.exists() and not force:
            raise RunExists(self.path)
        self.force = bool(force)
        self.image_every = int(image_every)
        self.image_format = image_format
        self.jpeg_quality = int(jpeg_quality)
        self.png_compression = int(png_compression)
        self.chunk_size = int(chunk_size)
        self.flush_interval = float(flush_interval)
        self.background = bool(background)
        self.stats = WriterStats()
        self._queue: queue.Queue = queue.Queue(maxsize=int(queue_size))
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None
        self._file: BinaryIO | None = None
        self._writer: LaneWriter | None = None
        self._channels: dict[str, int] = {}
        self._rigs: dict[str, Any] = {}
        self._cameras: tuple[tuple[str, str], ...] = rig_cameras(None)  # (frame id, name) per camera
        self._image_topics: dict[str, str] = {}
        self._e_T_nominal: dict[str, np.ndarray] = {}
        self._tf = TfEncoder()
        self._n = 0
        self._signature: tuple | None = None
        self._closed = False
        self._last_flush_ns: int | None = None

    # -- RunSink --------------------------------------------------------------------------
    def begin(self, metadata: RunMetadata) -> None:
        """Open the file, write the header, schemas, channels and the ``vslog.run`` metadata:
        ``metadata`` with the writer's ``log`` settings, and ``versions`` and ``command_line``
        unless given. Its rigs (``nominal_rig``, else ``true_rig``) name the cameras."""
        if self._writer is not None:
            raise RuntimeError("McapSink.begin() called twice")
        meta: RunMetadata = {**metadata}
        meta.setdefault("versions", versions())
        meta.setdefault("command_line", list(sys.argv))
        meta["log"] = {"format_version": FORMAT_VERSION, "image_every": self.image_every,
                       "image_format": self.image_format, "jpeg_quality": self.jpeg_quality,
                       "chunk_size": self.chunk_size, "flush_interval_s": self.flush_interval}
        encoded = encode_metadata(meta)  # fail on bad metadata before touching the disk
        self._rigs = self._rigs_from(meta)
        nominal = self._rigs.get("nominal")
        self._cameras = rig_cameras(nominal if nominal is not None else self._rigs.get("true"))
        self._image_topics = {c: image_topic(name) for c, name in self._cameras}
        self._e_T_nominal = ({NOMINAL_FRAMES[c]: np.asarray(cam.e_T_c, dtype=float)
                              for (c, _), cam in zip(self._cameras, nominal.cameras, strict=True)}
                             if nominal is not None else {})
        self._tf = TfEncoder(self._e_T_nominal)
        created = not self.path.exists()
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.path, "wb" if self.force else "xb")
        except FileExistsError:
            raise RunExists(self.path) from None
        except OSError as exc:
            raise _write_error(self.path, exc) from None
        try:
            self._begin_file(encoded)
        except OSError as exc:  # e.g. a full disk: leave no empty log behind to block a re-run
            try:
                self._file.close()
            except OSError:
                pass
            if created:
                self.path.unlink(missing_ok=True)
            self._writer = None
            raise _write_error(self.path, exc) from None
        if self.background:
            self._thread = threading.Thread(target=self._run, name=f"McapSink({self.path.name})", daemon=True)
            self._thread.start()

    def _begin_file(self, encoded: dict[str, str]) -> None:
        """The header, schemas, channels and run metadata, flushed to the OS."""
        assert self._file is not None
        w = self._writer = LaneWriter(self._file, chunk_size=self.chunk_size)
        w.start(library=f"vslog {_vslog_version()}")
        sid = {}
        classes: list[Any] = [ServoStepMsg, FrameTransforms, Log, CameraCalibration]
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
            for _, name in self._cameras:
                self._channels[image_topic(name)] = w.add_channel(image_topic(name), sid[classes[-1]])
        for kind in ("nominal", "true"):
            if kind in self._rigs:
                for _, name in self._cameras:
                    topic = calibration_topic(name, kind == "true")
                    self._channels[topic] = w.add_channel(topic, sid[CameraCalibration])
        w.add_metadata(RUN_METADATA, encoded)
        w.flush()

    def write_step(self, step: ServoStep, obs: Observation) -> None:
        """Queue one step: its message is encoded here, its images on the writer thread."""
        self._check_open()
        sig = _shape_signature(step)
        if self._signature is None:
            self._signature = sig
        elif sig != self._signature:
            raise ValueError(f"step {step.iteration}: vector/matrix sizes or law changed within the run")
        t_ns = ns(step.sim_time)
        t0 = time.perf_counter()
        data = step_message(step).SerializeToString()
        self.stats.step_s += time.perf_counter() - t0
        # the writer thread reads the poses later: its own copies; written here and now, they are read at once
        world_T = (dict(obs.world_T or {}) if self._thread is None
                   else {k: np.array(v, dtype=float) for k, v in (obs.world_T or {}).items()})
        images = None
        if self.image_format != "none" and obs.images and self._n % self.image_every == 0:
            # no copy: a backend never modifies an image it returned, and the writer thread
            # encodes through obs.encoded_image, which shares the bytes with other sinks
            images = {c: obs for c, _ in self._cameras if c in obs.images}
            for c in images:
                img = obs.images[c]
                if img.dtype != np.uint8 or not (img.ndim == 2 or (img.ndim == 3 and img.shape[2] == 3)):
                    raise ValueError(f"image {c!r} must be uint8 (H, W, 3) RGB or (H, W), "
                                     f"got {img.dtype} {img.shape}")
        calib = self._n == 0 or images is not None
        self._n += 1
        self._put(_StepItem(t_ns, data, world_T, images, calib))

    def write_encoded_steps(self, sim_times: Sequence[float], datas: Sequence[bytes]) -> None:
        """Write steps already encoded as ``vslog.ServoStep`` payloads
        (:func:`vslog.log.step_encoding.encode_steps`), with no frames and no images (a replay's
        steps), on this thread (``background=False``), in chunks of ``chunk_size``. The
        calibrations go with the first step of the run, as :meth:`write_step` writes them."""
        self._check_open()
        if self._thread is not None:
            raise RuntimeError("McapSink.write_encoded_steps needs background=False")
        if len(sim_times) != len(datas):
            raise ValueError(f"{len(sim_times)} times for {len(datas)} steps")
        if not datas:
            return
        t = [ns(x) for x in sim_times]
        self._put(_StepItem(t[0], datas[0], {}, None, self._n == 0))
        w, channel = self._writer, self._channels[STEP_TOPIC]
        assert w is not None
        try:
            for t_ns, data in zip(t[1:], datas[1:], strict=True):
                w.add_message("state", channel, t_ns, data)
        except BaseException as exc:
            self._error = exc
            raise self._failure() from exc
        self._n += len(datas)
        self.stats.steps += len(datas) - 1  # the first counted as it was written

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
        if self._thread is not None:
            self._thread.join()
        self._closed = True
        if self._error is not None:
            raise self._failure() from self._error

    def _check_open(self) -> None:
        if self._writer is None:
            raise RuntimeError("McapSink: begin() first")
        if self._closed:
            raise RuntimeError("McapSink: the log is closed")
        if self._error is not None:
            raise self._failure() from self._error

    def _failure(self) -> BaseException:
        """The writer thread's error as the control thread raises it: writing errors (a full
        disk) as one :class:`LogWriteError` line naming the file."""
        exc = self._error
        if isinstance(exc, OSError):
            return _write_error(self.path, exc)
        return RuntimeError(f"McapSink: the writer thread failed: {exc!r}")

    def _put(self, item: Any) -> None:
        if self._thread is None:  # background=False: written here, now
            self._handle(item)
            if self._error is not None:
                raise self._failure() from self._error
            return
        while True:
            try:
                self._queue.put(item, timeout=0.2)
                break
            except queue.Full:
                if self._error is not None or not (self._thread and self._thread.is_alive()):
                    self._check_open()
                    raise RuntimeError("McapSink: the writer thread stopped") from None
        self.stats.max_queue = max(self.stats.max_queue, self._queue.qsize())

    @staticmethod
    def _rigs_from(meta: RunMetadata) -> dict[str, Any]:
        from vslog.model import Rig

        rigs = {}
        for kind, key, d in (("nominal", "nominal_rig", meta.get("nominal_rig")),
                             ("true", "true_rig", meta.get("true_rig"))):
            if isinstance(d, dict):
                try:
                    rigs[kind] = Rig.from_dict(d)
                except (KeyError, TypeError, ValueError) as exc:
                    raise ValueError(f"metadata {key!r} is not a rig ({exc!r})") from None
            elif d is not None and hasattr(d, "to_dict"):
                rigs[kind] = d
        return rigs

    # -- writer thread --------------------------------------------------------------------
    def _run(self) -> None:
        while self._handle(self._queue.get()):
            pass

    def _handle(self, item: Any) -> bool:
        """Write one queued item; False once the file is closed (the end, or an error kept in
        ``_error``, which the control thread raises on its next call)."""
        w, f = self._writer, self._file
        assert w is not None and f is not None
        try:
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
                f.close()
                return False
            return True
        except BaseException as exc:
            self._error = exc
            try:
                w.flush()  # what fits still reaches the file (a full disk: nothing more)
            except Exception:
                pass
            try:
                f.close()
            except OSError:
                pass
            return False

    def _write_step(self, w: LaneWriter, item: _StepItem) -> None:
        t = item.t_ns
        w.add_message("state", self._channels[STEP_TOPIC], t, item.step_bytes)
        if item.world_T:
            t0 = time.perf_counter()
            tf = self._tf.encode(item.world_T, t)
            self.stats.tf_s += time.perf_counter() - t0
            w.add_message("state", self._channels[TF_TOPIC], t, tf)
        if item.calibrations:
            for kind in ("nominal", "true"):
                rig = self._rigs.get(kind)
                if rig is not None:
                    # the true calibration sits in the image's frame; the nominal one in the
                    # frame the controller believed the camera to be in
                    for (c, name), cam in zip(self._cameras, rig.cameras, strict=True):
                        frame = c if kind == "true" else NOMINAL_FRAMES[c]
                        w.add_message("state", self._channels[calibration_topic(name, kind == "true")], t,
                                      calibration_message(cam, frame, t).SerializeToString())
        if item.images:
            t0 = time.perf_counter()
            for c, obs in item.images.items():
                data = self._encode_image(obs, c, t)
                self.stats.image_bytes += len(data)
                w.add_message("images", self._channels[self._image_topics[c]], t, data)
                self.stats.images += 1
            self.stats.encode_s += time.perf_counter() - t0
        self.stats.steps += 1
        self.stats.chunks_s = w.chunks_s
        if self._last_flush_ns is None:
            self._last_flush_ns = t
        elif t - self._last_flush_ns >= self.flush_interval * 1e9:
            w.flush()
            self.stats.chunks_s = w.chunks_s
            self._last_flush_ns = t
            self.stats.flushes += 1

    def _encode_image(self, obs: Observation, frame_id: str, t_ns: int) -> bytes:
        sec, nsec = divmod(t_ns, 1_000_000_000)
        if self.image_format == "raw":
            assert obs.images is not None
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


def _validate(*, image_format: str, image_every: int, jpeg_quality: int, chunk_size: int, flush_interval: float,
              queue_size: int, png_compression: int) -> None:
    """The writer's settings: ``ValueError`` naming the first bad one."""
    if image_format not in IMAGE_FORMATS:
        raise ValueError(f"image format must be one of {', '.join(IMAGE_FORMATS)}, got {image_format!r}")
    for name, value, low, high in (("image_every", image_every, 1, None), ("jpeg quality", jpeg_quality, 1, 100),
                                   ("chunk size", chunk_size, 1024, None), ("queue_size", queue_size, 1, None),
                                   ("png compression", png_compression, 0, 9)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise ValueError(f"{name} must be an integer, got {value!r}")
        if value < low or (high is not None and value > high):
            raise ValueError(f"{name} must be in {low}..{high if high is not None else ''}, got {value!r}")
    if isinstance(flush_interval, bool) or not isinstance(flush_interval, (int, float)) \
            or not 0 < float(flush_interval) < float("inf"):
        raise ValueError(f"flush_interval must be a finite number of seconds > 0, got {flush_interval!r}")


def _write_error(path: Path, exc: OSError) -> LogWriteError:
    if exc.errno == errno.ENOSPC:
        return LogWriteError(f"{path}: no space left on device: the log holds what was written up to the last flush")
    return LogWriteError(f"{path}: cannot write the log: {exc.strerror or exc}")


def _vslog_version() -> str:
    from vslog import __version__

    return __version__
