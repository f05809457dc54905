"""What the report's figures share: matplotlib off-screen, the figure records, and the dress of a
panel over iterations. The run report (:mod:`vslog_analysis.figures`), its k-point figures
(:mod:`vslog_analysis.points_figures`), the overlay of many runs (:mod:`vslog_analysis.overlay`)
and the sweep report draw with these; matplotlib is imported only when a figure is drawn.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vslog.step import Phase

if TYPE_CHECKING:
    from .summary import RunAnalysis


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


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the off-screen Agg backend (no display is ever needed)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def png_bytes(fig: Any, *, dpi: int, tight: bool = False) -> bytes:
    """The figure as PNG bytes (``tight``: cropped to what is drawn); the figure is closed."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, **({"bbox_inches": "tight"} if tight else {}))
    pyplot().close(fig)
    return buf.getvalue()


def render(spec: FigureSpec, fig: Any, out_dir: Path | str | None, *, dpi: int) -> RenderedFigure:
    """The report's figure ``spec`` drawn as ``fig``: its PNG (the figure closed), written to
    ``out_dir/<name>.png`` when ``out_dir`` is given."""
    png = png_bytes(fig, dpi=dpi)
    path = None if out_dir is None else Path(out_dir) / f"{spec.name}.png"
    if path is not None:
        path.write_bytes(png)
    return RenderedFigure(spec, png, path)


def masked(a: RunAnalysis, y: np.ndarray) -> np.ndarray:
    """A copy of the series ``y`` with the steps that could not be analysed as NaN (gaps)."""
    y = np.array(y, dtype=float, copy=True)
    y[~a.rec.analysable] = np.nan
    return y


def phase_steps(a: RunAnalysis, phase: Phase | None) -> np.ndarray:
    """The steps of one phase (every step for None), as a mask."""
    return np.ones(a.rec.n, dtype=bool) if phase is None else (a.rec.phase == int(phase))


def run_columns(analyses, title: str, *, rows: int = 1, height: float = 2.8, sharey: bool = True):
    """A figure with one column per run (its law and calibration on top) and ``rows`` rows."""
    plt = pyplot()
    n = len(analyses)
    fig, axes = plt.subplots(rows, n, figsize=(4.6 * n + 0.6, height * rows + 0.5), squeeze=False,
                             sharey="row" if sharey else False, layout="constrained")
    fig.suptitle(title, fontsize=10)
    for j, a in enumerate(analyses):
        axes[0, j].set_title(f"{a.law.replace('_', ' ')} ({a.run.calibration})", fontsize=9)
    return fig, axes


def phase_line(ax: Any, a: RunAnalysis) -> None:
    """A dotted line where the secondary task starts."""
    sec = a.rec.iteration[a.rec.phase == int(Phase.SECONDARY)]
    if sec.size:
        ax.axvline(sec[0], color="0.6", lw=0.8, ls=":")


def time_axis(ax: Any, a: RunAnalysis, first: bool, ylabel: str, grid_which: str = "major") -> None:
    """The common dress of a panel over iterations: phase change, grid, labels (y on the left only)."""
    phase_line(ax, a)
    ax.grid(True, lw=0.3, which=grid_which)
    ax.tick_params(labelsize=7)
    ax.set_xlabel("iteration", fontsize=8)
    if first:
        ax.set_ylabel(ylabel, fontsize=8)
