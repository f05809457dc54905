"""Sweep files: expansion (grid x Monte Carlo x laws), run ids, seeds, and every bad input."""

from __future__ import annotations

import pytest

from vslog.errors import BadInput
from vslog.sweep import parse_sweep
from vslog.sweep.spec import make_scenario

BASE = """
[run]
calibration = "rough"
positioning_steps = 10
secondary_steps = 10
"""

GRID = BASE + """
[[grid]]
key = "scenario.true.right.rotation_offset_deg[0]"
values = [0.0, -0.5, -1.0]
[[grid]]
key = "run.feature_noise"
values = [0.0, 0.5]
"""

MC = GRID + """
[random]
samples = 4
seed = 1
[[random.param]]
key = "scenario.true.right.position_offset_m[1]"
uniform = [-0.01, 0.01]
[[random.param]]
key = "scenario.true.left.focal_px[0]"
normal = [300.0, 3.0]
"""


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

    def counting():
        for r in runs():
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
