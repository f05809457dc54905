"""``vslog check``: assert rules on runs (the CI gate). Exit 1 when a rule fails."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from vslog.cli._args import nonempty_path
from vslog.errors import BadInput

#: The largest report JSON read (bytes): one run's report is a few tens of KB; a list of a
#: thousand of them fits.
MAX_REPORT_JSON_BYTES = 64 << 20


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("runs", nargs="+", type=nonempty_path, metavar="RUN",
                   help="run logs (.mcap), or report JSON files (.json from vslog report --json: one report or a list)")
    p.add_argument("--rules", default=None, metavar="FILE",
                   help="rules TOML file, or a shipped set: paper (the default, vslog/data/rules/paper.toml: the "
                        "ranks of L_st, L_sm and W, ker L_st against eq. 6, the agreement with the logged "
                        "controller, the exponential decay, the final error, the roll rate per law and the "
                        "secondary task), points (k-point targets, vslog/data/rules/points.toml) or references "
                        "(ViSP's and MVTB's reference runs, vslog/data/rules/references.toml); see docs/ci.md")
    p.add_argument("--junit", type=nonempty_path, default=None, metavar="FILE",
                   help="also write JUnit XML: one test suite per run, one test case per rule")
    p.add_argument("--json", action="store_true", help="print the verdicts as JSON instead of tables")
    p.add_argument("--force", action="store_true", help="overwrite an existing --junit file")


def load_reports(path: Path) -> list[tuple[str, dict]]:
    """``(name, report JSON)`` of each run in a file.

    Args:
        path: a run log, a report JSON file, or a list of them (``vslog report A.mcap B.mcap
            --json``, named by their ``source``).
    """
    if path.suffix.lower() == ".json":
        from vslog.tomlfile import read_text

        text = read_text(path, "report JSON", max_bytes=MAX_REPORT_JSON_BYTES)
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as exc:
            raise BadInput(f"{path}: not a readable report JSON ({exc})") from None
        except RecursionError:  # json recurses per nesting level; a report is a few levels deep
            raise BadInput(f"{path}: not a report JSON (nested too deeply)") from None
        docs = doc if isinstance(doc, list) else [doc]
        if not docs or not all(isinstance(d, dict) for d in docs):
            raise BadInput(f"{path}: a report JSON is an object (or a list of them), this holds "
                           f"{type(doc).__name__ if not isinstance(doc, list) else 'a list of something else'}")
        if len(docs) == 1:
            return [(str(path), docs[0])]
        return [(str(d.get("source") or f"{path}[{i}]"), d) for i, d in enumerate(docs)]
    if not path.exists():
        raise BadInput(f"{path}: no such file")
    from vslog_analysis import report_json

    return [(str(path), report_json(path))]


def run(args: argparse.Namespace) -> int:
    from vslog.checks.completeness import completeness, completeness_result
    from vslog.checks.junit import RunVerdicts, write_junit
    from vslog.checks.rules import RuleError, evaluate, load_rules

    rules = load_rules(args.rules)  # a bad rules file fails before any run is analysed
    if args.junit is not None and args.junit.exists() and not args.force:
        raise BadInput(f"--junit {args.junit} already exists (use --force to overwrite)")
    verdicts: list[RunVerdicts] = []
    for path in args.runs:
        t0 = time.perf_counter()
        for name, report in load_reports(path):
            law = report.get("law")
            if not isinstance(law, str):
                raise BadInput(f"{name}: the report names no law")
            try:
                results = evaluate(rules, report, law)
            except RuleError as exc:
                raise BadInput(f"{name}: {exc}") from None
            kind, reason = completeness(report)
            results.insert(0, completeness_result(report, rules.allow_partial))
            verdicts.append(RunVerdicts(name=name, law=law, results=results, time_s=time.perf_counter() - t0,
                                        properties={"calibration": str(report.get("calibration", "")),
                                                    "rules": args.rules or "paper", "completeness": kind,
                                                    "stopped_reason": reason or "",
                                                    "allow_partial": str(rules.allow_partial).lower()}))
            t0 = time.perf_counter()
    if args.junit is not None:
        write_junit(args.junit, verdicts)
    if args.json:
        json.dump(verdicts_json(verdicts, args.rules or "paper", rules.allow_partial), sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print_tables(verdicts)
    return 0 if all(v.passed for v in verdicts) else 1


def verdicts_json(verdicts, rules_source: str, allow_partial: bool = False) -> dict:
    return {"passed": all(v.passed for v in verdicts), "rules": rules_source, "allow_partial": allow_partial,
            "runs": [{"path": v.name, "law": v.law, "calibration": v.properties.get("calibration"),
                      "completeness": v.properties.get("completeness"),
                      "stopped_reason": v.properties.get("stopped_reason") or None,
                      "passed": v.passed, "failures": v.failures, "skipped": v.skipped,
                      "not_available": v.not_available,
                      "results": [r.to_dict() for r in v.results]} for v in verdicts]}


def _fmt(x) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, str):
        return x
    return f"{x:.4g}"


def print_tables(verdicts) -> None:
    """One table per run, then the claims behind the failed rules."""
    from rich.markup import escape
    from rich.table import Table

    from vslog.cli._console import make_console

    out = make_console()
    style = {"pass": "green", "fail": "bold red", "skip": "dim", "n/a": "yellow"}
    for v in verdicts:
        cal = v.properties.get("calibration")
        # the run's line above its table, on one line: a table title would be folded to the table's width
        out.print(escape(f"{v.name}: {v.law}{', ' + cal if cal else ''}"), style="italic", soft_wrap=True)
        t = Table()
        t.add_column("#", justify="right")
        t.add_column("rule")
        t.add_column("for")
        t.add_column("value", justify="right")
        t.add_column("bound", no_wrap=True)
        t.add_column("verdict")
        for r in v.results:
            s = style[r.status]
            name = f"\n[dim]{escape(r.rule.name)}[/]" if r.rule.name else ""
            t.add_row(str(r.rule.index), escape(r.rule.key) + name, escape(r.rule.scope), escape(_fmt(r.value)),
                      escape(r.rule.bound),
                      f"[{s}]{r.status}[/]", style="dim" if r.status == "skip" else None)
        out.print(t)
        for r in v.results:
            if r.status == "pass" and r.message:  # an accepted partial run: say what was accepted
                out.print(f"[yellow]note[/] rule {r.rule.index}: {escape(r.message)}")
            if r.status == "n/a":
                out.print(f"[yellow]n/a[/] rule {r.rule.index}: {escape(r.message)}")
        for r in v.results:
            if r.status == "fail":
                out.print(f"[bold red]FAIL[/] rule {r.rule.index}: {escape(r.message)}"
                          + (f"\n  why: {escape(r.rule.why)}" if r.rule.why else ""))
    n_fail = sum(v.failures for v in verdicts)
    n_na = sum(v.not_available for v in verdicts)
    n_skip = sum(v.skipped for v in verdicts) - n_na
    n = sum(len(v.results) for v in verdicts)
    verdict = "[bold red]FAILED[/]" if n_fail else "[bold green]passed[/]"
    out.print(f"{verdict}: {len(verdicts)} run(s), {n - n_fail - n_skip - n_na} rule(s) passed, {n_fail} failed, "
                  f"{n_skip} skipped" + (f", {n_na} not available" if n_na else ""))
