"""Every line of the viewer can be told apart: colours and names read back from the saved .rrd
(Rerun's own reader), legends and y ranges from the blueprint that travels with it."""

from __future__ import annotations

import numpy as np
import pytest
import rerun.blueprint as rrb
from hypothesis import given
from hypothesis import strategies as st

from vslog.log import McapSink, read_run
from vslog.scenario import load_scenario
from vslog.viewer import palette
from vslog.viewer.blueprint import make_blueprint
from vslog.viewer.layout import value_range
from vslog.viewer.record import run_view
from vslog.viewer.replay import load_run, recompute_run, replay_runs, y_ranges
from vslog.viewer.rrd import read_rrd
from vslog_sim.experiment import ExperimentConfig, run_experiment
from vslog_sim.kinematic import KinematicBackend

LAWS = ("stacked_mono", "real_stereo")


@pytest.fixture(scope="module")
def replay(tmp_path_factory):
    """Both laws (kinematic, rough, short), replayed into one .rrd; the blueprint the replay made."""
    d = tmp_path_factory.mktemp("style")
    scenario = load_scenario("rough")
    paths = []
    for law in LAWS:
        paths.append(d / f"{law}.mcap")
        run_experiment(KinematicBackend(scenario), scenario, ExperimentConfig(law=law, positioning_steps=60,
                                                                              secondary_steps=60),
                       [McapSink(paths[-1])])
    replay_runs(paths, "save", save_path=d / "both.rrd")
    runs = [load_run(p) for p in paths]
    views = [run_view(r.law, r.law, dict(r.metadata), analysis=True, y_ranges=y_ranges(r, recompute_run(r)))
             for r in runs]
    return {"rrd": read_rrd(d / "both.rrd"), "blueprint": make_blueprint(views), "runs": [read_run(p) for p in paths]}


def rgb(packed: int) -> tuple[int, int, int]:
    """Rerun's 0xRRGGBBAA colour as (r, g, b)."""
    return (packed >> 24) & 255, (packed >> 16) & 255, (packed >> 8) & 255


def lines(rrd, path: str) -> list[tuple[str, tuple[int, int, int]]]:
    """(name, colour) of each line of a series entity, as saved."""
    st_ = rrd[path].static
    names, colors = st_["SeriesLines:names"], [rgb(c) for c in st_["SeriesLines:colors"]]
    assert len(names) == len(colors), path
    return list(zip(names, colors, strict=True))


def series_entities(rrd) -> list[str]:
    return sorted(p for p, e in rrd.entities.items() if "Scalars" in e.archetypes)


def time_series_views(container) -> list[rrb.TimeSeriesView]:
    out = []
    for c in container.contents:
        if isinstance(c, rrb.TimeSeriesView):
            out.append(c)
        elif hasattr(c, "contents") and not isinstance(c, rrb.View):
            out.extend(time_series_views(c))
    return out


def tabs(blueprint) -> dict[str, list[rrb.TimeSeriesView]]:
    return {t.name: time_series_views(t) for t in blueprint.root_container.contents}


def entities_of(view: rrb.TimeSeriesView, rrd) -> list[str]:
    """The series entities a view shows (its contents: ``$origin/**`` or ``+ $origin/x`` / ``+ /x``)."""
    origin = str(view.origin)
    exprs = [str(e) for e in (view.contents if isinstance(view.contents, list) else [view.contents])]
    out = []
    for e in exprs:
        e = e.removeprefix("+ ").replace("$origin", origin)
        if e.endswith("/**"):
            base = e[:-3]
            out += [p for p in series_entities(rrd) if p == base or p.startswith(base + "/")]
        else:
            out.append(e)
    return out


def test_every_series_has_a_colour_and_a_name_per_line(replay) -> None:
    rrd = replay["rrd"]
    for path in series_entities(rrd):
        _, values = rrd[path].values("Scalars:scalars")
        named = lines(rrd, path)
        assert len(named) == len(values[0]), path
        assert len({n for n, _ in named}) == len(named), f"{path}: two lines share a name"


def test_the_same_signal_has_the_same_colour_everywhere(replay) -> None:
    rrd = replay["rrd"]
    seen: dict[str, tuple[int, int, int]] = {}
    for path in series_entities(rrd):
        for name, color in lines(rrd, path):
            assert seen.setdefault(name, color) == color, f"{name}: {color} in {path}, {seen[name]} elsewhere"
    assert seen["T_x"] != seen["T_y"] and seen["rank L_sm"] != seen["rank W"] and seen["rank L_st"] != seen["rank W"]
    # both columns of the compare tab draw a signal alike: the law is the column, not the colour
    for path in series_entities(rrd):
        if path.startswith("/stacked_mono/series/") and "compare" not in path and "rank" not in path:
            other = path.replace("/stacked_mono/", "/real_stereo/")
            if "singular_values" not in path:  # sigma_i(L_sm) vs sigma_i(L_st): different signals
                assert lines(rrd, path) == lines(rrd, other), path


def test_every_plot_tells_its_lines_apart_and_shows_them_all_in_its_legend(replay) -> None:
    rrd = replay["rrd"]
    n_views = 0
    for tab, views in tabs(replay["blueprint"]).items():
        for view in views:
            named = [nc for p in entities_of(view, rrd) for nc in lines(rrd, p)]
            assert named, f"{tab}/{view.name}: no series"
            assert len({c for _, c in named}) == len(named), f"{tab}/{view.name}: two lines share a colour {named}"
            assert len({n for n, _ in named}) == len(named), f"{tab}/{view.name}: two lines share a name"
            legend = view.properties["PlotLegend"]
            assert legend.visible is not None and bool(legend.visible.as_arrow_array()[0].as_py()), view.name
            n_views += 1
    assert n_views >= 20
    wz = next(v for v in tabs(replay["blueprint"])["compare"] if v.name == "W_z, all runs (rad/s)")
    assert [n for p in entities_of(wz, rrd) for n, _ in lines(rrd, p)] == ["W_z stacked_mono", "W_z real_stereo"]


def axis_range(view: rrb.TimeSeriesView) -> tuple[float, float]:
    lo, hi = view.properties["ScalarAxis"].range.as_arrow_array()[0].as_py()
    return lo, hi


def test_every_y_axis_spans_its_data_and_the_columns_share_a_scale(replay) -> None:
    rrd = replay["rrd"]
    for tab, views in tabs(replay["blueprint"]).items():
        for view in views:
            lo, hi = axis_range(view)
            assert hi > lo, view.name
            for p in entities_of(view, rrd):
                v = np.array(rrd[p].values("Scalars:scalars")[1], dtype=float)
                v = v[np.isfinite(v)]
                assert lo <= v.min() and v.max() <= hi, f"{tab}/{view.name}: {p} outside [{lo}, {hi}]"
            if "rank" in str(view.origin):
                assert (lo, hi) == (-0.25, 6.25)  # the whole range of a rank of 6 columns
    compare = {v.name: axis_range(v) for v in tabs(replay["blueprint"])["compare"]}
    for title in ("sensor signals s (px)", "errors (px)", "translation (m/s)", "rotation velocities (rad/s)"):
        assert compare[f"stacked_mono: {title}"] == compare[f"real_stereo: {title}"], title


@given(st.lists(st.floats(-1e6, 1e6), min_size=1, max_size=50), st.floats(1e-6, 10.0))
def test_value_range_holds_the_values_and_at_least_the_minimum_span(values, min_span) -> None:
    lo, hi = value_range(np.array(values), min_span)
    assert lo <= min(values) and max(values) <= hi
    assert hi - lo >= min_span - 4 * np.finfo(float).eps * max(abs(lo), abs(hi))  # up to the endpoints' rounding


def test_a_constant_series_gets_a_span_around_its_value() -> None:
    assert value_range(np.zeros(10), 2.0) == (-1.0, 1.0)
    assert value_range(np.array([np.nan, 3.0, np.inf]), 1.0) == (2.5, 3.5)
    assert value_range(np.array([np.nan]), 1.0) is None


def test_every_signal_name_of_the_layout_has_a_colour() -> None:
    from vslog.viewer.layout import series_for
    from vslog.viewer.replay import ANALYSIS_SERIES

    for law in (*LAWS, "other_law"):
        for s in series_for(law):
            assert len(s.line_colors()) == len(s.names)
    for a in ANALYSIS_SERIES:
        assert [palette.color(n) for n in a.names]
    assert palette.run_color("stacked_mono", "stacked_mono") != palette.run_color("real_stereo", "real_stereo")
    assert palette.run_color("real_stereo_a", "real_stereo") == palette.run_color("real_stereo_a", "real_stereo")
