"""The viewer layout: the paper's figures (section 4) as a Rerun blueprint.

One tab per run (the law's dashboard): both camera images with the centroid, the desired
point and a trail; the image-plane trajectories (fig. 4); the 3D scene; the four errors
(fig. 5/8), translation (fig. 6/9) and rotation velocities with W_z drawn thick (fig. 7/10);
singular values and ranks of L_st / L_sm, kernel components of the twist; events.
With two runs or more a first tab, "compare", puts them side by side as the paper does
(stacked mono left, real stereo right) plus one plot of W_z for all runs.
"""

from __future__ import annotations

from dataclasses import dataclass

import rerun.blueprint as rrb

from .layout import L_NAME, SIM_TIME, STEP


@dataclass(frozen=True)
class RunView:
    """What the blueprint needs to know of one run."""

    root: str
    law: str
    image_sizes: tuple[tuple[int, int], tuple[int, int]] = ((640, 480), (640, 480))  # (w, h) left, right
    analysis: bool = False  # recomputed series under /<root>/series/analysis


def _up_to_cursor() -> list[rrb.VisibleTimeRange]:
    """Everything from the start to the time cursor, on both timelines: a trajectory that
    grows as the cursor moves."""
    return [rrb.VisibleTimeRange(tl, start=rrb.TimeRangeBoundary.infinite(),
                                 end=rrb.TimeRangeBoundary.cursor_relative()) for tl in (STEP, SIM_TIME)]


def _camera(run: RunView, side: str) -> rrb.Spatial2DView:
    w, h = run.image_sizes[0 if side == "left" else 1]
    return rrb.Spatial2DView(origin=f"/{run.root}/camera/{side}", name=f"{side} camera",
                             visual_bounds=rrb.VisualBounds2D(x_range=[0, w], y_range=[0, h]))


def _image_plane(run: RunView) -> rrb.Spatial2DView:
    # no fixed bounds: the trajectories span tens of pixels, the image hundreds
    return rrb.Spatial2DView(origin=f"/{run.root}/image_plane", name=f"{run.root}: image-plane trajectories",
                             time_ranges=_up_to_cursor())


def _series(run: RunView, path: str, name: str, contents: list[str] | None = None) -> rrb.TimeSeriesView:
    origin = f"/{run.root}/series/{path}"
    return rrb.TimeSeriesView(origin=origin, name=name, contents=contents or "$origin/**",
                              plot_legend=rrb.Corner2D.RightTop)


def _rotation(run: RunView) -> rrb.TimeSeriesView:
    return _series(run, "velocity", f"{run.root}: rotation velocities (rad/s)", ["+ $origin/rotation", "+ $origin/W_z"])


def run_tab(run: RunView) -> rrb.Container:
    """The dashboard of one run."""
    top = rrb.Horizontal(_camera(run, "left"), _camera(run, "right"), _image_plane(run),
                         rrb.Spatial3DView(origin=f"/{run.root}/world", name="3D: rig, cameras, object"),
                         column_shares=[1, 1, 1, 1.3])
    middle = rrb.Horizontal(_series(run, "error", "errors s - s* (px)"),
                            _series(run, "velocity/translation", "translation velocities (m/s)"),
                            _rotation(run))
    lname = L_NAME.get(run.law, "L")
    bottom_views: list[rrb.View] = [_series(run, "singular_values", f"singular values of {lname}"),
                    _series(run, "rank", "ranks"),
                    _series(run, "kernel/v_ker", "twist: component in ker W"),
                    _series(run, "kernel/norm", "|v_ker|, |v_range|")]
    bottom_views.append(rrb.TextLogView(origin=f"/{run.root}/events", name="events"))
    rows = [top, middle, rrb.Horizontal(*bottom_views)]
    if run.analysis:  # recomputed offline from the features and the calibration (vslog_analysis.recompute)
        rows.append(rrb.Horizontal(
            _series(run, "analysis", "recomputed: singular values of L_st, L_sm",
                    ["+ $origin/sv_L_st", "+ $origin/sv_L_sm"]),
            _series(run, "analysis/rank", "recomputed: ranks"),
            _series(run, "analysis/kernel_eq6", "recomputed: twist in ker L_st, eq. 6 basis"),
            _series(run, "analysis/angle_ker_L_st_eq6_deg", "recomputed: angles ker L_st vs eq. 6 (deg)")))
    return rrb.Vertical(*rows, row_shares=[1.3, 1, 1, 1][:len(rows)], name=run.root)


def compare_tab(runs: list[RunView]) -> rrb.Container:
    """The runs side by side, one column each, rows as the paper's figures 3-10."""
    columns = [rrb.Vertical(_series(r, "features", f"{r.root}: sensor signals s (px)"),
                            _image_plane(r),
                            _series(r, "error", f"{r.root}: errors (px)"),
                            _series(r, "velocity/translation", f"{r.root}: translation (m/s)"),
                            _rotation(r), name=r.root) for r in runs]
    wz = rrb.TimeSeriesView(origin="/", name="W_z, all runs (rad/s)",
                            contents=[f"+ /{r.root}/series/velocity/W_z" for r in runs],
                            plot_legend=rrb.Corner2D.RightTop)
    return rrb.Vertical(rrb.Horizontal(*columns), wz, row_shares=[4, 1], name="compare")


def make_blueprint(runs: list[RunView], active_tab: int | str = 0) -> rrb.Blueprint:
    """The blueprint for one or more runs (one entity root each); ``active_tab``: index or name
    ("compare", or a run's root)."""
    if not runs:
        raise ValueError("make_blueprint needs at least one run")
    tabs = ([compare_tab(runs)] if len(runs) > 1 else []) + [run_tab(r) for r in runs]
    if isinstance(active_tab, str):  # Rerun 0.41 finds a tab by name only among views, not containers
        names = (["compare"] if len(runs) > 1 else []) + [r.root for r in runs]
        if active_tab not in names:
            raise ValueError(f"no tab {active_tab!r} (tabs: {', '.join(names)})")
        active_tab = names.index(active_tab)
    # side panels collapsed: the figures get the room; the time panel stays (scrubbing is the
    # point), following the data: a replay opens on the whole run, a live stream on its last step
    return rrb.Blueprint(rrb.Tabs(*tabs, active_tab=active_tab), rrb.BlueprintPanel(state="collapsed"),
                         rrb.SelectionPanel(state="collapsed"),
                         rrb.TimePanel(timeline=STEP, state="collapsed", play_state="following"))
