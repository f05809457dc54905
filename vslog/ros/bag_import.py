"""``import_bag``: a ROS 2 recording (rosbag2 directory or ``.mcap``) of 1 to 4 cameras -> a
vslog run log.

Two streaming passes over the bag (``rosbags.rosbag2.Reader`` reads chunk by chunk; nothing is
loaded whole):

1. every message of the configured topics: the blobs of every frame (``vslog.vision``, the
   simulator's vision: one colour, or the k markers' colours), its header stamp; the twists,
   joint states and the first camera info of each camera (all small);
2. if the log keeps images (the default), the frames of the kept sets again, to store them.

Before either pass, the first ``CameraInfo`` of each camera is read: it gives the nominal rig (with
the poses of the topics file, or a stereo pair's baseline from ``P``) and the frame size, and
every frame's size is read from its header (PNG IHDR, JPEG start of frame, the raw ``Image``
fields) and checked against its own camera's info before a pixel is decoded, so that memory stays
bounded by the largest valid frame (:data:`MAX_FRAME_PIXELS` at most). A message that is not
valid CDR for its type, or a frame of another size than its camera info, is bad input naming
the topic and the message's index; a frame without pixels (empty, zero-sized) or that does not
decode is skipped and counted per camera, like a dropped one.

Frames are matched by header stamp (:func:`match_frames`): a frame of camera 0 and, of each other
camera, the frame that is its nearest and whose nearest it is, less than half a frame period
apart (the period: median stamp step of each camera); on a stereo pair, left/right pairs. A set's
time is its latest stamp; its twist the last one commanded at or before it (the stamp of a
``TwistStamped``, the bag time of a ``Twist``). Unmatched frames, and sets before the first
twist, are dropped and counted in the ``vslog.run`` metadata (``imported``).

Each set becomes one ``/servo/step``: ``s`` measured in the frames, ``v_cmd`` the recorded twist,
``L``, ``W``, ``e1`` the law's (``vslog.control``) on the nominal rig of the camera infos, the
recorded twist split in ``ker W`` and its complement. A recording has no ground truth:
``z_true`` and ``p_e_true`` are NaN, ``v_sec`` is NaN (unknown), and so is ``v_meas`` without a
measured-twist topic.
"""

from __future__ import annotations

import contextlib
import math
import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vslog.errors import BadInput, InvalidValue
from vslog.run_metadata import ImportedCamera, ImportedFrames, ImportedRecord, RunMetadata
from vslog.step import BlobStats, Observation, Phase, ServoStep

from . import messages as rm
from .topics import Topics

if TYPE_CHECKING:
    from vslog.control.registry import LawRef
    from vslog.model import Rig

#: The largest frame imported (pixels, 8192 x 8192): decoding one and finding its blob holds about
#: 14 bytes a pixel (the decoded frame, its RGB and HSV copies, the mask, the labels).
MAX_FRAME_PIXELS = 1 << 26
#: Messages read between two calls of an import's ``progress`` callback.
PROGRESS_EVERY = 16

@dataclass
class _Frame:
    stamp: int
    blobs: tuple[BlobStats, ...]  # the k markers', in order


@dataclass
class _Scan:
    """What pass 1 keeps: per-camera frame results (rig order) and the small topics."""

    infos: list[Any]
    frames: list[list[_Frame]] = field(default_factory=list)
    undecodable: list[int] = field(default_factory=list)
    twist_t: list[int] = field(default_factory=list)
    twist_v: list[np.ndarray] = field(default_factory=list)
    meas_t: list[int] = field(default_factory=list)
    meas_v: list[np.ndarray] = field(default_factory=list)
    joint_t: list[int] = field(default_factory=list)
    joint_q: list[np.ndarray] = field(default_factory=list)
    joint_qdot: list[np.ndarray] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.frames = [[] for _ in self.infos]
        self.undecodable = [0 for _ in self.infos]


@dataclass(frozen=True)
class FrameSets:
    """The kept frame sets: per camera, the index into its frame list of each set's frame (set
    order: camera 0's stamp order); the frame period (ns) and the frames each camera dropped."""

    indices: tuple[np.ndarray, ...]
    period_ns: float
    dropped: tuple[int, ...]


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


def _nearest(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Index into the sorted ``b`` of the stamp nearest to each of the sorted ``a`` (ties: the earlier)."""
    if len(b) <= 1:
        return np.zeros(len(a), int)
    j = np.clip(np.searchsorted(b, a), 1, len(b) - 1)
    return np.where(np.abs(b[j - 1] - a) <= np.abs(b[j] - a), j - 1, j)


def match_frames(stamps: Sequence[np.ndarray]) -> FrameSets:
    """Frame sets of N cameras' stamps (ns): a frame of camera 0 and, of every other camera, the
    frame that is its nearest and whose nearest it is, less than half a frame period apart (the
    period: the smallest of the cameras' median stamp steps). One camera: every frame a set."""
    ts = [np.asarray(t, dtype=np.int64) for t in stamps]
    period = min(_period(t) for t in ts)
    if any(not t.size for t in ts):
        return FrameSets(tuple(np.zeros(0, int) for _ in ts), period, tuple(int(t.size) for t in ts))
    order0 = np.argsort(ts[0], kind="stable")
    t0 = ts[0][order0]
    keep = np.ones(t0.size, bool)
    partners = []
    for t in ts[1:]:
        order = np.argsort(t, kind="stable")
        ti = t[order]
        j = _nearest(t0, ti)
        keep &= _nearest(ti, t0)[j] == np.arange(t0.size)
        if np.isfinite(period):
            keep &= np.abs(ti[j] - t0).astype(float) < period / 2
        partners.append(order[j])
    kept = int(keep.sum())
    return FrameSets((order0[keep], *(p[keep] for p in partners)), period, tuple(int(t.size) - kept for t in ts))


def pair_frames(t_left: np.ndarray, t_right: np.ndarray) -> Pairing:
    """Mutually nearest left/right stamps less than half a frame period apart (ns): the frame
    sets of two cameras (:func:`match_frames`)."""
    m = match_frames([t_left, t_right])
    return Pairing(m.indices[0], m.indices[1], m.period_ns, m.dropped[0], m.dropped[1])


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


def _camera_infos(reader, bag: Path, topics: Topics) -> list[Any]:
    """The first ``CameraInfo`` of each camera, in rig order (read until every camera's is found:
    normally the first messages of the bag), checked: a usable size, at most
    :data:`MAX_FRAME_PIXELS`."""
    index = {cam.camera_info: i for i, cam in enumerate(topics.cameras)}
    conns = [c for c in reader.connections if c.topic in index]
    infos: dict[int, Any] = {}
    for conn, _t, raw, k in _messages(reader, bag, conns):
        i = index[conn.topic]
        if i not in infos:
            infos[i] = _deserialize(raw, conn, k, bag)
            if len(infos) == len(index):
                break
    for i, cam in enumerate(topics.cameras):
        if i not in infos:
            raise BadInput(f"{bag}: no CameraInfo message on {cam.camera_info}")
        w, h = int(infos[i].width), int(infos[i].height)
        if w * h > MAX_FRAME_PIXELS:
            raise BadInput(f"{bag}: {cam.camera_info} says {w}x{h} images, more than the "
                           f"{MAX_FRAME_PIXELS:,} px a frame may have")
    return [infos[i] for i in range(len(topics.cameras))]


def _rig(infos: list[Any], topics: Topics, bag: Path) -> Rig:
    """The nominal rig of the camera infos: the stereo form's parallel pair (baseline from the
    right ``P``), or the camera list at the poses its ``[[camera]]`` tables give."""
    if topics.stereo:
        return rm.rig_from_camera_infos(infos[0], infos[1], topics.baseline, str(bag))
    poses = []
    for cam in topics.cameras:
        e_T_c = cam.e_T_c
        assert e_T_c is not None  # the camera-list form gives every camera's pose
        poses.append(e_T_c)
    return rm.rig_from_camera_list(infos, poses, [cam.name for cam in topics.cameras], str(bag))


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
    """What an import wrote: the log, its steps (one per kept frame set) and the counts of the
    ``imported.frames`` record."""

    path: Path
    steps: int
    counts: ImportedFrames


def import_bag(bag: str | os.PathLike, topics: Topics, out_dir: str | os.PathLike, *, law: str | None = None,
               s_star: tuple[float, ...] | None = None, p_star: tuple[float, ...] | None = None,
               positioning_s: float | None = None, force: bool = False, images: bool = True,
               progress: Callable[[int, int], None] | None = None) -> ImportResult:
    """Build ``out_dir/<law>.mcap`` from a recording (module docstring), with nothing left at the
    output path when it fails.

    Args:
        bag: the rosbag2 directory (MCAP or SQLite storage) or a ``.mcap`` recording.
        topics: which topics carry what (``TOPICS.toml``, :func:`vslog.ros.topics.load_topics`).
        out_dir: the directory of the log (created when writing starts).
        law: the law that ran; None: ``topics``'s ``[experiment] law``.
        s_star: the desired features, px, 2N per point (N cameras; 4 on a stereo pair); None:
            ``topics``'s ``[experiment] s_star``.
        p_star: one camera only: the goal's points in ``F_e``, m, 3 per point; None:
            ``topics``'s ``[experiment] p_star``.
        positioning_s: where the secondary phase starts (s from the first frame set); None:
            ``topics``'s ``[experiment] positioning_s``. Missing or bad ``law``, ``s_star``,
            ``p_star``, ``positioning_s``: :class:`vslog.errors.InvalidValue` naming the parameter.
        force: overwrite an existing log (else :class:`vslog.log.RunExists`, an ``OutputExists``).
        images: copy the kept frames into the log (a second pass over the bag).
        progress: called as ``progress(done, total)`` while the bag's messages are read
            (``total``: those of the topics read, twice the image topics' with ``images``).

    Any other bad input (the bag, its messages, the output directory) is
    :class:`vslog.errors.BadInput`."""
    from vslog.log import McapSink
    from vslog.log.rosbag2_reader import open_bag

    bag = Path(bag)
    exp = _experiment(topics, law, s_star, p_star, positioning_s)
    out = _output(Path(out_dir), exp.law_ref.name, force)
    reader = open_bag(bag)
    try:
        topics.check_bag({t: info.msgtype for t, info in reader.topics.items()})
        infos = _camera_infos(reader, bag, topics)
        rig = _rig(infos, topics, bag)
        sc, ticker = _first_pass(reader, bag, topics, infos, images, progress)
        sets = _frame_sets(sc, bag, topics)
        steps = _steps(sc, topics, rig, exp, sets)
        meta = _metadata(bag, topics, rig, exp, sets, steps)
        _write(out, meta, steps, sc, reader, bag, topics, rig, sets.indices, images, ticker, McapSink)
        ticker.finish()
        return ImportResult(out, len(steps), sets.counts)
    finally:
        reader.close()


@dataclass(frozen=True)
class _Experiment:
    """What ran: the law, the desired features (px), the goal's points of one camera (m; None
    with more) and where the secondary phase starts (s)."""

    law_ref: LawRef
    s_star: tuple[float, ...]
    p_star: tuple[float, ...] | None
    positioning_s: float


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _experiment(topics: Topics, law: str | None, s_star: tuple[float, ...] | None, p_star: tuple[float, ...] | None,
                positioning_s: float | None) -> _Experiment:
    """The arguments of :func:`import_bag`, else ``topics``'s ``[experiment]`` values, checked:
    :class:`vslog.errors.InvalidValue` naming the parameter that is missing or bad."""
    from vslog.control import resolve_law

    law = law or topics.law
    if law is None:
        raise InvalidValue("law", f"is not given, and {topics.source} has no [experiment] law")
    law_ref = resolve_law(law)  # InvalidValue("law", ...) naming it
    n_cam, k = len(topics.cameras), topics.n_points
    if n_cam < law_ref.cls.min_cameras:
        raise InvalidValue("law", f"{law_ref.name} needs {law_ref.cls.min_cameras} or more cameras, "
                                  f"{topics.source} gives {n_cam}")
    star = s_star if s_star is not None else topics.s_star
    if star is None:
        raise InvalidValue("s_star", f"is not given, and {topics.source} has no [experiment] s_star "
                           "(the desired features)")
    if len(star) != 2 * n_cam * k or not all(_finite(x) for x in star):
        what = "u_l, v_l, u_r, v_r" if 2 * n_cam * k == 4 else f"2 per camera ({n_cam}) and point ({k})"
        raise InvalidValue("s_star", f"must be {2 * n_cam * k} finite numbers ({what}; px), got {star!r}")
    goal = _p_star(topics, p_star, n_cam, k)
    pos_s = positioning_s if positioning_s is not None else topics.positioning_s
    if pos_s is None:
        raise InvalidValue("positioning_s", f"is not given, and {topics.source} has no [experiment] positioning_s "
                           "(where the secondary phase starts; a large value: positioning only)")
    if not pos_s >= 0:
        raise InvalidValue("positioning_s", f"must be >= 0, got {pos_s!r}")
    return _Experiment(law_ref, tuple(float(x) for x in star), goal, float(pos_s))


def _p_star(topics: Topics, p_star: tuple[float, ...] | None, n_cam: int, k: int) -> tuple[float, ...] | None:
    """The goal's points of a one-camera rig (``s*`` gives no depth); None with more cameras,
    which triangulate ``p*`` from ``s*``."""
    if n_cam > 1:
        if p_star is not None:
            raise InvalidValue("p_star", f"is for one camera: with {n_cam} the goal's points are triangulated "
                                         "from s_star")
        return None
    goal = p_star if p_star is not None else topics.p_star
    if goal is None:
        raise InvalidValue("p_star", f"is not given, and {topics.source} has no [experiment] p_star (the goal's "
                           "points in F_e, m: one camera gives no depth)")
    if len(goal) != 3 * k or not all(_finite(x) for x in goal):
        raise InvalidValue("p_star", f"must be {3 * k} finite numbers (x, y, z in F_e, m, per point), got {goal!r}")
    return tuple(float(x) for x in goal)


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


def _first_pass(reader: Any, bag: Path, topics: Topics, infos: list[Any], images: bool,
                progress: Callable[[int, int], None] | None) -> tuple[_Scan, _Ticker]:
    """Pass 1 over every configured topic but the camera infos (only their first message
    counts), and the ticker that counts both passes' messages."""
    infos_topics = {cam.camera_info for cam in topics.cameras}
    images_topics = {cam.image for cam in topics.cameras}
    conns = [c for c in reader.connections if c.topic in set(topics.topics.values()) - infos_topics]
    n_images = sum(c.msgcount for c in conns if c.topic in images_topics)
    ticker = _Ticker(progress, sum(c.msgcount for c in conns) + (n_images if images else 0))
    return _scan(reader, bag, topics, conns, infos, ticker), ticker


@dataclass(frozen=True)
class _Sets:
    """The kept frame sets in time order: per camera its frames' indices (pass-1 order), their
    time (ns: the latest stamp of the set), the twist commanded at or before each, and what was
    counted."""

    indices: tuple[np.ndarray, ...]
    t: np.ndarray
    v_cmd: np.ndarray
    period_s: float  # the frame period (inf: one frame per camera)
    counts: ImportedFrames


def _frame_sets(sc: _Scan, bag: Path, topics: Topics) -> _Sets:
    """The frames matched by stamp (:func:`match_frames`), each set with its twist; the sets
    before the first twist dropped. BadInput when no set is left."""
    for cam, frames, skipped in zip(topics.cameras, sc.frames, sc.undecodable, strict=True):
        if not frames:
            raise BadInput(f"{bag}: no decodable image on {cam.image}"
                           + (f" ({skipped} frames without pixels, or not PNG or JPEG, or damaged)"
                              if skipped else ""))
    if not sc.twist_t:
        raise BadInput(f"{bag}: no twist message on {topics.topics['twist']}")
    stamps = [np.array([f.stamp for f in frames], dtype=np.int64) for frames in sc.frames]
    sets = match_frames(stamps)
    if not sets.indices[0].size:
        raise BadInput(f"{bag}: {_no_sets(topics, stamps)}, none within half a frame period of each other "
                       "(stamps from different clocks?)")
    t_set = np.max([t[i] for t, i in zip(stamps, sets.indices, strict=True)], axis=0)
    order = np.argsort(t_set, kind="stable")
    indices, t_set = tuple(i[order] for i in sets.indices), t_set[order]
    tw_t = np.array(sc.twist_t, dtype=np.int64)
    tw_order = np.argsort(tw_t, kind="stable")
    tw_t, tw_v = tw_t[tw_order], np.array(sc.twist_v)[tw_order]
    k_tw = np.searchsorted(tw_t, t_set, side="right") - 1
    keep = k_tw >= 0
    if not keep.any():
        raise BadInput(f"{bag}: every frame {'pair' if topics.stereo else 'set'} comes before the first twist on "
                       f"{topics.topics['twist']}")
    counts = _counts(sc, topics, sets, int(keep.sum()), int(np.sum(~keep)))
    return _Sets(tuple(i[keep] for i in indices), t_set[keep], tw_v[k_tw[keep]], sets.period_ns / 1e9, counts)


def _no_sets(topics: Topics, stamps: list[np.ndarray]) -> str:
    if topics.stereo:
        return f"no left/right frame pairs: {stamps[0].size} left and {stamps[1].size} right frames"
    frames = ", ".join(f"{t.size} {cam.name}" for cam, t in zip(topics.cameras, stamps, strict=True))
    return f"no frame sets (one frame of each camera): {frames} frames"


def _counts(sc: _Scan, topics: Topics, sets: FrameSets, used: int, before_twist: int) -> ImportedFrames:
    """The ``imported.frames`` record: a stereo pair's per side (``left_frames``, ...), a camera
    list's per camera name (``cameras``)."""
    robot: ImportedFrames = {"twists": len(sc.twist_t), "measured_twists": len(sc.meas_t),
                             "joint_states": len(sc.joint_t)}
    if topics.stereo:
        return {"left_frames": len(sc.frames[0]), "right_frames": len(sc.frames[1]), "pairs_used": used,
                "left_dropped": sets.dropped[0], "right_dropped": sets.dropped[1],
                "pairs_before_first_twist": before_twist, "undecodable_left": sc.undecodable[0],
                "undecodable_right": sc.undecodable[1], **robot}
    cameras: dict[str, ImportedCamera] = {
        cam.name: {"frames": len(frames), "dropped": dropped, "undecodable": skipped}
        for cam, frames, dropped, skipped in zip(topics.cameras, sc.frames, sets.dropped, sc.undecodable,
                                                 strict=True)}
    return {"cameras": cameras, "sets_used": used, "sets_before_first_twist": before_twist, **robot}


def _metadata(bag: Path, topics: Topics, rig: Rig, exp: _Experiment, sets: _Sets,
              steps: list[ServoStep]) -> RunMetadata:
    """The imported run's ``vslog.run`` record: no seed, no true rig, the ``imported`` record;
    ``dt`` the median step between sets (the frame period with a single set)."""
    period_s = sets.period_s
    dt = (float(np.median(np.diff(sets.t))) / 1e9 if sets.t.size > 1
          else (period_s if np.isfinite(period_s) else 0.0))
    n_pos = int(sum(s.phase == Phase.POSITIONING for s in steps))
    law_ref = exp.law_ref
    config: dict[str, Any] = {
        "law": law_ref.spec, "s_star": [float(x) for x in exp.s_star], "lambda": topics.lam, "gamma": topics.gamma,
        "interaction": topics.interaction, "depth": topics.depth, "dt": dt, "positioning_steps": n_pos,
        "secondary_steps": len(steps) - n_pos, "positioning_s": exp.positioning_s}
    if exp.p_star is not None:
        config["p_star"] = list(exp.p_star)
    imported: ImportedRecord = {
        "source_bag": str(bag.resolve()), "topics": dict(topics.topics), "ground_truth": False, "frames": sets.counts,
        "frame_period_s": period_s if np.isfinite(period_s) else None, "first_pair_stamp_ns": int(sets.t[0]),
        "blob_hsv": topics.detector.hsv.__dict__, "blob_min_area": topics.detector.min_area}
    if topics.markers:
        imported["markers_hsv"] = [box.__dict__ for box in topics.markers]
    meta: RunMetadata = {"law": law_ref.name, "seed": None, "backend": {"name": "imported", "bag": str(bag)},
                         "scenario": {"name": "imported"}, "nominal_rig": rig.to_dict(), "config": config,
                         "imported": imported}
    plugin = law_ref.metadata()
    if plugin is not None:
        meta["law_plugin"] = plugin
    return meta


def _scan(reader, bag: Path, topics: Topics, conns: list, infos: list[Any], ticker: _Ticker) -> _Scan:
    sc = _Scan(infos=infos)
    camera_of = {cam.image: i for i, cam in enumerate(topics.cameras)}
    offsets = [rm.principal_offset(info) for info in infos]
    sizes = [(int(info.width), int(info.height)) for info in infos]
    find = topics.blob_finder()
    role_of = {topic: role for role, topic in topics.topics.items()}
    for conn, t_bag, raw, k in _messages(reader, bag, conns):
        ticker.tick()
        msg = _deserialize(raw, conn, k, bag)
        i = camera_of.get(conn.topic)
        role = role_of[conn.topic]
        if i is not None:
            rgb = _frame(msg, conn, k, bag, sizes[i])
            if rgb is None:
                sc.undecodable[i] += 1
                continue
            sc.frames[i].append(_Frame(rm.stamp_ns(msg.header), tuple(_shift(b, offsets[i]) for b in find(rgb))))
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


def _steps(sc: _Scan, topics: Topics, rig: Rig, exp: _Experiment, sets: _Sets) -> list[ServoStep]:
    """One step per kept frame set: ``s`` its frames' blobs (marker-major, cameras in rig order),
    ``v_cmd`` its twist, the law's matrices on the nominal rig."""
    from vslog.control import make_law

    s_star = np.asarray(exp.s_star, dtype=float)
    law = make_law(exp.law_ref, rig, s_star, lam=topics.lam or 1.0, gamma=topics.gamma or 0.0,
                   interaction=topics.interaction, depth=topics.depth or "estimated",
                   p_star=None if exp.p_star is None else np.asarray(exp.p_star).reshape(-1, 3))
    t_set = sets.t
    t0 = int(t_set[0])
    v_meas = _last_at_or_before(np.array(sc.meas_t), sc.meas_v, t_set, 6)
    dof = len(sc.joint_q[0]) if sc.joint_q else 0
    q = _last_at_or_before(np.array(sc.joint_t), sc.joint_q, t_set, dof)
    qdot = _last_at_or_before(np.array(sc.joint_t), sc.joint_qdot, t_set, dof)
    nan_p, nan6 = np.full(3 * topics.n_points, np.nan), np.full(6, np.nan)
    steps: list[ServoStep] = []
    ref = None
    for k in range(t_set.size):
        per_camera = [frames[int(idx[k])].blobs for frames, idx in zip(sc.frames, sets.indices, strict=True)]
        markers = tuple(zip(*per_camera, strict=True))  # marker m: its blob in each camera
        s = np.array([x for marker in markers for b in marker for x in (b.u, b.v)], dtype=float)
        valid = all(b.valid for marker in markers for b in marker) and bool(np.isfinite(s).all())
        # the law's matrices (s only enters when evaluated at the current features)
        cmd = law.command(s if valid else s_star)
        if ref is None:
            ref = cmd
        v = sets.v_cmd[k]
        P = cmd.projector
        t_s = (int(t_set[k]) - t0) / 1e9
        e1 = cmd.e1 if valid else np.full_like(cmd.e1, np.nan)
        steps.append(ServoStep(
            iteration=k, sim_time=t_s, phase=Phase.POSITIONING if t_s < exp.positioning_s else Phase.SECONDARY,
            law=exp.law_ref.name, valid=valid, s=s, s_star=s_star, e1=e1, z_hat=cmd.z_hat if valid else float("nan"),
            z_true=float("nan"), blobs=markers[0], extra_blobs=markers[1:], v_cmd=v, v_meas=v_meas[k], v_sec=nan6,
            L=cmd.L, W=cmd.W, W_singular_values=cmd.W_singular_values, W_rank=cmd.W_rank,
            W_kernel=cmd.W_kernel if cmd.W_kernel.shape == ref.W_kernel.shape else ref.W_kernel,
            v_ker=P @ v, v_range=v - P @ v, q=q[k], qdot=qdot[k], p_e_true=nan_p))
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
           topics: Topics, rig: Rig, indices: tuple[np.ndarray, ...], images: bool, ticker: _Ticker,
           McapSink) -> None:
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
        sink.event(0.0, "info", f"imported from {bag} ({len(steps)} frame {'pairs' if topics.stereo else 'sets'}; "
                                "no ground truth)")
        if images:
            _write_with_images(sink, steps, reader, bag, topics, rig, indices, sc, ticker)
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
                      q=st.q, qdot=st.qdot, images=imgs, extra_blobs=st.extra_blobs)
    sink.write_step(st, obs)


def _write_with_images(sink, steps: list[ServoStep], reader, bag: Path, topics: Topics, rig: Rig,
                       indices: tuple[np.ndarray, ...], sc: _Scan, ticker: _Ticker) -> None:
    """Pass 2: the kept frames, written with their step as soon as every camera's is read (bag
    order is close to stamp order, so few decoded frames wait)."""
    # per camera: frame index (pass-1 order) -> step index
    want = [{int(j): k for k, j in enumerate(idx)} for idx in indices]
    camera_of = {cam.image: i for i, cam in enumerate(topics.cameras)}
    sizes = [(int(info.width), int(info.height)) for info in sc.infos]
    conns = [c for c in reader.connections if c.topic in camera_of]
    seen = [-1 for _ in topics.cameras]
    got: dict[int, dict[str, np.ndarray]] = {}
    nxt = 0
    for conn, _t, raw, k_msg in _messages(reader, bag, conns):
        ticker.tick()
        i = camera_of[conn.topic]
        rgb = _frame(_deserialize(raw, conn, k_msg, bag), conn, k_msg, bag, sizes[i])
        if rgb is None:
            continue  # skipped in pass 1 too: it has no index
        seen[i] += 1
        k = want[i].get(seen[i])
        if k is None:
            continue
        got.setdefault(k, {})[rig.frame_ids[i]] = rgb
        while nxt in got and len(got[nxt]) == rig.n_cameras:
            _put(sink, steps[nxt], got.pop(nxt), steps[nxt - 1] if nxt else None)
            nxt += 1
    if nxt != len(steps):
        raise BadInput(f"{bag}: the bag changed between the two reads ({nxt} of {len(steps)} frame sets found again)")
