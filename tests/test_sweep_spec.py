"""Sweep files: expansion (grid x Monte Carlo x laws), run ids, seeds, and every bad input."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vslog.errors import BadInput, InvalidValue
from vslog.sweep import RandomParam, parse_sweep, sweep_text
from vslog.sweep.spec import make_scenario

RUN = {"calibration": "rough", "positioning_steps": 10, "secondary_steps": 10}
AXES = {"scenario.true.right.rotation_offset_deg[0]": [0.0, -0.5, -1.0], "run.feature_noise": [0.0, 0.5]}
BASE = sweep_text(RUN)
GRID = sweep_text(RUN, AXES)
MC = sweep_text(RUN, AXES, "random", [RandomParam("scenario.true.right.position_offset_m[1]", "uniform", -0.01, 0.01),
                                      RandomParam("scenario.true.left.focal_px[0]", "normal", 300.0, 3.0)],
                samples=4, seed=1)


def test_grid_times_samples_times_laws_with_the_values_set():
    spec = parse_sweep(MC)
    runs = list(spec.runs())
    assert len(runs) == len(spec) == 3 * 2 * 4 * 2
    assert spec.keys == ["scenario.true.right.rotation_offset_deg[0]", "run.feature_noise",
                         "scenario.true.right.position_offset_m[1]", "scenario.true.left.focal_px[0]"]
    assert len({r.run_id for r in runs}) == len(runs)
    for r in runs:
        right = r.scenario["true"]["right"]
        assert right["rotation_offset_deg"][0] == r.values["scenario.true.right.rotation_offset_deg[0]"]
        assert right["position_offset_m"][1] == r.values["scenario.true.right.position_offset_m[1]"]
        assert -0.01 <= right["position_offset_m"][1] <= 0.01
        assert r.options["feature_noise"] == r.values["run.feature_noise"]
        assert r.scenario["true"]["left"]["focal_px"][0] == r.values["scenario.true.left.focal_px[0]"]
        sc = make_scenario(r.scenario)  # the value really reaches the true rig
        assert sc.true.left.fu == pytest.approx(r.values["scenario.true.left.focal_px[0]"])
    # both laws of one point share the seed (the same noise); points differ
    by_point: dict = {}
    for r in runs:
        by_point.setdefault(tuple(r.values.values()), []).append(r)
    assert all(len(v) == 2 and v[0].seed == v[1].seed and {x.law for x in v} == {"stacked_mono", "real_stereo"}
               for v in by_point.values())
    assert len({v[0].seed for v in by_point.values()}) == len(by_point)


def test_expansion_is_stable_and_a_changed_value_changes_only_its_runs():
    a = [r.run_id for r in parse_sweep(MC).runs()]
    assert a == [r.run_id for r in parse_sweep(MC).runs()]
    more = MC.replace("values = [0.0, -0.5, -1.0]", "values = [0.0, -0.5, -1.0, -2.0]")
    b = [r.run_id for r in parse_sweep(more).runs()]
    assert set(a) < set(b)  # an added grid value keeps every existing run (a rerun skips them)
    seeded = MC.replace("calibration", "seed = 3\ncalibration")
    assert not set(a) & {r.run_id for r in parse_sweep(seeded).runs()}


def test_expansion_copies_only_the_swept_paths_and_equals_a_deep_copy():
    """Runs share the unswept parts of the base table: the tables and run ids equal those of a deep
    copy per run (a resumed DIR keeps its ids), the base is unchanged, and no run sees another's values."""
    import copy
    import json

    from vslog.sweep.spec import _get_slot, _hash, split_key

    spec = parse_sweep(MC)
    base = copy.deepcopy(spec.base_scenario)
    runs = list(spec.runs())
    assert spec.base_scenario == base
    for r in runs:
        ref = copy.deepcopy(base)
        for key, value in r.values.items():
            root, parts = split_key(key)
            if root == "scenario":
                holder, slot = _get_slot(ref, key, parts)
                holder[slot] = float(value)
        assert json.dumps(r.scenario, sort_keys=True) == json.dumps(ref, sort_keys=True)
        assert r.run_id == _hash({"run": r.options, "scenario": ref})[:16]
    right = [r.scenario["true"]["right"]["position_offset_m"] for r in runs]
    assert len({id(x) for x in right}) == len({r.seed for r in runs})  # one list per point, not shared


def test_one_law_and_a_law_axis():
    assert {r.law for r in parse_sweep(BASE.replace("[run]", "[run]\nlaw = 'real_stereo'")).runs()} == {"real_stereo"}
    spec = parse_sweep(BASE + '[[grid]]\nkey = "run.law"\nvalues = ["stacked_mono", "real_stereo"]\n')
    assert len(spec) == 2 and [r.law for r in spec.runs()] == ["stacked_mono", "real_stereo"]


@pytest.mark.parametrize("text, message", [
    (BASE + "bogus = 1\n", "unknown key 'run.bogus'"),
    (BASE.replace("positioning_steps = 10", "positioning_steps = 'ten'"), "run.positioning_steps = 'ten': must be"),
    (BASE + '[[grid]]\nkey = "scenario.true.right.tilt"\nvalues = [1.0]\n', "unknown key 'tilt' in true.right"),
    (BASE + '[[grid]]\nkey = "scenario.true.right.rotation_offset_deg[3]"\nvalues = [1.0]\n',
     "index 3 out of range"),
    (BASE + '[[grid]]\nkey = "scenario.true.right.rotation_offset_deg[0]"\nvalues = ["a"]\n', "wrong type"),
    (BASE + '[[grid]]\nkey = "scenario.true.right.rotation_offset_deg[0]"\nvalues = []\n',
     "values must be a non-empty list"),
    (BASE + '[[grid]]\nkey = "run.lambda"\nvalues = [-1.0]\n', "key 'run.lambda': value -1.0: must be a number > 0"),
    (BASE + '[[grid]]\nkey = "run.nothing"\nvalues = [1]\n', "unknown run option"),
    (BASE + '[[grid]]\nkey = "camera.fu"\nvalues = [1]\n', "must start with 'scenario.' or 'run.'"),
    (BASE + '[[grid]]\nkey = "scenario.start.object_in_e_m[0]"\nvalues = [5.0]\n', "outside a true camera's image"),
    (BASE + '[random]\nsamples = 3\n[[random.param]]\nkey = "run.gamma"\nuniform = [1.0, 0.0]\n', "needs low < high"),
    (BASE + '[random]\nsamples = 3\n[[random.param]]\nkey = "run.gamma"\nnormal = [1.0, 0.0]\n', "needs std > 0"),
    (BASE + '[random]\nsamples = 3\n[[random.param]]\nkey = "run.gamma"\nnormal = [1.0]\n', "must be 2 numbers"),
    (BASE + '[random]\nsamples = 0\n[[random.param]]\nkey = "run.gamma"\nnormal = [1.0, 1.0]\n',
     "random.samples = 0"),
    (BASE + '[random]\nsamples = 2\n', "needs at least one [[random.param]]"),
    (BASE + '[[grid]]\nkey = "run.gamma"\nvalues = [1.0]\n[[grid]]\nkey = "run.gamma"\nvalues = [2.0]\n',
     "swept twice"),
    ("[run]\ncalibration = 'nowhere.toml'\n", "run.calibration"),
    ("", "an empty sweep file"),
    ("# only a comment\n", "an empty sweep file"),
    (BASE + '[random]\nsamples = 2\n[[random.param]]\nkey = "scenario.true.right.position_offset_m[1]"\n'
     'uniform = [-1e308, 1e308]\n', "the draws overflow (high - low"),
    (BASE + '[random]\nsamples = 2\n[[random.param]]\nkey = "run.gamma"\nnormal = [0.0, 1e307]\n',
     "the draws overflow (|mean| + 40 std"),
    ("[runs]\n", "unknown table"),
    ("[run\n", "not valid TOML"),
])
def test_bad_input_is_one_line_naming_it(text, message):
    with pytest.raises(BadInput) as exc:
        parse_sweep(text, "s.toml")
    assert message in str(exc.value) and "\n" not in str(exc.value)


def test_the_shipped_sweeps_load_by_name():
    from vslog.sweep import load_sweep

    grid, mc = load_sweep("right_camera_errors"), load_sweep("right_camera_monte_carlo")
    assert len(grid) == 1250 and len(grid.grid) == 4 and not grid.params
    assert len(mc) == 2000 and mc.samples == 1000 and len(mc.params) == 8
    assert all(k.startswith("scenario.true.right.") for k in grid.keys + mc.keys)


def _counting(spec):
    """Count how many runs the expansion has made so far."""
    runs, seen = spec.runs, [0]

    def counting(**kwargs):
        for r in runs(**kwargs):
            seen[0] += 1
            yield r

    spec.runs = counting
    return seen


@pytest.mark.parametrize("param, batched", [("scenario.true.right.position_offset_m[1]", True), ("run.gamma", False)])
def test_a_100000_run_sweep_is_expanded_lazily(param, batched):
    from vslog_sim.sweep_runner import MAX_OPEN, plan_batches

    text = BASE + f"[random]\nsamples = 50000\n[[random.param]]\nkey = \"{param}\"\nuniform = [0.0, 0.003]\n"
    spec = parse_sweep(text)
    assert len(spec) == 100_000  # counted, not expanded
    seen = _counting(spec)
    batches = plan_batches(spec, set(), 64)
    first = next(batches)
    if batched:  # a world parameter: the runs share the controller
        assert len(first) == 64 and seen[0] <= 2 * 64  # both laws interleave: two open batches
    else:  # a controller parameter: batches of one, at most MAX_OPEN of them waiting
        assert len(first) == 1 and seen[0] == MAX_OPEN + 1
        for _ in range(1000):
            next(batches)
        assert seen[0] == MAX_OPEN + 1001


# -- a run's scenario, built from its table ---------------------------------------------------------
def _via_toml(table: dict):
    """The scenario the table's TOML text parses to (what make_scenario built before: the reference)."""
    from vslog.scenario import parse_scenario
    from vslog.tomlfile import dump_toml

    return parse_scenario(dump_toml(table), str(table.get("name", "sweep")))


def _same_scenario(a, b) -> None:
    import numpy as np

    assert (a.name, a.description, a.source) == (b.name, b.description, b.source)
    assert a.to_dict() == b.to_dict()  # every float of both rigs and the start, exactly
    pairs = [(a.object_in_e, b.object_in_e)]
    for c, d in zip(a.true.cameras, b.true.cameras, strict=True):
        pairs += [(c.e_T_c, d.e_T_c), (c.c_T_e, d.c_T_e)]
    for x, y in pairs:
        assert np.array_equal(x, y) and x.tobytes() == y.tobytes()  # -0.0 and 0.0 told apart


@pytest.mark.parametrize("calibration", ["ideal", "rough"])
def test_a_shipped_scenario_from_its_table_is_its_toml_round_trip(calibration):
    from vslog.sweep.spec import full_scenario_table

    table = full_scenario_table(calibration)
    _same_scenario(make_scenario(table), _via_toml(table))


def test_the_shipped_monte_carlo_scenarios_are_their_toml_round_trips():
    from itertools import islice

    from vslog.sweep import load_sweep

    for run in islice(load_sweep("right_camera_monte_carlo").runs(), 40):
        _same_scenario(make_scenario(run.scenario), _via_toml(run.scenario))


_offsets = st.lists(st.floats(-0.05, 0.05, allow_nan=False), min_size=3, max_size=3)
_angles = st.lists(st.floats(-20.0, 20.0, allow_nan=False), min_size=3, max_size=3)
_focals = st.lists(st.one_of(st.floats(-50.0, 2000.0), st.sampled_from([0.0, -0.0, math.nan, math.inf])),
                   min_size=2, max_size=2)
_starts = st.lists(st.floats(-1.0, 1.0, allow_nan=False).map(lambda x: round(x, 6)),  # no depth of 1e-300 m
                   min_size=3, max_size=3)


@settings(max_examples=150, deadline=None)
@given(side=st.sampled_from(["left", "right"]), off=_offsets, rot=_angles, f=_focals, start=_starts,
       calibration=st.sampled_from(["ideal", "rough"]))
def test_a_drawn_scenario_from_its_table_is_its_toml_round_trip_or_the_same_error(side, off, rot, f, start,
                                                                                   calibration):
    """Drawn offsets, rotations, focal lengths (zero, negative, NaN, infinite too) and start points
    (behind the rig, outside an image too): the scenario built from the table is the one its TOML
    text parses to, or both fail with the same message (a failed row names it)."""
    from vslog.scenario import ScenarioError
    from vslog.sweep.spec import full_scenario_table

    table = full_scenario_table(calibration)
    table["true"][side].update(position_offset_m=off, rotation_offset_deg=rot, focal_px=f)
    table["start"]["object_in_e_m"] = start
    try:
        expected = _via_toml(table)
    except ScenarioError as exc:
        with pytest.raises(ScenarioError) as got:
            make_scenario(table)
        assert str(got.value) == str(exc)
        return
    _same_scenario(make_scenario(table), expected)


def test_runs_of_one_sweep_share_their_nominal_rig_and_an_unmoved_camera_is_the_nominal_one():
    runs = list(parse_sweep(GRID.replace('"rough"', '"ideal"')).runs())
    scenarios = [make_scenario(r.scenario) for r in runs]
    assert all(sc.nominal is scenarios[0].nominal for sc in scenarios)  # one controller rig: one batch
    for sc, r in zip(scenarios, runs, strict=True):
        assert sc.true.left is sc.nominal.left  # the grid moves the right camera only
        assert (sc.true.right is sc.nominal.right) == (r.values["scenario.true.right.rotation_offset_deg[0]"] == 0)


def test_a_bad_drawn_value_is_a_failed_row_naming_it():
    from vslog_sim.sweep_tasks import run_kinematic_batch

    spec = parse_sweep(BASE + """
[random]
samples = 3
seed = 1
[[random.param]]
key = "scenario.true.right.focal_px[0]"
uniform = [-20.0, -10.0]
""")
    rows, _ = run_kinematic_batch(list(spec.runs()))
    assert {r["status"] for r in rows} == {"failed"}
    assert all(r["error"].startswith("ScenarioError: rough: fu must be > 0, got -1") for r in rows)


# -- runs by index, resuming, identity ----------------------------------------------------------------
def _sweep_text(axes: list[int], samples: int, law: str) -> str:
    keys = ["scenario.true.right.rotation_offset_deg[0]", "run.feature_noise", "scenario.true.left.focal_px[0]"]
    values = [lambda i: -0.1 * i, lambda i: 0.1 * i, lambda i: 300.0 + i]
    grid = {key: [val(i) for i in range(n)] for n, key, val in zip(axes, keys, values, strict=False)}
    if law == "axis":
        grid["run.law"] = ["stacked_mono", "real_stereo"]
    run = RUN if law == "axis" else {**RUN, "law": law}
    if not samples:
        return sweep_text(run, grid)
    return sweep_text(run, grid, "random", [RandomParam("scenario.true.right.position_offset_m[1]", "uniform", -0.002,
                                                        0.002)], samples=samples, seed=4)


_sweeps = st.builds(_sweep_text, st.lists(st.integers(1, 3), max_size=3), st.integers(0, 3),
                    st.sampled_from(["both", "real_stereo", "axis"]))


@settings(max_examples=40, deadline=None)
@given(text=_sweeps, data=st.data())
def test_any_run_is_made_from_its_index_alone_and_skipping_leaves_out_exactly_those(text, data):
    spec = parse_sweep(text)
    runs = list(spec.runs())
    assert len(runs) == len(spec) and [r.index for r in runs] == list(range(len(spec)))
    assert len({r.run_id for r in runs}) == len(runs)
    i = data.draw(st.integers(0, len(spec) - 1))
    assert spec.run_at(i) == runs[i]
    skip = data.draw(st.sets(st.integers(0, len(spec) - 1)))
    assert [r.run_id for r in spec.runs(skip=skip)] == [r.run_id for r in runs if r.index not in skip]
    with pytest.raises(IndexError):
        spec.run_at(len(spec))


def test_the_expansion_by_index_keeps_the_product_order_and_the_run_ids():
    """Index order is the product order of the axes (the last fastest), then the draw, then the
    law: the run ids of a sweep file are those of the expansion by nested loops."""
    import itertools

    import numpy as np

    from vslog.sweep.spec import apply_values

    spec = parse_sweep(MC)
    expected = []
    for combo in itertools.product(*(a.values for a in spec.grid)):
        for j in range(spec.samples):
            values = dict(zip(spec.keys, combo, strict=False))
            rng = np.random.default_rng([spec.random_seed, j])
            values.update({p.key: p.draw(rng) for p in spec.params})
            _, scenario = apply_values(spec.base_options, spec.base_scenario, values)
            expected += [(values, law) for law in spec.laws]
    got = list(spec.runs())
    assert [(r.values, r.law) for r in got] == expected


def test_a_resumed_sweep_does_not_expand_what_is_done():
    """99,990 of 100,000 runs done: the first batch comes after expanding only the runs left."""
    import numpy as np

    from vslog_sim.sweep_runner import plan_batches

    spec = parse_sweep(BASE + "[random]\nsamples = 50000\n[[random.param]]\n"
                       'key = "scenario.true.right.position_offset_m[1]"\nuniform = [0.0, 0.003]\n')
    made = [0]
    point = spec._point

    def counting(p):
        made[0] += 1
        yield from point(p)

    spec._point = counting  # type: ignore[method-assign]
    left = np.array([5, 17, 40_001, 99_998, 99_999])
    done = np.setdiff1d(np.arange(len(spec)), left)
    batches = list(plan_batches(spec, done, 64))
    assert sorted(r.index for b in batches for r in b) == left.tolist()
    assert made[0] <= len(left)  # one point per run left (a point holds both laws)


def test_len_counts_the_runs_of_one_law():
    one = parse_sweep(GRID.replace("[run]", "[run]\nlaw = 'real_stereo'"))
    assert len(one) == len(list(one.runs())) == 6


def test_the_identity_is_the_expanded_configuration_not_the_text(tmp_path):
    from vslog.sweep import load_sweep
    from vslog.sweep.spec import spec_from_config

    cal_a, cal_b = tmp_path / "a" / "cal.toml", tmp_path / "b" / "cal.toml"
    rough = (Path(__file__).parents[1] / "vslog" / "data" / "scenarios" / "rough.toml").read_text()
    for cal, text in ((cal_a, rough), (cal_b, rough.replace("[0.0, 0.004, 0.0]", "[0.0, 0.006, 0.0]"))):
        cal.parent.mkdir()
        cal.write_text(text)
        (cal.parent / "s.toml").write_text(GRID.replace('"rough"', '"cal.toml"'))
    a, b = load_sweep(tmp_path / "a" / "s.toml"), load_sweep(tmp_path / "b" / "s.toml")
    assert a.source == b.source and a.fingerprint != b.fingerprint  # the same text, other calibration files
    assert not {r.run_id for r in a.runs()} & {r.run_id for r in b.runs()}
    # the same configuration written otherwise (comments, order, spacing) is the same sweep
    other = tmp_path / "a" / "t.toml"
    other.write_text("# reformatted\n" + GRID.replace('"rough"', '"cal.toml"').replace("secondary_steps = 10\n", "")
                     .replace("positioning_steps = 10", "secondary_steps=10\npositioning_steps = 10"))
    assert load_sweep(other).fingerprint == a.fingerprint
    # the configuration alone gives the same sweep (what DIR/sweep.json holds), without the file
    again = spec_from_config(a.config)
    cal_a.unlink()
    assert again.fingerprint == a.fingerprint
    assert [r.run_id for r in again.runs()] == [r.run_id for r in a.runs()]


# -- writing sweep files ---------------------------------------------------------------------------
_AXES = {"scenario.true.right.rotation_offset_deg[0]": st.floats(-0.5, 0.5), "scenario.true.left.focal_px[0]":
         st.floats(290.0, 310.0), "run.feature_noise": st.floats(0.0, 1.0)}
_DRAWN_KEYS = ("scenario.true.right.position_offset_m[1]", "scenario.true.right.focal_px[1]", "run.gamma")
_params = st.lists(st.tuples(st.sampled_from(_DRAWN_KEYS), st.sampled_from(["uniform", "normal"]),
                             st.floats(0.0, 0.004), st.floats(0.001, 0.004)),
                   min_size=1, max_size=3, unique_by=lambda p: p[0]).map(
    lambda ps: [RandomParam(k, d, a, a + w) if d == "uniform" else RandomParam(k, d, a, w) for k, d, a, w in ps])


@settings(max_examples=60, deadline=None)
@given(steps=st.integers(1, 50), law=st.sampled_from(["both", "real_stereo", "stacked_mono"]),
       grid=st.lists(st.sampled_from(list(_AXES)), max_size=2, unique=True).flatmap(
           lambda keys: st.fixed_dictionaries({k: st.lists(_AXES[k], min_size=1, max_size=3) for k in keys})),
       params=st.none() | _params, samples=st.integers(1, 5), seed=st.integers(0, 2**31 - 1))
def test_a_written_sweep_file_reads_back_as_what_was_written(steps, law, grid, params, samples, seed):
    run = {"calibration": "ideal", "positioning_steps": steps, "secondary_steps": 0, "law": law}
    if params is None:
        text = sweep_text(run, grid)
    else:
        text = sweep_text(run, grid, "random", params, samples=samples, seed=seed)
    spec = parse_sweep(text)
    assert {k: spec.base_options[k] for k in run} == run
    assert [(a.key, list(a.values)) for a in spec.grid] == [(k, v) for k, v in grid.items()]
    assert list(spec.params) == (params or [])
    assert (spec.samples, spec.random_seed) == ((samples, seed) if params else (0, 0))
    assert len(spec) == math.prod(map(len, grid.values())) * (samples if params else 1) * (2 if law == "both" else 1)


def test_a_written_design_reads_back_and_draws_need_their_table():
    params = [RandomParam("run.gamma", "uniform", 0.1, 0.3), RandomParam("run.feature_noise", "normal", 0.5, 0.1)]
    d = parse_sweep(sweep_text({"law": "stacked_mono"}, None, "sobol", params, samples=8, seed=3, second_order=True))
    assert d.design is not None
    assert (d.design.method, list(d.design.params), d.design.samples, d.design.seed, d.design.second_order) == (
        "sobol", params, 8, 3, True)
    m = parse_sweep(sweep_text({}, None, "morris", params, trajectories=4, levels=6, seed=1)).design
    assert m is not None and (m.method, m.samples, m.levels, m.seed) == ("morris", 4, 6, 1)
    with pytest.raises(InvalidValue, match="sampling"):
        sweep_text({}, params=params)
    with pytest.raises(InvalidValue, match="sampling"):
        sweep_text({}, samples=4)


def test_the_python_example_of_docs_sweeps_runs_as_written():
    doc = Path(__file__).resolve().parents[1] / "docs" / "sweeps.md"
    (example,) = [b for b in re.findall(r"```python\n(.*?)```", doc.read_text(), re.S) if "sweep_text" in b]
    namespace: dict = {}
    exec(compile(example, str(doc), "exec"), namespace)  # its assert checks the count it states
    assert len(parse_sweep(namespace["text"]).keys) == 2
