"""``vslog compare``: step-aligned differences of two runs with tolerances. Exit 1 beyond tolerance."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from vslog.cli._args import nonempty_path
from vslog.errors import BadInput

#: the library's parameter -> this command's option (vslog.cli._errors)
OPTION_OF = {"tolerance": "--tol"}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("baseline", type=Path, metavar="BASELINE", help="the reference run (.mcap)")
    p.add_argument("candidate", type=Path, metavar="CANDIDATE", help="the run to compare with it (.mcap)")
    p.add_argument("--tol", action="append", default=[], metavar="FIELD=ABS[,REL]",
                   help="tolerance of one field: pass when |c - b| <= ABS + REL |b| (repeatable; "
                        "e.g. --tol v_cmd=1e-6,1e-4); see docs/ci.md for the defaults")
    p.add_argument("--tolerances", type=nonempty_path, default=None, metavar="FILE",
                   help="TOML file of [tolerance.FIELD] tables with abs and/or rel (--tol wins over it)")
    p.add_argument("--exact", action="store_true",
                   help="every tolerance zero: any difference fails (a re-run of the same seed passes)")
    p.add_argument("--ignore-meta", action="append", default=[], metavar="PATTERN",
                   help="also leave metadata keys matching this glob out of the summary (repeatable)")
    p.add_argument("--json", action="store_true", help="print the comparison as JSON instead of tables")


def _load(path: Path):
    from vslog.log import read_run

    if not path.exists():
        raise BadInput(f"{path}: no such file")
    return read_run(path)


def run(args: argparse.Namespace) -> int:
    from vslog.checks.compare import (
        IGNORED_METADATA,
        Tolerance,
        check_tolerance_fields,
        compare_runs,
        load_tolerances,
        parse_tolerance,
        with_derived,
    )

    explicit: dict[str, Tolerance] = {}
    if args.tolerances is not None:
        explicit.update(load_tolerances(args.tolerances))
    explicit.update(dict(parse_tolerance(t) for t in args.tol))
    base, cand = _load(args.baseline), _load(args.candidate)
    fields = set(with_derived(base.arrays)) | set(with_derived(cand.arrays))
    check_tolerance_fields(explicit, fields)
    # --exact zeroes the defaults; a tolerance given by name still wins
    tolerances = {**{name: Tolerance() for name in fields}, **explicit} if args.exact else explicit
    result = compare_runs(base.law, base.arrays, base.metadata, cand.law, cand.arrays, cand.metadata,
                          tolerances=tolerances, ignore_metadata=IGNORED_METADATA + tuple(args.ignore_meta))
    for path, log in ((args.baseline, base), (args.candidate, cand)):
        if getattr(log, "truncated", False):
            result.notes.append(f"{path} is truncated (the run did not close its log): compared what it holds")
    if args.json:
        out = {"baseline": str(args.baseline), "candidate": str(args.candidate), **result.to_dict()}
        json.dump(out, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        print_comparison(result, args.baseline, args.candidate, base.arrays.get("iteration"))
    return 0 if result.passed else 1


def _short(x, width: int = 60) -> str:
    text = json.dumps(x) if not isinstance(x, str) else x
    text = text.replace("\n", "\\n")
    return text if len(text) <= width else text[: width - 3] + "..."


def print_comparison(result, baseline: Path, candidate: Path, iterations=None) -> None:
    """A table of the fields that differ (identical ones on one line), the metadata changes, the verdict."""
    from rich.markup import escape
    from rich.table import Table

    from vslog.cli._console import make_console

    console = make_console()

    def step(k):  # the row, and its iteration number when it differs (a run with lost steps)
        if k is None:
            return "-"
        if iterations is not None and k < len(iterations) and int(iterations[k]) != k:
            return f"{k} (iteration {int(iterations[k])})"
        return str(k)

    steps = (f"{result.steps_baseline} vs {result.steps_candidate} steps (compared the first {result.n_steps})"
             if result.lengths_differ else f"{result.n_steps} steps")
    console.print(f"[bold]{escape(str(baseline))}[/] -> [bold]{escape(str(candidate))}[/]: "
                  f"{escape(str(result.law))}, {steps}")
    differing = [f for f in result.fields if not f.identical]
    same = [f.field for f in result.fields if f.identical]
    if differing:
        t = Table(title="fields that differ (tolerance: |c - b| <= abs + rel |b|)", title_justify="left")
        for col, just in (("field", "left"), ("shape", "left"), ("max |diff|", "right"), ("max rel", "right"),
                          ("abs tol", "right"), ("rel tol", "right"), ("first diff", "right"),
                          ("first beyond tol", "right"), ("steps beyond", "right"), ("verdict", "left")):
            t.add_column(col, justify=just)  # type: ignore[arg-type]  # rich's Literal of justifications
        for f in differing:
            verdict = "[yellow]within tol[/]" if f.passed else "[bold red]DIFFERS[/]"
            nan = f" [bold red]+ {f.nan_mismatches} NaN vs number[/]" if f.nan_mismatches else ""
            t.add_row(escape(f.field), "x".join(map(str, f.shape[1:])) or "1", f"{f.max_abs:.3g}{nan}",
                      f"{f.max_rel:.3g}", f"{f.tolerance.abs:g}", f"{f.tolerance.rel:g}", step(f.first_diff_step),
                      step(f.first_violation_step), str(f.n_violations), verdict)
        console.print(t)
    if same:
        console.print(f"[green]identical[/] ({len(same)} fields): {escape(', '.join(same))}")
    if result.only_in_baseline or result.only_in_candidate:
        console.print("[yellow]fields not compared[/]: only in the baseline "
                      f"{escape(str(result.only_in_baseline or '-'))}, "
                      f"only in the candidate {escape(str(result.only_in_candidate or '-'))}")
    if result.metadata:
        m = Table(title="metadata changes (ignoring command line, timestamps, timings)", title_justify="left")
        m.add_column("key")
        m.add_column("baseline")
        m.add_column("candidate")
        for c in result.metadata:
            m.add_row(escape(c.key), escape(_short(c.baseline)) if c.baseline is not None else "[dim]absent[/]",
                      escape(_short(c.candidate)) if c.candidate is not None else "[dim]absent[/]")
        console.print(m)
    else:
        console.print("metadata: no changes (ignoring command line, timestamps, timings)")
    for note in result.notes:
        console.print(f"[yellow]note[/]: {escape(note)}")
    if result.passed:
        what = "identical" if result.identical else "within tolerance"
        console.print(f"[bold green]passed[/]: {what}")
    else:
        bad = [f.field for f in result.fields if not f.passed]
        why = ([f"{escape(', '.join(bad))} beyond tolerance"] if bad else []) + (
            [f"the lengths differ ({result.steps_baseline} vs {result.steps_candidate} steps)"]
            if result.lengths_differ else [])
        console.print(f"[bold red]FAILED[/]: {'; '.join(why)}, first at step {step(result.first_violation_step)}")
