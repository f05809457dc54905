"""The streamed run summary against the same numbers computed from the whole run at once."""

from __future__ import annotations

import numpy as np
import pytest

from vslog.scenario import load_scenario
from vslog.step import Phase
from vslog_sim.experiment import ExperimentConfig, run_experiment
from vslog_sim.kinematic import KinematicBackend


@pytest.fixture(scope="module")
def run():
    sc = load_scenario("rough")
    return run_experiment(KinematicBackend(sc), sc, ExperimentConfig(law="stacked_mono", secondary_steps=250))


def test_summary_numbers_are_those_of_the_whole_run(run):
    for phase in Phase:
        sel = [s for s in run.steps if s.phase == phase and s.valid]
        err = np.array([s.s - s.s_star for s in sel])
        wz = np.abs(np.array([s.v_cmd[5] for s in sel]))
        got = run.summary[phase.label]
        assert got["steps"] == len(sel)
        np.testing.assert_array_equal(got["final_error_px"], err[-1])
        assert got["roll_rate_rad_s_mean_abs"] == pytest.approx(wz.mean(), rel=1e-12)
        assert got["roll_rate_rad_s_last_100"] == pytest.approx(wz[-100:].mean(), rel=1e-12)
        assert got["error_px_rms"] == pytest.approx(np.sqrt(np.mean(err**2)), rel=1e-12)
    assert run.summary["steps"] == len(run.steps) == 550
    assert run.summary["real_time_factor"] == pytest.approx(550 / 30 / run.loop_s)


def test_without_keep_steps_nothing_is_kept_and_the_summary_is_the_same(run):
    sc = load_scenario("rough")
    lean = run_experiment(KinematicBackend(sc), sc, ExperimentConfig(law="stacked_mono", secondary_steps=250),
                          keep_steps=False)
    assert lean.steps == [] and lean.memory.observations == []
    for phase in Phase:
        assert lean.summary[phase.label] == run.summary[phase.label]
