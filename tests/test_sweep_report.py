"""The sweep report's first-order prediction of stacked mono's steady roll (docs/theory.md)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vslog.model import StereoRig
from vslog.scenario import load_scenario
from vslog_analysis import analyze
from vslog_analysis.sweep_report import roll_per_disparity, vertical_disparity_at_goal
from vslog_sim.experiment import ExperimentConfig
from vslog_sim.kinematic_batch import BatchRun, run_batch
from vslog_sim.sweep_tasks import batch_run_data


@settings(max_examples=40, deadline=None)
@given(fu=st.floats(200, 800), ratio=st.floats(0.5, 2.0), baseline=st.floats(0.05, 0.3),
       u_l=st.floats(5, 150), d=st.floats(20, 150), lam=st.floats(0.1, 5.0))
def test_general_form_equals_the_closed_form_on_the_horizontal_line(fu, ratio, baseline, u_l, d, lam):
    rig = StereoRig(fu=fu, fv=fu * ratio, baseline=baseline)
    c = roll_per_disparity(rig, [u_l, 0.0, u_l - d, 0.0], lam)
    assert c == pytest.approx(lam * fu / (fu * ratio * d), rel=1e-8)


def test_the_prediction_matches_kinematic_runs_for_small_disparities():
    ideal = load_scenario("ideal")
    cfg = ExperimentConfig(law="stacked_mono", positioning_steps=300, secondary_steps=0)
    worlds = []
    for dy, tilt in ((0.002, 0.0), (0.0, -0.25), (0.004, -0.5), (-0.003, 0.2)):
        true = StereoRig.perturbed(ideal.nominal, right_offset_m=(0.0, dy, 0.0), right_rotation_deg=(tilt, 0.0, 0.0))
        worlds.append(replace(ideal, true=true))
    batch = run_batch([BatchRun(sc, cfg) for sc in worlds])
    c = roll_per_disparity(ideal.nominal, cfg.s_star, cfg.lam)
    for b, sc in enumerate(worlds):
        delta = vertical_disparity_at_goal(sc.true, sc.nominal, cfg.s_star)
        run = batch_run_data(batch, b)
        measured = analyze(run).json["phases"]["positioning"]["roll_rate_rad_s_last_100"]
        assert 1.5 < abs(delta) < 9.0
        assert measured == pytest.approx(abs(c * delta), rel=0.05), (delta, measured)
    # and no disparity, no roll
    assert vertical_disparity_at_goal(ideal.true, ideal.nominal, cfg.s_star) == pytest.approx(0.0, abs=1e-9)
    assert np.isfinite(c)


def test_monte_carlo_draws_are_binned_not_joined_and_grid_values_are_grouped():
    """Against a Monte Carlo parameter the median is taken over quantile bins of it (a median per
    distinct draw would be each draw itself, joined into a zigzag); against a grid axis, per value."""
    from vslog_analysis.sweep_report import MC_BINS, MIN_PER_BIN, _band

    rng = np.random.default_rng(0)
    x = rng.normal(size=400)
    y = x**2 + rng.normal(scale=0.01, size=400)
    xs, med, lo, hi = _band(x, y, continuous=True)
    assert xs.size == MC_BINS and np.all(np.diff(xs) > 0) and np.all((lo <= med) & (med <= hi))
    assert np.allclose(med, xs**2, atol=0.3)  # the binned median follows the trend, not the noise
    assert _band(x[: 2 * MIN_PER_BIN], y[: 2 * MIN_PER_BIN], continuous=True)[0].size == 2
    grid = np.repeat([0.0, 1.0, 2.0], 10)
    xs, med, _, _ = _band(grid, grid * 3, continuous=False)
    assert xs.tolist() == [0.0, 1.0, 2.0] and med.tolist() == [0.0, 3.0, 6.0]


def test_distribution_bins_follow_the_data():
    """Histogram bins are shared by the laws, span the data (not numpy's +-0.5 around a constant),
    and are logarithmic for positive values over more than two decades."""
    from vslog_analysis.sweep_report import _hist_bins

    bins, log = _hist_bins(np.array([1e-6, 3e-4, 0.02, 0.09]))
    assert log and bins[0] == 1e-6 and bins[-1] == pytest.approx(0.09)
    bins, log = _hist_bins(np.array([0.0, 0.0, 0.0]))
    assert not log and bins[-1] - bins[0] < 1e-9
    bins, log = _hist_bins(np.array([0.5, 1.0, 4.0]))
    assert not log and (bins[0], bins[-1]) == (0.5, 4.0)
