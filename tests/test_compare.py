"""Step-aligned run comparison (`vslog compare`) on in-memory runs and plain arrays."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vslog.checks import DEFAULT_TOLERANCES, Tolerance, compare_arrays, compare_runs, diff_metadata
from vslog.checks.compare import (
    IGNORED_METADATA,
    check_tolerance_fields,
    diff_field,
    flatten,
    load_tolerances,
    parse_tolerance,
    with_derived,
)
from vslog.errors import BadInput, InvalidValue
from vslog.scenario import load_scenario
from vslog.step import steps_to_arrays
from vslog_sim.experiment import ExperimentConfig, run_experiment
from vslog_sim.kinematic import KinematicBackend

SHORT = dict(positioning_steps=120, secondary_steps=30)


def simulate(law: str = "stacked_mono", noise: float = 0.0, seed: int = 0, **cfg):
    scenario = load_scenario("rough")
    r = run_experiment(KinematicBackend(scenario, feature_noise_px=noise), scenario,
                       ExperimentConfig(law=law, seed=seed, **{**SHORT, **cfg}), command_line=["test", law])
    return steps_to_arrays(r.steps), r


@pytest.fixture(scope="module")
def mono():
    return simulate("stacked_mono", noise=0.3, seed=7)


def test_a_rerun_of_the_same_seed_is_identical(mono):
    again, _ = simulate("stacked_mono", noise=0.3, seed=7)
    diffs, only_b, only_c = compare_arrays(mono[0], again)
    assert only_b == only_c == []
    assert all(d.identical and d.passed for d in diffs)
    assert {d.field for d in diffs} >= {"s", "e1", "v_cmd", "W_rank", "W_kernel_projector", "z_hat"}
    assert "W_kernel" not in {d.field for d in diffs}


def test_another_seed_diverges_at_the_first_step_and_fails(mono):
    other, _ = simulate("stacked_mono", noise=0.3, seed=8)
    diffs = {d.field: d for d in compare_arrays(mono[0], other)[0]}
    s = diffs["s"]
    assert s.first_diff_step == 0 and s.first_violation_step == 0 and not s.passed
    assert s.n_violations == mono[0]["s"].shape[0]
    assert diffs["iteration"].identical and diffs["phase"].identical
    assert 0.1 < s.max_abs < 5  # pixel noise of 0.3 px, and where it leads


def test_the_first_divergent_step_of_a_change_in_the_middle(mono):
    arrays = mono[0]
    cand = {k: v.copy() for k, v in arrays.items()}
    cand["v_cmd"][100:, 5] += 1e-6  # a roll rate of a micro-radian per second, from step 100 on
    cand["W_rank"][140] = 3
    diffs = {d.field: d for d in compare_arrays(arrays, cand)[0]}
    v = diffs["v_cmd"]
    assert (v.first_diff_step, v.first_violation_step, v.n_violations) == (100, 100, len(arrays["v_cmd"]) - 100)
    assert v.max_abs == pytest.approx(1e-6)
    r = diffs["W_rank"]
    assert (r.first_diff_step, r.first_violation_step, r.n_violations, r.max_abs) == (140, 140, 1, 1.0)
    # the same change within a tolerance of 2e-6 rad/s passes, but is not "identical"
    loose = {d.field: d for d in compare_arrays(arrays, cand, {"v_cmd": Tolerance(2e-6, 0)})[0]}
    assert loose["v_cmd"].passed and not loose["v_cmd"].identical and loose["v_cmd"].first_violation_step is None


@given(b=st.floats(-1e6, 1e6), delta=st.floats(-1e3, 1e3), abs_tol=st.floats(0, 10), rel_tol=st.floats(0, 1))
def test_tolerance_is_abs_plus_rel_of_the_baseline(b, delta, abs_tol, rel_tol):
    c = b + delta
    d = diff_field("x", np.array([b]), np.array([c]), Tolerance(abs_tol, rel_tol))
    assert d.passed == (abs(c - b) <= abs_tol + rel_tol * abs(b))
    assert d.identical == (c == b)


def test_nan_matches_nan_only():
    b = np.array([[1.0, np.nan], [np.nan, 2.0], [np.inf, 0.0]])
    same = diff_field("s", b, b.copy(), Tolerance())
    assert same.identical and same.passed
    c = b.copy()
    c[1, 0] = 5.0  # a feature the baseline lost and the candidate saw
    d = diff_field("s", b, c, Tolerance(1e9, 1e9))
    assert not d.passed and d.first_violation_step == 1 and d.first_diff_step == 1
    # counted as what it is, not as an infinite difference (the numbers that differ: none)
    assert d.nan_mismatches == 1 and d.max_abs == 0.0 and d.to_dict()["nan_mismatches"] == 1
    c[2, 1] = 0.5
    d = diff_field("s", b, c, Tolerance())
    assert d.nan_mismatches == 1 and d.max_abs == 0.5 and d.n_violations == 2


def test_compare_cli_says_nan_against_a_number(tmp_path):
    """``vslog compare`` prints a NaN met by a number as that, never as ``inf``."""
    from vslog.cli import main
    from vslog.log.synthetic import write_synthetic_log

    def lose_z_hat(step):
        if step.iteration == 3:
            step.z_hat = float("nan")

    paths = [str(write_synthetic_log(tmp_path / "b.mcap", 6)),
             str(write_synthetic_log(tmp_path / "c.mcap", 6, edit=lose_z_hat))]
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["compare", *paths]) == 1
    text = out.getvalue()
    assert "1 NaN vs number" in text and "inf" not in text, text


def test_the_kernel_is_compared_by_its_projector():
    rng = np.random.default_rng(0)
    k = np.linalg.qr(rng.normal(size=(6, 3)))[0]
    rot = np.linalg.qr(rng.normal(size=(3, 3)))[0]  # another orthonormal basis of the same kernel
    b = {"W_kernel": k[None], "iteration": np.array([0])}
    c = {"W_kernel": (k @ rot)[None], "iteration": np.array([0])}
    assert not np.allclose(b["W_kernel"], c["W_kernel"])
    (it, proj), *_ = compare_arrays(b, c)[:1]
    assert proj.field == "W_kernel_projector" and proj.passed
    assert with_derived(b)["W_kernel_projector"].shape == (1, 6, 6)


def test_runs_of_different_lengths_compare_their_common_steps_and_differ(mono):
    arrays, _ = mono
    short = {k: v[:-10] for k, v in arrays.items()}
    for b, c, longer in ((arrays, short, "baseline"), (short, arrays, "candidate")):
        res = compare_runs("stacked_mono", b, {}, "stacked_mono", c, {})
        assert all(f.identical for f in res.fields) and res.n_steps == 140
        assert res.lengths_differ and not res.passed and not res.identical
        assert res.first_violation_step == 140  # the first step only one run has
        d = res.to_dict()
        assert (d["steps"], d["steps_baseline"], d["steps_candidate"]) == (140, len(b["s"]), len(c["s"]))
        assert res.notes == [f"runs of different lengths: baseline {len(b['s'])} steps, candidate {len(c['s'])}; "
                             f"compared the first 140, the 10 step(s) only the {longer} has count as a difference"]
    # a difference inside the common steps is still found, and comes first
    bent = {**short, "s": short["s"].copy()}
    bent["s"][7, 1] += 1.0
    res = compare_runs("stacked_mono", arrays, {}, "stacked_mono", bent, {})
    assert res.first_violation_step == 7 and {f.field for f in res.fields if not f.passed} == {"s"}
    same = compare_runs("stacked_mono", arrays, {}, "stacked_mono", arrays, {})
    assert same.passed and same.identical and not same.lengths_differ and same.notes == []


def test_different_shapes_of_one_law_are_bad_input(mono):
    arrays, _ = mono
    wider = {**arrays, "e1": np.zeros((len(arrays["e1"]), 3))}
    with pytest.raises(BadInput, match=r"field e1: shape \(150, 4\) in the baseline, \(150, 3\) in the candidate"):
        compare_arrays(arrays, wider)


def test_fields_only_on_one_side_are_listed_not_compared(mono):
    arrays, _ = mono
    newer = {**arrays, "v_extra": np.zeros(len(arrays["s"]))}
    older = {k: v for k, v in arrays.items() if k != "q"}
    diffs, only_b, only_c = compare_arrays(older, newer)
    assert only_b == [] and only_c == ["q", "v_extra"]
    assert "q" not in {d.field for d in diffs}


def test_metadata_changes_ignore_what_is_expected_to_differ():
    b = {"law": "real_stereo", "seed": 0, "command_line": ["vslog", "run"], "created_utc": "2025-01-01T00:00:00",
         "config": {"lambda": 1.0, "gamma": 0.2, "secondary": {"omega": [0.6, 0.6]}}, "python": "3.11.9",
         "summary": {"wall_s": 1.2, "real_time_factor": 300.0, "stages_ms": {"backend": 0.1}}}
    c = {**b, "command_line": ["vslog", "run", "--force"], "created_utc": "2025-02-02T00:00:00",
         "config": {"lambda": 1.5, "gamma": 0.2, "secondary": {"omega": [0.6, 0.7]}}, "numpy": "2.4.0",
         "summary": {"wall_s": 9.9, "real_time_factor": 3.0, "stages_ms": {"backend": 5.0}}}
    changes = {m.key: (m.baseline, m.candidate) for m in diff_metadata(b, c)}
    assert changes == {"config.lambda": (1.0, 1.5), "config.secondary.omega": ([0.6, 0.6], [0.6, 0.7]),
                       "numpy": (None, "2.4.0")}
    assert diff_metadata(b, c, ignore=IGNORED_METADATA + ("config.*", "numpy")) == []
    assert diff_metadata(b, dict(b)) == []
    assert flatten({"a": {"b": {"c": 1}, "d": {}}}) == {"a.b.c": 1, "a.d": {}}


def test_two_laws_compare_what_they_share():
    # a law's own matrices of other shapes (W 4x6 against 3x6, e1 px against m) are left out and
    # listed; the commands, the features and the state are compared, and differ
    sm, _ = simulate("stacked_mono")
    rs, _ = simulate("real_stereo")
    res = compare_runs("stacked_mono", sm, {}, "real_stereo", rs, {})
    assert res.law == "stacked_mono vs real_stereo" and not res.passed
    apart = ["W", "W_singular_values", "e1"]
    assert res.only_in_baseline == apart == res.only_in_candidate
    fields = {f.field: f for f in res.fields}
    assert not set(apart) & set(fields) and {"L", "v_cmd", "s"} <= set(fields)
    assert fields["v_cmd"].first_violation_step == 0 and fields["iteration"].identical
    assert any("runs of two laws" in n for n in res.notes)
    with pytest.raises(BadInput, match="field e1: shape"):  # one law: other shapes are not comparable
        compare_runs("stacked_mono", sm, {}, "stacked_mono", rs, {})


def test_a_changed_gain_shows_in_twists_and_metadata():
    base, rb = simulate("real_stereo")
    cand, rc = simulate("real_stereo", lam=1.1)
    res = compare_runs("real_stereo", base, rb.config.to_dict(), "real_stereo", cand, rc.config.to_dict())
    assert not res.passed
    fields = {f.field: f for f in res.fields}
    assert fields["v_cmd"].first_violation_step == 0 and fields["s"].first_diff_step == 1
    assert fields["W_rank"].identical and fields["s_star"].identical
    assert [(m.key, m.baseline, m.candidate) for m in res.metadata] == [("lambda", 1.0, 1.1)]
    d = res.to_dict()
    assert d["passed"] is False and d["first_violation_step"] == 0
    keys = {"field", "max_abs_diff", "first_diff_step", "first_violation_step", "abs_tol", "rel_tol"}
    assert keys <= set(d["fields"][0])


def test_default_tolerances_cover_every_logged_field(mono):
    fields = set(with_derived(mono[0]))
    assert fields <= set(DEFAULT_TOLERANCES), fields - set(DEFAULT_TOLERANCES)
    for exact in ("iteration", "phase", "valid", "W_rank", "blob_valid"):
        assert DEFAULT_TOLERANCES[exact] == Tolerance()


def test_tolerance_options_and_files(tmp_path):
    assert parse_tolerance("v_cmd=1e-6,1e-4") == ("v_cmd", Tolerance(1e-6, 1e-4))
    assert parse_tolerance("s=0.5") == ("s", Tolerance(0.5, 0.0))
    for bad in ("v_cmd", "v_cmd=", "=1", "v_cmd=a", "v_cmd=1,2,3", "v_cmd=-1", "v_cmd=inf"):
        with pytest.raises(InvalidValue, match="^tolerance ") as err:  # the library names no option
            parse_tolerance(bad)
        assert err.value.name == "tolerance" and "--" not in str(err.value)
    f = tmp_path / "tol.toml"
    f.write_text("[tolerance.s]\nabs = 0.01\n[tolerance.v_cmd]\nabs = 1e-6\nrel = 1e-3\n")
    assert load_tolerances(f) == {"s": Tolerance(0.01, 0.0), "v_cmd": Tolerance(1e-6, 1e-3)}
    for text, message in (("[tolerance.s]\nabs = 'x'\n", r"\[tolerance.s\] abs and rel must be numbers"),
                          ("[tolerance.s]\nabsolute = 1\n", r"\[tolerance.s\] takes abs and/or rel"),
                          ("s = 1\n", "expected only"), ("[tolerance\n", "not valid TOML")):
        f.write_text(text)
        with pytest.raises(BadInput, match=message):
            load_tolerances(f)
    with pytest.raises(BadInput, match="tolerance for unknown field 'v_cmnd'"):
        check_tolerance_fields({"v_cmnd": Tolerance()}, {"v_cmd", "s"})
