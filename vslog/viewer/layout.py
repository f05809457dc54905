"""Entity paths and scalar series of a run in Rerun, shared by the live stream and the replay.

Both paths compute every series with the same functions (on a getter that returns stacked
arrays named as in :func:`vslog.step.steps_to_arrays`), so a live ``.rrd`` and the replay of the
run's MCAP hold the same values at the same entity paths. No Rerun import here.

One root per run (``/<root>``, normally the law's name); ``{left,right}`` are a stereo rig's
cameras, a rig of N cameras has one entity per camera, named as the camera::

    /<root>/camera/{left,right}/image          EncodedImage (JPEG/PNG, as logged)
    /<root>/camera/{left,right}/centroid       Points2D, pixel coordinates (top-left origin)
    /<root>/camera/{left,right}/desired        Points2D, static
    /<root>/camera/{left,right}/trail          LineStrips2D, the last TRAIL_STEPS centroids
    /<root>/image_plane/{left,right}           Points2D per step, centred pixels (paper fig. 4)
    /<root>/image_plane/desired                Points2D, static
    /<root>/world                              ViewCoordinates (z up), static
    /<root>/world/rig                          Transform3D per step: F_e in the world
    /<root>/world/rig/{left,right}             Transform3D (true e_T_c) + Pinhole (true intrinsics), static
    /<root>/world/{flange,base}                Transform3D per step (when the backend has them)
    /<root>/world/object                       Transform3D per step + Points3D, the object point
    /<root>/world/trajectory                   LineStrips3D, the rig origin's path
    /<root>/series/...                         Scalars (see SERIES), one entity per plot group
    /<root>/events                             TextLog: phase changes, lost features, stop
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..model import RTOL, StereoRig, singular_values
from . import palette

#: Timelines: the control iteration (sequence) and the simulated time (duration, seconds).
STEP = "step"
SIM_TIME = "sim_time"

CAMERAS = (("left", 0), ("right", 1))  # entity name, index into s = (u_l, v_l, u_r, v_r)
#: A stereo rig's cameras: (entity name, index of its pixel pair in a point's features, frame id).
STEREO_CAMERAS: tuple[tuple[str, int, str], ...] = (("left", 0, "l"), ("right", 1, "r"))


def cameras_of(rig) -> tuple[tuple[str, int, str], ...]:
    """``(entity name, index, frame id)`` of each camera of a rig (:data:`STEREO_CAMERAS` for a
    stereo rig or none): a rig of N cameras names its entities after its cameras."""
    if rig is None or isinstance(rig, StereoRig):
        return STEREO_CAMERAS
    return tuple((name, i, frame) for i, (name, frame) in enumerate(zip(rig.names, rig.frame_ids, strict=True)))
TRAIL_STEPS = 150  # 5 s at 30 Hz: a trail, not the whole trajectory (that is image_plane)

#: The paper's matrix name for each law's interaction matrix L.
L_NAME = {"real_stereo": "L_st", "stacked_mono": "L_sm", "ibvs": "L_st"}

Getter = Callable[[str], np.ndarray]  # name -> array with a leading step axis


@dataclass(frozen=True)
class Series:
    """One plot group: ``/<root>/series/<path>``, one scalar per name.

    The y axis spans the values (:func:`value_range`), at least ``min_span``, or ``fixed_range``
    when given.

    Attributes:
        path: the series path, under ``/<root>/series``.
        names: the scalars' names.
        fn: computes them from a getter, (n, len(names)).
        widths: the lines' widths (None: the viewer's).
        colors: one per name (None: each signal's, :mod:`vslog.viewer.palette`).
        min_span: the y axis's smallest span, in the series' unit.
        fixed_range: the y axis's range (None: from the values).
    """

    path: str
    names: tuple[str, ...]
    fn: Callable[[Getter], np.ndarray]  # -> (n, len(names))
    widths: tuple[float, ...] | None = None
    colors: tuple[palette.RGB, ...] | None = None
    min_span: float = 1e-3
    fixed_range: tuple[float, float] | None = None

    def line_colors(self) -> list[palette.RGB]:
        return list(self.colors) if self.colors is not None else [palette.color(n) for n in self.names]


def value_range(values: np.ndarray, min_span: float) -> tuple[float, float] | None:
    """A y range that shows the scale of the values: their extent plus 5 % each side.

    Args:
        values: the series' values.
        min_span: the range is widened around its middle to at least this (a constant series
            gets ticks around its value, not one "0").

    Returns:
        ``(low, high)``, or None without a finite value.
    """
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if not v.size:
        return None
    lo, hi = float(v.min()), float(v.max())
    pad = 0.05 * (hi - lo)
    lo, hi = lo - pad, hi + pad
    if hi - lo < min_span:
        mid = 0.5 * (lo + hi)
        lo, hi = mid - 0.5 * min_span, mid + 0.5 * min_span
    return lo, hi


def union_range(ranges) -> tuple[float, float] | None:
    """The smallest range holding every given one (None entries ignored)."""
    ranges = [r for r in ranges if r is not None]
    if not ranges:
        return None
    return min(r[0] for r in ranges), max(r[1] for r in ranges)


def series_ranges(series, g: Getter) -> dict[str, tuple[float, float]]:
    """path -> y range of each series over the steps ``g`` returns."""
    out = {}
    for s in series:
        r = s.fixed_range or value_range(s.fn(g), s.min_span)
        if r is not None:
            out[s.path] = r
    return out


def _sv(g: Getter) -> np.ndarray:
    return singular_values(g("L"))


def _rank(g: Getter) -> np.ndarray:
    sv = _sv(g)
    rank_l = np.sum(sv > RTOL * sv[..., :1], axis=-1)
    return np.stack([rank_l, g("W_rank")], -1).astype(float)


def _norms(g: Getter) -> np.ndarray:
    return np.stack([np.linalg.norm(g("v_ker"), axis=-1), np.linalg.norm(g("v_range"), axis=-1)], -1)


_FEATURES = ("u_l", "v_l", "u_r", "v_r")
_TWIST = ("T_x", "T_y", "T_z", "W_x", "W_y", "W_z")


#: ranks of 6-column matrices: the whole possible range, so that 3 and 4 read as such
RANK_RANGE = (-0.25, 6.25)


def feature_names(cameras: tuple[tuple[str, int, str], ...] = STEREO_CAMERAS) -> tuple[str, ...]:
    """A point's features: ``u_l, v_l, u_r, v_r`` on a stereo rig, ``u_<camera>, v_<camera>`` per camera."""
    if cameras == STEREO_CAMERAS:
        return _FEATURES
    return tuple(f"{c}_{name}" for name, _, _ in cameras for c in "uv")


def series_for(law: str, root: str | None = None, n_features: int = 4,
               cameras: tuple[tuple[str, int, str], ...] = STEREO_CAMERAS) -> tuple[Series, ...]:
    """The scalar series of a run (the first point's features when there are several).

    W_z is also sent as ``compare/W_z``, named and coloured after the run, for the plot of every
    run's W_z.

    Args:
        law: the run's law.
        root: the run's entity root (None: the law's name).
        n_features: the features of all points, 2N per point.
        cameras: the rig's (entity, index, frame) of each camera.
    """
    L = L_NAME.get(law, "L")
    root = root or law
    per = 2 * len(cameras)
    names = feature_names(cameras)
    # a stereo rig's features have their signal colours; N cameras' take the cycle, in order
    colors = None if cameras == STEREO_CAMERAS else tuple(_CYCLE[i % len(_CYCLE)] for i in range(per))
    sv_names = tuple(f"σ{i + 1}({L})" for i in range(min(n_features, 6)))
    return (
        Series("features", names, lambda g: g("s")[:, :per], colors=colors, min_span=2.0),
        Series("error", tuple(f"{f} - {f}*" for f in names), lambda g: (g("s") - g("s_star"))[:, :per],
               colors=colors, min_span=2.0),
        Series("velocity/translation", _TWIST[:3], lambda g: g("v_cmd")[:, :3]),
        Series("velocity/rotation", _TWIST[3:5], lambda g: g("v_cmd")[:, 3:5]),
        # W_z on its own entity: the paper's point (fig. 7/10), drawn thick
        Series("velocity/W_z", ("W_z",), lambda g: g("v_cmd")[:, 5:6], widths=(3.0,)),
        Series("compare/W_z", (f"W_z {root}",), lambda g: g("v_cmd")[:, 5:6], widths=(3.0,),
               colors=(palette.run_color(root, law),)),
        Series("depth", ("z_hat", "z_true"), lambda g: np.stack([g("z_hat"), g("z_true")], -1), min_span=0.01),
        Series("singular_values", sv_names, _sv, min_span=1.0),
        # rank L wide, rank W thin on top of it: equal ranks (stacked mono: 4 and 4) both show
        Series("rank", (f"rank {L}", "rank W"), _rank, widths=(6.0, 2.0), fixed_range=RANK_RANGE),
        Series("kernel/v_ker", _TWIST, lambda g: g("v_ker")),
        Series("kernel/norm", ("|v_ker|", "|v_range|"), _norms),
    ) + _marker_errors(n_features // per, per)


_CYCLE = (palette.BLUE, palette.ORANGE, palette.GREEN, palette.RED, palette.PURPLE, palette.BROWN, palette.PINK,
          palette.CYAN, palette.OLIVE, palette.GRAY)


def _marker_errors(k: int, per: int = 4) -> tuple[Series, ...]:
    """Several markers: each one's error norm ``|s_i - s_i*|`` (px), under the error view."""
    if k < 2:
        return ()
    return (Series("error/markers", tuple(f"|s_{i} - s_{i}*|" for i in range(k)),
                   lambda g: np.linalg.norm((g("s") - g("s_star")).reshape(len(g("s")), k, per), axis=2),
                   colors=tuple(_CYCLE[i % len(_CYCLE)] for i in range(k)), min_span=2.0),)


def array_getter(arrays: dict[str, np.ndarray]) -> Getter:
    """A getter over whole-run arrays (replay)."""
    return lambda name: np.asarray(arrays[name])


def root_names(laws: list[str], stems: list[str]) -> list[str]:
    """Entity roots for runs: the law's name, or ``<law>_<file stem>`` when two runs share a law."""
    roots = []
    for law, stem in zip(laws, stems, strict=False):
        root = law if laws.count(law) == 1 else f"{law}_{stem}"
        root = re.sub(r"[^A-Za-z0-9_\-]", "_", root)
        while root in roots:
            root += "_"
        roots.append(root)
    return roots


def pixel_coords(s_uv: np.ndarray, width: int, height: int, cx: float | None = None,
                 cy: float | None = None) -> np.ndarray:
    """Centred pixels to image pixels (top-left origin), for drawing on the camera image.

    Args:
        s_uv: pixels from the principal point (the model's convention), (..., 2).
        width: the image width, px.
        height: the image height, px.
        cx: the principal point's column, px (None: the centre).
        cy: the principal point's row, px (None: the centre).
    """
    return np.asarray(s_uv, dtype=float) + np.array([width / 2.0 if cx is None else cx,
                                                     height / 2.0 if cy is None else cy])
