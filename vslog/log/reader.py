"""``read_run``: a logged run as typed records or as numpy arrays; images on demand.

Steps are bulk-decoded: the ``/servo/step`` payloads of a run, joined, parse as one
``vslog.ServoStepColumns`` message (protobuf merges concatenated messages, and a repeated field
accepts singular values on the wire), which gives each field as one column in C. Only the
chunks that hold steps, transforms or events are decompressed; image chunks are read when an
image is asked for.
"""

from __future__ import annotations

import json
import os
from collections import OrderedDict
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any, BinaryIO

import numpy as np
from google.protobuf.message import DecodeError

from vslog.model.se3 import quat_to_matrix
from vslog.step import BlobStats, Phase, ServoStep

from . import _chunk_reader, _scanner
from ._records import MAGIC
from ._scanner import ChunkRef, CorruptLog, Scan
from .errors import LogError
from .schemas import (
    EVENTS_TOPIC,
    LEVEL_NAMES,
    RUN_METADATA,
    STEP_TOPIC,
    SUMMARY_METADATA,
    TF_TOPIC,
    CompressedImage,
    FrameTransforms,
    Log,
    RawImage,
    image_topic,
    rig_cameras,
)
from .step_decoding import decode_steps

if TYPE_CHECKING:
    from vslog.model import Rig

__all__ = ["COMPLETENESS", "EncodedImage", "RunLog", "decode_steps", "read_run"]

#: the values of :attr:`RunLog.completeness`
COMPLETENESS = ("complete", "truncated", "stopped_early")
#: JSON types of the ``vslog.run`` metadata entries the commands use (others are kept as they are)
RUN_METADATA_TYPES: dict[str, type | tuple[type, ...]] = {
    "law": str, "seed": (int, type(None)), "vslog_version": str, "backend": dict, "scenario": dict,
    "nominal_rig": dict, "true_rig": dict, "config": dict, "controller": dict, "command_line": list,
    "versions": dict, "log": dict}
SUMMARY_METADATA_TYPES: dict[str, type | tuple[type, ...]] = {
    "steps": int, "stopped_reason": (str, type(None)), "positioning": dict, "secondary": dict, "stages_ms": dict}


@dataclass(frozen=True)
class EncodedImage:
    """A logged camera frame as stored: ``format`` is "jpeg" / "png" (``data`` is the file) or a
    raw encoding ("rgb8", "bgr8", "mono8", ...; ``data`` is the pixel rows)."""

    camera: str
    index: int
    sim_time: float
    format: str
    data: bytes
    width: int | None = None
    height: int | None = None


@dataclass(frozen=True)
class _ImageRef:
    log_time: int
    chunk: int
    offset: int


def _decode_meta(d: dict[str, str]) -> dict:
    """MCAP metadata (string -> string) as JSON values; a value that is not JSON is kept as text
    (not written by vslog)."""
    out = {}
    for k, v in d.items():
        try:
            out[k] = json.loads(v)
        except ValueError:
            out[k] = v
    return out


def decode_metadata(path: Path, sc: Scan) -> dict[str, dict]:
    """Metadata record name -> decoded entries. vslog's own records (``vslog.run``,
    ``vslog.summary``) must hold JSON of the types the commands use: else :class:`LogError`
    naming the record's byte offset."""
    out: dict[str, dict] = {}
    kinds = {RUN_METADATA: RUN_METADATA_TYPES, SUMMARY_METADATA: SUMMARY_METADATA_TYPES}
    for m, at in zip(sc.metadata, sc.metadata_offsets, strict=True):
        types = kinds.get(m.name)
        if types is None:
            out.setdefault(m.name, _decode_meta(m.metadata))
            continue
        if m.name in out:
            raise LogError(f"{path}: damaged metadata at byte {at}: a second {m.name!r} record")
        d: dict[str, Any] = {}
        for k, v in m.metadata.items():
            try:
                d[k] = json.loads(v)
            except ValueError:
                raise LogError(f"{path}: damaged metadata at byte {at}: {m.name} {k!r} is not JSON") from None
            want = types.get(k)
            if want is not None and not isinstance(d[k], want):
                raise LogError(f"{path}: damaged metadata at byte {at}: {m.name} {k!r} is "
                               f"{_type_names(type(d[k]))}, not {_type_names(want)}")
        if m.name == RUN_METADATA:
            _name_the_backend(d)
        out[m.name] = d
    return out


def _name_the_backend(meta: dict[str, Any]) -> None:
    """``backend.name`` names the simulator in every log: the robosuite backend of vslog 0.1 wrote
    it as ``backend.backend``, read here under the documented key (one key for every reader)."""
    b = meta.get("backend")
    if isinstance(b, dict) and "name" not in b and isinstance(b.get("backend"), str):
        meta["backend"] = {"name": b["backend"], **{k: v for k, v in b.items() if k != "backend"}}


def _type_names(t: type | tuple[type, ...]) -> str:
    names = {"dict": "an object", "list": "a list", "str": "a string", "int": "an integer", "float": "a number",
             "bool": "a boolean", "NoneType": "null"}
    return " or ".join(names.get(x.__name__, x.__name__) for x in (t if isinstance(t, tuple) else (t,)))


def open_mcap(path: Path) -> tuple[BinaryIO, int]:
    """``path`` opened for reading and its size, once it is a regular file that starts with the
    MCAP magic: else :class:`LogError` saying what it is (a FIFO or a device is refused before it
    is opened, which could block)."""
    if not path.exists():
        raise LogError(f"{path}: no such file")
    if path.is_dir():
        raise LogError(f"{path}: is a directory, not a run log")
    if not path.is_file():  # a FIFO or a device: opening it could block
        raise LogError(f"{path}: not a regular file, not a run log")
    try:
        f = open(path, "rb")
    except OSError as exc:
        raise LogError(f"{path}: cannot open: {exc.strerror or exc}") from None
    size = os.fstat(f.fileno()).st_size
    if size == 0:
        f.close()
        raise LogError(f"{path}: empty file, not a run log")
    if f.read(len(MAGIC)) != MAGIC:
        f.close()
        raise LogError(f"{path}: not an MCAP file")
    return f, size


def scan(path: Path, f: BinaryIO, size: int, *, check_data_crc: bool) -> Scan:
    """The file's structure (:func:`vslog.log._scanner.scan`); damage becomes :class:`LogError`."""
    try:
        return _scanner.scan(f, size, check_data_crc=check_data_crc)
    except CorruptLog as exc:
        raise LogError(f"{path}: {exc}") from None
    except ValueError as exc:
        raise LogError(f"{path}: unreadable MCAP structure ({exc})") from None
    except OSError as exc:  # e.g. a file system that cannot map files
        raise LogError(f"{path}: cannot read: {exc.strerror or exc}") from None


def load_chunk(path: Path, f: BinaryIO, ref: ChunkRef) -> bytes:
    """A chunk's records, CRC-checked; damage becomes a :class:`LogError` naming its offset."""
    try:
        return _chunk_reader.load_chunk(f, ref, validate_crc=True)
    except CorruptLog as exc:
        raise LogError(f"{path}: {exc}") from None


class RunLog:
    """One logged run. ``arrays`` holds every ServoStep field stacked over steps; ``frames``
    the world poses from ``/tf``; images are read on demand (``image``, ``encoded_image``).

    ``completeness`` says whether the run is whole: "complete" (the log is closed and its run
    summary records no early stop), "truncated" (the end of the file is missing: a crashed or
    killed writer) or "stopped_early" (the log is closed, but the run stopped before its last
    iteration: ``stopped_reason`` says why). A corrupt file never gets this far: the reader
    raises :class:`LogError`."""

    def __init__(self, path: Path, sc: Scan, steps: tuple[list[int], list[bytes]],
                 tf: tuple[list[int], list[bytes]], events: tuple[list[int], list[bytes]],
                 images: dict[str, list[_ImageRef]] | None, metadata: dict, summary: dict) -> None:
        self.path = path
        self.truncated = sc.truncated
        self.metadata = metadata
        self.summary = summary
        self._scan = sc
        self._tf = list(zip(*tf, strict=True))
        self._images = images
        self._chunk_cache: OrderedDict[int, bytes] = OrderedDict()
        times, datas = steps
        self._log_times = np.array(times, dtype=np.int64)  # in file order: read_run checked the iterations
        try:
            self.arrays, self.law = decode_steps(list(datas))
            self.events = [self._event(t, d) for t, d in sorted(zip(*events, strict=True), key=lambda e: e[0])]
        except LogError as exc:
            raise LogError(f"{path}: {exc}") from None
        self.n_steps = len(datas)
        self.completeness, self.stopped_reason = _completeness(sc.truncated, summary,
                                                               any(m.name == SUMMARY_METADATA for m in sc.metadata))

    # -- steps ----------------------------------------------------------------------------
    def iter_steps(self) -> Iterator[ServoStep]:
        """The steps as :class:`vslog.step.ServoStep` records (views into ``arrays``)."""
        a = self.arrays
        for i in range(self.n_steps):
            rank = int(a["W_rank"][i])
            kernel = a["W_kernel"][i]
            kernel = kernel[:, :6 - rank] if 0 <= rank <= 6 and kernel.shape[1] >= 6 - rank else kernel
            blobs = tuple(BlobStats(valid=bool(a["blob_valid"][i, j]), u=float(a["blob_u"][i, j]),
                                    v=float(a["blob_v"][i, j]), area=float(a["blob_area"][i, j]),
                                    aspect_ratio=float(a["blob_aspect_ratio"][i, j]),
                                    orientation=float(a["blob_orientation"][i, j]),
                                    reason=str(a["blob_reason"][i, j])) for j in range(a["blob_valid"].shape[1]))
            phase = int(a["phase"][i])
            yield ServoStep(
                iteration=int(a["iteration"][i]), sim_time=float(a["sim_time"][i]),
                phase=Phase(phase) if phase in Phase._value2member_map_ else phase,  # type: ignore[arg-type]
                law=self.law,
                valid=bool(a["valid"][i]), s=a["s"][i], s_star=a["s_star"][i], e1=a["e1"][i],
                z_hat=float(a["z_hat"][i]), z_true=float(a["z_true"][i]), blobs=blobs,
                v_cmd=a["v_cmd"][i], v_meas=a["v_meas"][i], v_sec=a["v_sec"][i], L=a["L"][i], W=a["W"][i],
                W_singular_values=a["W_singular_values"][i], W_rank=rank, W_kernel=kernel,
                v_ker=a["v_ker"][i], v_range=a["v_range"][i], q=a["q"][i], qdot=a["qdot"][i],
                p_e_true=a["p_e_true"][i], extra_blobs=_extra_blobs(a, i),
                **({"v_jla": a["v_jla"][i]} if "v_jla" in a else {}))

    def __len__(self) -> int:
        return self.n_steps

    @property
    def duration(self) -> float:
        """Sim time from the first to the last step, s."""
        t = self.arrays["sim_time"]
        return float(t[-1] - t[0]) if len(t) else 0.0

    # -- transforms -----------------------------------------------------------------------
    @cached_property
    def frames(self) -> dict[str, np.ndarray]:
        """Frame name -> (n, 4, 4) world poses at each step (NaN where a step has none)."""
        decoded = self._tf_messages()
        trees = {tuple((tr.child_frame_id, tr.parent_frame_id) for tr in msg) for _, msg in decoded}
        if len(trees) == 1:  # every message the same tree (vslog's logs): all steps at once
            return _world_poses(decoded, trees.pop(), self.n_steps)
        return _world_poses_each(decoded, self.n_steps)

    def _tf_messages(self) -> list[tuple[int, Any]]:
        """(step, transforms) of every /tf message at or after the first step, in log order."""
        decoded = []
        for t, data in self._tf:
            i = self._step_index(t)
            if i is None:
                continue
            try:
                decoded.append((i, FrameTransforms.FromString(data).transforms))
            except DecodeError:
                raise LogError(f"{self.path}: a {TF_TOPIC} message does not decode: the file is corrupt") from None
        return decoded

    def _step_index(self, t: int) -> int | None:
        """The step logged at ``t`` ns, else the last one before it."""
        i = int(np.searchsorted(self._log_times, t, side="right")) - 1
        return i if i >= 0 else None

    # -- events ---------------------------------------------------------------------------
    @staticmethod
    def _event(t: int, data: bytes) -> tuple[float, str, str]:
        try:
            m = Log.FromString(data)
        except DecodeError:
            raise LogError(f"an {EVENTS_TOPIC} message does not decode: the file is corrupt") from None
        return (t / 1e9, LEVEL_NAMES.get(m.level, "unknown"), m.message)

    # -- calibration ----------------------------------------------------------------------
    @cached_property
    def calibration_nominal(self):
        """The nominal rig the controller used (``vslog.model.StereoRig``), None if not logged."""
        return self._rig("nominal_rig")

    @cached_property
    def calibration_true(self):
        """The true (simulated) rig, None if not logged."""
        return self._rig("true_rig")

    def _rig(self, key: str) -> Rig | None:
        from vslog.model import Rig

        d = self.metadata.get(key)
        return Rig.from_dict(d) if isinstance(d, dict) else None

    @cached_property
    def cameras(self) -> tuple[str, ...]:
        """The cameras' frame ids in rig order (``l``, ``r`` for a stereo rig; ``c0``, ... otherwise):
        what :meth:`image` and :meth:`n_images` take."""
        return tuple(c for c, _ in self._camera_names)

    @cached_property
    def _camera_names(self) -> tuple[tuple[str, str], ...]:
        rig = self.calibration_nominal if "nominal_rig" in self.metadata else self.calibration_true
        return rig_cameras(rig)

    # -- images ---------------------------------------------------------------------------
    def image_steps(self, camera: str) -> np.ndarray:
        """Step indices (into ``arrays``) of the logged frames of a camera, in order; the
        position in this array is the ``index`` of :meth:`image`."""
        refs = self._image_refs(camera)
        idx = [self._step_index(r.log_time) for r in refs]
        return np.array([-1 if i is None else i for i in idx], dtype=np.int64)

    def n_images(self, camera: str) -> int:
        return len(self._image_refs(camera))

    def encoded_image(self, camera: str, index: int) -> EncodedImage:
        """A logged frame without decoding it (JPEG/PNG bytes, or raw pixel rows)."""
        refs = self._image_refs(camera)
        if not -len(refs) <= index < len(refs):
            raise IndexError(f"camera {camera!r} has {len(refs)} logged images, no index {index}")
        index %= len(refs)
        ref = refs[index]
        raw = self._chunk(ref.chunk)
        try:
            data = _chunk_reader.message_at(raw, ref.offset, self._scan.chunks[ref.chunk].offset)
        except CorruptLog as exc:
            raise LogError(f"{self.path}: {exc}") from None
        schema = self._image_schema(camera)
        try:
            if schema == "foxglove.RawImage":
                r = RawImage.FromString(data)
                return EncodedImage(camera, index, ref.log_time / 1e9, r.encoding, r.data, r.width, r.height)
            m = CompressedImage.FromString(data)
        except DecodeError:
            raise LogError(f"{self.path}: image {index} of camera {camera!r} does not decode: "
                           "the file is corrupt") from None
        return EncodedImage(camera, index, ref.log_time / 1e9, m.format.lower(), m.data)

    def image(self, camera: str, index: int) -> np.ndarray:
        """A logged frame as an RGB uint8 array (H, W, 3)."""
        enc = self.encoded_image(camera, index)
        if enc.format in ("jpeg", "jpg", "png"):
            import cv2

            bgr = cv2.imdecode(np.frombuffer(enc.data, np.uint8), cv2.IMREAD_COLOR)
            if bgr is None:
                raise LogError(f"{self.path}: image {index} of camera {camera!r} does not decode as {enc.format}")
            return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        channels = {"rgb8": 3, "bgr8": 3, "mono8": 1, "rgba8": 4, "bgra8": 4}.get(enc.format)
        if channels is None or enc.width is None or enc.height is None:
            raise LogError(f"{self.path}: unsupported image encoding {enc.format!r}")
        px = np.frombuffer(enc.data, np.uint8)
        if px.size < enc.width * enc.height * channels:
            raise LogError(f"{self.path}: image {index} of camera {camera!r} is short")
        img = px[: enc.width * enc.height * channels].reshape(enc.height, enc.width, channels)
        if enc.format.startswith("bgr"):
            img = img[..., 2::-1]
        elif channels == 1:
            img = np.repeat(img, 3, axis=2)
        return np.ascontiguousarray(img[..., :3])

    def _image_topic(self, camera: str) -> str:
        names = dict(self._camera_names)
        if camera not in names:
            raise ValueError(f"camera must be one of {tuple(names)}, got {camera!r}")
        return image_topic(names[camera])

    def _image_schema(self, camera: str) -> str | None:
        topic = self._image_topic(camera)
        for ch in self._scan.channels.values():
            if ch.topic == topic:
                s = self._scan.schemas.get(ch.schema_id)
                return s.name if s else None
        return None

    def _image_refs(self, camera: str) -> list[_ImageRef]:
        self._image_topic(camera)  # a known camera
        if self._images is None:
            self._images = self._index_images()
        return self._images.get(camera, [])

    def _index_images(self) -> dict[str, list[_ImageRef]]:
        """Image positions from the chunks' message indexes (no image is decompressed)."""
        topics = {image_topic(name): c for c, name in self._camera_names}
        ids = {ch.id: topics[ch.topic] for ch in self._scan.channels.values() if ch.topic in topics}
        out: dict[str, list[_ImageRef]] = {c: [] for c in self.cameras}
        for k, ref in enumerate(self._scan.chunks):
            if ref.channels is None:
                raw = self._chunk(k)
                try:
                    for cid, t, off, _ in _chunk_reader.iter_chunk_messages(raw, self._scan, ref.offset):
                        if cid in ids:
                            out[ids[cid]].append(_ImageRef(t, k, off))
                except CorruptLog as exc:
                    raise LogError(f"{self.path}: {exc}") from None
                continue
            for cid in ref.channels & ids.keys():
                for t, off in ref.index_entries(cid):
                    out[ids[cid]].append(_ImageRef(t, k, off))
        for refs in out.values():
            refs.sort(key=lambda r: (r.log_time, r.chunk, r.offset))
        return out

    def _chunk(self, k: int) -> bytes:
        raw = self._chunk_cache.get(k)
        if raw is None:
            with open(self.path, "rb") as f:
                raw = load_chunk(self.path, f, self._scan.chunks[k])
            self._chunk_cache[k] = raw
            while len(self._chunk_cache) > 2:
                self._chunk_cache.popitem(last=False)
        return raw

    # -- tables (vslog.log.tables) -------------------------------------------------------
    def to_arrow(self):
        """One row per step, one column per scalar (``s.0 .. s.3``, ``L.0.0 ...``): a ``pyarrow.Table``."""
        from .tables import to_arrow

        return to_arrow(self)

    def to_pandas(self):
        """The table of :meth:`to_arrow` as a ``pandas.DataFrame`` (the extra ``vslog[pandas]``)."""
        from .tables import to_pandas

        return to_pandas(self)

    def __repr__(self) -> str:
        return (f"RunLog({str(self.path)!r}, law={self.law!r}, steps={self.n_steps}"
                f"{', truncated' if self.truncated else ''})")


def _completeness(truncated: bool, summary: dict, has_summary: bool) -> tuple[str, str | None]:
    """(completeness, stopped_reason) from the file's end and the ``vslog.summary`` metadata."""
    if truncated:
        return "truncated", None  # no summary to say why: the writer was killed or crashed
    if not has_summary:
        return "stopped_early", "the log was closed without a run summary"
    reason = summary.get("stopped_reason")
    if reason is not None:
        return "stopped_early", str(reason)
    return "complete", None


def _resolve(name: str, rel: dict[str, tuple[str, np.ndarray]], world: dict[str, np.ndarray | None],
             depth: int = 0) -> np.ndarray | None:
    """The world pose of a frame from the relative poses ``rel`` (child -> (parent, pose));
    ``world`` caches the results; None when the chain does not reach the world."""
    if name == "world":
        return np.eye(4)
    if name in world:
        return world[name]
    if name not in rel or depth > 32:
        return None
    parent, T = rel[name]
    base = _resolve(parent, rel, world, depth + 1)
    world[name] = None if base is None else base @ T
    return world[name]


def _world_poses_each(decoded: list, n: int) -> dict[str, np.ndarray]:
    """:attr:`RunLog.frames` message by message (``decoded``: (step, transforms) in log order),
    for logs whose tree changes from message to message."""
    out: dict[str, np.ndarray] = {}
    for i, transforms in decoded:
        R = quat_to_matrix(np.array([(tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w)
                                     for tr in transforms], dtype=float).reshape(-1, 4))
        rel: dict[str, tuple[str, np.ndarray]] = {}
        for tr, R_k in zip(transforms, R, strict=True):
            T = np.eye(4)
            T[:3, :3] = R_k
            T[:3, 3] = (tr.translation.x, tr.translation.y, tr.translation.z)
            rel[tr.child_frame_id] = (tr.parent_frame_id, T)
        world: dict[str, np.ndarray | None] = {}
        for name in rel:
            w_T = _resolve(name, rel, world)
            if w_T is not None:
                if name not in out:
                    out[name] = np.full((n, 4, 4), np.nan)
                out[name][i] = w_T
    return out


def _world_poses(decoded: list, tree: tuple[tuple[str, str], ...], n: int) -> dict[str, np.ndarray]:
    """:attr:`RunLog.frames` of messages that all hold the same tree (child, parent pairs, in the
    same order): each frame's relative poses stacked over the messages, chained to the world by
    one batched product per frame, the message logged last at a step winning, as one by one."""
    steps = np.array([i for i, _ in decoded], dtype=np.int64)
    keep = np.unique(len(steps) - 1 - np.unique(steps[::-1], return_index=True)[1])  # last message per step
    steps = steps[keep]
    raw = np.array([[(tr.translation.x, tr.translation.y, tr.translation.z, tr.rotation.x, tr.rotation.y,
                      tr.rotation.z, tr.rotation.w) for tr in decoded[j][1]] for j in keep], dtype=float)
    raw = raw.reshape(len(keep), len(tree), 7)
    T = np.zeros((len(keep), len(tree), 4, 4))
    T[..., :3, :3] = quat_to_matrix(raw[..., 3:])
    T[..., :3, 3] = raw[..., :3]
    T[..., 3, 3] = 1.0
    rel = {child: (parent, T[:, k]) for k, (child, parent) in enumerate(tree)}  # a later duplicate wins
    world: dict[str, np.ndarray | None] = {}

    def resolve(name: str, depth: int = 0) -> np.ndarray | None:
        if name == "world":
            return np.broadcast_to(np.eye(4), (len(keep), 4, 4))
        if name in world:
            return world[name]
        if name not in rel or depth > 32:
            return None
        parent, rel_T = rel[name]
        base = resolve(parent, depth + 1)
        world[name] = None if base is None else base @ rel_T
        return world[name]

    out: dict[str, np.ndarray] = {}
    for name in rel:
        w_T = resolve(name)
        if w_T is not None:
            out[name] = np.full((n, 4, 4), np.nan)
            out[name][steps] = w_T
    return out


def read_metadata(path: str | os.PathLike) -> dict:
    """The run metadata (the ``vslog.run`` record) of a log, without reading its steps: the
    structure is scanned (a damaged one is :class:`LogError`), no chunk is decompressed."""
    path = Path(path)
    f, size = open_mcap(path)
    with f:
        sc = scan(path, f, size, check_data_crc=False)
        return decode_metadata(path, sc).get(RUN_METADATA, {})


def read_run(path: str | os.PathLike) -> RunLog:
    """Read a run log. Raises :class:`LogError` for a file that is missing, empty, not MCAP,
    corrupt (the data-section and summary CRCs, the CRC of every chunk holding steps,
    transforms or events, the record structure, the metadata, the step order: the message
    names the byte offset), or holds no ``/servo/step``. A truncated file (a crashed run)
    reads up to its last complete chunk, with ``completeness`` "truncated"; image chunks are
    checked when an image is read."""
    path = Path(path)
    f, size = open_mcap(path)
    with f:
        sc = scan(path, f, size, check_data_crc=True)
        topic_of = {ch.id: ch.topic for ch in sc.channels.values()}
        wanted = {cid for cid, t in topic_of.items() if t in (STEP_TOPIC, TF_TOPIC, EVENTS_TOPIC)}

        def must_read(ref: ChunkRef) -> bool:
            # unknown contents, a wanted channel, or channels defined inside chunks (other writers)
            return ref.channels is None or bool(ref.channels & wanted) or not ref.channels <= sc.channels.keys()

        if STEP_TOPIC not in topic_of.values() and not any(must_read(r) for r in sc.chunks):
            raise LogError(f"{path}: no {STEP_TOPIC} messages: "
                           + ("the file is truncated before them" if sc.truncated else "not a vslog run log"))
        lists: dict[str, tuple[list, list]] = {topic: ([], []) for topic in (STEP_TOPIC, TF_TOPIC, EVENTS_TOPIC)}
        by_channel = {cid: lists[topic] for cid, topic in topic_of.items() if topic in lists}
        step_chunks: list[tuple[int, int]] = []  # (steps read before the chunk, chunk offset)
        try:
            for ref in sc.chunks:
                if not must_read(ref):
                    continue
                raw = load_chunk(path, f, ref)
                step_chunks.append((len(lists[STEP_TOPIC][0]), ref.offset))
                known = set(sc.channels)
                _chunk_reader.collect_messages(raw, sc, by_channel, ref.offset)
                new = {cid: lists[sc.channels[cid].topic] for cid in set(sc.channels) - known
                       if sc.channels[cid].topic in lists}
                if new:  # channels defined inside this chunk (other writers do that): read it again for them
                    _chunk_reader.collect_messages(raw, sc, new, ref.offset)
                    by_channel.update(new)
                    wanted |= set(new)
            sc.check_data_crc()
        except CorruptLog as exc:
            raise LogError(f"{path}: {exc}") from None
        steps = lists[STEP_TOPIC]
        if not steps[0]:
            raise LogError(f"{path}: no {STEP_TOPIC} messages"
                           + (" (the file is truncated before the first complete chunk)" if sc.truncated else ""))
        _check_step_count(path, sc, len(steps[0]))
        meta = decode_metadata(path, sc)
        run = RunLog(path, sc, steps, lists[TF_TOPIC], lists[EVENTS_TOPIC], None,
                     meta.get(RUN_METADATA, {}), meta.get(SUMMARY_METADATA, {}))
        _check_iterations(path, run.arrays["iteration"], step_chunks)
        _check_rigs(path, run)
        return run


def _check_step_count(path: Path, sc: Scan, n: int) -> None:
    """A closed log's statistics count the steps: the data section must hold as many."""
    if sc.truncated or sc.statistics is None:
        return
    ids = [ch.id for ch in sc.channels.values() if ch.topic == STEP_TOPIC]
    counted = sum(sc.statistics.channel_message_counts.get(i, 0) for i in ids)
    if counted != n:
        raise LogError(f"{path}: corrupt: the summary counts {counted} {STEP_TOPIC} messages, the data section "
                       f"holds {n}")


def _check_iterations(path: Path, iterations: np.ndarray, step_chunks: list[tuple[int, int]]) -> None:
    """The steps of a run are its iterations in order, each once: a repeat, a jump back or a gap
    is damage (a duplicated or lost chunk), never a step counted twice."""
    bad = np.nonzero(np.diff(iterations) != 1)[0]
    if bad.size:
        i = int(bad[0]) + 1
        k = max(j for j, (first, _) in enumerate(step_chunks) if first <= i)
        what = "repeats" if iterations[i] <= iterations[i - 1] else "skips to"
        raise LogError(f"{path}: corrupt at byte {step_chunks[k][1]}: iteration {int(iterations[i - 1])} "
                       f"{what} {int(iterations[i])} (a duplicated, reordered or lost chunk)")


def _check_rigs(path: Path, run: RunLog) -> None:
    """The logged calibrations must parse (every command builds the rigs from them)."""
    for key in ("nominal_rig", "true_rig"):
        if key in run.metadata:
            try:
                run._rig(key)
            except (KeyError, TypeError, ValueError, IndexError) as exc:
                raise LogError(f"{path}: damaged metadata: {RUN_METADATA} {key!r} is not a rig "
                               f"({exc!r})") from None


def _extra_blobs(a: dict[str, np.ndarray], i: int) -> tuple:
    """Markers 1..k-1 of step ``i`` as per-camera :class:`BlobStats` tuples (empty for one point)."""
    if "markers_valid" not in a:
        return ()
    k, n_cam = a["markers_valid"].shape[1:]
    return tuple(tuple(BlobStats(valid=bool(a["markers_valid"][i, m, j]), u=float(a["markers_u"][i, m, j]),
                                 v=float(a["markers_v"][i, m, j]), area=float(a["markers_area"][i, m, j]),
                                 aspect_ratio=float(a["markers_aspect_ratio"][i, m, j]),
                                 orientation=float(a["markers_orientation"][i, m, j]),
                                 reason=str(a["markers_reason"][i, m, j])) for j in range(n_cam))
                 for m in range(1, k))
