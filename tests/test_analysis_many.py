"""analyze_many (one recomputation for the runs sharing a model) gives analyze's numbers, run by run:
every key of the report JSON, on batches with noise, several seeds, both laws, runs that stop early
(so a group holds runs of different lengths) and runs of different models mixed in one call."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from vslog.scenario import load_scenario
from vslog_analysis import analyze, analyze_many, recompute, recompute_many
from vslog_sim.experiment import ExperimentConfig
from vslog_sim.kinematic_batch import BatchRun, run_batch
from vslog_sim.sweep_runner import batch_run_data, flatten

from .test_sweep_batch import _perturbed

RTOL = 1e-9


def _batch_runs(options: dict, noise=(0.0, 0.7, 3.0)):
    cfg = ExperimentConfig(positioning_steps=80, secondary_steps=120, **options)
    worlds = [load_scenario("rough"), _perturbed(-1.0, 0.01), _perturbed(0.3, -0.004)]
    runs = [BatchRun(sc, replace(cfg, seed=21 + i), sigma)
            for i, (sc, sigma) in enumerate(zip(worlds, noise, strict=True))]
    batch = run_batch(runs)
    return [batch_run_data(batch, b) for b in range(len(runs))], batch


def _same(x, y) -> bool:
    if isinstance(x, float) and isinstance(y, float):
        return math.isclose(x, y, rel_tol=RTOL, abs_tol=0.0) or (math.isnan(x) and math.isnan(y))
    return x == y


@pytest.mark.parametrize("options", [
    dict(law="stacked_mono"),
    dict(law="real_stereo"),
    dict(law="real_stereo", interaction="current"),
    dict(law="stacked_mono", s_star=(300.0, 0.0, 200.0, 0.0)),  # features lost: the runs stop early
], ids=lambda o: "-".join(str(v) for v in o.values()))
@pytest.mark.parametrize("max_rows", [8192, 450])  # 450: a group is cut into stacks of two runs
def test_analyze_many_equals_analyze_run_by_run(options, max_rows, monkeypatch):
    import vslog_analysis.many

    monkeypatch.setattr(vslog_analysis.many, "MAX_ROWS", max_rows)
    data, batch = _batch_runs(options)
    other, _ = _batch_runs(dict(law="real_stereo" if options["law"] == "stacked_mono" else "stacked_mono"))
    mixed = [*data, *other]  # two models in one call: two groups
    for run, a in zip(mixed, analyze_many(mixed), strict=True):
        expected, got = flatten(analyze(run).json), flatten(a.json)
        assert got.keys() == expected.keys()
        bad = [(k, expected[k], got[k]) for k in expected if not _same(expected[k], got[k])]
        assert not bad, bad[:5]
    if options.get("s_star"):
        assert len({r.n_steps for r in data}) > 1 and any(batch.stopped_reason), "no run stopped early"


def test_recompute_many_gives_each_run_its_own_rows():
    data, _ = _batch_runs(dict(law="stacked_mono", s_star=(300.0, 0.0, 200.0, 0.0)))
    for run, rec in zip(data, recompute_many(data), strict=True):
        alone = recompute(run)
        assert rec.n == run.n_steps
        for name in ("v", "sv_L_st", "rank_L_st", "angles_sm_st_rad", "e1", "z_hat", "analysable"):
            a, b = getattr(alone, name), getattr(rec, name)
            assert a.shape == b.shape and ((a == b) | ((a != a) & (b != b))).all(), name
