"""The benchmarks' target checks (``benchmarks/targets.py``) and the doc blocks ``run_all`` rewrites."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parent.parent / "benchmarks"


def _load(name: str):
    sys.path.insert(0, str(BENCH))
    try:
        spec = importlib.util.spec_from_file_location(name, BENCH / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module
    finally:
        sys.path.remove(str(BENCH))


targets = _load("targets")
TARGETS = [("a.x", ">=", 4.0, "x"), ("b", "<=", 0.8, "b")]
QUIET = {"start": 0.2, "end": 0.4, "cores": 2, "per_core": 0.2}
BUSY = {"start": 9.0, "end": 11.0, "cores": 2, "per_core": 5.5}


def test_met_targets_exit_0_and_list_nothing(capsys):
    res = {"a": {"x": 4.0}, "b": 0.8}
    assert targets.finish(res, TARGETS, QUIET) == 0 and res["missed"] == [] and capsys.readouterr().err == ""
    assert res["load_average"] == QUIET and res["not_judged"] == []


def test_a_speed_target_missed_on_a_busy_machine_is_not_judged_and_others_still_are(capsys):
    """A target holds at the load it states: above it a miss is not judged (exit 0, said so);
    a target that holds at any load (memory, accuracy) is judged whatever the load."""
    res = {"a": {"x": 3.0}, "b": 0.9}
    assert targets.finish(res, TARGETS, BUSY) == 0 and res["missed"] == []
    assert [m.split()[0] for m in res["not_judged"]] == ["a.x", "b"]
    assert "at load 5.50 per core, above the 1 it holds at" in res["not_judged"][0]
    assert capsys.readouterr().err.startswith("NOT JUDGED a.x ")
    anyload = [("a.x", ">=", 4.0, "x", targets.ANY_LOAD)]
    assert targets.finish(res, anyload, BUSY) == 1 and [m.split()[0] for m in res["missed"]] == ["a.x"]
    assert targets.load_during()["cores"] >= 1


@pytest.mark.parametrize("res, key", [({"a": {"x": 3.99}, "b": 0.5}, "a.x"), ({"a": {"x": 5}, "b": 0.81}, "b"),
                                      ({"a": {}, "b": 0.1}, "a.x"), ({"a": {"x": None}, "b": 0.1}, "a.x")])
def test_a_missed_or_missing_value_exits_1_and_says_missed(capsys, res, key):
    assert targets.finish(res, TARGETS, QUIET) == 1
    assert [m.split()[0] for m in res["missed"]] == [key]
    assert capsys.readouterr().err.startswith(f"MISSED {key} ")


def test_every_generated_block_of_the_doc_exists_and_is_replaced_alone():
    run_all = _load("run_all")
    text = run_all.DOC.read_text()
    for name in ("machine", "loop", "substeps", "log", "report", "viewer", "memory"):
        new = run_all.replace_block(text, name, "NEW")
        assert f"<!-- generated: {name} -->\nNEW\n<!-- end generated: {name} -->" in new
        assert len(new) < len(text) + 10 and new.count("NEW") == 1
    with pytest.raises(KeyError):
        run_all.replace_block(text, "nonesuch", "x")


def test_the_sweep_benchmark_parts_run_on_a_small_case():
    """bench_sweep's in-process parts run (a broken benchmark must not wait for its next use): its
    sweep has the asked size and steps, and a task body's cost per run is measured."""
    bench = _load("bench_sweep")
    from vslog.sweep import parse_sweep

    runs = list(parse_sweep(bench.benchmark_sweep(3, steps=10)).runs())
    assert len(runs) == 3 and {r.options["positioning_steps"] + r.options["secondary_steps"] for r in runs} == {10}
    body = bench.bench_task_body(n_runs=2, steps=10, repeats=1)
    assert body["ms_per_run"] > 0 and body["runs"] == 2
    engine = bench.bench_engine(n_runs=12, steps=10)
    assert engine["run_steps_per_s"] > 0
    svd = bench.bench_svd(steps=20, repeats=1)
    assert svd["matrices"] >= 20 and min(svd["lapack_us"], svd["jacobi_us"], svd["jacobi_unpreconditioned_us"]) > 0
