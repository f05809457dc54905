"""``vslog check``: assert rules on runs (the CI gate). Exit 1 when a rule fails."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from vslog.cli._args import nonempty_path
from vslog.errors import BadInput


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("runs", nargs="+", type=Path, metavar="RUN",
                   help="run logs (.mcap), or report JSON files (.json from vslog report --json: one report or a list)")
    p.add_argument("--rules", default=None, metavar="FILE",
                   help="rules TOML file (default: the shipped paper rules, vslog/rules/paper.toml: the "
                        "ranks of L_st, L_sm and W, ker L_st against eq. 6, the agreement with the logged "
                        "controller, the exponential decay, the final error, the roll rate per law and the "
                        "secondary task; see docs/ci.md)")
    p.add_argument("--junit", type=nonempty_path, default=None, metavar="FILE",
                   help="also write JUnit XML: one test suite per run, one test case per rule")
    p.add_argument("--json", action="store_true", help="print the verdicts as JSON instead of tables")


def load_reports(path: Path) -> list[tuple[str, dict]]:
    """``(name, report JSON)`` of each run in ``path``: a run log, a report JSON file, or a
    list of them (``vslog report A.mcap B.mcap --json``, named by their ``source``)."""
    if path.suffix.lower() == ".json":
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise BadInput(f"{path}: no such file") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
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
    if not path.is_file():
        raise BadInput(f"{path}: no such file")
    from vslog_analysis import report_json

    return [(str(path), report_json(path))]


def run(args: argparse.Namespace) -> int:
    from vslog.checks.junit import RunVerdicts, write_junit
    from vslog.checks.rules import RuleError, evaluate, load_rules

    rules = load_rules(args.rules)  # a bad rules file fails before any run is analysed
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
            verdicts.append(RunVerdicts(name=name, law=law, results=results, time_s=time.perf_counter() - t0,
                                        properties={"calibration": str(report.get("calibration", "")),
                                                    "rules": args.rules or "paper"}))
            t0 = time.perf_counter()
    if args.junit is not None:
        try:
            write_junit(args.junit, verdicts)
        except OSError as exc:
            raise BadInput(f"--junit {args.junit}: cannot write it ({exc.strerror})") from None
    if args.json:
        json.dump(verdicts_json(verdicts, args.rules or "paper"), sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print_tables(verdicts)
    return 0 if all(v.passed for v in verdicts) else 1


def verdicts_json(verdicts, rules_source: str) -> dict:
    return {"passed": all(v.passed for v in verdicts), "rules": rules_source,
            "runs": [{"path": v.name, "law": v.law, "calibration": v.properties.get("calibration"),
                      "passed": v.passed, "failures": v.failures, "skipped": v.skipped,
                      "results": [r.to_dict() for r in v.results]} for v in verdicts]}


def _fmt(x) -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "true" if x else "false"
    return f"{x:.4g}"


def print_tables(verdicts) -> None:
    """One table per run, then the claims behind the failed rules."""
    from rich.markup import escape
    from rich.table import Table

    from vslog.cli._console import make_console

    out = make_console()
    style = {"pass": "green", "fail": "bold red", "skip": "dim"}
    for v in verdicts:
        cal = v.properties.get("calibration")
        t = Table(title=f"{v.name}: {v.law}{', ' + cal if cal else ''}", title_justify="left")
        t.add_column("#", justify="right")
        t.add_column("rule")
        t.add_column("for")
        t.add_column("value", justify="right")
        t.add_column("bound", no_wrap=True)
        t.add_column("verdict")
        for r in v.results:
            s = style[r.status]
            name = f"\n[dim]{escape(r.rule.name)}[/]" if r.rule.name else ""
            t.add_row(str(r.rule.index), escape(r.rule.key) + name, r.rule.scope, _fmt(r.value), escape(r.rule.bound),
                      f"[{s}]{r.status}[/]", style="dim" if r.status == "skip" else None)
        out.print(t)
        for r in v.results:
            if r.status == "fail":
                out.print(f"[bold red]FAIL[/] rule {r.rule.index}: {escape(r.message)}"
                          + (f"\n  why: {escape(r.rule.why)}" if r.rule.why else ""))
    n_fail = sum(v.failures for v in verdicts)
    n_skip = sum(v.skipped for v in verdicts)
    n = sum(len(v.results) for v in verdicts)
    verdict = "[bold red]FAILED[/]" if n_fail else "[bold green]passed[/]"
    out.print(f"{verdict}: {len(verdicts)} run(s), {n - n_fail - n_skip} rule(s) passed, {n_fail} failed, "
                  f"{n_skip} skipped")
