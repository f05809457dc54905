"""`vslog check` and `vslog compare` through real subprocesses, on report JSON files and on
real kinematic runs logged to MCAP."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from tests.test_check_rules import REPORT

from .conftest import CI_LENGTH, one_line_exit_2, vslog


@pytest.fixture
def reports(tmp_path) -> tuple[Path, Path]:
    sm = tmp_path / "stacked_mono.json"
    sm.write_text(json.dumps(REPORT))
    rs = tmp_path / "real_stereo.json"
    stereo = json.loads(json.dumps(REPORT))
    stereo["law"] = "real_stereo"
    stereo["rank"]["W"] = {"min": 3, "max": 3}
    stereo["phases"]["positioning"]["roll_rate_rad_s_last_100"] = 0.0
    stereo["phases"]["positioning"]["measured_roll_rate_rad_s_last_100"] = 0.0003
    stereo["phases"]["secondary"]["roll_rate_rad_s_rms"] = 0.0
    rs.write_text(json.dumps(stereo))
    return sm, rs


def test_check_passes_the_paper_result_with_tables_and_junit(tmp_path, reports):
    junit = tmp_path / "out" / "paper.xml"
    out = vslog("check", *reports, "--junit", junit)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "phases.positioning.roll_rate_rad_s_last_100" in out.stdout and "passed: 2 run(s)" in out.stdout
    root = ET.parse(junit).getroot()
    assert len(root.findall("testsuite")) == 2 and root.get("failures") == "0"


def test_check_fails_with_exit_1_when_the_roll_comes_back(tmp_path, reports):
    sm, rs = reports
    bad = json.loads(rs.read_text())
    bad["phases"]["positioning"]["roll_rate_rad_s_last_100"] = 0.066
    rs.write_text(json.dumps(bad))
    junit = tmp_path / "j.xml"
    out = vslog("check", sm, rs, "--junit", junit, "--json")
    assert out.returncode == 1, out.stderr
    verdicts = json.loads(out.stdout)
    assert verdicts["passed"] is False and [r["passed"] for r in verdicts["runs"]] == [True, False]
    failed = [r for r in verdicts["runs"][1]["results"] if r["status"] == "fail"]
    assert [(r["key"], r["law"], r["actual"]) for r in failed] == [
        ("phases.positioning.roll_rate_rad_s_last_100", "real_stereo", 0.066)]
    assert "cancelled" in failed[0]["why"]
    failures = ET.parse(junit).getroot().findall(".//failure")
    assert len(failures) == 1 and "roll_rate_rad_s_last_100 = 0.066, expected < 0.005" in failures[0].get("message")


def test_check_a_list_of_reports_names_each_by_its_source(tmp_path, reports):
    both = tmp_path / "reports.json"
    docs = [dict(json.loads(p.read_text()), source=f"runs/{p.stem}.mcap") for p in reports]
    both.write_text(json.dumps(docs))
    out = vslog("check", both, "--json")
    assert out.returncode == 0, out.stderr
    assert [r["path"] for r in json.loads(out.stdout)["runs"]] == ["runs/stacked_mono.mcap", "runs/real_stereo.mcap"]


def test_check_with_a_rules_file_of_ones_own(tmp_path, reports):
    rules = tmp_path / "lab.toml"
    rules.write_text('[[rule]]\nkey = "depth.rmse_m"\nop = "<="\nvalue = 0.001\nwhy = "our lab wants 1 mm"\n')
    out = vslog("check", reports[0], "--rules", rules)
    assert out.returncode == 1 and "FAIL rule 1: depth.rmse_m = 0.0027, expected <= 0.001" in out.stdout
    assert "why: our lab wants 1 mm" in out.stdout


@pytest.mark.parametrize("rules, message", [
    ('[[rule]]\nkey = "phases.positioning.roll_rate"\nop = "<"\nvalue = 1\n',
     "rule 1 (phases.positioning.roll_rate): unknown key: no 'roll_rate' in phases.positioning"),
    ('[[rule]]\nkey = "depth.rmse_m"\nop = "<"\nvalue = "small"\n',
     "rule 1 (depth.rmse_m): 'value' must be a number or a boolean, got str 'small'"),
    ('[[rule]]\nkey = "depth.rmse_m"\nop = "<"\nvalue = 1\n[[rule]\n', "not valid TOML"),
    ('[[rule]]\nkey = "phases.positioning.final_error_px"\nop = "<"\nvalue = 10\n',
     "rule 1 (phases.positioning.final_error_px): the report value is a list of 4"),
])
def test_bad_rules_are_one_line_and_exit_2(tmp_path, reports, rules, message):
    f = tmp_path / "bad.toml"
    f.write_text(rules)
    one_line_exit_2(vslog("check", reports[0], "--rules", f), message)


def test_check_bad_inputs(tmp_path, reports):
    one_line_exit_2(vslog("check", tmp_path / "nope.mcap"), "nope.mcap: no such file")
    one_line_exit_2(vslog("check", reports[0], "--rules", tmp_path / "none.toml"), "none.toml: no such file")
    garbage = tmp_path / "r.json"
    garbage.write_text("{not json")
    one_line_exit_2(vslog("check", garbage), "r.json: not a readable report JSON")
    garbage.write_text("[1, 2]")
    one_line_exit_2(vslog("check", garbage), "a report JSON is an object (or a list of them)")
    garbage.write_text("{}")
    one_line_exit_2(vslog("check", garbage), "r.json: the report names no law")
    notmcap = tmp_path / "run.mcap"
    notmcap.write_bytes(b"not an mcap file at all")
    out = vslog("check", notmcap)
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1 and "Traceback" not in out.stderr


# -- real runs, logged to MCAP ---------------------------------------------------------------

@pytest.fixture(scope="module")
def runs(tmp_path_factory, ci_runs) -> dict[str, Path]:
    """Two kinematic runs of both laws, same seed, short (CI length: ``a`` is the session's), and
    one with a gain changed."""
    base = tmp_path_factory.mktemp("runs")
    short = [*CI_LENGTH, "--no-progress"]
    for name, extra in (("b", []), ("gain", ["--lambda", "1.2"])):
        out = vslog("run", "--backend", "kinematic", "--law", "both", "--calibration", "rough",
                    "--out", base / name, *short, *extra)
        assert out.returncode == 0, out.stderr
    return {"a": ci_runs, **{name: base / name for name in ("b", "gain")}}


@pytest.mark.slow
def test_check_real_runs_with_the_shipped_rules(runs, tmp_path):
    junit = tmp_path / "j.xml"
    out = vslog("check", runs["a"] / "stacked_mono.mcap", runs["a"] / "real_stereo.mcap", "--junit", junit, "--json")
    assert out.returncode == 0, out.stdout + out.stderr
    verdicts = json.loads(out.stdout)
    assert verdicts["passed"] and {r["law"] for r in verdicts["runs"]} == {"stacked_mono", "real_stereo"}
    values = {(run["law"], r["key"]): r["actual"] for run in verdicts["runs"] for r in run["results"]
              if r["status"] == "pass"}
    assert values[("stacked_mono", "phases.positioning.roll_rate_rad_s_last_100")] == pytest.approx(0.066, abs=0.01)
    assert values[("real_stereo", "phases.positioning.roll_rate_rad_s_last_100")] < 1e-9
    root = ET.parse(junit).getroot()
    assert root.get("failures") == "0" and int(root.get("tests")) == 2 * len(verdicts["runs"][0]["results"])


def test_compare_a_rerun_of_the_same_seed_passes_exactly(runs):
    for law in ("stacked_mono", "real_stereo"):
        out = vslog("compare", runs["a"] / f"{law}.mcap", runs["b"] / f"{law}.mcap", "--exact", "--json")
        assert out.returncode == 0, out.stdout + out.stderr
        res = json.loads(out.stdout)
        assert res["passed"] and res["identical"] and res["metadata_changes"] == [], res["metadata_changes"]
        assert all(f["max_abs_diff"] == 0 and f["first_diff_step"] is None for f in res["fields"])
    out = vslog("compare", runs["a"] / "real_stereo.mcap", runs["b"] / "real_stereo.mcap")
    assert out.returncode == 0 and "passed: identical" in out.stdout


def test_compare_a_changed_gain_fails_and_says_where_and_what(runs):
    out = vslog("compare", runs["a"] / "real_stereo.mcap", runs["gain"] / "real_stereo.mcap", "--json")
    assert out.returncode == 1
    res = json.loads(out.stdout)
    fields = {f["field"]: f for f in res["fields"]}
    assert fields["v_cmd"]["first_violation_step"] == 0 and fields["s"]["first_violation_step"] == 1
    assert fields["W_rank"]["passed"] and fields["iteration"]["passed"]
    changes = {m["key"]: (m["baseline"], m["candidate"]) for m in res["metadata_changes"]}
    assert changes["config.lambda"] == (1.0, 1.2)
    assert "command_line" not in changes
    table = vslog("compare", runs["a"] / "real_stereo.mcap", runs["gain"] / "real_stereo.mcap")
    assert table.returncode == 1 and "DIFFERS" in table.stdout and "config.lambda" in table.stdout
    # loose enough tolerances make it pass, but never "identical"
    loose = vslog("compare", runs["a"] / "real_stereo.mcap", runs["gain"] / "real_stereo.mcap",
                  *[f"--tol={f}=1e3,0" for f in fields if f not in ("iteration", "phase")], "--json")
    assert loose.returncode == 0 and json.loads(loose.stdout)["identical"] is False


@pytest.mark.slow
def test_compare_bad_inputs(runs, tmp_path):
    a = runs["a"]
    two = vslog("compare", a / "stacked_mono.mcap", a / "real_stereo.mcap")  # two laws: what they share
    assert two.returncode == 1 and "stacked_mono vs real_stereo" in two.stdout, two.stdout + two.stderr
    assert "note: runs of two laws: baseline stacked_mono, candidate real_stereo" in two.stdout
    short = tmp_path / "short"
    assert vslog("run", "--backend", "kinematic", "--law", "real_stereo", "--positioning-steps", "300",
                 "--secondary-steps", "10", "--out", short, "--no-progress").returncode == 0
    differ = vslog("compare", a / "real_stereo.mcap", short / "real_stereo.mcap")  # a difference, not bad input
    assert differ.returncode == 1, differ.stdout + differ.stderr
    assert "real_stereo, 360 vs 310 steps (compared the first 310)" in differ.stdout
    assert "FAILED: the lengths differ (360 vs 310 steps), first at step 310" in differ.stdout
    res = json.loads(vslog("compare", short / "real_stereo.mcap", a / "real_stereo.mcap", "--json").stdout)
    assert (res["passed"], res["steps"], res["steps_baseline"], res["steps_candidate"]) == (False, 310, 310, 360)
    assert res["first_violation_step"] == 310 and all(f["passed"] for f in res["fields"])
    one_line_exit_2(vslog("compare", a / "real_stereo.mcap", a / "real_stereo.mcap", "--tol", "v_cmnd=1"),
                    "tolerance for unknown field 'v_cmnd'")
    one_line_exit_2(vslog("compare", a / "real_stereo.mcap", a / "real_stereo.mcap", "--tol", "v_cmd=x"),
                    "--tol 'v_cmd=x'")
    one_line_exit_2(vslog("compare", a / "real_stereo.mcap", tmp_path / "nope.mcap"), "nope.mcap: no such file")
