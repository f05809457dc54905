"""A sweep whose runs start from an experiment file (``[run] experiment = ...``): the
experiment's settings under the sweep's own, its rig and poses in every run."""

from __future__ import annotations

import pytest

from vslog.errors import BadInput
from vslog.experiment_file import ExperimentError, parse_experiment
from vslog.sweep import parse_sweep, sweep_text
from vslog_sim.sweep_tasks import run_kinematic_batch


def _sweep(**run) -> str:
    """The ViSP experiment swept over the gain, with ``run``'s options of the sweep's own."""
    return sweep_text({"experiment": "visp-4pts", **run}, {"run.gain": [0.5, 0.6]})


def test_the_experiments_settings_are_the_base_the_sweeps_own_win():
    spec = parse_sweep(_sweep(interaction="mean"))
    runs = list(spec.runs())
    assert [r.law for r in runs] == ["ibvs", "ibvs"]
    o = runs[0].options
    assert (o["experiment"], o["period"], o["stop_sumsq"], o["depth"]) == ("visp-4pts", 0.04, 1e-4, "true")
    assert o["interaction"] == "mean"  # the sweep's [run] over the experiment's "current"
    assert "camera" in runs[0].scenario and runs[0].scenario["camera"][0]["fu"] == 800.0


def test_the_runs_are_the_experiments_runs():
    """gain 0.5 is ViSP's tutorial: 191 iterations, as `vslog run --experiment visp-4pts`."""
    rows, _ = run_kinematic_batch(list(parse_sweep(_sweep()).runs()))
    assert [r["status"] for r in rows] == ["ok", "ok"]
    by_gain = {r["run.gain"]: r for r in rows}
    assert by_gain[0.5]["convergence.iterations"] == 191
    assert by_gain[0.6]["convergence.iterations"] < 191
    assert by_gain[0.5]["rig.cameras"] == 1


def test_bad_experiments_are_one_line():
    with pytest.raises(BadInput, match="run.experiment: experiment 'nosuch': not one of"):
        parse_sweep('[run]\nexperiment = "nosuch"\n')
    with pytest.raises(ExperimentError, match="unknown key 'run.experiment'"):
        parse_experiment('[run]\nexperiment = "paper"\n', "x.toml")
