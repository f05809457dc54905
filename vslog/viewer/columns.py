"""Steps to Rerun in bulk (``send_columns``): one call per entity for a block of steps.

The replay sends a whole run as one block; the live sink sends a block every few tenths of a
second: one ``log`` per entity and step pays the SDK's cost per call on every step, over the live
stream's budget per iteration, where a block costs about the same whatever its length
(benchmarks/bench_viewer.py measures the stream). The rows do not depend on where blocks start
or end.
"""

from __future__ import annotations

import numpy as np
import rerun as rr

from . import layout

#: the 3D trajectory (a growing strip) gets a row every TRAJECTORY_EVERY steps
TRAJECTORY_EVERY = 10

#: world_T frame name -> entity under /<root>/world ("l"/"r" are the static children of "rig")
WORLD_FRAMES = (("e", "rig"), ("flange", "flange"), ("base", "base"), ("object", "object"))


def time_columns(k: np.ndarray, t: np.ndarray) -> list[rr.TimeColumn]:
    return [rr.TimeColumn(layout.STEP, sequence=np.asarray(k, dtype=np.int64)),
            rr.TimeColumn(layout.SIM_TIME, duration=np.asarray(t, dtype=float))]


def _points(rec: rr.RecordingStream, path: str, idx, pts: np.ndarray) -> None:
    """One row per step with the step's points that are found (styles are static, see record.log_static).

    Args:
        rec: the recording.
        path: the entity path.
        idx: the steps' time columns.
        pts: the points, px, (n, k, 2), or (n, 2) for one point (NaN: lost).
    """
    pts = pts.reshape(len(pts), -1, 2)
    ok = np.isfinite(pts).all(axis=2)  # (n, k)
    cols = rr.Points2D.columns(positions=pts[ok])
    rec.send_columns(path, indexes=idx, columns=cols.partition(ok.sum(axis=1).astype(np.int64)))


class TrailState:
    """Carried across blocks: the pixel centroids of every marker over the last TRAIL_STEPS
    iterations, (steps, k, 2) per camera, and the world frames already given their axes."""

    def __init__(self, cameras: tuple[tuple[str, int, str], ...] = layout.STEREO_CAMERAS) -> None:
        self.history: dict[str, np.ndarray | None] = {side: None for side, _, _ in cameras}
        self.frames_seen: set[str] = set()


def send_steps(rec: rr.RecordingStream, root: str, series: tuple[layout.Series, ...], g: layout.Getter,
               world_T: dict[str, np.ndarray], image_sizes, trail: TrailState,
               cameras: tuple[tuple[str, int, str], ...] = layout.STEREO_CAMERAS, principal_points=None) -> None:
    """A block of ``n`` steps: scalar series, centroids, trails, image-plane points, world frames.

    Args:
        rec: the recording.
        root: the run's entity root.
        series: the scalar series sent.
        g: returns arrays over the block's steps (names as in ``steps_to_arrays``).
        world_T: frame name -> (n, 4, 4) world poses (missing frames are skipped).
        image_sizes: (w, h) of each camera, px.
        trail: the state carried across blocks.
        cameras: the rig's (entity, index, frame) of each camera.
        principal_points: (cx, cy) of each camera, px (None: the centres).
    """
    k, t = g("iteration"), g("sim_time")
    idx = time_columns(k, t)
    for s in series:
        rec.send_columns(f"/{root}/series/{s.path}", indexes=idx,
                         columns=rr.Scalars.columns(scalars=np.asarray(s.fn(g), dtype=float)))
    feats = g("s")
    per = 2 * len(cameras)
    n_pts = feats.shape[1] // per
    pps = principal_points or (None,) * len(cameras)
    for (side, i, _), (w, h), pp in zip(cameras, image_sizes, pps, strict=False):
        uv = feats.reshape(len(feats), n_pts, per)[:, :, 2 * i:2 * i + 2]  # (n, k, 2): every marker
        px = layout.pixel_coords(uv, w, h, *(pp or (None, None)))
        _points(rec, f"/{root}/image_plane/{side}", idx, uv)
        _points(rec, f"/{root}/camera/{side}/centroid", idx, px)
        prev = trail.history[side]
        prev = np.zeros((0, n_pts, 2)) if prev is None else prev
        hist = np.concatenate([prev, px])
        m = len(prev)
        strips, counts = [], []
        for j in range(len(px)):
            win = hist[max(0, m + j + 1 - layout.TRAIL_STEPS):m + j + 1]
            for q in range(n_pts):  # one strip per marker
                strips.append(win[:, q][np.isfinite(win[:, q]).all(axis=1)])
            counts.append(n_pts)
        trail.history[side] = hist[-layout.TRAIL_STEPS:]
        cols = rr.LineStrips2D.columns(strips=strips)
        rec.send_columns(f"/{root}/camera/{side}/trail", indexes=idx,
                         columns=cols if n_pts == 1 else cols.partition(np.asarray(counts, dtype=np.int64)))
    for name, entity in WORLD_FRAMES:
        T = world_T.get(name)
        if T is not None and len(T):
            if entity not in trail.frames_seen and entity in ("flange", "base"):
                # axes only for frames the backend has (the kinematic one has neither)
                rec.log(f"/{root}/world/{entity}", rr.TransformAxes3D(0.15), static=True)
            trail.frames_seen.add(entity)
            rec.send_columns(f"/{root}/world/{entity}", indexes=idx,
                             columns=rr.Transform3D.columns(translation=T[:, :3, 3], mat3x3=T[:, :3, :3]))


def send_trajectory(rec: rr.RecordingStream, root: str, positions: np.ndarray, k: np.ndarray, t: np.ndarray,
                    start: int = 0, final: bool = True) -> None:
    """The rig origin's path so far, a row at every TRAJECTORY_EVERY-th step of ``k``.

    The row at ``k[j]`` holds ``positions[:start + j + 1]`` (a live run sends it block by block).

    Args:
        rec: the recording.
        root: the run's entity root.
        positions: the rig origin's world positions so far, m, (steps, 3).
        k: the block's steps.
        t: their times, s.
        start: the index of ``k[0]`` in ``positions``.
        final: a row at the last step too.
    """
    pts = np.asarray(positions, dtype=float)
    k, t = np.asarray(k), np.asarray(t)
    rows = [j for j in range(len(k)) if (k[j] + 1) % TRAJECTORY_EVERY == 0 or (final and j == len(k) - 1)]
    if not rows:
        return
    strips = []
    for j in rows:
        p = pts[:start + j + 1]
        strips.append(p[np.isfinite(p).all(axis=1)])
    rec.send_columns(f"/{root}/world/trajectory", indexes=time_columns(k[rows], t[rows]),
                     columns=rr.LineStrips3D.columns(strips=strips))


def send_events(rec: rr.RecordingStream, root: str, events, step_of) -> None:
    """The run's events, as a text log.

    Args:
        rec: the recording.
        root: the run's entity root.
        events: (sim_time, level, message) of each event.
        step_of: ``step_of(sim_time) -> step``.
    """
    if not events:
        return
    t = np.array([float(e[0]) for e in events])
    k = np.array([int(step_of(x)) for x in t], dtype=np.int64)
    levels = [_level(e[1]) for e in events]
    rec.send_columns(f"/{root}/events", indexes=time_columns(k, t),
                     columns=rr.TextLog.columns(text=[str(e[2]) for e in events], level=levels))


def _level(level: str) -> str:
    return {"info": "INFO", "warning": "WARN", "warn": "WARN", "error": "ERROR", "debug": "DEBUG"}.get(
        str(level).lower(), str(level).upper())
