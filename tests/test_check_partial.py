"""`vslog check` on unfinished runs: a truncated log or a run that stopped early fails (exit 1)
unless the rules file says ``allow_partial = true``; the table, ``--json`` and JUnit say why.
Also: ``--junit`` refuses an existing file without ``--force``; strings from files are text."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from tests.test_check_rules import REPORT
from vslog.checks.completeness import completeness, completeness_result

from .conftest import SUBPROCESS_TIMEOUT_S, vslog

ALLOW = """allow_partial = true

[[rule]]
key = "rank.L_st.max"
op = "=="
value = 3
"""


@pytest.fixture(scope="module")
def kinematic_run(ci_runs) -> Path:
    return ci_runs / "stacked_mono.mcap"


def truncated_copy(src: Path, dst: Path, fraction: float = 0.5) -> Path:
    data = src.read_bytes()
    dst.write_bytes(data[: int(len(data) * fraction)])
    return dst


def test_a_whole_run_passes_rule_0(kinematic_run):
    out = vslog("check", kinematic_run, "--json")
    assert out.returncode == 0, out.stdout + out.stderr
    run = json.loads(out.stdout)["runs"][0]
    assert run["completeness"] == "complete" and run["stopped_reason"] is None
    assert run["results"][0]["key"] == "completeness" and run["results"][0]["status"] == "pass"


def test_a_truncated_log_fails_in_table_json_and_junit(tmp_path, kinematic_run):
    t = truncated_copy(kinematic_run, tmp_path / "t.mcap")
    junit = tmp_path / "j.xml"
    table = vslog("check", t)
    assert table.returncode == 1, table.stdout + table.stderr
    assert "completeness" in table.stdout and "truncated" in table.stdout and "FAILED" in table.stdout
    out = vslog("check", t, "--json", "--junit", junit)
    assert out.returncode == 1, out.stderr
    doc = json.loads(out.stdout)
    run = doc["runs"][0]
    assert doc["passed"] is False and run["passed"] is False and run["completeness"] == "truncated"
    rule0 = run["results"][0]
    assert rule0["status"] == "fail" and "truncated" in rule0["message"] and "of 360 steps" in rule0["message"]
    assert rule0["actual"] == "truncated"
    # the other rules are judged as usual: only rule 0 says the run is partial
    failures = ET.parse(junit).getroot().findall(".//failure")
    assert any("truncated" in f.get("message", "") for f in failures)
    props = {p.get("name"): p.get("value") for p in ET.parse(junit).getroot().iter("property")}
    assert props["completeness"] == "truncated"


def test_allow_partial_accepts_a_truncated_log_and_says_so(tmp_path, kinematic_run):
    t = truncated_copy(kinematic_run, tmp_path / "t.mcap", 0.6)
    rules = tmp_path / "rules.toml"
    rules.write_text(ALLOW)
    out = vslog("check", t, "--rules", rules)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "allow_partial" in out.stdout and "truncated" in out.stdout
    j = json.loads(vslog("check", t, "--rules", rules, "--json").stdout)
    assert j["allow_partial"] is True and j["runs"][0]["completeness"] == "truncated" and j["passed"] is True


def test_allow_partial_must_be_a_boolean(tmp_path, kinematic_run):
    rules = tmp_path / "rules.toml"
    rules.write_text(ALLOW.replace("true", '"yes"', 1))
    out = vslog("check", kinematic_run, "--rules", rules)
    assert out.returncode == 2 and "allow_partial" in out.stderr and "Traceback" not in out.stderr


@pytest.mark.parametrize("report, kind, reason", [
    ({}, "complete", None),
    ({"truncated": True}, "truncated", None),
    ({"stopped_reason": "interrupted"}, "stopped_early", "interrupted"),
    ({"completeness": "stopped_early", "stopped_reason": "features lost for more than 1 s"}, "stopped_early",
     "features lost for more than 1 s"),
    ({"phases": {"positioning": {"complete": True}, "secondary": {"complete": False}}}, "stopped_early", None),
])
def test_completeness_of_reports(report, kind, reason):
    full = {**json.loads(json.dumps(REPORT)), **report}
    if "phases" in report:
        full["phases"] = {k: {**REPORT["phases"].get(k, {}), **v} for k, v in report["phases"].items()}
    assert completeness(full) == (kind, reason)
    assert completeness_result(full).status == ("pass" if kind == "complete" else "fail")
    assert completeness_result(full, allow_partial=True).status == "pass"


def test_a_stopped_early_report_fails_with_its_reason(tmp_path):
    r = dict(json.loads(json.dumps(REPORT)), stopped_reason="interrupted", steps=120)
    r["config"] = {**r.get("config", {}), "positioning_steps": 300, "secondary_steps": 600}
    p = tmp_path / "r.json"
    p.write_text(json.dumps(r))
    out = vslog("check", p, "--json")
    assert out.returncode == 1
    rule0 = json.loads(out.stdout)["runs"][0]["results"][0]
    assert rule0["status"] == "fail" and "interrupted" in rule0["message"] and "120 of 900 steps" in rule0["message"]


def test_junit_refuses_an_existing_file_without_force(tmp_path, kinematic_run):
    junit = tmp_path / "j.xml"
    junit.write_text("keep me")
    out = vslog("check", kinematic_run, "--junit", junit)
    assert out.returncode == 2 and "already exists" in out.stderr and "--force" in out.stderr
    assert junit.read_text() == "keep me"
    out = vslog("check", kinematic_run, "--junit", junit, "--force")
    assert out.returncode == 0, out.stderr
    assert ET.parse(junit).getroot().tag == "testsuites"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary left


def test_markup_in_names_is_printed_as_text(tmp_path, kinematic_run):
    r = dict(json.loads(json.dumps(REPORT)), calibration="[/oops]")
    p = tmp_path / "[bold]r[x].json"
    p.write_text(json.dumps(r))
    rules = tmp_path / "rules.toml"
    rules.write_text('[[rule]]\nname = "[/oops]"\nkey = "rank.L_st.max"\nop = "=="\nvalue = 4\nwhy = "[red]x[/"\n')
    env = {k: v for k, v in os.environ.items() if k != "COLUMNS"}  # off a terminal: lines are not folded
    out = subprocess.run([sys.executable, "-m", "vslog", "check", str(p), "--rules", str(rules)],
                         capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT_S, env=env)
    assert out.returncode == 1, out.stdout + out.stderr
    assert "Traceback" not in out.stderr and "[/oops]" in out.stdout and str(p) in out.stdout
    assert "why: [red]x[/" in out.stdout
