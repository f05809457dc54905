"""The report's figures (matplotlib, Agg backend, small PNGs): the paper's Figs. 3-10, plus the
singular values of ``L_st`` and ``L_sm``, the kernel components of the twist, depth and joint
limits. One column per run, ordered as in the paper: stacked mono on the left, real stereo on
the right (then any other run).

All series are the recomputed ones (:class:`vslog_analysis.batched.Recomputed`); steps that could
not be analysed (lost features) are gaps in the curves.
"""

from __future__ import annotations

import io
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vslog.defaults import BOTH_LAWS
from vslog.step import Phase

from .summary import RunAnalysis

DPI = 100
_LAW_ORDER = {law: i for i, law in enumerate(BOTH_LAWS)}
_FEATURE_LABELS = ("u_l", "v_l", "u_r", "v_r")
_T_LABELS = ("T_x", "T_y", "T_z")
_W_LABELS = ("W_x", "W_y", "W_z")


@dataclass(frozen=True)
class FigureSpec:
    """One figure of the report: file stem, title, what it shows (and which paper figure)."""

    name: str
    title: str
    caption: str


@dataclass(frozen=True)
class RenderedFigure:
    spec: FigureSpec
    png: bytes
    path: Path | None = None


def order_runs(analyses: Sequence[RunAnalysis]) -> list[RunAnalysis]:
    """Paper order: stacked mono first (left), real stereo second (right), others after; stable."""
    return sorted(analyses, key=lambda a: _LAW_ORDER.get(a.law, 2))


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _masked(a: RunAnalysis, y: np.ndarray) -> np.ndarray:
    y = np.array(y, dtype=float, copy=True)
    y[~a.rec.analysable] = np.nan
    return y


def _grid(analyses, title: str, *, rows: int = 1, height: float = 2.8, sharey: bool = True):
    plt = _plt()
    n = len(analyses)
    fig, axes = plt.subplots(rows, n, figsize=(4.6 * n + 0.6, height * rows + 0.5), squeeze=False,
                             sharey="row" if sharey else False, layout="constrained")
    fig.suptitle(title, fontsize=10)
    for j, a in enumerate(analyses):
        axes[0, j].set_title(f"{a.law.replace('_', ' ')} ({a.run.calibration})", fontsize=9)
    return fig, axes


def _phase_line(ax, a: RunAnalysis) -> None:
    sec = a.rec.iteration[a.rec.phase == int(Phase.SECONDARY)]
    if sec.size:
        ax.axvline(sec[0], color="0.6", lw=0.8, ls=":")


def _time_axis(ax, a: RunAnalysis, first: bool, ylabel: str, grid_which: str = "major") -> None:
    """The common dress of a panel over iterations: phase change, grid, labels (y on the left only)."""
    _phase_line(ax, a)
    ax.grid(True, lw=0.3, which=grid_which)
    ax.tick_params(labelsize=7)
    ax.set_xlabel("iteration", fontsize=8)
    if first:
        ax.set_ylabel(ylabel, fontsize=8)


def _lines(ax, x, Y, labels, ylabel: str | None = None) -> None:
    for k, lab in enumerate(labels):
        ax.plot(x, Y[:, k], lw=1.0, label=lab)
    ax.grid(True, lw=0.3)
    ax.tick_params(labelsize=7)
    if ylabel:
        ax.set_ylabel(ylabel, fontsize=8)


def _phase_sel(a: RunAnalysis, phase: Phase | None) -> np.ndarray:
    return np.ones(a.rec.n, dtype=bool) if phase is None else (a.rec.phase == int(phase))


def _signals(analyses, title, phase: Phase | None, series: Callable[[RunAnalysis], np.ndarray], labels, ylabel):
    fig, axes = _grid(analyses, title)
    for j, a in enumerate(analyses):
        sel = _phase_sel(a, phase)
        ax = axes[0, j]
        _lines(ax, a.rec.iteration[sel], _masked(a, series(a))[sel], labels, ylabel if j == 0 else None)
        ax.set_xlabel("iteration", fontsize=8)
        if phase is None:
            _phase_line(ax, a)
    axes[0, -1].legend(fontsize=7, loc="best")
    return fig


def fig_features(analyses):
    """Fig. 3: the sensor signals s = (u_l, v_l, u_r, v_r) over the whole task."""
    return _signals(analyses, "Sensor signals during the whole task (paper Fig. 3)", None,
                    lambda a: a.run.arrays["s"], _FEATURE_LABELS, "px")


def fig_image_trajectories(analyses):
    """Fig. 4: the image-point trajectories, left and right points in the same image plane."""
    fig, axes = _grid(analyses, "Image point trajectories (paper Fig. 4)", height=3.4)
    for j, a in enumerate(analyses):
        ax = axes[0, j]
        s = _masked(a, a.run.arrays["s"])
        rig = a.run.nominal_rig
        w, h = rig.width / 2, rig.height / 2
        for (iu, iv), name, c in (((0, 1), "left", "C0"), ((2, 3), "right", "C3")):
            ax.plot(s[:, iu], s[:, iv], lw=1.0, color=c, label=f"{name} point")
            first = np.flatnonzero(np.isfinite(s[:, iu]))
            if first.size:
                ax.plot(s[first[0], iu], s[first[0], iv], "o", ms=4, color=c)
            ax.plot(a.run.s_star[iu], a.run.s_star[iv], "x", ms=7, color="k")
        ax.set_xlim(-w, w)
        ax.set_ylim(h, -h)  # v points down, as in the image
        ax.set_aspect("equal")
        ax.set_xlabel("u (px from the principal point)", fontsize=8)
        if j == 0:
            ax.set_ylabel("v (px, down)", fontsize=8)
        ax.grid(True, lw=0.3)
        ax.tick_params(labelsize=7)
    axes[0, -1].legend(fontsize=7, loc="lower right")
    return fig


def fig_errors(analyses, phase: Phase, paper_fig: int):
    return _signals(analyses, f"Errors s - s* during the {phase.label} task (paper Fig. {paper_fig})", phase,
                    lambda a: a.error_px, tuple(f"e_{lab}" for lab in _FEATURE_LABELS), "px")


def fig_translation(analyses, phase: Phase, paper_fig: int):
    return _signals(analyses, f"Translation velocities during the {phase.label} task (paper Fig. {paper_fig})", phase,
                    lambda a: a.rec.v[:, :3], _T_LABELS, "m/s")


def fig_rotation(analyses, phase: Phase, paper_fig: int):
    return _signals(analyses, f"Rotation velocities during the {phase.label} task (paper Fig. {paper_fig})", phase,
                    lambda a: a.rec.v[:, 3:], _W_LABELS, "rad/s")


def fig_singular_values(analyses):
    """Singular values of L_st (rank 3: sigma_4 at rounding level) and L_sm (rank 4) over time."""
    fig, axes = _grid(analyses, "Singular values of L_st (solid) and L_sm (dashed), at the current point")
    for j, a in enumerate(analyses):
        ax = axes[0, j]
        x = a.rec.iteration
        for k in range(4):
            ax.semilogy(x, _masked(a, a.rec.sv_L_st[:, k]), lw=1.0, color=f"C{k}", label=f"sigma_{k + 1}(L_st)")
            ax.semilogy(x, _masked(a, a.rec.sv_L_sm[:, k]), lw=1.0, ls="--", color=f"C{k}",
                        label=f"sigma_{k + 1}(L_sm)")
        thr = a.rec.rtol * _masked(a, a.rec.sv_L_st[:, 0])
        ax.semilogy(x, thr, lw=0.8, color="k", ls=":", label="rank threshold rtol*sigma_1")
        _time_axis(ax, a, j == 0, "singular value", grid_which="both")
    axes[0, -1].legend(fontsize=6, loc="center right", ncol=2)
    return fig


def fig_twist_kernel(analyses):
    """The commanded twist in ker L_st, in eq. 6 coordinates (v1, v2, v3: rotation rates about
    axes through the point parallel to x, y, z of F_e), and the norm of its range part (the part
    that moves the images)."""
    fig, axes = _grid(analyses, "Twist in ker L_st (eq. 6 coordinates) and its range part", rows=2, height=2.3)
    for j, a in enumerate(analyses):
        x = a.rec.iteration
        ax = axes[0, j]
        _lines(ax, x, _masked(a, a.rec.v_eq6), ("v1 (about x)", "v2 (about y)", "v3 (about z: roll)"),
               "rad/s" if j == 0 else None)
        _phase_line(ax, a)
        ax = axes[1, j]
        rng = np.stack([np.linalg.norm(a.rec.v_range_L_st, axis=1), np.linalg.norm(a.rec.v_range_L_sm, axis=1)], 1)
        _lines(ax, x, _masked(a, rng), ("|v in range L_st^T|", "|v in range L_sm^T|"), "norm" if j == 0 else None)
        ax.set_yscale("symlog", linthresh=1e-4)
        _phase_line(ax, a)
        ax.set_xlabel("iteration", fontsize=8)
    axes[0, -1].legend(fontsize=7, loc="best")
    axes[1, -1].legend(fontsize=7, loc="best")
    return fig


def fig_depth(analyses):
    """Claim 4: the disparity depth (eq. 14) against the true depth."""
    fig, axes = _grid(analyses, "Depth from disparity (eq. 14) vs true depth")
    for j, a in enumerate(analyses):
        ax = axes[0, j]
        x = a.rec.iteration
        ax.plot(x, _masked(a, a.rec.z_hat), lw=1.0, label="z_hat (eq. 14)")
        if "p_e_true" in a.run.arrays:
            z_true = a.run.nominal_rig.depths(np.asarray(a.run.arrays["p_e_true"], dtype=float)[:, :3])[0]
            ax.plot(x, z_true, lw=1.0, ls="--", label="true depth")
        _time_axis(ax, a, j == 0, "m")
    axes[0, -1].legend(fontsize=7)
    return fig


def fig_joint_margin(analyses):
    """Distance to the nearest joint limit (the paper's warning: unwanted rolls drive the arm
    into its limits)."""
    fig, axes = _grid(analyses, "Distance to the nearest joint limit")
    for j, a in enumerate(analyses):
        ax = axes[0, j]
        ax.plot(a.rec.iteration, a.joint_margin_rad, lw=1.0)
        ax.axhline(0.0, color="r", lw=0.8)
        _time_axis(ax, a, j == 0, "rad")
    return fig


P, S = Phase.POSITIONING, Phase.SECONDARY
#: The report's figures, in order: (spec, builder).
FIGURES: tuple[tuple[FigureSpec, Callable], ...] = (
    (FigureSpec("fig03_features", "Sensor signals (Fig. 3)", "s = (u_l, v_l, u_r, v_r) in px over the whole task; "
                "the dotted line is the start of the secondary task."), fig_features),
    (FigureSpec("fig04_image_trajectories", "Image point trajectories (Fig. 4)", "Left and right image points in "
                "the same image plane (640x480, v down); o: start, x: s*."), fig_image_trajectories),
    (FigureSpec("fig05_positioning_errors", "Positioning: errors (Fig. 5)", "s - s* in px: exponential decay to "
                "a persistent offset when the rig is miscalibrated."), lambda r: fig_errors(r, P, 5)),
    (FigureSpec("fig06_positioning_translation", "Positioning: translation velocities (Fig. 6)",
                "T_x, T_y, T_z of the recomputed command, m/s, in F_e."), lambda r: fig_translation(r, P, 6)),
    (FigureSpec("fig07_positioning_rotation", "Positioning: rotation velocities (Fig. 7)",
                "W_x, W_y, W_z, rad/s: stacked mono keeps a persistent roll rate W_z, real stereo does not."),
     lambda r: fig_rotation(r, P, 7)),
    (FigureSpec("fig08_secondary_errors", "Secondary task: errors (Fig. 8)", "s - s* in px while turning around "
                "the object."), lambda r: fig_errors(r, S, 8)),
    (FigureSpec("fig09_secondary_translation", "Secondary task: translation velocities (Fig. 9)",
                "T_x, T_y follow v_sec; T_z appears through the kernel vectors v1, v2 (eq. 6)."),
     lambda r: fig_translation(r, S, 9)),
    (FigureSpec("fig10_secondary_rotation", "Secondary task: rotation velocities (Fig. 10)",
                "T_x, T_y produce W_y, W_x; W_z stays at zero only for real stereo."),
     lambda r: fig_rotation(r, S, 10)),
    (FigureSpec("singular_values", "Singular values of L_st and L_sm", "At the current point, log scale, with the "
                "rank threshold rtol * sigma_1: sigma_4(L_st) sits at rounding level (rank 3), L_sm keeps four."),
     fig_singular_values),
    (FigureSpec("twist_kernel", "Kernel components of the twist", "Top: the twist's component in ker L_st in "
                "eq. 6 coordinates (v3 is the roll about the axis through the point). Bottom: norms of the parts "
                "outside ker L_st and ker L_sm."), fig_twist_kernel),
    (FigureSpec("depth", "Depth", "z_hat = b Fu / (u_l - u_r) (eq. 14) against the true depth of the object "
                "point."), fig_depth),
    (FigureSpec("joint_margin", "Joint limits", "min over joints of the distance to the nearest limit, rad "
                "(only when the log has joint positions and limits)."), fig_joint_margin),
)


def render_figures(analyses: Sequence[RunAnalysis], out_dir: Path | None = None) -> list[RenderedFigure]:
    """Draw every figure for these runs (paper order of columns); write ``<name>.png`` files to
    ``out_dir`` when given. The joint-limit figure is drawn only when some run has the data."""
    plt = _plt()
    runs = order_runs(analyses)
    has_joints = any(np.isfinite(a.joint_margin_rad).any() for a in runs)
    out: list[RenderedFigure] = []
    for spec, build in FIGURES:
        if spec.name == "joint_margin" and not has_joints:
            continue
        fig = build(runs)
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=DPI)
        plt.close(fig)
        png = buf.getvalue()
        path = None
        if out_dir is not None:
            path = Path(out_dir) / f"{spec.name}.png"
            path.write_bytes(png)
        out.append(RenderedFigure(spec, png, path))
    return out
