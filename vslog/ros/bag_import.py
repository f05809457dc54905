"""``import_bag``: a ROS 2 recording (rosbag2 directory or ``.mcap``) -> a vslog run log.

Two streaming passes over the bag (``rosbags.rosbag2.Reader`` reads chunk by chunk; nothing is
loaded whole):

1. every message of the configured topics: the blob of every frame (``vslog.vision``, the
   simulator's vision), its header stamp; the twists, joint states and the first camera info
   of each camera (all small);
2. if the log keeps images (the default), the frames of the kept pairs again, to store them.

Before either pass, the first ``CameraInfo`` of each camera is read: it gives the nominal rig and
the frame size, and every frame's size is read from its header (PNG IHDR, JPEG start of frame,
the raw ``Image`` fields) and checked against it before a pixel is decoded, so that memory stays
bounded by the largest valid frame (:data:`MAX_FRAME_PIXELS` at most). A message that is not
valid CDR for its type, or a frame of another size than its camera info, is bad input naming
the topic and the message's index; a frame without pixels (empty, zero-sized) or that does not
decode is skipped and counted (``undecodable_left``, ``undecodable_right``), like a dropped one.

Frames are paired by header stamp: left and right frames that are each other's nearest, less
than half a frame period apart (the period: median stamp step of each camera). A pair's time is
its later stamp; its twist the last one commanded at or before it (the stamp of a
``TwistStamped``, the bag time of a ``Twist``). Unpaired frames, and pairs before the first
twist, are dropped and counted in the ``vslog.run`` metadata (``imported``).

Each pair becomes one ``/servo/step``: ``s`` measured in the frames, ``v_cmd`` the recorded twist,
``L``, ``W``, ``e1`` the law's (``vslog.control``) on the nominal rig of the camera infos, the
recorded twist split in ``ker W`` and its complement. A recording has no ground truth:
``z_true`` and ``p_e_true`` are NaN, ``v_sec`` is NaN (unknown), and so is ``v_meas`` without a
measured-twist topic.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vslog.errors import BadInput, InvalidValue
from vslog.run_metadata import ImportedFrames, RunMetadata
from vslog.step import BlobStats, Observation, Phase, ServoStep

from . import messages as rm
from .topics import Topics

if TYPE_CHECKING:
    from vslog.control.registry import LawRef
    from vslog.model import StereoRig

SIDES = ("left", "right")
#: The largest frame imported (pixels, 8192 x 8192): decoding one and finding its blob holds about
#: 14 bytes a pixel (the decoded frame, its RGB and HSV copies, the mask, the labels).
MAX_FRAME_PIXELS = 1 << 26
#: Messages read between two calls of an import's ``progress`` callback.
PROGRESS_EVERY = 16


@dataclass
class _Frame:
    stamp: int
    blob: BlobStats


@dataclass
class _Scan:
    """What pass 1 keeps: per-frame results and the small topics."""

    frames: dict[str, list[_Frame]] = field(default_factory=lambda: {s: [] for s in SIDES})
    infos: dict[str, Any] = field(default_factory=dict)
    twist_t: list[int] = field(default_factory=list)
    twist_v: list[np.ndarray] = field(default_factory=list)
    meas_t: list[int] = field(default_factory=list)
    meas_v: list[np.ndarray] = field(default_factory=list)
    joint_t: list[int] = field(default_factory=list)
    joint_q: list[np.ndarray] = field(default_factory=list)
    joint_qdot: list[np.ndarray] = field(default_factory=list)
    undecodable: dict[str, int] = field(default_factory=lambda: {s: 0 for s in SIDES})


@dataclass(frozen=True)
class Pairing:
    """Indices into the left and right frame lists of each kept pair, and what was dropped."""

    left: np.ndarray
    right: np.ndarray
    period_ns: float
    dropped_left: int
    dropped_right: int


def _period(stamps: np.ndarray) -> float:
    d = np.diff(np.unique(stamps))
    return float(np.median(d)) if d.size else float("inf")


def pair_frames(t_left: np.ndarray, t_right: np.ndarray) -> Pairing:
    """Mutually nearest left/right stamps less than half a frame period apart (ns)."""
    t_left, t_right = np.asarray(t_left, dtype=np.int64), np.asarray(t_right, dtype=np.int64)
    period = min(_period(t_left), _period(t_right))
    if not t_left.size or not t_right.size:
        return Pairing(np.zeros(0, int), np.zeros(0, int), period, t_left.size, t_right.size)
    ol, orr = np.argsort(t_left, kind="stable"), np.argsort(t_right, kind="stable")
    L, R = t_left[ol], t_right[orr]

    def nearest(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        j = np.clip(np.searchsorted(b, a), 1, len(b) - 1) if len(b) > 1 else np.zeros(len(a), int)
        if len(b) > 1:
            j = np.where(np.abs(b[j - 1] - a) <= np.abs(b[j] - a), j - 1, j)
        return j

    jr = nearest(L, R)
    jl = nearest(R, L)
    i = np.arange(len(L))
    keep = (jl[jr] == i) & (np.abs(R[jr] - L).astype(float) < period / 2 if np.isfinite(period) else True)
    li, ri = ol[i[keep]], orr[jr[keep]]
    return Pairing(li, ri, period, int(len(L) - keep.sum()), int(len(R) - keep.sum()))


def _messages(reader, bag: Path, conns: list) -> Iterator[tuple[Any, int, bytes, int]]:
    """``(connection, bag time, raw CDR, index)`` of the messages on ``conns``, ``index`` counting
    each topic's messages from 0 (bag order, as ``ros2 bag`` numbers them)."""
    from vslog.log.rosbag2_reader import one_line

    seen: dict[str, int] = {}
    try:
        for conn, t_bag, raw in reader.messages(connections=conns):
            k = seen.get(conn.topic, 0)
            seen[conn.topic] = k + 1
            yield conn, t_bag, raw, k
    except BadInput:
        raise
    except Exception as exc:
        raise BadInput(f"{bag}: the bag is corrupt or truncated ({one_line(exc)})") from None


def _deserialize(raw: bytes, conn, k: int, bag: Path) -> Any:
    """The message, or BadInput naming its topic and index: bytes that are not CDR of the topic's
    type mean a damaged bag or a wrong type in its metadata, nothing a skipped frame would mend."""
    from vslog.log.rosbag2_reader import one_line

    try:
        return rm.deserialize(raw, conn.msgtype)
    except Exception as exc:  # rosbags' SerdeError, and whatever else garbage makes its parser raise
        raise BadInput(f"{bag}: {conn.topic} message {k} is not a valid {conn.msgtype} ({one_line(exc)})") from None


class _Ticker:
    """Calls ``progress(done, total)`` every :data:`PROGRESS_EVERY` messages (and at 0 and the end)."""

    def __init__(self, progress: Callable[[int, int], None] | None, total: int) -> None:
        self.progress, self.total, self.done = progress, total, 0
        if progress is not None:
            progress(0, total)

    def tick(self) -> None:
        self.done += 1
        if self.progress is not None and (self.done % PROGRESS_EVERY == 0 or self.done == self.total):
            self.progress(self.done, self.total)

    def finish(self) -> None:
        """The end (``total`` comes from the bag's metadata, which may miscount)."""
        if self.progress is not None and self.done != self.total:
            self.progress(self.done, self.done)


def _camera_infos(reader, bag: Path, topics: Topics) -> dict[str, Any]:
    """The first ``CameraInfo`` of each camera (read until both are found: normally the first
    messages of the bag), checked: a usable size, at most :data:`MAX_FRAME_PIXELS`."""
    roles = {topics.topics[f"{side}_camera_info"]: side for side in SIDES}
    conns = [c for c in reader.connections if c.topic in roles]
    infos: dict[str, Any] = {}
    for conn, _t, raw, k in _messages(reader, bag, conns):
        side = roles[conn.topic]
        if side not in infos:
            infos[side] = _deserialize(raw, conn, k, bag)
            if len(infos) == len(SIDES):
                break
    for side in SIDES:
        if side not in infos:
            raise BadInput(f"{bag}: no CameraInfo message on {topics.topics[side + '_camera_info']}")
        w, h = int(infos[side].width), int(infos[side].height)
        if w * h > MAX_FRAME_PIXELS:
            raise BadInput(f"{bag}: {topics.topics[side + '_camera_info']} says {w}x{h} images, more than the "
                           f"{MAX_FRAME_PIXELS:,} px a frame may have")
    return infos


def _frame(msg, conn, k: int, bag: Path, size: tuple[int, int]) -> np.ndarray | None:
    """The frame as RGB, or None when it has no pixels or does not decode (skipped and counted);
    BadInput when its header claims another size than its camera info (checked before decoding)."""
    claimed = rm.image_size(msg, conn.msgtype)
    if claimed is None:
        return None
    if claimed != size:
        raise BadInput(f"{bag}: {conn.topic} message {k} is a {claimed[0]}x{claimed[1]} image, its camera info "
                       f"says {size[0]}x{size[1]}")
    try:
        rgb = rm.image_rgb(msg, conn.msgtype)
    except ValueError:
        return None
    if rgb.shape[1::-1] != size:  # a decoder that disagrees with the header: not the frame it claims
        return None
    return rgb


@dataclass(frozen=True)
class ImportResult:
    path: Path
    steps: int
    counts: ImportedFrames


def import_bag(bag: str | os.PathLike, topics: Topics, out_dir: str | os.PathLike, *, law: str | None = None,
               s_star: tuple[float, ...] | None = None, positioning_s: float | None = None, force: bool = False,
               images: bool = True, progress: Callable[[int, int], None] | None = None) -> ImportResult:
    """Build ``out_dir/<law>.mcap`` from a recording (module docstring), with nothing left at the
    output path when it fails.

    Args:
        bag: the rosbag2 directory (MCAP or SQLite storage) or a ``.mcap`` recording.
        topics: which topics carry what (``TOPICS.toml``, :func:`vslog.ros.topics.load_topics`).
        out_dir: the directory of the log (created when writing starts).
        law: the law that ran; None: ``topics``'s ``[experiment] law``.
        s_star: the desired features (px); None: ``topics``'s ``[experiment] s_star``.
        positioning_s: where the secondary phase starts (s from the first pair); None:
            ``topics``'s ``[experiment] positioning_s``. Missing or bad ``law``, ``s_star``,
            ``positioning_s``: :class:`vslog.errors.InvalidValue` naming the parameter.
        force: overwrite an existing log (else :class:`vslog.log.RunExists`, an ``OutputExists``).
        images: copy the kept frames into the log (a second pass over the bag).
        progress: called as ``progress(done, total)`` while the bag's messages are read
            (``total``: those of the topics read, twice the image topics' with ``images``).

    Any other bad input (the bag, its messages, the output directory) is
    :class:`vslog.errors.BadInput`."""
    from vslog.log import McapSink
    from vslog.log.rosbag2_reader import open_bag

    bag = Path(bag)
    exp = _experiment(topics, law, s_star, positioning_s)
    out = _output(Path(out_dir), exp.law_ref.name, force)
    reader = open_bag(bag)
    try:
        topics.check_bag({t: info.msgtype for t, info in reader.topics.items()})
        infos = _camera_infos(reader, bag, topics)
        rig = rm.rig_from_camera_infos(infos["left"], infos["right"], topics.baseline, str(bag))
        sc, ticker = _first_pass(reader, bag, topics, infos, images, progress)
        pairs = _pairs(sc, bag, topics)
        steps = _steps(sc, topics, rig, exp.law_ref, np.asarray(exp.s_star, dtype=float), exp.positioning_s,
                       pairs.left, pairs.right, pairs.t, pairs.v_cmd)
        meta = _metadata(bag, topics, rig, exp, pairs, steps)
        _write(out, meta, steps, sc, reader, bag, topics, pairs.left, pairs.right, images, ticker, McapSink)
        ticker.finish()
        return ImportResult(out, len(steps), pairs.counts)
    finally:
        reader.close()


@dataclass(frozen=True)
class _Experiment:
    """What ran: the law, the desired features (px) and where the secondary phase starts (s)."""

    law_ref: LawRef
    s_star: tuple[float, ...]
    positioning_s: float


def _experiment(topics: Topics, law: str | None, s_star: tuple[float, ...] | None,
                positioning_s: float | None) -> _Experiment:
    """The arguments of :func:`import_bag`, else ``topics``'s ``[experiment]`` values, checked:
    :class:`vslog.errors.InvalidValue` naming the parameter that is missing or bad."""
    from vslog.control import resolve_law

    law = law or topics.law
    if law is None:
        raise InvalidValue("law", f"is not given, and {topics.source} has no [experiment] law")
    law_ref = resolve_law(law)  # InvalidValue("law", ...) naming it
    star = s_star if s_star is not None else topics.s_star
    if star is None:
        raise InvalidValue("s_star", f"is not given, and {topics.source} has no [experiment] s_star "
                           "(the desired features)")
    if len(star) != 4 or not all(isinstance(x, (int, float)) and math.isfinite(x) for x in star):
        raise InvalidValue("s_star", f"must be 4 finite numbers (u_l, v_l, u_r, v_r; px), got {star!r}")
    pos_s = positioning_s if positioning_s is not None else topics.positioning_s
    if pos_s is None:
        raise InvalidValue("positioning_s", f"is not given, and {topics.source} has no [experiment] positioning_s "
                           "(where the secondary phase starts; a large value: positioning only)")
    if not pos_s >= 0:
        raise InvalidValue("positioning_s", f"must be >= 0, got {pos_s!r}")
    return _Experiment(law_ref, tuple(star), float(pos_s))


def _output(out_dir: Path, name: str, force: bool) -> Path:
    """``out_dir/<name>.mcap``, checked before the passes over the bag: not there (unless
    ``force``), not a directory, in a directory that is (or can be made) writable."""
    out = out_dir / f"{name}.mcap"
    if out.exists() and not force:
        from vslog.log import RunExists

        raise RunExists(out)
    if out.is_dir():
        raise BadInput(f"{out} is a directory")
    _check_out_dir(out_dir)  # it is created only when the log is written
    return out


def _first_pass(reader: Any, bag: Path, topics: Topics, infos: dict[str, Any], images: bool,
                progress: Callable[[int, int], None] | None) -> tuple[_Scan, _Ticker]:
    """Pass 1 over every configured topic but the camera infos (only their first message
    counts), and the ticker that counts both passes' messages."""
    role_of = {topic: role for role, topic in topics.topics.items() if not role.endswith("_camera_info")}
    conns = [c for c in reader.connections if c.topic in role_of]
    n_images = sum(c.msgcount for c in conns if role_of[c.topic].endswith("_image"))
    ticker = _Ticker(progress, sum(c.msgcount for c in conns) + (n_images if images else 0))
    return _scan(reader, bag, topics, conns, role_of, infos, ticker), ticker


@dataclass(frozen=True)
class _Pairs:
    """The kept frame pairs in time order: their frames' indices (pass-1 order, per side), their
    time (ns: the later stamp), the twist commanded at or before each, and what was counted."""

    left: np.ndarray
    right: np.ndarray
    t: np.ndarray
    v_cmd: np.ndarray
    period_s: float  # the frame period (inf: one frame per camera)
    counts: ImportedFrames


def _pairs(sc: _Scan, bag: Path, topics: Topics) -> _Pairs:
    """The frames paired by stamp (:func:`pair_frames`), each pair with its twist; the pairs
    before the first twist dropped. BadInput when no pair is left."""
    for side in SIDES:
        if not sc.frames[side]:
            skipped = sc.undecodable[side]
            raise BadInput(f"{bag}: no decodable image on {topics.topics[side + '_image']}"
                           + (f" ({skipped} frames without pixels, or not PNG or JPEG, or damaged)"
                              if skipped else ""))
    if not sc.twist_t:
        raise BadInput(f"{bag}: no twist message on {topics.topics['twist']}")
    t_l = np.array([f.stamp for f in sc.frames["left"]], dtype=np.int64)
    t_r = np.array([f.stamp for f in sc.frames["right"]], dtype=np.int64)
    pairing = pair_frames(t_l, t_r)
    if not pairing.left.size:
        raise BadInput(f"{bag}: no left/right frame pairs: {t_l.size} left and {t_r.size} right frames, "
                       "none within half a frame period of each other (stamps from different clocks?)")
    t_pair = np.maximum(t_l[pairing.left], t_r[pairing.right])
    order = np.argsort(t_pair, kind="stable")
    li, ri, t_pair = pairing.left[order], pairing.right[order], t_pair[order]
    tw_t = np.array(sc.twist_t, dtype=np.int64)
    tw_order = np.argsort(tw_t, kind="stable")
    tw_t, tw_v = tw_t[tw_order], np.array(sc.twist_v)[tw_order]
    k_tw = np.searchsorted(tw_t, t_pair, side="right") - 1
    keep = k_tw >= 0
    if not keep.any():
        raise BadInput(f"{bag}: every frame pair comes before the first twist on {topics.topics['twist']}")
    counts: ImportedFrames = {
        "left_frames": int(t_l.size), "right_frames": int(t_r.size), "pairs_used": int(keep.sum()),
        "left_dropped": pairing.dropped_left, "right_dropped": pairing.dropped_right,
        "pairs_before_first_twist": int(np.sum(k_tw < 0)), "undecodable_left": sc.undecodable["left"],
        "undecodable_right": sc.undecodable["right"], "twists": len(sc.twist_t), "measured_twists": len(sc.meas_t),
        "joint_states": len(sc.joint_t)}
    return _Pairs(li[keep], ri[keep], t_pair[keep], tw_v[k_tw[keep]], pairing.period_ns / 1e9, counts)


def _metadata(bag: Path, topics: Topics, rig: StereoRig, exp: _Experiment, pairs: _Pairs,
              steps: list[ServoStep]) -> RunMetadata:
    """The imported run's ``vslog.run`` record: no seed, no true rig, the ``imported`` record;
    ``dt`` the median step between pairs (the frame period with a single pair)."""
    period_s = pairs.period_s
    dt = (float(np.median(np.diff(pairs.t))) / 1e9 if pairs.t.size > 1
          else (period_s if np.isfinite(period_s) else 0.0))
    n_pos = int(sum(s.phase == Phase.POSITIONING for s in steps))
    law_ref = exp.law_ref
    meta: RunMetadata = {
        "law": law_ref.name,
        "seed": None,
        "backend": {"name": "imported", "bag": str(bag)},
        "scenario": {"name": "imported"},
        "nominal_rig": rig.to_dict(),
        "config": {"law": law_ref.spec, "s_star": [float(x) for x in exp.s_star], "lambda": topics.lam,
                   "gamma": topics.gamma,
                   "interaction": topics.interaction, "depth": "estimated", "dt": dt,
                   "positioning_steps": n_pos, "secondary_steps": len(steps) - n_pos,
                   "positioning_s": exp.positioning_s},
        "imported": {"source_bag": str(bag.resolve()), "topics": dict(topics.topics), "ground_truth": False,
                     "frames": pairs.counts, "frame_period_s": period_s if np.isfinite(period_s) else None,
                     "first_pair_stamp_ns": int(pairs.t[0]),
                     "blob_hsv": topics.detector.hsv.__dict__, "blob_min_area": topics.detector.min_area},
    }
    plugin = law_ref.metadata()
    if plugin is not None:
        meta["law_plugin"] = plugin
    return meta


def _scan(reader, bag: Path, topics: Topics, conns: list, role_of: dict, infos: dict[str, Any],
          ticker: _Ticker) -> _Scan:
    sc = _Scan(infos=infos)
    offsets = {side: rm.principal_offset(info) for side, info in infos.items()}
    sizes = {side: (int(info.width), int(info.height)) for side, info in infos.items()}
    for conn, t_bag, raw, k in _messages(reader, bag, conns):
        ticker.tick()
        role = role_of[conn.topic]
        msg = _deserialize(raw, conn, k, bag)
        if role.endswith("_image"):
            side = role.split("_")[0]
            rgb = _frame(msg, conn, k, bag, sizes[side])
            if rgb is None:
                sc.undecodable[side] += 1
                continue
            blob = topics.detector(rgb)
            sc.frames[side].append(_Frame(rm.stamp_ns(msg.header), _shift(blob, offsets[side])))
        elif role in ("twist", "twist_measured"):
            t = rm.stamp_ns(msg.header) if hasattr(msg, "header") else int(t_bag)
            (sc.twist_t if role == "twist" else sc.meas_t).append(t)
            (sc.twist_v if role == "twist" else sc.meas_v).append(rm.twist_vector(msg))
        elif role == "joint_states":
            sc.joint_t.append(rm.stamp_ns(msg.header))
            sc.joint_q.append(np.asarray(msg.position, dtype=float).copy())
            sc.joint_qdot.append(np.asarray(msg.velocity, dtype=float).copy())
    return sc


def _shift(b: BlobStats, off: tuple[float, float]) -> BlobStats:
    return b._replace(u=b.u + off[0], v=b.v + off[1]) if b.valid else b


def _last_at_or_before(t: np.ndarray, values: list[np.ndarray], t_pair: np.ndarray, width: int) -> np.ndarray:
    """The last value stamped at or before each pair time; NaN before the first or when sizes differ."""
    out = np.full((t_pair.size, width), np.nan)
    if len(t) == 0:
        return out
    tt = np.asarray(t, dtype=np.int64)
    order = np.argsort(tt, kind="stable")
    tt = tt[order]
    k = np.searchsorted(tt, t_pair, side="right") - 1
    for i, j in enumerate(k):
        if j >= 0:
            v = values[order[j]]
            if v.size == width:
                out[i] = v
    return out


def _steps(sc: _Scan, topics: Topics, rig, law_ref, s_star: np.ndarray, pos_s: float, li: np.ndarray,
           ri: np.ndarray, t_pair: np.ndarray, v_cmd: np.ndarray) -> list[ServoStep]:
    from vslog.control import make_law

    law = make_law(law_ref, rig, s_star, lam=topics.lam or 1.0, gamma=topics.gamma or 0.0,
                   interaction=topics.interaction)
    t0 = int(t_pair[0])
    v_meas = _last_at_or_before(np.array(sc.meas_t), sc.meas_v, t_pair, 6)
    dof = len(sc.joint_q[0]) if sc.joint_q else 0
    q = _last_at_or_before(np.array(sc.joint_t), sc.joint_q, t_pair, dof)
    qdot = _last_at_or_before(np.array(sc.joint_t), sc.joint_qdot, t_pair, dof)
    nan3, nan6 = np.full(3, np.nan), np.full(6, np.nan)
    steps: list[ServoStep] = []
    ref = None
    for k in range(t_pair.size):
        bl, br = sc.frames["left"][li[k]].blob, sc.frames["right"][ri[k]].blob
        s = np.array([bl.u, bl.v, br.u, br.v], dtype=float)
        valid = bl.valid and br.valid and bool(np.isfinite(s).all())
        # the law's matrices (s only enters when evaluated at the current features)
        cmd = law.command(s if valid else s_star)
        if ref is None:
            ref = cmd
        v = v_cmd[k]
        P = cmd.projector
        t_s = (int(t_pair[k]) - t0) / 1e9
        e1 = cmd.e1 if valid else np.full_like(cmd.e1, np.nan)
        steps.append(ServoStep(
            iteration=k, sim_time=t_s, phase=Phase.POSITIONING if t_s < pos_s else Phase.SECONDARY, law=law_ref.name,
            valid=valid, s=s, s_star=s_star, e1=e1, z_hat=cmd.z_hat if valid else float("nan"),
            z_true=float("nan"), blobs=(bl, br), v_cmd=v, v_meas=v_meas[k], v_sec=nan6, L=cmd.L, W=cmd.W,
            W_singular_values=cmd.W_singular_values, W_rank=cmd.W_rank,
            W_kernel=cmd.W_kernel if cmd.W_kernel.shape == ref.W_kernel.shape else ref.W_kernel,
            v_ker=P @ v, v_range=v - P @ v, q=q[k], qdot=qdot[k], p_e_true=nan3))
    return steps


def _check_out_dir(out_dir: Path) -> None:
    """BadInput unless ``out_dir`` is, or can be made as, a writable directory."""
    existing = out_dir
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        raise BadInput(f"{out_dir}: cannot create the output directory ({existing} is not a directory)")
    if not os.access(existing, os.W_OK):
        raise BadInput(f"{out_dir}: the output directory is not writable")


def _write(out: Path, meta: RunMetadata, steps: list[ServoStep], sc: _Scan, reader, bag: Path,
           topics: Topics, li: np.ndarray, ri: np.ndarray, images: bool, ticker: _Ticker, McapSink) -> None:
    """Write the log to a temporary file next to ``out`` and move it in place when complete; on
    failure neither it nor the directories made for it are left."""
    made = []  # the directories created for the log, deepest first
    d = out.parent
    while not d.exists():
        made.append(d)
        d = d.parent
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BadInput(f"{out.parent}: cannot create the output directory ({exc.strerror or exc})") from None
    tmp = out.with_name(f".{out.name}.{os.getpid()}.partial")
    sink = None
    try:
        sink = McapSink(tmp, image_every=1, image_format="jpeg" if images else "none", force=True)
        sink.begin(meta)
        sink.event(0.0, "info", f"imported from {bag} ({len(steps)} frame pairs; no ground truth)")
        if images:
            _write_with_images(sink, steps, reader, bag, topics, li, ri, sc, ticker)
        else:
            for k, st in enumerate(steps):
                _put(sink, st, None, steps[k - 1] if k else None)
        sink.end({"steps": len(steps), "imported": meta["imported"]["frames"], "stopped_reason": None})
        os.replace(tmp, out)
    except BaseException:
        try:
            if sink is not None:
                sink.close()
        except Exception:
            pass
        tmp.unlink(missing_ok=True)
        for d in made:
            with contextlib.suppress(OSError):  # not empty: something else wrote there meanwhile
                d.rmdir()
        raise


def _put(sink, st: ServoStep, imgs: dict[str, np.ndarray] | None, prev: ServoStep | None) -> None:
    if prev is not None and prev.phase != st.phase:
        sink.event(st.sim_time, "info", f"phase: {st.phase.label}")
    obs = Observation(sim_time=st.sim_time, s=st.s, blobs=st.blobs, p_e_true=st.p_e_true, v_meas=st.v_meas,
                      q=st.q, qdot=st.qdot, images=imgs)
    sink.write_step(st, obs)


def _write_with_images(sink, steps: list[ServoStep], reader, bag: Path, topics: Topics, li: np.ndarray,
                       ri: np.ndarray, sc: _Scan, ticker: _Ticker) -> None:
    """Pass 2: the kept frames, written with their step as soon as both are read (bag order is
    close to stamp order, so few decoded frames wait)."""
    # frame index (per side, in pass-1 order) -> step index
    want = {"left": {int(j): k for k, j in enumerate(li)}, "right": {int(j): k for k, j in enumerate(ri)}}
    side_of = {topics.topics["left_image"]: "left", topics.topics["right_image"]: "right"}
    sizes = {side: (int(info.width), int(info.height)) for side, info in sc.infos.items()}
    conns = [c for c in reader.connections if c.topic in side_of]
    seen = {s: -1 for s in SIDES}
    got: dict[int, dict[str, np.ndarray]] = {}
    nxt = 0
    for conn, _t, raw, k_msg in _messages(reader, bag, conns):
        ticker.tick()
        side = side_of[conn.topic]
        rgb = _frame(_deserialize(raw, conn, k_msg, bag), conn, k_msg, bag, sizes[side])
        if rgb is None:
            continue  # skipped in pass 1 too: it has no index
        seen[side] += 1
        k = want[side].get(seen[side])
        if k is None:
            continue
        got.setdefault(k, {})["l" if side == "left" else "r"] = rgb
        while nxt in got and len(got[nxt]) == 2:
            _put(sink, steps[nxt], got.pop(nxt), steps[nxt - 1] if nxt else None)
            nxt += 1
    if nxt != len(steps):
        raise BadInput(f"{bag}: the bag changed between the two reads ({nxt} of {len(steps)} pairs found again)")
