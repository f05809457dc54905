"""analyze_many (one recomputation for the runs sharing a model) gives analyze's numbers, run by run:
every key of the report JSON, on batches with noise, several seeds, both laws, runs that stop early
(so a group holds runs of different lengths) and runs of different models mixed in one call."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from vslog.keys import flatten
from vslog.scenario import load_scenario
from vslog_analysis import analyze, analyze_many, recompute, recompute_many
from vslog_sim.experiment import ExperimentConfig
from vslog_sim.kinematic_batch import BatchRun, run_batch
from vslog_sim.sweep_tasks import batch_run_data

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
    """Each run's rows of the stacked recomputation are its rows alone. Not bit for bit: a row of a
    matrix product (the command ``e1 @ W+ᵀ``) may differ in its last bit with the row's place in
    the BLAS kernel's blocks (OpenBLAS's Nehalem kernel: 3.5e-18 on 0.14), so each column is
    compared to 8 ulp of its scale; a row of another run or another step differs by 1e-4 or more."""
    import numpy as np

    data, _ = _batch_runs(dict(law="stacked_mono", s_star=(300.0, 0.0, 200.0, 0.0)))
    for run, rec in zip(data, recompute_many(data), strict=True):
        alone = recompute(run)
        assert rec.n == run.n_steps
        for name in ("v", "sv_L_st", "rank_L_st", "angles_sm_st_rad", "e1", "z_hat", "analysable"):
            a, b = getattr(alone, name), getattr(rec, name)
            assert a.shape == b.shape, name
            if a.dtype.kind != "f":
                assert (a == b).all(), name
                continue
            assert (np.isnan(a) == np.isnan(b)).all(), name
            scale = np.nanmax(np.abs(a), axis=0, keepdims=True)
            both = ~np.isnan(a)
            bound = np.broadcast_to(8 * np.finfo(float).eps * scale, a.shape)
            assert (np.abs(a - b)[both] <= bound[both]).all(), name


def test_the_statistics_of_runs_made_together_are_each_runs_alone_bit_for_bit():
    """analyze_recomputed_many (statistics and agreement as reductions over the stacked runs) gives
    each run the report analyze_recomputed gives it alone, every float bit for bit: runs with noise,
    runs that stop early (a group of other steps), phases longer than numpy's pairwise-sum block
    (128 steps), a logged quantity tampered with or not finite where it should be (those runs'
    checks alone)."""
    import json

    import numpy as np

    from vslog_analysis.summary import analyze_recomputed, analyze_recomputed_many

    cfg = ExperimentConfig(positioning_steps=150, secondary_steps=200, law="stacked_mono")
    worlds = [load_scenario("rough"), _perturbed(-1.0, 0.01), _perturbed(0.3, -0.004), _perturbed(-0.5, 0.002)]
    noise = (0.0, 0.7, 3.0, 1.0)
    runs = [BatchRun(sc, replace(cfg, seed=3 + i), noise[i]) for i, sc in enumerate(worlds)]
    together_batch = run_batch(runs)
    data = [batch_run_data(together_batch, b) for b in range(len(runs))]
    lost = replace(cfg, s_star=(300.0, 0.0, 200.0, 0.0))
    batch = run_batch([BatchRun(sc, replace(lost, seed=9 + i)) for i, sc in enumerate(worlds[:2])])
    data += [batch_run_data(batch, b) for b in range(2)]
    assert any(batch.stopped_reason)
    for name, row, value in (("v_cmd", 10, np.nan), ("e1", 20, 1e-3)):  # runs 1 and 2: their own checks
        arr = np.array(data[1 if name == "v_cmd" else 2].arrays[name])
        arr[row, 0] = value if np.isnan(value) else arr[row, 0] + value
        data[1 if name == "v_cmd" else 2].arrays[name] = arr
    recs = recompute_many(data)
    together = analyze_recomputed_many(data, recs)
    for run, rec, a in zip(data, recs, together, strict=True):
        assert json.dumps(a.json) == json.dumps(analyze_recomputed(run, rec).json)
    assert [a.agreement.ok for a in together[:3]] == [True, False, False]
