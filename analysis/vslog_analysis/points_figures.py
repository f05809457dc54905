"""The report's figures for k-point runs: one figure of errors per marker, every marker's image
trajectory, and the unwanted rotations (about the optical axis and about the marker line).

Drawn only when a run has more than one point (:func:`points_figures`), after the paper's
figures; the same column layout (one column per run, stacked mono first).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .plotting import FigureSpec, masked, phase_line, run_columns, time_axis
from .summary import RunAnalysis

_FEATURES = ("u_l", "v_l", "u_r", "v_r")


def _marker_name(a: RunAnalysis, i: int) -> str:
    names = a.json.get("points", {}).get("markers", [])
    return names[i] if i < len(names) else f"m{i}"


def fig_marker_errors(analyses: Sequence[RunAnalysis], i: int):
    """Marker ``i``'s errors s_i - s_i* (px) over the whole task; runs with fewer markers stay empty."""
    fig, axes = run_columns(analyses, f"Errors of marker {i} over the whole task")
    for j, a in enumerate(analyses):
        ax = axes[0, j]
        if i < a.run.n_points:
            err = masked(a, a.error_px[:, 4 * i:4 * i + 4])
            for c, lab in enumerate(_FEATURES):
                ax.plot(a.rec.iteration, err[:, c], lw=1.0, label=f"e_{lab}")
            ax.set_title(f"{a.law.replace('_', ' ')} ({a.run.calibration}): {_marker_name(a, i)}", fontsize=9)
        time_axis(ax, a, j == 0, "px")
    axes[0, -1].legend(fontsize=7, loc="best")
    return fig


def fig_marker_trajectories(analyses: Sequence[RunAnalysis]):
    """Every marker's image trajectory, left (solid) and right (dashed) in one image plane."""
    fig, axes = run_columns(analyses, "Image trajectories of every marker", height=3.4)
    for j, a in enumerate(analyses):
        ax = axes[0, j]
        s = masked(a, a.run.arrays["s"])
        rig = a.run.stereo_rig
        for i in range(a.run.n_points):
            c = f"C{i}"
            for off, ls, side in ((0, "-", "left"), (2, "--", "right")):
                u, v = s[:, 4 * i + off], s[:, 4 * i + off + 1]
                ax.plot(u, v, lw=1.0, ls=ls, color=c, label=f"{_marker_name(a, i)} {side}")
                ax.plot(a.run.s_star[4 * i + off], a.run.s_star[4 * i + off + 1], "x", ms=6, color="k")
        ax.set_xlim(-rig.width / 2, rig.width / 2)
        ax.set_ylim(rig.height / 2, -rig.height / 2)
        ax.set_aspect("equal")
        ax.set_xlabel("u (px from the principal point)", fontsize=8)
        ax.grid(True, lw=0.3)
        ax.tick_params(labelsize=7)
    axes[0, -1].legend(fontsize=6, loc="lower right", ncol=2)
    return fig


def fig_unwanted_rotation(analyses: Sequence[RunAnalysis]):
    """The roll rate W_z (about the optical axis) and the rotation rate about the line through
    markers 0 and 1 (current triangulated points), rad/s."""
    fig, axes = run_columns(analyses, "Rotation rates about the optical axis and about the marker line")
    for j, a in enumerate(analyses):
        ax = axes[0, j]
        v = a.rec.v
        ax.plot(a.rec.iteration, masked(a, v[:, 5]), lw=1.0, label="W_z (optical axis)")
        if a.points_series is not None:
            p = a.points_series["p"]
            d = p[:, 1] - p[:, 0]
            d = d / np.linalg.norm(d, axis=1, keepdims=True)
            ax.plot(a.rec.iteration, masked(a, np.einsum("ni,ni->n", v[:, 3:], d)), lw=1.0,
                    label="W . d (marker line)")
        ax.set_yscale("symlog", linthresh=1e-5)
        time_axis(ax, a, j == 0, "rad/s")
        phase_line(ax, a)
    axes[0, -1].legend(fontsize=7, loc="best")
    return fig


def points_figures(analyses: Sequence[RunAnalysis]) -> list[tuple[FigureSpec, object]]:
    """(spec, matplotlib figure) of the k-point figures of stereo runs (their ``points`` analysis);
    empty when every run has one point or another rig (its ``rig`` section covers the k points)."""
    analyses = [a for a in analyses if a.points_series is not None]
    if not analyses:
        return []
    k = max(a.run.n_points for a in analyses)
    if k < 2:
        return []
    out: list[tuple[FigureSpec, object]] = [
        (FigureSpec("points_trajectories", "Every marker's image trajectory", "Left (solid) and right (dashed) "
                    "images of each marker in one image plane; x: s*."), fig_marker_trajectories(analyses)),
        (FigureSpec("points_unwanted_rotation", "Unwanted rotations", "W_z (about the optical axis) and the rate "
                    "about the line through markers 0 and 1, rad/s, symlog scale."), fig_unwanted_rotation(analyses)),
    ]
    for i in range(k):
        out.append((FigureSpec(f"points_marker{i}_errors", f"Marker {i}: errors", f"s - s* of marker {i}, px, "
                               "over the whole task."), fig_marker_errors(analyses, i)))
    return out
