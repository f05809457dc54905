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

import numpy as np
import zstandard

from vslog.step import BlobStats, Phase, ServoStep

from . import _mcapio
from .errors import LogError
from .schemas import (
    CAMERAS,
    EVENTS_TOPIC,
    IMAGE_TOPICS,
    LEVEL_NAMES,
    RUN_METADATA,
    STEP_TOPIC,
    SUMMARY_METADATA,
    TF_TOPIC,
    CompressedImage,
    FrameTransforms,
    Log,
    RawImage,
    ServoStepColumns,
    ServoStepMsg,
)

_SCALARS = {"iteration": np.int64, "sim_time": float, "phase": np.int32, "valid": bool, "z_hat": float,
            "z_true": float, "W_rank": np.int64}
_VECTORS = ("s", "s_star", "e1", "v_cmd", "v_meas", "v_sec", "W_singular_values", "v_ker", "v_range",
            "q", "qdot", "p_e_true")
_MATRICES = ("L", "W", "W_kernel")
_BLOB_FIELDS = ("valid", "u", "v", "area", "aspect_ratio", "orientation")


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
    out = {}
    for k, v in d.items():
        try:
            out[k] = json.loads(v)
        except ValueError:
            out[k] = v  # not written by vslog: keep the string
    return out


def _open_checked(path: Path):
    if not path.exists():
        raise LogError(f"{path}: no such file")
    if path.is_dir():
        raise LogError(f"{path}: is a directory, not a run log")
    size = path.stat().st_size
    if size == 0:
        raise LogError(f"{path}: empty file, not a run log")
    f = open(path, "rb")
    if f.read(8) != _mcapio.MAGIC:
        f.close()
        raise LogError(f"{path}: not an MCAP file")
    return f, size


def scan(path: str | os.PathLike, f=None, size: int | None = None) -> _mcapio.Scan:
    """The file's structure: from the summary section when the file is complete, else by a
    linear walk that stops where a crashed writer's file ends."""
    path = Path(path)
    own = f is None
    if own:
        f, size = _open_checked(path)
    try:
        footer = _mcapio.read_footer(f, size)
        sc = _mcapio.scan_summary(f, size, footer) if footer is not None else None
        if sc is not None and sc.summary_crc_ok is False:
            raise LogError(f"{path}: CRC error in the summary section: the file is corrupt")
        if sc is None:
            sc = _mcapio.scan_linear(f, size)
            if sc.summary_crc_ok is False:
                raise LogError(f"{path}: CRC error in the summary section: the file is corrupt")
        return sc
    except (_mcapio.TruncatedRecord, ValueError, EOFError) as exc:
        if isinstance(exc, LogError):
            raise
        raise LogError(f"{path}: unreadable MCAP structure ({exc or type(exc).__name__})") from None
    finally:
        if own:
            f.close()


def load_chunk(path: Path, f, ref: _mcapio.ChunkRef) -> bytes:
    """A chunk's records, CRC-checked; corruption becomes a :class:`LogError`."""
    try:
        return _mcapio.load_chunk(f, ref, validate_crc=True)
    except _mcapio.ChunkCRCError:
        raise LogError(f"{path}: CRC error in the chunk at byte {ref.offset}: the file is corrupt") from None
    except (zstandard.ZstdError, _mcapio.TruncatedRecord, ValueError) as exc:
        raise LogError(f"{path}: cannot decompress the chunk at byte {ref.offset} ({exc}): the file is corrupt") from None


class RunLog:
    """One logged run. ``arrays`` holds every ServoStep field stacked over steps; ``frames``
    the world poses from ``/tf``; images are read on demand (``image``, ``encoded_image``)."""

    def __init__(self, path: Path, sc: _mcapio.Scan, steps: tuple[list[int], list[bytes]],
                 tf: tuple[list[int], list[bytes]], events: tuple[list[int], list[bytes]],
                 images: dict[str, list[_ImageRef]] | None, metadata: dict, summary: dict) -> None:
        self.path = path
        self.truncated = sc.truncated
        self.metadata = metadata
        self.summary = summary
        self._scan = sc
        self._tf = list(zip(*tf))
        self._images = images
        self._chunk_cache: OrderedDict[int, bytes] = OrderedDict()
        times, datas = steps
        self._log_times = np.array(times, dtype=np.int64)
        if np.any(np.diff(self._log_times) < 0):  # other writers may interleave; ours never do
            order = np.argsort(self._log_times, kind="stable")
            self._log_times = self._log_times[order]
            datas = [datas[i] for i in order]
        self.arrays, self.law = decode_steps(list(datas))
        self.n_steps = len(datas)
        self.events = [self._event(t, d) for t, d in sorted(zip(*events), key=lambda e: e[0])]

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
                                    reason=str(a["blob_reason"][i, j])) for j in range(2))
            phase = int(a["phase"][i])
            yield ServoStep(
                iteration=int(a["iteration"][i]), sim_time=float(a["sim_time"][i]),
                phase=Phase(phase) if phase in Phase._value2member_map_ else phase, law=self.law,
                valid=bool(a["valid"][i]), s=a["s"][i], s_star=a["s_star"][i], e1=a["e1"][i],
                z_hat=float(a["z_hat"][i]), z_true=float(a["z_true"][i]), blobs=blobs,  # type: ignore[arg-type]
                v_cmd=a["v_cmd"][i], v_meas=a["v_meas"][i], v_sec=a["v_sec"][i], L=a["L"][i], W=a["W"][i],
                W_singular_values=a["W_singular_values"][i], W_rank=rank, W_kernel=kernel,
                v_ker=a["v_ker"][i], v_range=a["v_range"][i], q=a["q"][i], qdot=a["qdot"][i],
                p_e_true=a["p_e_true"][i])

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
        out: dict[str, np.ndarray] = {}
        n = self.n_steps
        for t, data in self._tf:
            i = self._step_index(t)
            if i is None:
                continue
            rel: dict[str, tuple[str, np.ndarray]] = {}
            for tr in FrameTransforms.FromString(data).transforms:
                T = np.eye(4)
                T[:3, :3] = _rotation(tr.rotation.x, tr.rotation.y, tr.rotation.z, tr.rotation.w)
                T[:3, 3] = (tr.translation.x, tr.translation.y, tr.translation.z)
                rel[tr.child_frame_id] = (tr.parent_frame_id, T)
            world: dict[str, np.ndarray] = {}

            def resolve(name: str, depth: int = 0) -> np.ndarray | None:
                if name == "world":
                    return np.eye(4)
                if name in world:
                    return world[name]
                if name not in rel or depth > 32:
                    return None
                parent, T = rel[name]
                base = resolve(parent, depth + 1)
                world[name] = None if base is None else base @ T
                return world[name]

            for name in rel:
                T = resolve(name)
                if T is not None:
                    if name not in out:
                        out[name] = np.full((n, 4, 4), np.nan)
                    out[name][i] = T
        return out

    def _step_index(self, t: int) -> int | None:
        """The step logged at ``t`` ns, else the last one before it."""
        i = int(np.searchsorted(self._log_times, t, side="right")) - 1
        return i if i >= 0 else None

    # -- events ---------------------------------------------------------------------------
    @staticmethod
    def _event(t: int, data: bytes) -> tuple[float, str, str]:
        m = Log.FromString(data)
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

    def _rig(self, key: str):
        from vslog.model import StereoRig

        d = self.metadata.get(key)
        return StereoRig.from_dict(d) if isinstance(d, dict) else None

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
        data = _mcapio.message_at(raw, ref.offset)
        schema = self._image_schema(camera)
        if schema == "foxglove.RawImage":
            m = RawImage.FromString(data)
            return EncodedImage(camera, index, ref.log_time / 1e9, m.encoding, m.data, m.width, m.height)
        m = CompressedImage.FromString(data)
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

    def _image_schema(self, camera: str) -> str | None:
        for ch in self._scan.channels.values():
            if ch.topic == IMAGE_TOPICS[camera]:
                s = self._scan.schemas.get(ch.schema_id)
                return s.name if s else None
        return None

    def _image_refs(self, camera: str) -> list[_ImageRef]:
        if camera not in CAMERAS:
            raise ValueError(f"camera must be one of {CAMERAS}, got {camera!r}")
        if self._images is None:
            self._images = self._index_images()
        return self._images.get(camera, [])

    def _index_images(self) -> dict[str, list[_ImageRef]]:
        """Image positions from the chunks' message indexes (no image is decompressed)."""
        ids = {ch.id: c for ch in self._scan.channels.values() for c in CAMERAS if ch.topic == IMAGE_TOPICS[c]}
        out: dict[str, list[_ImageRef]] = {c: [] for c in CAMERAS}
        with open(self.path, "rb") as f:
            for k, ref in enumerate(self._scan.chunks):
                if ref.channels is None:
                    raw = self._chunk(k)
                    for cid, t, off, _ in _mcapio.iter_chunk_messages(raw, self._scan):
                        if cid in ids:
                            out[ids[cid]].append(_ImageRef(t, k, off))
                    continue
                for cid in ref.channels & ids.keys():
                    for t, off in _mcapio.read_message_index(f, ref, cid):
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


def _rotation(x: float, y: float, z: float, w: float) -> np.ndarray:
    q = np.array([x, y, z, w], dtype=float)
    nq = np.dot(q, q)
    if nq < 1e-300:
        return np.eye(3)
    x, y, z, w = q * np.sqrt(2.0 / nq)
    return np.array([[1 - y * y - z * z, x * y - z * w, x * z + y * w],
                     [x * y + z * w, 1 - x * x - z * z, y * z - x * w],
                     [x * z - y * w, y * z + x * w, 1 - x * x - y * y]])


def read_run(path: str | os.PathLike) -> RunLog:
    """Read a run log. Raises :class:`LogError` for a file that is missing, empty, not MCAP,
    has CRC errors in what is read (the summary and every chunk holding steps, transforms or
    events; image chunks when an image is read), or holds no ``/servo/step``. A truncated
    file (a crashed run) reads up to its last complete chunk, with ``truncated`` set."""
    path = Path(path)
    f, size = _open_checked(path)
    with f:
        sc = scan(path, f, size)
        topic_of = {ch.id: ch.topic for ch in sc.channels.values()}
        wanted = {cid for cid, t in topic_of.items() if t in (STEP_TOPIC, TF_TOPIC, EVENTS_TOPIC)}

        def must_read(ref: _mcapio.ChunkRef) -> bool:
            # unknown contents, a wanted channel, or channels defined inside chunks (other writers)
            return ref.channels is None or bool(ref.channels & wanted) or not ref.channels <= sc.channels.keys()

        if STEP_TOPIC not in topic_of.values() and not any(must_read(r) for r in sc.chunks):
            raise LogError(f"{path}: no {STEP_TOPIC} messages: not a vslog run log")
        lists = {topic: ([], []) for topic in (STEP_TOPIC, TF_TOPIC, EVENTS_TOPIC)}
        by_channel = {cid: lists[topic] for cid, topic in topic_of.items() if topic in lists}
        for ref in sc.chunks:
            if not must_read(ref):
                continue
            raw = load_chunk(path, f, ref)
            known = set(sc.channels)
            _mcapio.collect_messages(raw, sc, by_channel)
            new = {cid: lists[sc.channels[cid].topic] for cid in set(sc.channels) - known
                   if sc.channels[cid].topic in lists}
            if new:  # channels defined inside this chunk (other writers do that): read it again for them
                _mcapio.collect_messages(raw, sc, new)
                by_channel.update(new)
                wanted |= set(new)
        if not lists[STEP_TOPIC][0]:
            raise LogError(f"{path}: no {STEP_TOPIC} messages"
                           + (" (the file is truncated before the first complete chunk)" if sc.truncated else ""))
        meta = {m.name: _decode_meta(m.metadata) for m in sc.metadata}
        return RunLog(path, sc, lists[STEP_TOPIC], lists[TF_TOPIC], lists[EVENTS_TOPIC], None,
                      meta.get(RUN_METADATA, {}), meta.get(SUMMARY_METADATA, {}))


# ---------------------------------------------------------------------------------------
# Bulk decoding


def decode_steps(datas: list[bytes], *, fast: bool = True) -> tuple[dict[str, np.ndarray], str]:
    """``/servo/step`` payloads -> (arrays, law). ``fast`` decodes all steps as one
    ``ServoStepColumns`` message; it falls back to decoding step by step when the columns do not
    line up (a writer that left out fields)."""
    if fast and datas:
        out = _decode_columns(datas)
        if out is not None:
            return out
    return _decode_each(datas)


def _decode_columns(datas: list[bytes]) -> tuple[dict[str, np.ndarray], str] | None:
    n = len(datas)
    c = ServoStepColumns.FromString(b"".join(datas))
    first = ServoStepMsg.FromString(datas[0])
    a: dict[str, np.ndarray] = {}
    for name, dtype in _SCALARS.items():
        col = np.array(getattr(c, name), dtype=dtype)
        if len(col) != n:
            return None
        a[name] = col
    for name in _VECTORS:
        col = np.array(getattr(c, name), dtype=float)
        width = len(getattr(first, name))
        if len(col) != n * width:
            return None
        a[name] = col.reshape(n, width)
    for name in _MATRICES:
        m = getattr(c, name)
        rows, cols = np.array(m.rows, dtype=np.int64), np.array(m.cols, dtype=np.int64)
        data = np.array(m.data, dtype=float)
        if len(rows) != n or len(cols) != n or len(data) != int(np.sum(rows * cols)):
            return None
        a[name] = _stack_matrices(data, rows, cols)
    for side, blob in (("left", c.blob_left), ("right", c.blob_right)):
        for fld in _BLOB_FIELDS:
            if len(getattr(blob, fld)) != n:
                return None
        if len(blob.reason) != n:
            return None
    for fld in _BLOB_FIELDS:
        dtype = bool if fld == "valid" else float
        a[f"blob_{fld}"] = np.stack([np.array(getattr(c.blob_left, fld), dtype=dtype),
                                     np.array(getattr(c.blob_right, fld), dtype=dtype)], axis=1)
    a["blob_reason"] = np.stack([np.array(list(c.blob_left.reason), dtype=str),
                                 np.array(list(c.blob_right.reason), dtype=str)], axis=1)
    laws = set(c.law)
    if len(c.law) != n or len(laws) > 1:
        return None
    return a, first.law


def _stack_matrices(data: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """Row-major matrices of per-step shapes -> (n, max rows, max cols), NaN-padded."""
    n = len(rows)
    if n == 0:
        return np.zeros((0, 0, 0))
    if np.all(rows == rows[0]) and np.all(cols == cols[0]):
        return data.reshape(n, int(rows[0]), int(cols[0]))
    R, C = int(rows.max()), int(cols.max())
    out = np.full((n, R, C), np.nan)
    starts = np.concatenate([[0], np.cumsum(rows * cols)[:-1]])
    for r, cc in set(zip(rows.tolist(), cols.tolist())):
        idx = np.nonzero((rows == r) & (cols == cc))[0]
        gather = starts[idx][:, None] + np.arange(r * cc)[None, :]
        out[idx, :r, :cc] = data[gather].reshape(len(idx), r, cc)
    return out


def _decode_each(datas: list[bytes]) -> tuple[dict[str, np.ndarray], str]:
    n = len(datas)
    msgs = [ServoStepMsg.FromString(d) for d in datas]
    a: dict[str, np.ndarray] = {}
    for name, dtype in _SCALARS.items():
        default = np.nan if dtype is float else 0
        a[name] = np.array([getattr(m, name) if m.HasField(name) else default for m in msgs], dtype=dtype)
    for name in _VECTORS:
        width = max((len(getattr(m, name)) for m in msgs), default=0)
        col = np.full((n, width), np.nan)
        for i, m in enumerate(msgs):
            v = getattr(m, name)
            col[i, :len(v)] = v
        a[name] = col
    for name in _MATRICES:
        mats = [getattr(m, name) for m in msgs]
        rows = np.array([x.rows for x in mats], dtype=np.int64)
        cols = np.array([x.cols for x in mats], dtype=np.int64)
        data = np.array([v for x in mats for v in x.data], dtype=float)
        if len(data) != int(np.sum(rows * cols)):
            raise LogError(f"a {name} matrix does not match its rows x cols")
        a[name] = _stack_matrices(data, rows, cols)
    for fld in _BLOB_FIELDS:
        dtype = bool if fld == "valid" else float
        default = False if fld == "valid" else np.nan
        a[f"blob_{fld}"] = np.array(
            [[getattr(b, fld) if b.HasField(fld) else default for b in (m.blob_left, m.blob_right)] for m in msgs],
            dtype=dtype).reshape(n, 2)
    a["blob_reason"] = np.array([[m.blob_left.reason, m.blob_right.reason] for m in msgs], dtype=str).reshape(n, 2)
    laws = {m.law for m in msgs}
    if len(laws) > 1:
        raise LogError(f"the steps of one run have different laws: {sorted(laws)}")
    return a, (msgs[0].law if msgs else "")
