"""The rules engine of `vslog check` on plain dicts: parsing, every op, keys, reductions, filters."""

from __future__ import annotations

import math
import operator
import xml.etree.ElementTree as ET
from importlib import resources

import pytest
from hypothesis import given
from hypothesis import strategies as st

from vslog.checks import RuleError, RunVerdicts, evaluate, junit_xml, load_rules, lookup, parse_rules
from vslog.errors import BadInput

#: A report shaped like the report JSON (docs/report.md), with the kinematic backend's numbers on `rough`.
REPORT = {
    "law": "stacked_mono", "steps": 900, "calibration": "rough",
    "rank": {"L_st": {"min": 3, "max": 3}, "L_sm": {"min": 4, "max": 4}, "W": {"min": 4, "max": 4}},
    "kernel_vs_eq6_max_angle_deg": 1e-7,
    "phases": {"positioning": {"final_error_px": [0.18, 4.01, 0.18, -3.93], "roll_rate_rad_s_last_100": 0.066,
                               "measured_roll_rate_rad_s_last_100": 0.065,
                               "time_constant_s": 1.33, "time_constant_ratio": 1.33, "error_fit_r2": 0.997,
                               "velocity_fit_r2": 0.997},
               "secondary": {"roll_rate_rad_s_rms": 0.066, "error_px_rms": 2.81, "twist_kernel_fraction_L_st": 0.99999,
                             "object_distance_m": {"min": 0.4446, "max": 0.4448, "mean": 0.4447}}},
    "depth": {"rmse_m": 0.0027},
    "agreement": {"ok": True},
    "agrees_with_controller": True,
}


def rule_toml(key: str = "rank.L_st.max", op: str = "==", value: str = "3", **extra: str) -> str:
    lines = [f'key = "{key}"', f'op = "{op}"', f"value = {value}"] + [f"{k} = {v}" for k, v in extra.items()]
    return "[[rule]]\n" + "\n".join(lines) + "\n"


def one(text: str, report: dict = REPORT, law: str | None = None):
    (res,) = evaluate(parse_rules(text), report, law)
    return res


OPS = {"<": operator.lt, "<=": operator.le, "==": operator.eq, ">=": operator.ge, ">": operator.gt}
finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@given(op=st.sampled_from(sorted(OPS)), x=finite | st.integers(-10**6, 10**6), bound=finite | st.integers(-50, 50))
def test_every_op_agrees_with_python(op, x, bound):
    rules = parse_rules(rule_toml("a.b", op, repr(float(bound)) if isinstance(bound, float) else str(bound)))
    (res,) = evaluate(rules, {"law": "real_stereo", "a": {"b": x}})
    assert res.status == ("pass" if OPS[op](x, bound) else "fail")
    assert res.value == x
    if res.status == "fail":
        assert "a.b = " in res.message and f"expected {op}" in res.message


@given(x=finite, bound=finite, tol=st.floats(0, 1e6))
def test_equality_with_tolerance(x, bound, tol):
    res = one(rule_toml("a", "==", repr(bound), tol=repr(tol)), {"law": "real_stereo", "a": x})
    assert res.passed == (abs(x - bound) <= tol)


@pytest.mark.parametrize("bound, expected", [(0.0, "pass"), (0.5, "fail")])
def test_the_boundary_belongs_to_non_strict_ops_only(bound, expected):
    report = {"law": "real_stereo", "a": 0.0}
    assert one(rule_toml("a", "<=", repr(bound)), report).status == "pass"
    assert one(rule_toml("a", "<", "0.0"), report).status == "fail"
    assert one(rule_toml("a", ">=", repr(bound)), report).status == expected


def test_booleans_compare_with_equality_only():
    assert one(rule_toml("agrees_with_controller", "==", "true")).status == "pass"
    assert one(rule_toml("agrees_with_controller", "==", "false")).status == "fail"
    with pytest.raises(RuleError, match=r"rule 1 \(agrees_with_controller\): a boolean value needs op \"==\""):
        parse_rules(rule_toml("agrees_with_controller", "<", "true"))


def test_a_boolean_report_value_against_a_number_is_bad_input_not_a_pass():
    # True == 1 in Python: the engine must not let that through
    with pytest.raises(RuleError, match=r"rule 1 \(agrees_with_controller\): the bound is a number"):
        one(rule_toml("agrees_with_controller", "==", "1"))
    with pytest.raises(RuleError, match=r"rule 1 \(rank.L_st.max\): the bound is a boolean"):
        one(rule_toml("rank.L_st.max", "==", "true"))


def test_list_values_need_an_index_or_a_reduction():
    with pytest.raises(RuleError,
                       match=r"rule 1 \(phases.positioning.final_error_px\): the report value is a list of 4"):
        one(rule_toml("phases.positioning.final_error_px", "<", "10"))
    assert one(rule_toml("phases.positioning.final_error_px[1]", ">", "4")).value == 4.01
    assert one(rule_toml("phases.positioning.final_error_px[-1]", "<", "-3.9")).value == -3.93
    with pytest.raises(RuleError, match=r"index \[4\] out of range"):
        one(rule_toml("phases.positioning.final_error_px[4]", "<", "1"))


@pytest.mark.parametrize("reduce, expected", [
    ("max_abs", 4.01), ("max", 4.01), ("min", -3.93), ("norm", math.sqrt(0.18**2 * 2 + 4.01**2 + 3.93**2)),
])
def test_reductions(reduce, expected):
    res = one(rule_toml("phases.positioning.final_error_px", ">", "0", reduce=f'"{reduce}"'))
    assert res.value == pytest.approx(expected)


def test_abs_is_for_one_number():
    assert one(rule_toml("phases.positioning.final_error_px[3]", ">", "3.9", reduce='"abs"')).status == "pass"
    with pytest.raises(RuleError, match="reduce 'abs' is for one number"):
        one(rule_toml("phases.positioning.final_error_px", ">", "3.9", reduce='"abs"'))


def test_unknown_keys_name_the_rule_and_where_the_path_stops():
    text = rule_toml() + rule_toml("phases.positioning.roll_rate_last_100", "<", "1")
    with pytest.raises(RuleError) as exc:
        evaluate(parse_rules(text), REPORT)
    msg = str(exc.value)
    assert msg.startswith("rule 2 (phases.positioning.roll_rate_last_100): unknown key: no 'roll_rate_last_100' in "
                          "phases.positioning")
    assert "roll_rate_rad_s_last_100" in msg  # the keys that do exist, to spot the typo
    assert isinstance(exc.value, BadInput)
    with pytest.raises(RuleError, match=r"rule 1 \(rank.L_st\[0\]\): unknown key: rank.L_st is not a list"):
        one(rule_toml("rank.L_st[0]"))
    with pytest.raises(KeyError):
        lookup(REPORT, "rank.L_st.mean")
    assert lookup(REPORT, "phases.positioning.final_error_px[1]") == 4.01


def test_rules_on_a_phase_the_run_did_not_have_are_skipped():
    report = {"law": "real_stereo", "phases": {"positioning": {"steps": 20, "x": 1.0}, "secondary": {"steps": 0}}}
    res = one(rule_toml("phases.secondary.roll_rate_rad_s_rms", "<", "0.005"), report)
    assert res.status == "skip" and res.message == "the run has no steps in phases.secondary"
    with pytest.raises(RuleError, match="unknown key: no 'y' in phases.positioning"):
        one(rule_toml("phases.positioning.y", "<", "1"), report)


def test_null_or_nan_values_fail_with_a_reason():
    for v in (None, math.nan):
        res = one(rule_toml("a", "<", "1"), {"law": "real_stereo", "a": v})
        assert res.status == "fail" and "no finite value" in res.message


def test_law_and_calibration_filters_skip_other_runs():
    text = (rule_toml("phases.positioning.roll_rate_rad_s_last_100", ">", "0.02", law='"stacked_mono"')
            + rule_toml("phases.positioning.roll_rate_rad_s_last_100", "<", "0.005", law='"real_stereo"')
            + rule_toml("phases.positioning.final_error_px", "<", "1", reduce='"max_abs"', calibration='"ideal"'))
    sm = evaluate(parse_rules(text), REPORT)
    assert [r.status for r in sm] == ["pass", "skip", "skip"]
    assert sm[1].message == "only for law real_stereo" and sm[2].message == "only for calibration ideal"
    # the law argument wins over the report's own (a caller who knows better)
    rs = evaluate(parse_rules(text), REPORT, law="real_stereo")
    assert [r.status for r in rs] == ["skip", "fail", "skip"]
    # a list of calibrations: any of them
    both = one(rule_toml("depth.rmse_m", "<", "1", calibration='["ideal", "rough"]'))
    assert both.status == "pass" and both.rule.scope == "ideal|rough"
    assert one(rule_toml("depth.rmse_m", "<", "1", calibration='["ideal", "lab"]')).message == \
        "only for calibration ideal or lab"
    assert sm[0].rule.scope == "stacked_mono" and sm[2].rule.scope == "ideal"
    # a skipped rule never looks its key up: a key a run cannot have is fine for other laws
    assert one(rule_toml("no.such.key", "<", "1", law='"real_stereo"')).status == "skip"


@pytest.mark.parametrize("text, message", [
    ("[[rule]]\nkey = 'a'\nop = '<'\nvalue = 1\n[[rule", "<string>: not valid TOML"),
    ("title = 'x'\n", "<string>: no [[rule]] tables"),
    ("[rules]\nkey = 'a'\n", "unknown top-level key(s) ['rules']"),
    (rule_toml(op="=<"), "rule 1 (rank.L_st.max): 'op' must be one of < <= == >= >, got '=<'"),
    (rule_toml(value='"3"'), "rule 1 (rank.L_st.max): 'value' must be a number or a boolean, got str '3'"),
    (rule_toml(value="[3, 3]"), "rule 1 (rank.L_st.max): 'value' must be a number or a boolean, got list"),
    (rule_toml(value="nan"), "rule 1 (rank.L_st.max): 'value' must not be nan"),
    ("[[rule]]\nkey = 'a'\nop = '<'\n", "rule 1 (a): no 'value'"),
    ("[[rule]]\nop = '<'\nvalue = 1\n", "rule 1: 'key' must be a dotted path"),
    (rule_toml(key="a..b"), "rule 1 (a..b): malformed key segment ''"),
    (rule_toml(key="a[x]"), "rule 1 (a[x]): malformed key segment 'a[x]'"),
    (rule_toml(vlaue="3"), "rule 1 (rank.L_st.max): unknown field(s) ['vlaue']"),
    (rule_toml(law='" "'), "rule 1 (rank.L_st.max): 'law' must name a law"),
    (rule_toml(calibration="3"), "'calibration' must be a scenario name or a list of names, got 3"),
    (rule_toml(calibration="[]"), "'calibration' must be a scenario name or a list of names, got []"),
    (rule_toml(why="3"), "rule 1 (rank.L_st.max): 'why' must be a string, got int 3"),
    (rule_toml(reduce='"sum"'), "'reduce' must be one of abs, max_abs, max, min, norm, got 'sum'"),
    (rule_toml(op="<", tol="0.1"), "'tol' only goes with op \"==\""),
    (rule_toml(tol="-1"), "'tol' must be a number >= 0"),
    (rule_toml() + rule_toml(key="b", op=">", value="true"), "rule 2 (b): a boolean value needs op"),
])
def test_malformed_rules_are_one_clear_line(text, message):
    with pytest.raises(RuleError) as exc:
        parse_rules(text)
    assert message in str(exc.value)
    assert "\n" not in str(exc.value)


def test_rules_files_by_path(tmp_path):
    with pytest.raises(RuleError, match=r"rules file .*nope.toml: no such file"):
        load_rules(tmp_path / "nope.toml")
    f = tmp_path / "mine.toml"
    f.write_text(rule_toml())
    (r,) = load_rules(f)
    assert (r.index, r.key, r.op, r.value, r.title) == (1, "rank.L_st.max", "==", 3, "rank.L_st.max == 3")
    f.write_text("[[rule]]\nkey = 1\n")
    with pytest.raises(RuleError, match=rf"{f}: rule 1: 'key' must be"):
        load_rules(f)


def test_the_paper_rules_ship_as_package_data_and_each_quotes_a_claim():
    assert resources.files("vslog.data.rules").joinpath("paper.toml").is_file()
    rules = load_rules()
    assert rules == load_rules("paper")
    assert len(rules) >= 12
    assert all(r.why and r.name for r in rules)
    keys = {r.key for r in rules}
    for key in ("rank.L_st.min", "rank.L_st.max", "rank.L_sm.min", "rank.L_sm.max", "kernel_vs_eq6_max_angle_deg",
                "phases.positioning.roll_rate_rad_s_last_100", "phases.secondary.roll_rate_rad_s_rms",
                "depth.rmse_m"):
        assert key in keys
    # the roll claims are law-specific, in both phases
    roll = {(r.key, r.law, r.op) for r in rules if "roll_rate" in r.key}
    assert roll == {("phases.positioning.roll_rate_rad_s_last_100", "stacked_mono", ">"),
                    ("phases.positioning.roll_rate_rad_s_last_100", "real_stereo", "<"),
                    ("phases.positioning.measured_roll_rate_rad_s_last_100", "stacked_mono", ">"),
                    ("phases.positioning.measured_roll_rate_rad_s_last_100", "real_stereo", "<"),
                    ("phases.secondary.roll_rate_rad_s_rms", "stacked_mono", ">"),
                    ("phases.secondary.roll_rate_rad_s_rms", "real_stereo", "<")}


def test_the_paper_rules_pass_the_paper_result_and_catch_the_roll_coming_back():
    rules = load_rules()
    assert all(r.passed for r in evaluate(rules, REPORT))
    stereo = {**REPORT, "law": "real_stereo", "rank": {**REPORT["rank"], "W": {"min": 3, "max": 3}},
              "phases": {"positioning": {**REPORT["phases"]["positioning"], "roll_rate_rad_s_last_100": 0.0,
                                         "measured_roll_rate_rad_s_last_100": 0.0003},
                         "secondary": {**REPORT["phases"]["secondary"], "roll_rate_rad_s_rms": 0.0}}}
    assert all(r.passed for r in evaluate(rules, stereo))
    # a real-stereo change that brings the roll back fails the roll rules, commanded and measured
    regressed = {**stereo, "phases": REPORT["phases"]}
    failed = [r.rule.name for r in evaluate(rules, regressed) if not r.passed]
    assert failed == ["real stereo drives the roll rate to zero",
                      "real stereo: the rig really stops rolling (measured twist)",
                      "real stereo: no roll while turning around the object"]
    # a stacked-mono run without the roll (e.g. a law that stacks properly by mistake) fails too
    failed = [r.rule.name for r in evaluate(rules, {**stereo, "law": "stacked_mono", "rank": REPORT["rank"]})
              if not r.passed]
    assert failed == ["stacked mono keeps a persistent roll rate",
                      "stacked mono: the rig really rolls (measured twist)",
                      "stacked mono: roll while turning around the object"]
    # ... but only on the rough rig: with an ideal one s* is reached and the roll dies out
    ideal = {**stereo, "law": "stacked_mono", "rank": REPORT["rank"], "calibration": "ideal",
             "phases": {**stereo["phases"], "positioning": {**stereo["phases"]["positioning"],
                                                            "final_error_px": [0.001, -0.002, 0.003, -0.002]}}}
    assert [r.rule.name for r in evaluate(rules, ideal) if not r.passed] == []
    # a real-stereo run with the stacked W (rank 4) is caught by the rank rules
    failed = [r.rule.name for r in evaluate(rules, {**stereo, "rank": REPORT["rank"]}) if not r.passed]
    assert failed == ["real stereo: W = L_3D(p*) has rank 3", "real stereo: W = L_3D(p*) has rank 3 (max)"]


def test_junit_xml_parses_with_one_suite_per_run_and_one_case_per_rule():
    rules = parse_rules(rule_toml() + rule_toml("depth.rmse_m", "<", "0.001", why='"eq. 14 <depth> & co"')
                        + rule_toml("rank.L_sm.max", "==", "4", law='"real_stereo"'))
    runs = [RunVerdicts("runs/stacked_mono.mcap", "stacked_mono", evaluate(rules, REPORT)),
            RunVerdicts("runs/real_stereo.mcap", "real_stereo", evaluate(rules, {**REPORT, "law": "real_stereo"}))]
    root = ET.fromstring(junit_xml(runs).encode())
    assert root.tag == "testsuites"
    assert (root.get("tests"), root.get("failures"), root.get("skipped")) == ("6", "2", "1")
    suites = root.findall("testsuite")
    assert [s.get("name") for s in suites] == ["runs/stacked_mono.mcap (stacked_mono)",
                                              "runs/real_stereo.mcap (real_stereo)"]
    cases = suites[0].findall("testcase")
    assert [c.get("name") for c in cases] == ["rule 1: rank.L_st.max == 3", "rule 2: depth.rmse_m < 0.001",
                                              "rule 3: rank.L_sm.max == 4"]
    assert cases[0].find("failure") is None and cases[0].find("skipped") is None
    failure = cases[1].find("failure")
    assert failure.get("message") == "depth.rmse_m = 0.0027, expected < 0.001"
    assert "why: eq. 14 <depth> & co" in failure.text  # escaped in the file, intact once parsed
    assert cases[2].find("skipped").get("message") == "only for law real_stereo"
    assert suites[1].findall("testcase")[2].find("skipped") is None
    assert {p.get("name"): p.get("value") for p in suites[0].iter("property")}["law"] == "stacked_mono"


@pytest.mark.slow
def test_the_paper_rules_are_in_the_wheel_and_found_from_it(tmp_path):
    """Package data: an installed vslog (here: the wheel on sys.path, zip-imported) finds paper.toml."""
    import shutil
    import subprocess
    import sys
    import zipfile
    from pathlib import Path

    uv = shutil.which("uv")
    if uv is None:
        pytest.skip("uv is not on PATH")
    root = Path(__file__).resolve().parents[1]
    build = subprocess.run([uv, "build", "--wheel", "-o", str(tmp_path), str(root)], capture_output=True, text=True,
                           timeout=300)
    if build.returncode != 0:
        pytest.skip(f"cannot build a wheel here: {build.stderr.strip().splitlines()[-1:]}")
    (wheel,) = tmp_path.glob("vslog-*.whl")
    assert "vslog/data/rules/paper.toml" in zipfile.ZipFile(wheel).namelist()
    code = ("import sys; sys.path.insert(0, sys.argv[1]); import vslog; assert sys.argv[1] in vslog.__file__; "
            "from vslog.checks import load_rules; print(len(load_rules()))")
    out = subprocess.run([sys.executable, "-c", code, str(wheel)], capture_output=True, text=True, timeout=60,
                         cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert int(out.stdout) == len(load_rules())
