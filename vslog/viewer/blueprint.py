"""The viewer layout: the paper's figures (section 4) as a Rerun blueprint.

One tab per run (the law's dashboard): both camera images with the centroid, the desired
point and a trail; the image-plane trajectories (fig. 4); the 3D scene; the four errors
(fig. 5/8), translation (fig. 6/9) and rotation velocities with W_z drawn thick (fig. 7/10);
singular values and ranks of L_st / L_sm, kernel components of the twist; events.
With two runs a first tab, "compare", puts them side by side as the paper does (stacked mono
left, real stereo right) plus, on the right, one plot of W_z for all runs. With three runs or
more (or ``--overlay``) a first tab, "overlay", plots each overlaid field for every run, one line
and colour per run, beside the rigs' trajectories of every run in one 3D view. Every
line has its signal's colour (:mod:`vslog.viewer.palette`), every plot a legend of all its lines
and a y range over its data (the same in both columns of the compare tab).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import rerun.blueprint as rrb

from .layout import L_NAME, SIM_TIME, STEP, union_range

if TYPE_CHECKING:
    from .overlay import Overlay


@dataclass(frozen=True)
class RunView:
    """What the blueprint needs to know of one run.

    Attributes:
        root: the run's entity root.
        law: the run's law.
        image_sizes: (w, h) of each camera, px.
        cameras: (entity, index, frame) of each camera: a stereo rig's left and right, or a rig's
            N cameras.
        principal_points: (cx, cy) of each camera, px (None: the centre).
        analysis: whether the run has recomputed series, under ``/<root>/series/analysis``.
        y_ranges: series path (under ``/<root>/series``) -> y axis range; a path without one is
            scaled by the viewer.
    """

    root: str
    law: str
    image_sizes: tuple[tuple[int, int], ...] = ((640, 480), (640, 480))  # (w, h) of each camera
    # (entity, index, frame) of each camera: a stereo rig's left and right, or a rig's N cameras
    cameras: tuple[tuple[str, int, str], ...] = (("left", 0, "l"), ("right", 1, "r"))
    principal_points: tuple[tuple[float, float] | None, ...] = (None, None)  # (cx, cy) of each; None: the centre
    analysis: bool = False  # recomputed series under /<root>/series/analysis
    y_ranges: Mapping[str, tuple[float, float]] = field(default_factory=dict)


def _legend() -> rrb.PlotLegend:
    return rrb.PlotLegend(corner=rrb.Corner2D.RightTop, visible=True)


def _up_to_cursor() -> list[rrb.VisibleTimeRange]:
    """Everything from the start to the time cursor, on both timelines: a trajectory that
    grows as the cursor moves."""
    return [rrb.VisibleTimeRange(tl, start=rrb.TimeRangeBoundary.infinite(),
                                 end=rrb.TimeRangeBoundary.cursor_relative()) for tl in (STEP, SIM_TIME)]


def _camera(run: RunView, side: str, index: int) -> rrb.Spatial2DView:
    w, h = run.image_sizes[index]
    return rrb.Spatial2DView(origin=f"/{run.root}/camera/{side}", name=f"{side} camera",
                             visual_bounds=rrb.VisualBounds2D(x_range=[0, w], y_range=[0, h]))


def _image_plane(run: RunView) -> rrb.Spatial2DView:
    # no fixed bounds: the trajectories span tens of pixels, the image hundreds
    return rrb.Spatial2DView(origin=f"/{run.root}/image_plane", name=f"{run.root}: image-plane trajectories",
                             time_ranges=_up_to_cursor())


def _series(run: RunView, path: str, name: str, contents: list[str] | None = None,
            ranges: list[str] | None = None) -> rrb.TimeSeriesView:
    """A plot of ``/<root>/series/<path>``.

    Args:
        run: the run.
        path: the series path.
        name: the plot's title.
        contents: the entities plotted, under it (None: all of them).
        ranges: the series paths whose y ranges the plot's holds (None: ``path``).
    """
    origin = f"/{run.root}/series/{path}"
    y = union_range(run.y_ranges.get(p) for p in (ranges or [path]))
    return rrb.TimeSeriesView(origin=origin, name=name, contents=contents or "$origin/**", plot_legend=_legend(),
                              axis_y=rrb.ScalarAxis(range=y) if y is not None else None)


def _rotation(run: RunView) -> rrb.TimeSeriesView:
    return _series(run, "velocity", f"{run.root}: rotation velocities (rad/s)",
                   ["+ $origin/rotation", "+ $origin/W_z"], ranges=["velocity/rotation", "velocity/W_z"])


def run_tab(run: RunView) -> rrb.Container:
    """The dashboard of one run."""
    cams = [_camera(run, side, i) for side, i, _ in run.cameras]
    top = rrb.Horizontal(*cams, _image_plane(run),
                         rrb.Spatial3DView(origin=f"/{run.root}/world", name="3D: rig, cameras, object"),
                         column_shares=[1] * (len(cams) + 1) + [1.3])
    middle = rrb.Horizontal(_series(run, "error", "errors s - s* (px)"),
                            _series(run, "velocity/translation", "translation velocities (m/s)"),
                            _rotation(run))
    lname = L_NAME.get(run.law, "L")
    bottom_views: list[rrb.View] = [_series(run, "singular_values", f"singular values of {lname}"),
                                    _series(run, "rank", "ranks"),
                                    _series(run, "kernel/v_ker", "twist: component in ker W"),
                                    _series(run, "kernel/norm", "|v_ker|, |v_range|")]
    bottom_views.append(rrb.TextLogView(origin=f"/{run.root}/events", name="events"))
    return rrb.Vertical(top, middle, rrb.Horizontal(*bottom_views), row_shares=[1.3, 1, 1], name=run.root)


def analysis_tab(run: RunView) -> rrb.Container:
    """The series recomputed offline from the features and the calibration
    (``vslog_analysis.recompute``), a tab of their own: room for the legend of 8 singular values."""
    return rrb.Grid(
        _series(run, "analysis", "recomputed: singular values of L_st, L_sm",
                ["+ $origin/sv_L_st", "+ $origin/sv_L_sm"], ranges=["analysis/sv_L_st", "analysis/sv_L_sm"]),
        _series(run, "analysis/rank", "recomputed: ranks"),
        _series(run, "analysis/kernel_eq6", "recomputed: twist in ker L_st, eq. 6 basis"),
        _series(run, "analysis/angle_ker_L_st_eq6_deg", "recomputed: angles ker L_st vs eq. 6 (deg)"),
        grid_columns=2, name=f"{run.root}: recomputed")


def compare_tab(runs: list[RunView]) -> rrb.Container:
    """The runs side by side, one column each, rows as the paper's figures 3-10; every row on
    one y scale across the columns (the paper's side-by-side figures)."""
    paths = sorted({p for r in runs for p in r.y_ranges})
    shared = {p: y for p in paths if (y := union_range(r.y_ranges.get(p) for r in runs)) is not None}
    same = [replace(r, y_ranges=shared) for r in runs]
    # s and its image-plane trajectories share a row, and W_z of every run is a column of its
    # own: four rows of plots, tall enough for a legend of four entries and labelled y ticks
    columns = [rrb.Vertical(rrb.Horizontal(_series(r, "features", f"{r.root}: sensor signals s (px)"),
                                           _image_plane(r)),
                            _series(r, "error", f"{r.root}: errors (px)"),
                            _series(r, "velocity/translation", f"{r.root}: translation (m/s)"),
                            _rotation(r), name=r.root) for r in same]
    y = shared.get("compare/W_z")
    wz = rrb.TimeSeriesView(origin="/", name="W_z, all runs (rad/s)",
                            contents=[f"+ /{r.root}/series/compare/W_z" for r in runs], plot_legend=_legend(),
                            axis_y=rrb.ScalarAxis(range=y) if y is not None else None)
    return rrb.Horizontal(*columns, wz, column_shares=[2] * len(columns) + [1], name="compare")


def overlay_tab(ov: Overlay) -> rrb.Container:
    """Each overlaid field of every run that has it, one line per run (named and coloured by the
    run), on one y range; the rigs' trajectories of every run in one 3D view."""
    from .overlay import overlay_path

    plots = [rrb.TimeSeriesView(origin="/", name=f"{name}, all runs",
                                contents=[f"+ {overlay_path(r, name)}" for r in ov.roots.get(name, [])],
                                plot_legend=_legend(),
                                axis_y=rrb.ScalarAxis(range=ov.y_ranges[name]) if name in ov.y_ranges else None)
             for name in ov.fields]
    views: list[rrb.View | rrb.Container] = [rrb.Vertical(*plots) if len(plots) > 1 else plots[0]]
    if ov.trajectories:
        views.append(rrb.Spatial3DView(origin="/", name="rig trajectories, all runs",
                                       contents=[f"+ /{r}/world/trajectory" for r in ov.trajectories]
                                       + [f"+ /{r}/world/object" for r in ov.trajectories[:1]]))
    return rrb.Horizontal(*views, column_shares=[2, 1][:len(views)], name="overlay")


def make_blueprint(runs: list[RunView], active_tab: int | str = 0, overlay: Overlay | None = None) -> rrb.Blueprint:
    """The blueprint for one or more runs (one entity root each); the compare tab is made for two runs.

    Args:
        runs: the runs, at least one.
        active_tab: the tab shown first, by index or name ("overlay", "compare", or a run's root).
        overlay: the fields overlaid across the runs, in a first tab (None: no such tab).

    Raises:
        ValueError: no run, or no tab of that name.
    """
    if not runs:
        raise ValueError("make_blueprint needs at least one run")
    tabs = [overlay_tab(overlay)] if overlay is not None else []
    names = ["overlay"] if overlay is not None else []
    if len(runs) == 2:
        tabs.append(compare_tab(runs))
        names.append("compare")
    for r in runs:
        tabs.append(run_tab(r))
        names.append(r.root)
        if r.analysis:
            tabs.append(analysis_tab(r))
            names.append(f"{r.root}: recomputed")
    if isinstance(active_tab, str):  # Rerun 0.41 finds a tab by name only among views, not containers
        if active_tab not in names:
            raise ValueError(f"no tab {active_tab!r} (tabs: {', '.join(names)})")
        active_tab = names.index(active_tab)
    # side panels collapsed: the figures get the room; the time panel stays (scrubbing is the
    # point), following the data: a replay opens on the whole run, a live stream on its last step
    return rrb.Blueprint(rrb.Tabs(*tabs, active_tab=active_tab), rrb.BlueprintPanel(state="collapsed"),
                         rrb.SelectionPanel(state="collapsed"),
                         rrb.TimePanel(timeline=STEP, state="collapsed", play_state="following"))
