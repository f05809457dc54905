"""The report's figures can be read: legends beside the curves, Fig. 4 zoomed to the data with
the whole image outlined, the singular values on a log scale with one panel per matrix (the
matplotlib figures themselves, before they become PNGs)."""

from __future__ import annotations

import numpy as np
import pytest

from vslog_analysis import analyze
from vslog_analysis.figures import fig_errors, fig_features, fig_image_trajectories, fig_singular_values, order_runs
from vslog_sim.experiment import ExperimentConfig, run_experiment

from .test_analysis_claims import kinematic_run


@pytest.fixture(scope="module")
def runs():
    return order_runs([analyze(kinematic_run(law)) for law in ("stacked_mono", "real_stereo")])


def _drawn(fig):
    fig.canvas.draw()
    return fig.canvas.get_renderer()


def _main_axes(fig):
    return [ax for ax in fig.axes if ax.get_label() != "inset_axes" and ax.get_subplotspec() is not None]


def _legends_clear_of_the_panels(fig) -> None:
    r = _drawn(fig)
    legends = [leg for ax in fig.axes if (leg := ax.get_legend()) is not None]
    assert legends
    for leg in legends:
        box = leg.get_window_extent(r)
        for ax in _main_axes(fig):
            assert not box.overlaps(ax.get_window_extent(r)), f"a legend covers the panel {ax.get_title()!r}"


def test_the_legends_of_figs_3_and_8_are_beside_the_curves(runs) -> None:
    from vslog.step import Phase

    for fig in (fig_features(runs), fig_errors(runs, Phase.SECONDARY, 8)):
        _legends_clear_of_the_panels(fig)


def test_fig4_is_zoomed_to_the_data_and_outlines_the_whole_image(runs) -> None:
    from matplotlib.patches import Rectangle

    fig = fig_image_trajectories(runs)
    _drawn(fig)
    _legends_clear_of_the_panels(fig)
    for a, ax in zip(runs, _main_axes(fig), strict=True):
        s = a.run.arrays["s"]
        u = np.concatenate([s[:, 0], s[:, 2]])
        v = np.concatenate([s[:, 1], s[:, 3]])
        (x0, x1), (y1, y0) = ax.get_xlim(), ax.get_ylim()  # y inverted: v down
        assert y0 < y1 and x0 <= u.min() and u.max() <= x1 and y0 <= v.min() and v.max() <= y1
        rig = a.run.nominal_rig
        # zoomed: the data fill a good part of the panel, far less than the 640 px image
        assert (x1 - x0) < 0.5 * rig.width
        assert (u.max() - u.min()) > 0.5 * (x1 - x0) or (v.max() - v.min()) > 0.5 * (y1 - y0)
        (inset,) = ax.child_axes
        frames = [p for p in inset.patches if isinstance(p, Rectangle) and not p.get_fill()]
        assert [(p.get_width(), p.get_height()) for p in frames] == [(rig.width, rig.height)]


def test_the_singular_values_have_a_log_panel_per_matrix(runs) -> None:
    fig = fig_singular_values(runs)
    axes = _main_axes(fig)
    assert len(axes) == 2 * len(runs)
    assert all(ax.get_yscale() == "log" for ax in axes)
    labels = sorted({ax.get_ylabel() for ax in axes} - {""})
    assert labels == ["sigma(L_sm)", "sigma(L_st)"]
    for ax in axes:  # four singular values and the rank threshold in each panel, nothing else
        assert len(ax.get_lines()) == 5 + 1  # + the phase-change line
    _legends_clear_of_the_panels(fig)


def test_a_run_with_nothing_to_draw_in_fig4_still_draws() -> None:
    from vslog.scenario import load_scenario
    from vslog_analysis import RunData
    from vslog_sim.kinematic import KinematicBackend

    sc = load_scenario("ideal")
    res = run_experiment(KinematicBackend(sc), sc, ExperimentConfig(law="real_stereo", positioning_steps=3,
                                                                    secondary_steps=0))
    a = analyze(RunData.from_result(res))
    fig = fig_image_trajectories([a])
    _drawn(fig)
    (ax,) = _main_axes(fig)
    lo, hi = ax.get_xlim()
    assert hi - lo >= 10.0  # a short run still gets a readable zoom
