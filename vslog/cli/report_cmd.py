"""``vslog report RUN.mcap [RUN2.mcap ...] [--json] [--out DIR] [--force]``: the offline
null-space report (docs/report.md).

Writes ``report.md`` (figures as ``figures/*.png``), a self-contained ``report.html`` and
``report.json`` into DIR (default: ``<first run>_report/`` next to the first run). ``--json``
prints the report JSON to stdout (one run: an object; several: a list in argument order) and,
unless ``--out`` is given too, writes nothing and draws no figures. Exit 0; 1 when the recomputed
model disagrees with what the controller logged (the report is still written); 2 bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from vslog.cli._args import nonempty_path
from vslog.errors import BadInput


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from vslog.cli._runs import add_where

    parser.add_argument("runs", nargs="+", metavar="RUN", type=nonempty_path,
                        help="run logs written by vslog run, run directories (every *.mcap under them), or one "
                             "sweep directory of vslog sweep (its sweep report; with --where, its kept logs as runs)")
    parser.add_argument("--json", action="store_true",
                        help="print the report JSON (object for one run, list for several); no files unless --out")
    parser.add_argument("--out", metavar="DIR", type=nonempty_path,
                        help="output directory (default: <first run>_report/ beside it)")
    parser.add_argument("--force", action="store_true", help="overwrite the files of an existing report in DIR")
    parser.add_argument("--no-figures", action="store_true", help="numbers and documents only, no PNG figures")
    add_where(parser)


def default_out_dir(first_run: str | Path) -> Path:
    p = Path(first_run)
    return p.with_name(p.stem + "_report")


def run(args: argparse.Namespace) -> int:
    from vslog_analysis import analyze
    from vslog_analysis.render import MANY, report_files, report_payload, write_report
    from vslog_analysis.sweep_report import is_sweep_dir

    if len(args.runs) == 1 and is_sweep_dir(args.runs[0]) and args.where is None:
        return _sweep_report(args)
    run_files = list(args.runs)
    if args.where is not None or any(Path(p).is_dir() for p in run_files):  # directories, a selection
        from vslog.cli._runs import select_runs

        run_files = [str(p) for p in select_runs(run_files, args.where).paths]
    # Where the report goes is settled before the (long) analysis and before any JSON is printed.
    out_dir = None
    if args.out is not None or not args.json:
        out_dir = args.out if args.out is not None else default_out_dir(run_files[0])
        if out_dir.exists() and not out_dir.is_dir():
            raise BadInput(f"--out {out_dir}: exists and is not a directory")
        existing = [p for p in report_files(out_dir) if p.exists()] + sorted((out_dir / "figures").glob("*.png"))
        if existing and not args.force:
            raise BadInput(f"{out_dir} already holds a report ({existing[0].name}, ...); pass --force to overwrite")
    if len(run_files) >= MANY:  # runs sharing a model are recomputed together: the same numbers
        from vslog_analysis import RunData, analyze_many

        analyses = analyze_many([RunData.from_log(p) for p in run_files])
    else:
        analyses = [analyze(path) for path in run_files]
    status = 0
    for a in analyses:
        if a.agreement.failed:
            print(f"vslog report: WARNING: {a.run.label}: {a.agreement.summary_line()}", file=sys.stderr)
            status = 1
        elif not a.agreement.ok:
            print(f"vslog report: note: {a.run.label}: {a.agreement.summary_line()}", file=sys.stderr)
        if a.run.truncated:
            print(f"vslog report: note: {a.run.source} is truncated; reporting its {a.run.n_steps} steps",
                  file=sys.stderr)
    if args.json:
        print(json.dumps(report_payload(analyses), indent=2, allow_nan=False))
    if out_dir is None:
        return status
    from vslog.outputs import staged_directory, write_error

    try:  # written beside out_dir first, moved in when whole: a full disk leaves no half report
        with staged_directory(out_dir) as staging:
            staged = write_report(analyses, staging, command="vslog report " + " ".join(map(str, args.runs))
                                  + (f" --where {args.where!r}" if args.where else ""),
                                  figures=not args.no_figures)
    except OSError as exc:
        raise write_error(out_dir, exc) from None
    paths = {kind: out_dir / p.relative_to(staging) for kind, p in staged.items()}
    if not args.json:
        print(f"report: {paths['markdown']}  {paths['html']}  {paths['json']}")
    return status


def _sweep_report(args: argparse.Namespace) -> int:
    """``vslog report DIR`` on a sweep directory: the sweep report in ``DIR/report/`` (docs/sweeps.md)."""
    from vslog.errors import BadInput
    from vslog_analysis.sweep_report import REPORT_FILES, write_sweep_report

    out_dir = Path(args.out) if args.out else Path(args.runs[0]) / "report"
    existing = [out_dir / f for f in REPORT_FILES if (out_dir / f).exists()]
    if existing and not args.force:
        raise BadInput(f"{out_dir} already holds a sweep report ({existing[0].name}, ...); pass --force to overwrite")
    try:
        paths = write_sweep_report(args.runs[0], out_dir, figures=not args.no_figures)
    except OSError as exc:
        raise BadInput(f"cannot write the sweep report to {out_dir}: {exc.strerror or exc}") from None
    if args.json:
        print(paths["json"].read_text())
    else:
        print(f"sweep report: {paths['markdown']}  {paths['html']}  {paths['json']}")
    return 0
