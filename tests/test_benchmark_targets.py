"""The benchmarks' target checks (``benchmarks/targets.py``) and the doc blocks ``run_all`` rewrites."""

from __future__ import annotations

import copy
import importlib.util
import json
import re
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


def test_finish_records_the_targets_and_the_load_each_holds_at():
    """The JSON states its targets (the doc's blocks show them from it): op, value, what, and the
    load per core it holds at, ``None`` for any load."""
    res = {"a": {"x": 4.0}, "b": 0.8}
    targets.finish(res, [*TARGETS, ("c", "<=", 1.0, "c", targets.ANY_LOAD), ("d", ">=", 2.0, "d", 0.5)], QUIET)
    assert res["targets"]["a.x"] == {"op": ">=", "value": 4.0, "what": "x", "load_per_core": targets.LOAD_PER_CORE}
    assert res["targets"]["c"]["load_per_core"] is None and res["targets"]["d"]["load_per_core"] == 0.5
    assert [m.split()[0] for m in res["missed"]] == ["c", "d"]


run_all = _load("run_all")
BLOCK_RE = re.compile(r"<!-- generated: (\w+) -->\n(.*?)\n<!-- end generated: \1 -->", re.S)


@pytest.fixture(scope="module")
def quick_results() -> dict:
    """What every script printed in a real ``run_all.py --quick`` (the JSON it keeps)."""
    return json.loads(run_all.QUICK_JSON.read_text())


def test_every_generated_block_of_the_doc_exists_and_is_replaced_alone():
    """The doc's blocks are exactly those run_all writes (one per script, and the machine), each
    with its anchor for other pages' links, and each replaced alone."""
    text = run_all.DOC.read_text()
    names = ("machine", *run_all.BLOCKS)
    found = [m.group(1) for m in BLOCK_RE.finditer(text)]
    assert sorted(found) == sorted(names)  # each once, none the code does not write
    assert {script for script, _ in run_all.BLOCKS.values()} == {*run_all.SCRIPTS, "bench_memory"}
    assert {f.stem for f in BENCH.glob("bench_*.py")} == {*run_all.SCRIPTS, "bench_memory"}
    for name in names:
        new = run_all.replace_block(text, name, "NEW")
        assert f"<!-- generated: {name} -->\nNEW\n<!-- end generated: {name} -->" in new
        assert len(new) < len(text) + 10 and new.count("NEW") == 1
        assert name == "machine" or f'<a id="{name}"></a>' in text
    with pytest.raises(KeyError):
        run_all.replace_block(text, "nonesuch", "x")


def test_every_link_into_the_benchmarks_page_names_an_anchor_it_has():
    root = BENCH.parent
    anchors = set(re.findall(r'<a id="([^"]+)"></a>', run_all.DOC.read_text()))
    links = [(p.name, a) for p in [root / "README.md", *sorted((root / "docs").glob("*.md"))]
             for a in re.findall(r"benchmarks\.md#([\w-]+)", p.read_text())]
    assert len(links) >= 10
    assert [(p, a) for p, a in links if a not in anchors] == []


def _target_cell(res: dict, key: str) -> re.Pattern:
    """The target column of ``key``'s row: its op and value, a unit maybe, and the load it holds at."""
    t = res["targets"][key]
    at = "any load" if t["load_per_core"] is None else f"load <= {t['load_per_core']:g} per core"
    return re.compile(rf"\| {re.escape(t['op'])} {re.escape(run_all._number(t['value']))}( ?[^|( ]+)? "
                      rf"\({re.escape(at)}\) \|")


def test_every_block_renders_from_a_real_quick_run_and_shows_every_target_it_states(quick_results):
    """Each renderer on the JSON its script printed (a real ``--quick`` run, committed): the block
    says when and at what load, that its sizes are not the doc's, and shows every target the
    script stated with the load it holds at and its verdict."""
    assert set(run_all.SCRIPTS) <= set(quick_results)
    blocks = run_all.render(quick_results)
    assert set(blocks) == {"machine", *run_all.BLOCKS}
    assert blocks["machine"].startswith(quick_results["_machine"]["machine"] + "; generated ")
    assert "the scripts took" in blocks["machine"]
    for block, (script, _) in run_all.BLOCKS.items():
        body = blocks[block]
        if script not in quick_results:  # the one-hour run: not part of --quick unless asked
            assert body.startswith("(not measured yet: ") and "--memory" in body
            continue
        res = quick_results[script]
        assert body.startswith(f"*Measured {res['_run']['date']}; load average {res['_run']['load_before']}")
        assert "Quick sizes (" in body and "per core, the larger of its start and end" in body
        assert res["targets"], script
        for key in res["targets"]:
            assert len(_target_cell(res, key).findall(body)) >= 1, (script, key)


def _verdicts(res: dict, key: str, missed: bool) -> dict:
    """``res`` with ``key`` missed (``missed``) or not judged at load 5 per core, as finish writes it."""
    res = copy.deepcopy(res)
    line = f"{key} 1 (target whatever)"
    res["missed"], res["not_judged"] = ([line], []) if missed else ([], [line + " at load 5.00 per core"])
    res["load_average"] = {**res.get("load_average", {}), "per_core": 5.0}
    return res


@pytest.mark.parametrize("missed", [True, False])
def test_a_block_marks_a_missed_or_not_judged_target_on_its_own_row(quick_results, missed):
    for block, (script, renderer) in run_all.BLOCKS.items():
        if script not in quick_results:
            continue
        for key in quick_results[script]["targets"]:
            res = _verdicts(quick_results[script], key, missed)
            want = "**missed**" if missed else "not judged (load 5.00 per core)"
            rows = [line for line in renderer(res).splitlines() if line.endswith(f"| {want} |")]
            assert len(rows) == 1 and _target_cell(res, key).search(rows[0]), (block, key, rows)


@pytest.mark.slow
def test_the_one_camera_comparison_runs_in_turn_and_its_block_shows_it(quick_results):
    """bench_loop's one-camera comparison, for real at small sizes: each run once, its ratios
    those of its medians; the loop block then shows the three iterations and both ratios, with
    no target (the one asked of it is against the release before, docs/benchmarks.md)."""
    bench_loop = _load("bench_loop")
    o = bench_loop.one_camera(20, 1)
    assert {k: len(v) for k, v in o["iterations_ms"].items()} == {"stereo": 1, "desired": 1, "current": 1}
    for name in ("desired", "current"):
        assert o[f"{name}_over_stereo"] == o[f"{name}_iteration_ms"] / o["stereo_iteration_ms"] > 0
    res = {**copy.deepcopy(quick_results["bench_loop"]), "one_camera": o}
    bench_loop.finish(res, bench_loop.TARGETS, QUIET)
    assert not any(k.startswith("one_camera") for k in res["targets"])
    block = run_all.loop_block(res)
    for label, key in (("one camera (desired) / stereo", "desired_over_stereo"),
                       ("one camera (current) / stereo", "current_over_stereo")):
        rows = [line for line in block.splitlines() if label in line]
        assert len(rows) == 1 and f"{o[key]:.2f}" in rows[0] and rows[0].endswith("|  |  |"), rows


def _fake_runs(monkeypatch, tmp_path: Path, quick_results: dict) -> Path:
    """run_all with every path in ``tmp_path`` and the scripts replaced by the quick run's JSON."""
    doc = tmp_path / "benchmarks.md"
    doc.write_text(run_all.DOC.read_text())
    for name, path in (("DOC", doc), ("LAST_RUN_JSON", tmp_path / "last_run.json"),
                       ("QUICK_JSON", tmp_path / "quick_run.json"), ("MEMORY_JSON", tmp_path / "memory.json")):
        monkeypatch.setattr(run_all, name, path)
    monkeypatch.setattr(run_all, "run_script", lambda name, *extra: copy.deepcopy(quick_results[name]))
    return doc


def test_quick_prints_the_blocks_and_writes_neither_the_doc_nor_the_last_full_run(monkeypatch, tmp_path,
                                                                                   quick_results, capsys):
    doc = _fake_runs(monkeypatch, tmp_path, quick_results)
    before = doc.read_text()
    assert run_all.main(["--quick"]) == 0  # misses at quick sizes are shown, not judged
    assert doc.read_text() == before and not run_all.LAST_RUN_JSON.exists()
    assert set(json.loads(run_all.QUICK_JSON.read_text())) == {*run_all.SCRIPTS, "_machine"}
    out = capsys.readouterr().out
    assert all(f"\n## {name}\n" in out for name in ("machine", *(b for b in run_all.BLOCKS if b != "memory")))


def test_a_full_run_writes_every_block_and_only_rewrites_the_named_ones(monkeypatch, tmp_path, quick_results):
    """A full run rewrites every block and exits 1 on a judged miss; ``--only`` rewrites its
    scripts' blocks (and the machine line) and is judged on what it measured, not on what it kept."""
    quick_results = {**quick_results, "bench_loop": _verdicts(quick_results["bench_loop"], "robosuite.startup_s", True)}
    doc = _fake_runs(monkeypatch, tmp_path, quick_results)
    assert run_all.main([]) == 1
    text = doc.read_text()
    blocks = dict(BLOCK_RE.findall(text))
    rendered = run_all.render(json.loads(run_all.LAST_RUN_JSON.read_text()))
    for name, (script, _) in run_all.BLOCKS.items():
        if script != "bench_memory":
            assert blocks[name] == rendered[name]
    assert blocks["machine"].split("; generated")[0] == run_all.machine()
    # --only: that block and the machine line again; every other block as it was
    fake = {**quick_results, "bench_log": {**quick_results["bench_log"],
                                           "_run": {**quick_results["bench_log"]["_run"], "date": "NEW DATE"}}}
    monkeypatch.setattr(run_all, "run_script", lambda name, *extra: copy.deepcopy(fake[name]))
    doc.write_text(run_all.replace_block(text, "report", "KEPT"))
    assert run_all.main(["--only", "bench_log"]) == 0  # bench_loop's kept miss is not this run's
    again = dict(BLOCK_RE.findall(doc.read_text()))
    assert again["log"].startswith("*Measured NEW DATE;") and again["report"] == "KEPT"
    assert {k: v for k, v in again.items() if k not in ("log", "report", "machine")} == \
        {k: v for k, v in blocks.items() if k not in ("log", "report", "machine")}


#: the scripts without robosuite, and bench_sweep without its robosuite part
CHEAP = (("bench_log", ()), ("bench_report", ()), ("bench_ros_import", ()), ("bench_replay", ()),
         ("bench_sweep", ("--skip-robosuite",)))


@pytest.mark.slow
def test_the_cheap_scripts_at_quick_sizes_print_json_their_blocks_render():
    """A real ``--quick`` run of the scripts that need no robosuite: their JSON today, not the
    committed one, goes through the renderers (a script whose output changed shape breaks here)."""
    results = {}
    for name, extra in CHEAP:
        results[name] = res = run_all.run_script(name, *run_all.QUICK[name], *extra)
        res["_run"]["quick"] = True
        assert res["_run"]["exit_code"] in (0, 1) and res["targets"] and "per_core" in res["load_average"]
    blocks = run_all.render(results)
    for block, (script, _) in run_all.BLOCKS.items():
        if script in results:
            assert blocks[block].startswith("*Measured ") and "Quick sizes (" in blocks[block]
    assert "not measured in this run (`--skip-robosuite`)" in blocks["sweep"]
    assert results["bench_ros_import"]["sizes"][0]["pairs"] < results["bench_ros_import"]["sizes"][-1]["pairs"]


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
