"""The report's figures (matplotlib, Agg backend, small PNGs): the paper's Figs. 3-10, plus the
singular values of ``L_st`` and ``L_sm``, the kernel components of the twist, depth and joint
limits. One column per run, ordered as in the paper: stacked mono on the left, real stereo on
the right (then any other run).

All series are the recomputed ones (:class:`vslog_analysis.batched.Recomputed`); steps that could
not be analysed (lost features) are gaps in the curves.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from vslog.defaults import BOTH_LAWS
from vslog.model import StereoRig
from vslog.step import Phase

from .plotting import (
    FigureSpec,
    RenderedFigure,
    masked,
    phase_line,
    phase_steps,
    render,
    run_columns,
    time_axis,
)
from .points_figures import points_figures
from .summary import RunAnalysis

DPI = 100
_LAW_ORDER = {law: i for i, law in enumerate(BOTH_LAWS)}
_FEATURE_LABELS = ("u_l", "v_l", "u_r", "v_r")
_T_LABELS = ("T_x", "T_y", "T_z")
_W_LABELS = ("W_x", "W_y", "W_z")


def order_runs(analyses: Sequence[RunAnalysis]) -> list[RunAnalysis]:
    """Paper order: stacked mono first (left), real stereo second (right), others after; stable."""
    return sorted(analyses, key=lambda a: _LAW_ORDER.get(a.law, 2))


def _lines(ax, x, Y, labels, ylabel: str | None = None) -> None:
    # each line a little thinner than the one before: equal series (e_u_l = e_u_r) both show
    for k, lab in enumerate(labels):
        ax.plot(x, Y[:, k], lw=1.0 + 0.35 * (len(labels) - 1 - k), label=lab)
    ax.grid(True, lw=0.3)
    ax.tick_params(labelsize=7)
    if ylabel:
        ax.set_ylabel(ylabel, fontsize=8)


def _legend_outside(ax, **kw) -> None:
    """The legend right of the panel, never on the curves (constrained layout makes room)."""
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, **kw)


def feature_labels(a: RunAnalysis) -> tuple[str, ...]:
    """The first point's feature names: ``u_l, v_l, u_r, v_r`` on a stereo rig, ``u_<camera>,
    v_<camera>`` per camera otherwise."""
    rig = a.run.nominal_rig
    if isinstance(rig, StereoRig):
        return _FEATURE_LABELS
    return tuple(f"{c}_{name}" for name in rig.names for c in "uv")


def _signals(analyses, title, phase: Phase | None, series: Callable[[RunAnalysis], np.ndarray], labels, ylabel):
    """One panel per run of ``series`` over iterations; ``labels`` a tuple, or a function of the
    run giving its own (the features of a rig of N cameras)."""
    fig, axes = run_columns(analyses, title)
    for j, a in enumerate(analyses):
        sel = phase_steps(a, phase)
        ax = axes[0, j]
        names = labels(a) if callable(labels) else labels
        _lines(ax, a.rec.iteration[sel], masked(a, series(a))[sel], names, ylabel if j == 0 else None)
        ax.set_xlabel("iteration", fontsize=8)
        if phase is None:
            phase_line(ax, a)
    _legend_outside(axes[0, -1])
    return fig


def fig_features(analyses):
    """Fig. 3: the sensor signals s = (u_l, v_l, u_r, v_r) over the whole task."""
    return _signals(analyses, "Sensor signals during the whole task (paper Fig. 3)", None,
                    lambda a: a.run.arrays["s"], feature_labels, "px")


def _zoom(u: np.ndarray, v: np.ndarray, margin: float = 0.12, min_px: float = 10.0) -> tuple[tuple, tuple]:
    """(u range, v range) around the finite points, with a margin, at least ``min_px`` wide."""
    ok = np.isfinite(u) & np.isfinite(v)
    if not ok.any():
        return (-min_px, min_px), (-min_px, min_px)
    out = []
    for x in (u[ok], v[ok]):
        lo, hi = float(x.min()), float(x.max())
        pad = max(margin * (hi - lo), 0.5 * max(min_px - (hi - lo), 0.0), 1.0)
        out.append((lo - pad, hi + pad))
    return out[0], out[1]


def _emptiest_corner(u, v, u_range, v_range, size=(0.3, 0.32)) -> tuple[float, float, float, float]:
    """Axes-fraction bounds of the corner inset box that covers the fewest points (v down)."""
    ok = np.isfinite(u) & np.isfinite(v)
    fu = (u[ok] - u_range[0]) / (u_range[1] - u_range[0])
    fv = 1.0 - (v[ok] - v_range[0]) / (v_range[1] - v_range[0])  # axes y grows up, v down
    best, where = None, (0.0, 0.0, *size)
    for x0 in (1 - size[0] - 0.02, 0.02):
        for y0 in (1 - size[1] - 0.02, 0.02):
            n = int(np.sum((fu >= x0) & (fu <= x0 + size[0]) & (fv >= y0) & (fv <= y0 + size[1])))
            if best is None or n < best:
                best, where = n, (x0, y0, *size)
    return where


def fig_image_trajectories(analyses):
    """Fig. 4: the image-point trajectories, left and right points in the same image plane,
    zoomed to the data; the inset shows the whole image (its frame outlined) and the zoomed box."""
    from matplotlib.patches import Rectangle

    fig, axes = run_columns(analyses, "Image point trajectories (paper Fig. 4)", height=3.4, sharey=False)
    for j, a in enumerate(analyses):
        ax = axes[0, j]
        s = masked(a, a.run.arrays["s"])
        rig = a.run.nominal_rig
        cam0 = rig.cameras[0]
        w, h = cam0.width / 2, cam0.height / 2
        cams = [((2 * i, 2 * i + 1), name, "C0" if i == 0 else "C3" if i == 1 else f"C{i + 1}")
                for i, name in enumerate(rig.names)]
        su = np.concatenate([s[:, iu] for (iu, _), _, _ in cams] + [a.run.s_star[[iu for (iu, _), _, _ in cams]]])
        sv = np.concatenate([s[:, iv] for (_, iv), _, _ in cams] + [a.run.s_star[[iv for (_, iv), _, _ in cams]]])
        (u0, u1), (v0, v1) = _zoom(su, sv)
        inset = ax.inset_axes(_emptiest_corner(su, sv, (u0, u1), (v0, v1)))
        for target in (ax, inset):
            for (iu, iv), name, c in cams:
                target.plot(s[:, iu], s[:, iv], lw=1.0, color=c, label=f"{name} point")
                first = np.flatnonzero(np.isfinite(s[:, iu]))
                if first.size and target is ax:
                    ax.plot(s[first[0], iu], s[first[0], iv], "o", ms=4, color=c)
                target.plot(a.run.s_star[iu], a.run.s_star[iv], "x", ms=7 if target is ax else 4, color="k")
        ax.plot([u0, u1], [v0, v1], alpha=0.0)  # the zoom, as data limits: equal aspect widens one of them
        ax.margins(0.0)
        ax.set_aspect("equal", adjustable="datalim")
        ax.invert_yaxis()  # v points down, as in the image
        ax.set_xlabel("u (px from the principal point)", fontsize=8)
        if j == 0:
            ax.set_ylabel("v (px, down)", fontsize=8)
        ax.grid(True, lw=0.3)
        ax.tick_params(labelsize=7)
        # the whole image: its frame as an outline, the zoomed region as a box
        inset.add_patch(Rectangle((-w, -h), 2 * w, 2 * h, fill=False, lw=0.8, ec="0.3"))
        inset.add_patch(Rectangle((u0, v0), u1 - u0, v1 - v0, fill=True, fc="0.85", ec="0.5", lw=0.6, zorder=0))
        inset.set_xlim(-w * 1.05, w * 1.05)
        inset.set_ylim(h * 1.05, -h * 1.05)
        inset.set_aspect("equal")
        inset.axis("off")
        inset.set_title(f"whole image ({2 * w:.0f}x{2 * h:.0f})", fontsize=6, pad=2)
    _legend_outside(axes[0, -1])
    return fig


def fig_errors(analyses, phase: Phase, paper_fig: int):
    return _signals(analyses, f"Errors s - s* during the {phase.label} task (paper Fig. {paper_fig})", phase,
                    lambda a: a.error_px, lambda a: tuple(f"e_{lab}" for lab in feature_labels(a)), "px")


def fig_translation(analyses, phase: Phase, paper_fig: int):
    return _signals(analyses, f"Translation velocities during the {phase.label} task (paper Fig. {paper_fig})", phase,
                    lambda a: a.rec.v[:, :3], _T_LABELS, "m/s")


def fig_rotation(analyses, phase: Phase, paper_fig: int):
    return _signals(analyses, f"Rotation velocities during the {phase.label} task (paper Fig. {paper_fig})", phase,
                    lambda a: a.rec.v[:, 3:], _W_LABELS, "rad/s")


def fig_singular_values(analyses):
    """Singular values of L_st (rank 3: sigma_4 at rounding level) and L_sm (rank 4) over time,
    one row per matrix, log scale, with each matrix's rank threshold."""
    fig, axes = run_columns(analyses, "Singular values at the current point (log scale): L_st (top), L_sm (bottom)",
                      rows=2, height=2.4)
    for j, a in enumerate(analyses):
        x = a.rec.iteration
        for row, (name, sv) in enumerate((("L_st", a.rec.sv_L_st), ("L_sm", a.rec.sv_L_sm))):
            ax = axes[row, j]
            for k in range(sv.shape[1]):
                ax.semilogy(x, masked(a, sv[:, k]), lw=1.0, color=f"C{k}", label=f"sigma_{k + 1}")
            ax.semilogy(x, a.rec.rtol * masked(a, sv[:, 0]), lw=0.8, color="k", ls=":",
                        label="rank threshold\nrtol * sigma_1")
            time_axis(ax, a, j == 0, f"sigma({name})", grid_which="major")
    for row in range(2):
        _legend_outside(axes[row, -1])
    return fig


def fig_twist_kernel(analyses):
    """The commanded twist in ker L_st, in eq. 6 coordinates (v1, v2, v3: rotation rates about
    axes through the point parallel to x, y, z of F_e), and the norm of its range part (the part
    that moves the images)."""
    fig, axes = run_columns(analyses, "Twist in ker L_st (eq. 6 coordinates) and its range part", rows=2, height=2.3)
    for j, a in enumerate(analyses):
        x = a.rec.iteration
        ax = axes[0, j]
        _lines(ax, x, masked(a, a.rec.v_eq6), ("v1 (about x)", "v2 (about y)", "v3 (about z: roll)"),
               "rad/s" if j == 0 else None)
        phase_line(ax, a)
        ax = axes[1, j]
        rng = np.stack([np.linalg.norm(a.rec.v_range_L_st, axis=1), np.linalg.norm(a.rec.v_range_L_sm, axis=1)], 1)
        _lines(ax, x, masked(a, rng), ("|v in range L_st^T|", "|v in range L_sm^T|"), "norm" if j == 0 else None)
        ax.set_yscale("symlog", linthresh=1e-4)
        phase_line(ax, a)
        ax.set_xlabel("iteration", fontsize=8)
    _legend_outside(axes[0, -1])
    _legend_outside(axes[1, -1])
    return fig


def fig_depth(analyses):
    """Claim 4: the disparity depth (eq. 14) against the true depth."""
    fig, axes = run_columns(analyses, "Depth from disparity (eq. 14) vs true depth")
    for j, a in enumerate(analyses):
        ax = axes[0, j]
        x = a.rec.iteration
        ax.plot(x, masked(a, a.rec.z_hat), lw=1.0, label="z_hat (eq. 14)")
        if a.run.has_ground_truth:
            p_true = np.asarray(a.run.arrays["p_e_true"], dtype=float)[:, :3]
            known = np.isfinite(p_true).all(1)
            z_true = np.full(len(x), np.nan)
            rig = a.run.nominal_rig
            z_true[known] = rig.depths(p_true[known])[0] if isinstance(rig, StereoRig) else p_true[known, 2]
            ax.plot(x, z_true, lw=1.0, ls="--", label="true depth")
        else:
            ax.text(0.5, 0.9, "true depth: not available (no ground truth)", transform=ax.transAxes,
                    ha="center", fontsize=8, color="0.4")
        time_axis(ax, a, j == 0, "m")
    axes[0, -1].legend(fontsize=7)
    return fig


def fig_joint_margin(analyses):
    """Distance to the nearest joint limit (the paper's warning: unwanted rolls drive the arm
    into its limits)."""
    fig, axes = run_columns(analyses, "Distance to the nearest joint limit")
    for j, a in enumerate(analyses):
        ax = axes[0, j]
        ax.plot(a.rec.iteration, a.joint_margin_rad, lw=1.0)
        ax.axhline(0.0, color="r", lw=0.8)
        time_axis(ax, a, j == 0, "rad")
    return fig


P, S = Phase.POSITIONING, Phase.SECONDARY
#: The report's figures, in order: (spec, builder).
FIGURES: tuple[tuple[FigureSpec, Callable], ...] = (
    (FigureSpec("fig03_features", "Sensor signals (Fig. 3)", "s = (u_l, v_l, u_r, v_r) in px over the whole task; "
                "the dotted line is the start of the secondary task."), fig_features),
    (FigureSpec("fig04_image_trajectories", "Image point trajectories (Fig. 4)", "Left and right image points in "
                "the same image plane, zoomed to the data (v down); o: start, x: s*; the inset shows the whole "
                "image, its frame outlined, and the zoomed region."), fig_image_trajectories),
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
    (FigureSpec("singular_values", "Singular values of L_st and L_sm", "At the current point, log scale, one row "
                "per matrix, with its rank threshold rtol * sigma_1: sigma_4(L_st) sits at rounding level (rank 3), "
                "L_sm keeps four."),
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
    runs = order_runs(analyses)
    has_joints = any(np.isfinite(a.joint_margin_rad).any() for a in runs)
    built = [(spec, build(runs)) for spec, build in FIGURES if spec.name != "joint_margin" or has_joints]
    # then the k-point figures (runs with several markers)
    return [render(spec, fig, out_dir, dpi=DPI) for spec, fig in built + points_figures(runs)]
