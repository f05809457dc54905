"""Global sensitivity designs ([sobol], [morris]): the sampling, the expansion into runs, the
analysis checked against published results (the Ishigami function) and closed forms, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vslog.errors import BadInput
from vslog.sweep import parse_sweep, sweep_text
from vslog.sweep.sensitivity import Design
from vslog.sweep.spec import RandomParam
from vslog_analysis.global_sensitivity import complete_blocks, design_rows, morris_indices, sobol_indices

from .conftest import one_line_exit_2, vslog
from .sweep_fixtures import make_sweep_dir

RUN = {"calibration": "ideal", "positioning_steps": 10, "secondary_steps": 10}
BASE = sweep_text(RUN)
DY, TILT, FV = ("scenario.true.right.position_offset_m[1]", "scenario.true.right.rotation_offset_deg[0]",
                "scenario.true.right.focal_px[1]")
PARAMS = [RandomParam(DY, "uniform", -0.008, 0.008), RandomParam(TILT, "normal", 0.0, 0.4),
          RandomParam(FV, "uniform", 440.0, 460.0)]
SOBOL = sweep_text(RUN, None, "sobol", PARAMS, samples=16, seed=3)
MORRIS = sweep_text(RUN, None, "morris", PARAMS[:2], trajectories=5, levels=4, seed=2)


def ishigami(x: np.ndarray, a: float = 7.0, b: float = 0.1) -> np.ndarray:
    return np.sin(x[:, 0]) + a * np.sin(x[:, 1]) ** 2 + b * x[:, 2] ** 4 * np.sin(x[:, 0])


def _ishigami_design(n: int, second_order: bool = False) -> Design:
    params = tuple(RandomParam(f"x{i + 1}", "uniform", -math.pi, math.pi) for i in range(3))
    return Design("sobol", params, n, seed=11, second_order=second_order)


def test_ishigami_reproduces_the_published_indices():
    """The Ishigami function (Ishigami & Homma 1990), SALib's own test case: analytic S1 = 0.3139,
    0.4424, 0; ST = 0.5576, 0.4424, 0.2437; S2(x1, x3) = 0.2437 (Saltelli et al. 2008, and
    SALib's documentation: S1 ~ 0.31, 0.44, 0.00; ST ~ 0.56, 0.44, 0.24)."""
    a, b = 7.0, 0.1
    v1 = 0.5 * (1 + b * math.pi ** 4 / 5) ** 2
    v2 = a ** 2 / 8
    v13 = b ** 2 * math.pi ** 8 * (1 / 18 - 1 / 50)
    v = v1 + v2 + v13
    s1 = np.array([v1 / v, v2 / v, 0.0])
    st_ = np.array([(v1 + v13) / v, v2 / v, v13 / v])
    assert s1 == pytest.approx([0.3139, 0.4424, 0.0], abs=5e-4) and st_ == pytest.approx([0.5576, 0.4424, 0.2437],
                                                                                             abs=5e-4)
    design = _ishigami_design(4096)
    x = design.points()
    assert x.shape == (4096 * 5, 3) and (np.abs(x) <= math.pi).all()
    res = sobol_indices(design, ishigami(x))
    assert res is not None and res["samples"] == 4096
    assert res["S1"] == pytest.approx(s1, abs=0.03)
    assert res["ST"] == pytest.approx(st_, abs=0.03)
    # the confidence intervals are of the estimator's size and hold the truth
    assert (np.abs(res["S1"] - s1) <= 2 * res["S1_conf"]).all() and (res["S1_conf"] < 0.1).all()
    assert (np.abs(res["ST"] - st_) <= 2 * res["ST_conf"]).all()
    second = _ishigami_design(2048, second_order=True)
    res2 = sobol_indices(second, ishigami(second.points()))
    assert second.points().shape == (2048 * 8, 3)
    assert res2["S2"][0, 2] == pytest.approx(v13 / v, abs=0.06) and res2["S2"][2, 0] == res2["S2"][0, 2]
    assert abs(res2["S2"][0, 1]) < 0.06 and abs(res2["S2"][1, 2]) < 0.06


@settings(max_examples=15, deadline=None)
@given(c=st.lists(st.floats(-5, 5).filter(lambda v: abs(v) > 0.05), min_size=2, max_size=4),
       lo=st.floats(-3, 3), width=st.floats(0.1, 4))
def test_morris_of_a_linear_function_is_each_slope_times_its_range(c, lo, width):
    """An elementary effect of y = sum c_i x_i is c_i times the range: mu* = |c_i| (high - low),
    sigma = 0, exactly (the design's points are on the levels)."""
    params = tuple(RandomParam(f"x{i}", "uniform", lo + i, lo + i + width) for i in range(len(c)))
    design = Design("morris", params, 6, seed=1, levels=4)
    x = design.points()
    res = morris_indices(design, x, x @ np.array(c))
    assert res["mu_star"] == pytest.approx(np.abs(c) * width, rel=1e-9)
    assert res["sigma"] == pytest.approx(np.zeros(len(c)), abs=1e-9 * max(map(abs, c)) * width)


@settings(max_examples=10, deadline=None)
@given(c=st.lists(st.floats(-3, 3).filter(lambda v: abs(v) > 0.2), min_size=2, max_size=3))
def test_sobol_of_an_additive_function_is_its_share_of_the_variance(c):
    """y = sum c_i x_i with x_i uniform on [0, 1]: S1_i = ST_i = c_i^2 / sum c_j^2."""
    params = tuple(RandomParam(f"x{i}", "uniform", 0.0, 1.0) for i in range(len(c)))
    design = Design("sobol", params, 1024, seed=4)
    res = sobol_indices(design, design.points() @ np.array(c))
    share = np.square(c) / np.sum(np.square(c))
    assert res["S1"] == pytest.approx(share, abs=0.04)
    assert res["ST"] == pytest.approx(share, abs=0.04)


def test_a_block_with_a_missing_value_is_left_out_whole():
    design = _ishigami_design(64)
    y = ishigami(design.points())
    y[5 * 3 + 2] = np.nan  # sample 3's AB_2 run failed
    y[5 * 10] = np.nan  # sample 10's A run
    assert complete_blocks(y, 5).size == 62
    res = sobol_indices(design, y)
    assert res["samples"] == 62 and np.isfinite(res["S1"]).all()
    assert sobol_indices(design, np.ones(len(design))) is None  # constant: nothing to apportion
    rows, skipped = design_rows(design, {("stacked_mono", "m"): y, ("real_stereo", "m"): np.zeros(len(design))})
    assert [r["key"] for r in rows] == sorted(["x1", "x2", "x3"], key=lambda k: -next(
        r["ST"] for r in rows if r["key"] == k))  # ranked by ST
    assert skipped == [{"law": "real_stereo", "metric": "m", "reason": "constant over the design"}]


def test_sobol_sweep_expands_into_its_design_points_per_law():
    spec = parse_sweep(SOBOL)
    runs = list(spec.runs())
    assert len(runs) == len(spec) == 16 * (3 + 2) * 2  # N (D + 2) per law
    assert spec.keys == [DY, TILT, FV]
    x = spec.design.points()
    for i, r in enumerate(runs):
        assert [r.values[k] for k in spec.keys] == list(x[i // 2])  # both laws of one point
        assert r.scenario["true"]["right"]["position_offset_m"][1] == r.values[DY]
    assert [r.law for r in runs[:2]] == ["stacked_mono", "real_stereo"] and runs[0].seed == runs[1].seed
    # A and AB_1 differ in x1 only; B's point is AB_i's value of parameter i
    a, ab1, ab2, b = x[0], x[1], x[2], x[4]
    assert ab1[0] != a[0] and (ab1[1:] == a[1:]).all() and ab2[1] == b[1] and ab1[0] == b[0]
    # the same file, the same runs (a resumed sweep finds them)
    assert [r.run_id for r in parse_sweep(SOBOL).runs()] == [r.run_id for r in runs]
    second = parse_sweep(SOBOL.replace("seed = 3", "seed = 3\nsecond_order = true"))
    assert len(second) == 16 * (2 * 3 + 2) * 2
    one_law = parse_sweep(SOBOL.replace('secondary_steps = 10', 'secondary_steps = 10\nlaw = "stacked_mono"'))
    assert len(one_law) == len(list(one_law.runs())) == 16 * 5


def test_morris_sweep_expands_into_trajectories_on_the_levels():
    spec = parse_sweep(MORRIS)
    runs = list(spec.runs())
    assert len(runs) == len(spec) == 5 * (2 + 1) * 2
    x = spec.design.points()
    assert x.shape == (15, 2)
    assert set(np.round(x[:, 0], 12)) <= set(np.round(np.linspace(-0.008, 0.008, 4), 12))
    steps = np.diff(x.reshape(5, 3, 2), axis=1)
    assert ((steps != 0).sum(axis=2) == 1).all()  # one parameter moved per step of a trajectory
    # a normal parameter's levels span mean +- 3 std
    assert x[:, 1].min() >= -1.2 - 1e-12 and x[:, 1].max() <= 1.2 + 1e-12


@pytest.mark.parametrize("text, message", [
    (SOBOL.replace("samples = 16", "samples = 1000"), "sobol.samples = 1000: must be a power of 2"),
    (SOBOL.replace("samples = 16", "samples = 1"), "sobol.samples = 1: must be a power of 2"),
    (SOBOL.replace("samples = 16", 'samples = "16"'), "must be a power of 2"),
    (BASE + f'[sobol]\nsamples = 8\n[[sobol.param]]\nkey = "{DY}"\nuniform = [0.0, 0.01]\n',
     "needs at least 2 parameters"),
    (SOBOL.replace("uniform = [440.0, 460.0]", "uniform = [460.0, 440.0]"), "needs low < high"),
    (SOBOL.replace("uniform = [440.0, 460.0]", "uniform = [450.0, 450.0]"), "needs low < high"),
    (SOBOL.replace("normal = [0.0, 0.4]", "normal = [0.0, 0.0]"), "needs std > 0"),
    (SOBOL.replace("second_order", "x").replace("seed = 3", "seed = 3\nsecond_order = 1"),
     "second_order = 1: must be true or false"),
    (SOBOL.replace("seed = 3", "seed = 3\nlevels = 4"), "unknown key(s) ['levels'] in [sobol]"),
    (SOBOL + '[random]\nsamples = 2\n[[random.param]]\nkey = "run.feature_noise"\nuniform = [0, 1]\n',
     "[sobol] and [random] cannot be combined"),
    (SOBOL + '[[grid]]\nkey = "run.feature_noise"\nvalues = [0.0]\n', "[sobol] and [[grid]] cannot be combined"),
    (SOBOL + MORRIS.replace(BASE, ""), "[sobol] and [morris] cannot be combined"),
    (SOBOL.replace(f'key = "{FV}"', f'key = "{DY}"'), "is swept twice"),
    (SOBOL.replace(f'key = "{FV}"', 'key = "scenario.true.right.focal_px[7]"'), "index 7 out of range"),
    (SOBOL.replace(f'key = "{FV}"', 'key = "run.interaction"'), "only real-valued options can be drawn"),
    (MORRIS.replace("levels = 4", "levels = 3"), "morris.levels = 3: must be an even integer"),
    (MORRIS.replace("trajectories = 5", "trajectories = 1"), "morris.trajectories = 1: must be an integer >= 2"),
])
def test_bad_designs_are_one_line(text, message):
    with pytest.raises(BadInput) as e:
        parse_sweep(text, "s.toml")
    assert message in str(e.value) and "\n" not in str(e.value) and str(e.value).startswith("s.toml: ")


@pytest.mark.parametrize("change, message", [
    (("samples = 16", "samples = 24"), "sobol.samples = 24: must be a power of 2"),
    (("uniform = [-0.008, 0.008]", "uniform = [0.008, -0.008]"), "needs low < high"),
])
def test_the_command_refuses_a_bad_design_before_running(tmp_path, change, message):
    bad = tmp_path / "bad.toml"
    bad.write_text(SOBOL.replace(*change))
    one_line_exit_2(vslog("sweep", bad, "--out", tmp_path / "out"), message)
    assert not (tmp_path / "out").exists()


@pytest.fixture(scope="module")
def sobol_dir(tmp_path_factory):
    """A small Sobol' sweep's directory, its runs made by the runner's task body (no Ray)."""
    text = SOBOL.replace("samples = 16", "samples = 8").replace("positioning_steps = 10", "positioning_steps = 300")
    return make_sweep_dir(text, tmp_path_factory.mktemp("sobol") / "sweep")


@pytest.mark.slow
def test_the_sweep_report_ranks_the_parameters_with_sobol_indices(sobol_dir, tmp_path):
    import json

    p = vslog("report", sobol_dir, "--json", "--out", tmp_path / "rep")
    assert p.returncode == 0, p.stderr
    summary = json.loads(p.stdout)
    rows = summary["sobol"]
    assert set(rows[0]) == {"law", "metric", "key", "S1", "S1_conf", "ST", "ST_conf", "samples"}
    assert summary["global_sensitivity"]["samples"] == 8 and summary["global_sensitivity"]["block"] == 5

    def ranking(law, metric):
        return [r["key"] for r in rows if r["law"] == law and r["metric"] == metric]

    roll = "phases.positioning.roll_rate_rad_s_last_100"
    # stacked mono's roll: the tilt and the vertical offset make the vertical disparity, Fv does not
    assert set(ranking("stacked_mono", roll)[:2]) == {DY, TILT}
    assert ranking("stacked_mono", "predicted.roll_rate_rad_s") == ranking("stacked_mono", roll)
    fv = next(r for r in rows if r["law"] == "stacked_mono" and r["metric"] == roll and r["key"] == FV)
    assert fv["ST"] < 0.05
    # real stereo does not roll: its roll has no indices, and the report says why
    assert not ranking("real_stereo", roll)
    assert {"law": "real_stereo", "metric": roll, "reason": "constant over the design"} in \
        summary["global_sensitivity"]["without_indices"]
    md = (tmp_path / "rep" / "sweep_report.md").read_text()
    assert "## Global sensitivity (Sobol' indices)" in md and "figures/sobol_0.png" in md
    assert (tmp_path / "rep" / "figures" / "sobol_0.png").read_bytes()[:4] == b"\x89PNG"


def test_the_shipped_sobol_sweep_draws_the_monte_carlo_errors():
    from vslog.sweep import load_sweep

    sobol, mc = load_sweep("right_camera_sobol"), load_sweep("right_camera_monte_carlo")
    assert sobol.design.method == "sobol" and sobol.design.samples == 512 and not sobol.design.second_order
    assert len(sobol) == 512 * (8 + 2) * 2
    assert [(p.key, p.dist, p.a, p.b) for p in sobol.design.params] == [(p.key, p.dist, p.a, p.b) for p in mc.params]
    assert sobol.base_options["feature_noise"] == 0.0  # all the variance is the errors'


@pytest.mark.slow
def test_the_sweep_report_screens_the_parameters_with_morris(tmp_path):
    from vslog_analysis.sweep_report import write_sweep_report

    text = MORRIS.replace("positioning_steps = 10", "positioning_steps = 200").replace(
        "secondary_steps = 10", "secondary_steps = 0").replace(
        "[[morris.param]]", f'[[morris.param]]\nkey = "{FV}"\nuniform = [440.0, 460.0]\n[[morris.param]]', 1)
    sweep = make_sweep_dir(text, tmp_path / "sweep")
    paths = write_sweep_report(sweep, tmp_path / "rep")
    import json

    summary = json.loads(paths["json"].read_text())
    rows = summary["morris"]
    assert set(rows[0]) == {"law", "metric", "key", "mu_star", "mu_star_conf", "sigma", "mu", "trajectories"}
    assert summary["global_sensitivity"]["method"] == "morris" and summary["global_sensitivity"]["levels"] == 4
    metric = "phases.positioning.roll_rate_rad_s_last_100"
    roll = [r for r in rows if r["law"] == "stacked_mono" and r["metric"] == metric]
    assert [r["key"] for r in roll][-1] == FV  # Fv moves no vertical disparity: screened out
    assert roll[0]["mu_star"] > 20 * roll[-1]["mu_star"] and all(r["trajectories"] == 5 for r in roll)
    md = paths["markdown"].read_text()
    assert "## Global sensitivity (Morris screening)" in md and "figures/morris_0.png" in md
