"""The report's figures for three runs or more: each figure overlaid across the runs, one colour
and one label per run (the label says what differs between the runs, ``vslog.log.runs.labels``).

The figures are the paper's and the report's (:mod:`vslog_analysis.figures`, same file names),
each signal on a panel of its own with one line per run: the sensor signals and errors (point
0's ``u_l, v_l, u_r, v_r``), both image planes, the twist's components, the singular values of
``L_st`` and ``L_sm``, the twist in eq. 6 coordinates, the depth, the joint-limit margin.

What the runs do not share is left out and said (:func:`left_out`): the features of a run whose
image features are not one left/right pair per point (another number of cameras), the per-marker
figures of runs with several points (every run shows point 0's features and one-point model).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from vslog.step import Phase

from .plotting import FigureSpec, RenderedFigure, masked, phase_steps, pyplot, render
from .summary import RunAnalysis

DPI = 100
_FEATURES = ("u_l", "v_l", "u_r", "v_r")
P, S = Phase.POSITIONING, Phase.SECONDARY


def run_colors(n: int) -> list[tuple[float, float, float, float]]:
    """One colour per run: Tableau 10 up to 10 runs, Tableau 20 up to 20, then a sequential map."""
    import matplotlib

    if n <= 10:
        cmap = matplotlib.colormaps["tab10"]
        return [cmap(i) for i in range(n)]
    if n <= 20:
        cmap = matplotlib.colormaps["tab20"]
        return [cmap(i) for i in range(n)]
    cmap = matplotlib.colormaps["viridis"]
    return [cmap(i / (n - 1)) for i in range(n)]


def cameras(a: RunAnalysis) -> int:
    """The run's number of cameras, from its nominal rig in the metadata (a stereo rig: 2)."""
    rig = a.run.metadata.get("nominal_rig", {})
    cams = rig.get("cameras") if isinstance(rig, dict) else None
    return len(cams) if isinstance(cams, (list, dict)) else 2


def feature_names(n_cameras: int) -> tuple[str, ...]:
    """Point 0's features, camera by camera: the paper's ``u_l, v_l, u_r, v_r`` on the stereo
    rig, ``u_0, v_0, u_1, ...`` on a rig of another number of cameras."""
    if n_cameras == 2:
        return _FEATURES
    return tuple(f"{c}_{i}" for i in range(n_cameras) for c in ("u", "v"))


#: panel title -> labels of the runs that have no value there (filled while the figures are drawn)
Missing = dict[str, list[str]]


def _value(p: Panel, a: RunAnalysis) -> np.ndarray | None:
    """The panel's values of run ``a``; None when the run has no such series (another rig's
    recomputation holds other matrices: a singular value it has not, a depth it does not make)."""
    try:
        y = p.y(a)
    except (AttributeError, IndexError, KeyError, ValueError):
        return None
    return None if y is None or np.shape(y) != (a.rec.n,) else y


@dataclass(frozen=True)
class Panel:
    """One signal: ``y(a)`` (n,) over the iterations of ``phase`` (None: the whole run)."""

    title: str
    ylabel: str
    y: Callable[[RunAnalysis], np.ndarray | None]
    phase: Phase | None = None
    log: bool = False


#: inches right of the panels for the legend of the runs
LEGEND_IN = 2.8


def _figure(plt, rows: int, ncols: int, panel_w: float, panel_h: float, n_runs: int):
    """A grid of panels with room on the right for the legend. Margins are set by hand: matplotlib's
    constrained layout measures every line of every panel, three times the cost of the figure."""
    legend = LEGEND_IN * (1 if n_runs <= 14 else 2)
    w, h = panel_w * ncols + legend + 0.4, panel_h * rows + 0.9
    fig, axes = plt.subplots(rows, ncols, figsize=(w, h), squeeze=False)
    fig.subplots_adjust(left=0.6 / w, right=1 - legend / w, bottom=0.5 / h, top=1 - 0.55 / h, wspace=0.4,
                        hspace=0.55)
    return fig, axes


def _signals(plt, runs, labels, colors, missing: Missing, title: str, panels: Sequence[Panel], ncols: int):
    rows = -(-len(panels) // ncols)
    fig, axes = _figure(plt, rows, ncols, 3.4, 2.3, len(runs))
    for ax, p in zip(axes.flat, panels, strict=False):
        for a, label, color in zip(runs, labels, colors, strict=True):
            y = _value(p, a)
            if y is None:
                missing.setdefault(p.title, []).append(label)
                continue
            sel = phase_steps(a, p.phase)
            ax.plot(a.rec.iteration[sel], masked(a, y)[sel], lw=0.9, color=color, label=label)
        if p.log:
            from matplotlib.ticker import LogFormatter, NullFormatter

            ax.set_yscale("log")  # plain "1e-05" labels: mathtext's parser costs a second a figure
            ax.yaxis.set_major_formatter(LogFormatter(labelOnlyBase=True))
            ax.yaxis.set_minor_formatter(NullFormatter())
        _dress(ax, p.title)
        ax.set_ylabel(p.ylabel, fontsize=7)
        ax.set_xlabel("iteration", fontsize=7)
        ax.tick_params(labelsize=7)
        ax.grid(True, lw=0.3)
    for ax in list(axes.flat)[len(panels):]:
        ax.set_visible(False)
    _legend(fig, axes.flat[0], len(runs))
    fig.suptitle(title, fontsize=10)
    return fig


def _dress(ax, title: str) -> None:
    """A panel's title at a fixed height (matplotlib otherwise measures every tick label to place
    it: a third of the figure's cost) and at most 5 ticks a side (fewer labels to lay out)."""
    ax.set_title(title, fontsize=8, y=1.0, pad=4)
    ax.locator_params(axis="x", nbins=5)
    if ax.get_yscale() == "linear":
        ax.locator_params(axis="y", nbins=5)


def legend_entries(labels: Sequence[str]) -> tuple[str, list[str]]:
    """The legend's title and entries: the ``key=`` parts every label has at the same place go to
    the title (``rotation_offset_deg[0]``), the entries keep the rest (``-0.5``)."""
    parts = [lab.split(", ") for lab in labels]
    if len({len(p) for p in parts}) != 1:
        return "runs", list(labels)
    common = []
    for j in range(len(parts[0])):
        keys = {p[j].split("=", 1)[0] if "=" in p[j] else None for p in parts}
        common.append(keys.pop() if len(keys) == 1 and None not in keys else None)
    if not any(common):
        return "runs", list(labels)
    title = ", ".join(k for k in common if k)
    return title, [", ".join(x.split("=", 1)[1] if k else x for x, k in zip(p, common, strict=True)) for p in parts]


def _legend(fig, ax, n: int) -> None:
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        right = fig.subplotpars.right
        title, entries = legend_entries(labels)
        fig.legend(handles, entries, loc="upper left", bbox_to_anchor=(right + 0.01, fig.subplotpars.top),
                   fontsize=7, ncols=1 if n <= 14 else 2, title=title, title_fontsize=7, frameon=False,
                   handlelength=1.5)


def _feature(i: int) -> Callable[[RunAnalysis], np.ndarray]:
    return lambda a: np.asarray(a.run.arrays["s"], dtype=float)[:, i]


def _error(i: int) -> Callable[[RunAnalysis], np.ndarray]:
    return lambda a: a.error_px[:, i]


def _twist(i: int) -> Callable[[RunAnalysis], np.ndarray]:
    return lambda a: a.rec.v[:, i]


def _true_depth(a: RunAnalysis) -> np.ndarray | None:
    if not a.run.has_ground_truth:
        return None
    p = np.asarray(a.run.arrays["p_e_true"], dtype=float)[:, :3]
    z = np.full(len(p), np.nan)
    ok = np.isfinite(p).all(1)
    z[ok] = a.run.nominal_rig.depths(p[ok])[0]
    return z


def _depth_error(a: RunAnalysis) -> np.ndarray | None:
    z = _true_depth(a)
    return None if z is None else a.rec.z_hat - z


_T, _W = ("T_x", "T_y", "T_z"), ("W_x", "W_y", "W_z")


def _twist_panels(phase: Phase, which: str) -> list[Panel]:
    names, base, unit = (_T, 0, "m/s") if which == "T" else (_W, 3, "rad/s")
    return [Panel(n, unit, _twist(base + k), phase) for k, n in enumerate(names)]


def _feature_panels(phase: Phase | None, error: bool, n_cameras: int) -> list[Panel]:
    return [Panel(f"e_{f}" if error else f, "px", (_error if error else _feature)(i), phase)
            for i, f in enumerate(feature_names(n_cameras))]


def fig_image_planes(plt, runs, labels, colors, missing: Missing, n_cameras: int):
    """Fig. 4 overlaid: each camera's image plane, every run's point-0 trajectory, x: s*."""
    sides = ("left", "right") if n_cameras == 2 else tuple(f"camera {i}" for i in range(n_cameras))
    fig, axes = _figure(plt, 1, n_cameras, 4.6, 3.6, len(runs))
    for ax, (iu, iv), side in zip(axes[0], ((2 * c, 2 * c + 1) for c in range(n_cameras)), sides, strict=True):
        for a, label, color in zip(runs, labels, colors, strict=True):
            s = masked(a, a.run.arrays["s"])
            ax.plot(s[:, iu], s[:, iv], lw=0.9, color=color, label=label)
            first = np.flatnonzero(np.isfinite(s[:, iu]))
            if first.size:
                ax.plot(s[first[0], iu], s[first[0], iv], "o", ms=3, color=color)
            ax.plot(a.run.s_star[iu], a.run.s_star[iv], "x", ms=7, color="k")
        ax.invert_yaxis()  # v points down, as in the image
        ax.set_aspect("equal", adjustable="datalim")
        _dress(ax, f"{side} image (point 0; o: start, x: s*)")
        ax.set_xlabel("u (px from the principal point)", fontsize=7)
        ax.set_ylabel("v (px, down)", fontsize=7)
        ax.tick_params(labelsize=7)
        ax.grid(True, lw=0.3)
    _legend(fig, axes[0, 0], len(runs))
    fig.suptitle("Image point trajectories (paper Fig. 4), all runs", fontsize=10)
    return fig


def _eq6(k: int) -> Callable[[RunAnalysis], np.ndarray]:
    return lambda a: a.rec.v_eq6[:, k]


def _sv(name: str, k: int) -> Callable[[RunAnalysis], np.ndarray]:
    return lambda a: getattr(a.rec, f"sv_{name}")[:, k]


#: (spec, builder ``(plt, runs, labels, colors, missing) -> figure``, uses the image features)
def _figures(has_joints: bool, n_cameras: int = 2) -> list[tuple[FigureSpec, Callable, bool]]:
    def signals(title: str, panels: list[Panel], ncols: int = 4) -> Callable:
        return lambda plt, runs, labels, colors, missing: _signals(plt, runs, labels, colors, missing, title,
                                                                  panels, ncols)

    def velocities(phase: Phase, paper_fig: int, which: str, caption: str) -> tuple[FigureSpec, Callable, bool]:
        """Figs. 6-7 and 9-10: the translation (``which = "T"``) or rotation (``"W"``) velocities of a phase."""
        kind = "translation" if which == "T" else "rotation"
        stage, during = ("Positioning", "positioning") if phase is P else ("Secondary task", "the secondary task")
        return (FigureSpec(f"fig{paper_fig:02d}_{phase.label}_{kind}",
                           f"{stage}: {kind} velocities (Fig. {paper_fig}), all runs", caption),
                signals(f"{kind.capitalize()} velocities during {during} (paper Fig. {paper_fig})",
                        _twist_panels(phase, which), 3), False)

    def planes(plt, runs, labels, colors, missing):
        return fig_image_planes(plt, runs, labels, colors, missing, n_cameras)

    feats = ", ".join(feature_names(n_cameras))

    out = [
        (FigureSpec("fig03_features", "Sensor signals (Fig. 3), all runs", f"Point 0's {feats} (px) over the whole "
                    "task, one line per run."),
         signals("Sensor signals during the whole task (paper Fig. 3)", _feature_panels(None, False, n_cameras),
                 2 * n_cameras if n_cameras <= 2 else 4), True),
        (FigureSpec("fig04_image_trajectories", "Image point trajectories (Fig. 4), all runs", "Each camera's image "
                    "plane (v down): point 0's trajectory of every run; o: start, x: s*."), planes, True),
        (FigureSpec("fig05_positioning_errors", "Positioning: errors (Fig. 5), all runs", "s - s* (px) during "
                    "positioning."), signals("Errors s - s* during positioning (paper Fig. 5)",
                                             _feature_panels(P, True, n_cameras)), True),
        velocities(P, 6, "T", "T_x, T_y, T_z of the recomputed command (m/s, F_e)."),
        velocities(P, 7, "W", "W_x, W_y, W_z (rad/s): stacked mono's persistent roll rate W_z grows with the "
                   "miscalibration."),
        (FigureSpec("fig08_secondary_errors", "Secondary task: errors (Fig. 8), all runs", "s - s* (px) while "
                    "turning around the object."),
         signals("Errors s - s* during the secondary task (paper Fig. 8)", _feature_panels(S, True, n_cameras)),
         True),
        velocities(S, 9, "T", "T_x, T_y, T_z (m/s)."),
        velocities(S, 10, "W", "W_x, W_y, W_z (rad/s)."),
        (FigureSpec("singular_values", "Smallest singular values of L_st and L_sm, all runs", "At the current "
                    "point: sigma_4(L_st) at rounding level (rank 3; log scale), L_sm keeps four; sigma_3 of each "
                    "beside it (the per-run report shows all four)."),
         signals("Smallest singular values at the current point",
                 # sigma_4(L_st) is at rounding level (1e-14): on a log scale; the others span less than a decade
                 [Panel(f"sigma_{k + 1}({m})", "", _sv(m, k), log=(m, k) == ("L_st", 3)) for m in ("L_st", "L_sm")
                  for k in (2, 3)]), False),
        (FigureSpec("twist_kernel", "Kernel components of the twist, all runs", "The twist's component in ker L_st "
                    "in eq. 6 coordinates (v3: the roll about the axis through the point) and the norm of its part "
                    "outside ker L_st."),
         signals("Twist in ker L_st (eq. 6 coordinates) and its range part",
                 [Panel(f"v{k + 1}", "rad/s", _eq6(k)) for k in range(3)]
                 + [Panel("|v in range L_st^T|", "norm", lambda a: np.linalg.norm(a.rec.v_range_L_st, axis=1))]),
         False),
        (FigureSpec("depth", "Depth, all runs", "z_hat (eq. 14) and its error against the true depth (m)."),
         signals("Depth from disparity (eq. 14)", [Panel("z_hat", "m", lambda a: a.rec.z_hat),
                                                   Panel("z_hat - true depth", "m", _depth_error)], 2), False),
    ]
    if has_joints:
        out.append((FigureSpec("joint_margin", "Joint limits, all runs", "min over joints of the distance to the "
                               "nearest limit (rad)."),
                    signals("Distance to the nearest joint limit", [Panel("margin", "rad",
                                                                          lambda a: a.joint_margin_rad)], 1), False))
    return out


def reference_cameras(analyses: Sequence[RunAnalysis]) -> int:
    """The number of cameras the feature figures are drawn for: that of most runs (the first
    run's among equals)."""
    counts = [cameras(a) for a in analyses]
    return max(dict.fromkeys(counts), key=counts.count)


def left_out(analyses: Sequence[RunAnalysis], labels: Sequence[str]) -> tuple[list[bool], list[str]]:
    """Which runs the feature figures can overlay (the camera layout of most runs), and sentences
    saying what was left out and why."""
    notes = []
    ref = reference_cameras(analyses)
    feature_ok = [cameras(a) == ref for a in analyses]
    if not all(feature_ok):
        out = [f"{lab} ({cameras(a)} cameras)" for a, lab, ok in zip(analyses, labels, feature_ok, strict=True)
               if not ok]
        notes.append(f"Left out of the feature figures (3, 4, 5, 8): {', '.join(out)}: their image features are "
                     f"not the {ref}-camera layout of the others; the twist, singular-value and depth figures "
                     "show every run that has them.")
    many = [f"{lab} (k = {a.run.n_points})" for a, lab in zip(analyses, labels, strict=True) if a.run.n_points > 1]
    if many:
        notes.append(f"Runs with several points: {', '.join(many)}. Every figure shows point 0 (its features and its "
                     "one-point model); their per-marker figures are left out here (report runs of one target "
                     "together to get them).")
    return feature_ok, notes


def render_overlays(analyses: Sequence[RunAnalysis], labels: Sequence[str], out_dir=None) -> tuple[
        list[RenderedFigure], list[str]]:
    """Draw every figure overlaid across the runs (in the order given); write ``<name>.png`` into
    ``out_dir`` when given. Returns the figures and the sentences saying what was left out
    (:func:`left_out`, and the panels a run has no series for)."""
    plt = pyplot()
    colors = run_colors(len(analyses))
    feature_ok, notes = left_out(analyses, labels)
    has_joints = any(np.isfinite(a.joint_margin_rad).any() for a in analyses)
    out: list[RenderedFigure] = []
    for spec, build, uses_features in _figures(has_joints, reference_cameras(analyses)):
        keep = [i for i in range(len(analyses)) if feature_ok[i] or not uses_features]
        missing: Missing = {}
        fig = build(plt, [analyses[i] for i in keep], [labels[i] for i in keep], [colors[i] for i in keep], missing)
        for panel, runs in missing.items():
            if not (spec.name == "depth" and panel == "z_hat - true depth"):  # no ground truth: said by the report
                notes.append(f"Left out of {spec.name} ({panel}): {', '.join(runs)} (no such series for their rig)")
        out.append(render(spec, fig, out_dir, dpi=DPI))
    return out, notes
