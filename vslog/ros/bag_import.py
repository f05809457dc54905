"""``import_bag``: a ROS 2 recording (rosbag2 directory or ``.mcap``) -> a vslog run log.

Two streaming passes over the bag (``rosbags.rosbag2.Reader`` reads chunk by chunk; nothing is
loaded whole):

1. every message of the configured topics: the blob of every frame (``vslog.vision``, the
   simulator's vision), its header stamp; the twists, joint states and the first camera info
   of each camera (all small);
2. if the log keeps images (the default), the frames of the kept pairs again, to store them.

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

import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vslog.defaults import LAW_NAMES
from vslog.errors import BadInput
from vslog.step import BlobStats, Observation, Phase, ServoStep

from . import messages as rm
from .topics import Topics

SIDES = ("left", "right")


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


def _open_reader(bag: Path):
    from rosbags.rosbag2 import Reader

    if not bag.exists():
        raise BadInput(f"{bag}: no such bag (a rosbag2 directory or its .mcap file)")
    try:
        reader = Reader(bag)
        reader.open()
    except Exception as exc:  # rosbags raises ReaderError, but also KeyError/ValueError on garbage
        raise BadInput(f"{bag}: cannot read the bag ({type(exc).__name__}: {exc})") from None
    return reader


def _messages(reader, bag: Path, conns: list) -> Iterator[tuple[Any, int, bytes]]:
    try:
        yield from reader.messages(connections=conns)
    except BadInput:
        raise
    except Exception as exc:
        raise BadInput(f"{bag}: the bag is corrupt or truncated ({type(exc).__name__}: {exc})") from None


def _progress(total: int, label: str, enabled: bool):
    if not enabled:
        return None
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    p = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                 console=Console(stderr=True), transient=True)
    p.start()
    p.add_task(label, total=total)
    return p


@dataclass(frozen=True)
class ImportResult:
    path: Path
    steps: int
    counts: dict


def import_bag(bag: str | os.PathLike, topics: Topics, out_dir: str | os.PathLike, *, law: str | None = None,
               s_star: tuple[float, ...] | None = None, positioning_s: float | None = None, force: bool = False,
               images: bool = True, progress: bool = False) -> ImportResult:
    """Build ``out_dir/<law>.mcap`` from a recording (module docstring); BadInput for bad input,
    with nothing left at the output path."""
    from vslog.log import McapSink, RunExists

    bag = Path(bag)
    law = law or topics.law
    if law is None:
        raise BadInput(f"{topics.source}: which law ran? give [experiment] law or --law")
    if law not in LAW_NAMES:
        raise BadInput(f"law must be one of {', '.join(LAW_NAMES)}, got {law!r}")
    star = s_star if s_star is not None else topics.s_star
    if star is None:
        raise BadInput(f"{topics.source}: the desired features are unknown: give [experiment] s_star or --s-star")
    pos_s = positioning_s if positioning_s is not None else topics.positioning_s
    if pos_s is None:
        raise BadInput(f"{topics.source}: where does the secondary phase start? give [experiment] positioning_s "
                       "or --positioning-s (a large value: positioning only)")
    out_dir = Path(out_dir)
    out = out_dir / f"{law}.mcap"
    if out.exists() and not force:
        raise RunExists(out)
    if out.is_dir():
        raise BadInput(f"{out} is a directory")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BadInput(f"{out_dir}: cannot create the output directory ({exc.strerror or exc})") from None
    if not os.access(out_dir, os.W_OK):
        raise BadInput(f"{out_dir}: the output directory is not writable")

    reader = _open_reader(bag)
    try:
        bag_topics = {t: info.msgtype for t, info in reader.topics.items()}
        topics.check_bag(bag_topics)
        role_of = {topic: role for role, topic in topics.topics.items()}
        conns = [c for c in reader.connections if c.topic in role_of]
        total = sum(c.msgcount for c in conns)
        sc = _scan(reader, bag, topics, conns, role_of, progress, total)
        for side in SIDES:
            if side not in sc.infos:
                raise BadInput(f"{bag}: no CameraInfo message on {topics.topics[side + '_camera_info']}")
            if not sc.frames[side]:
                raise BadInput(f"{bag}: no decodable image on {topics.topics[side + '_image']}")
        if not sc.twist_t:
            raise BadInput(f"{bag}: no twist message on {topics.topics['twist']}")
        rig = rm.rig_from_camera_infos(sc.infos["left"], sc.infos["right"], topics.baseline, str(bag))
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
        before = int(np.sum(k_tw < 0))
        keep = k_tw >= 0
        if not keep.any():
            raise BadInput(f"{bag}: every frame pair comes before the first twist on {topics.topics['twist']}")
        li, ri, t_pair, k_tw = li[keep], ri[keep], t_pair[keep], k_tw[keep]
        counts = {"left_frames": int(t_l.size), "right_frames": int(t_r.size), "pairs_used": int(t_pair.size),
                  "left_dropped": pairing.dropped_left, "right_dropped": pairing.dropped_right,
                  "pairs_before_first_twist": before, "undecodable_left": sc.undecodable["left"],
                  "undecodable_right": sc.undecodable["right"], "twists": len(sc.twist_t),
                  "measured_twists": len(sc.meas_t), "joint_states": len(sc.joint_t)}
        steps = _steps(sc, topics, rig, law, np.asarray(star, dtype=float), float(pos_s), li, ri, t_pair, tw_v[k_tw])
        period_s = pairing.period_ns / 1e9
        dt = (float(np.median(np.diff(t_pair))) / 1e9 if t_pair.size > 1
              else (period_s if np.isfinite(period_s) else 0.0))
        n_pos = int(sum(s.phase == Phase.POSITIONING for s in steps))
        meta = {
            "law": law,
            "seed": None,
            "backend": {"name": "imported", "bag": str(bag)},
            "scenario": {"name": "imported"},
            "nominal_rig": rig.to_dict(),
            "config": {"law": law, "s_star": [float(x) for x in star], "lambda": topics.lam, "gamma": topics.gamma,
                       "interaction": topics.interaction, "depth": "estimated", "dt": dt,
                       "positioning_steps": n_pos, "secondary_steps": len(steps) - n_pos,
                       "positioning_s": float(pos_s)},
            "imported": {"source_bag": str(bag.resolve()), "topics": dict(topics.topics), "ground_truth": False,
                         "frames": counts, "frame_period_s": period_s if np.isfinite(period_s) else None,
                         "first_pair_stamp_ns": int(t_pair[0]),
                         "blob_hsv": topics.detector.hsv.__dict__, "blob_min_area": topics.detector.min_area},
        }
        _write(out, force, meta, steps, sc, reader, bag, topics, li, ri, images, progress, McapSink)
        return ImportResult(out, len(steps), counts)
    finally:
        reader.close()


def _scan(reader, bag: Path, topics: Topics, conns: list, role_of: dict, progress: bool, total: int) -> _Scan:
    sc = _Scan()
    bar = _progress(total, f"reading {bag.name}", progress)
    offsets: dict[str, tuple[float, float]] = {}
    pending: dict[str, list[tuple[int, Any]]] = {s: [] for s in SIDES}  # frames before their camera info
    sizes: dict[str, set[tuple[int, int]]] = {}
    try:
        for i, (conn, t_bag, raw) in enumerate(_messages(reader, bag, conns)):
            role = role_of[conn.topic]
            msg = rm.deserialize(raw, conn.msgtype)
            if role.endswith("_image"):
                side = role.split("_")[0]
                try:
                    rgb = rm.image_rgb(msg, conn.msgtype)
                except ValueError:
                    sc.undecodable[side] += 1
                    continue
                sizes.setdefault(side, set()).add(rgb.shape[:2])
                blob = topics.detector(rgb)
                stamp = rm.stamp_ns(msg.header)
                if side in offsets:
                    sc.frames[side].append(_Frame(stamp, _shift(blob, offsets[side])))
                else:
                    pending[side].append((stamp, blob))
            elif role.endswith("_camera_info"):
                side = role.split("_")[0]
                if side not in sc.infos:
                    sc.infos[side] = msg
                    offsets[side] = rm.principal_offset(msg)
                    sc.frames[side].extend(_Frame(t, _shift(b, offsets[side])) for t, b in pending[side])
                    pending[side].clear()
            elif role in ("twist", "twist_measured"):
                t = rm.stamp_ns(msg.header) if hasattr(msg, "header") else int(t_bag)
                (sc.twist_t if role == "twist" else sc.meas_t).append(t)
                (sc.twist_v if role == "twist" else sc.meas_v).append(rm.twist_vector(msg))
            elif role == "joint_states":
                sc.joint_t.append(rm.stamp_ns(msg.header))
                sc.joint_q.append(np.asarray(msg.position, dtype=float).copy())
                sc.joint_qdot.append(np.asarray(msg.velocity, dtype=float).copy())
            if bar is not None and i % 16 == 0:
                bar.update(bar.task_ids[0], completed=i)
    finally:
        if bar is not None:
            bar.stop()
    for side, info in sc.infos.items():
        other = sizes.get(side, set()) - {(int(info.height), int(info.width))}
        if other:
            h, w = sorted(other)[0]
            raise BadInput(f"{bag}: {topics.topics[side + '_image']} has {w}x{h} images, its camera info says "
                           f"{info.width}x{info.height}")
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


def _steps(sc: _Scan, topics: Topics, rig, law_name: str, s_star: np.ndarray, pos_s: float, li: np.ndarray,
           ri: np.ndarray, t_pair: np.ndarray, v_cmd: np.ndarray) -> list[ServoStep]:
    from vslog.control import make_law

    law = make_law(law_name, rig, s_star, lam=topics.lam or 1.0, gamma=topics.gamma or 0.0,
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
            iteration=k, sim_time=t_s, phase=Phase.POSITIONING if t_s < pos_s else Phase.SECONDARY, law=law_name,
            valid=valid, s=s, s_star=s_star, e1=e1, z_hat=cmd.z_hat if valid else float("nan"),
            z_true=float("nan"), blobs=(bl, br), v_cmd=v, v_meas=v_meas[k], v_sec=nan6, L=cmd.L, W=cmd.W,
            W_singular_values=cmd.W_singular_values, W_rank=cmd.W_rank,
            W_kernel=cmd.W_kernel if cmd.W_kernel.shape == ref.W_kernel.shape else ref.W_kernel,
            v_ker=P @ v, v_range=v - P @ v, q=q[k], qdot=qdot[k], p_e_true=nan3))
    return steps


def _write(out: Path, force: bool, meta: dict, steps: list[ServoStep], sc: _Scan, reader, bag: Path,
           topics: Topics, li: np.ndarray, ri: np.ndarray, images: bool, progress: bool, McapSink) -> None:
    """Write the log to a temporary file next to ``out`` and move it in place when complete."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.partial")
    sink = McapSink(tmp, image_every=1, image_format="jpeg" if images else "none", force=True)
    try:
        sink.begin(meta)
        sink.event(0.0, "info", f"imported from {bag} ({len(steps)} frame pairs; no ground truth)")
        if images:
            _write_with_images(sink, steps, reader, bag, topics, li, ri, sc, progress)
        else:
            for k, st in enumerate(steps):
                _put(sink, st, None, steps[k - 1] if k else None)
        sink.end({"steps": len(steps), "imported": meta["imported"]["frames"], "stopped_reason": None})
        os.replace(tmp, out)
    except BaseException:
        try:
            sink.close()
        except Exception:
            pass
        if tmp.exists():
            tmp.unlink()
        raise


def _put(sink, st: ServoStep, imgs: dict[str, np.ndarray] | None, prev: ServoStep | None) -> None:
    if prev is not None and prev.phase != st.phase:
        sink.event(st.sim_time, "info", f"phase: {st.phase.label}")
    obs = Observation(sim_time=st.sim_time, s=st.s, blobs=st.blobs, p_e_true=st.p_e_true, v_meas=st.v_meas,
                      q=st.q, qdot=st.qdot, images=imgs)
    sink.write_step(st, obs)


def _write_with_images(sink, steps: list[ServoStep], reader, bag: Path, topics: Topics, li: np.ndarray,
                       ri: np.ndarray, sc: _Scan, progress: bool) -> None:
    """Pass 2: the kept frames, written with their step as soon as both are read (bag order is
    close to stamp order, so few decoded frames wait)."""
    # frame index (per side, in pass-1 order) -> step index
    want = {"left": {int(j): k for k, j in enumerate(li)}, "right": {int(j): k for k, j in enumerate(ri)}}
    side_of = {topics.topics["left_image"]: "left", topics.topics["right_image"]: "right"}
    conns = [c for c in reader.connections if c.topic in side_of]
    seen = {s: -1 for s in SIDES}
    got: dict[int, dict[str, np.ndarray]] = {}
    nxt = 0
    bar = _progress(len(steps), "writing the log", progress)
    try:
        for conn, _t, raw in _messages(reader, bag, conns):
            side = side_of[conn.topic]
            msg = rm.deserialize(raw, conn.msgtype)
            try:
                rgb = rm.image_rgb(msg, conn.msgtype)
            except ValueError:
                continue  # skipped in pass 1 too: it has no index
            seen[side] += 1
            k = want[side].get(seen[side])
            if k is None:
                continue
            got.setdefault(k, {})["l" if side == "left" else "r"] = rgb
            while nxt in got and len(got[nxt]) == 2:
                _put(sink, steps[nxt], got.pop(nxt), steps[nxt - 1] if nxt else None)
                nxt += 1
                if bar is not None:
                    bar.update(bar.task_ids[0], completed=nxt)
    finally:
        if bar is not None:
            bar.stop()
    if nxt != len(steps):
        raise BadInput(f"{bag}: the bag changed between the two reads ({nxt} of {len(steps)} pairs found again)")
