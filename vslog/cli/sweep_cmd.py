"""``vslog sweep SWEEP.toml --out DIR``: every run of a sweep file on Ray, one table
``DIR/results.parquet`` (docs/sweeps.md). Exit 0: done; 1: some runs failed (their rows say why);
2: bad input (nothing run); 130: interrupted (the finished rows are kept; rerun to go on).
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("sweep", metavar="SWEEP.toml", help="the sweep file (docs/sweeps.md), or a shipped sweep by name: "
                   "right_camera_errors, right_camera_monte_carlo, right_camera_sobol")
    p.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="results directory; a rerun on the same DIR skips the runs already done")
    p.add_argument("--address", metavar="HOST:PORT", help="join this Ray cluster (default: start a local one)")
    p.add_argument("--workers", type=int, metavar="N", help="at most N runs at once (default: every CPU)")
    p.add_argument("--keep-logs", action="store_true", help="also write each run's MCAP log to DIR/logs/<run_id>/")
    p.add_argument("--force", action="store_true", help="replace the results of a different sweep in DIR")
    p.add_argument("--json", action="store_true", help="print a JSON summary (runs, ok, failed, wall_s, ...)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    import json
    import sys

    from vslog.errors import BadInput
    from vslog.sweep import load_sweep

    spec = load_sweep(args.sweep)
    from vslog.control import resolve_law
    from vslog.errors import InvalidValue

    for law in spec.law_specs():  # a plug-in that does not import is bad input before anything runs
        try:
            resolve_law(law)
        except InvalidValue as exc:
            raise BadInput(f"{args.sweep}: run.law {exc.problem}") from None
    if args.workers is not None and args.workers < 1:
        raise BadInput(f"--workers must be >= 1, got {args.workers}")
    import importlib.util

    if importlib.util.find_spec("ray") is None:
        raise BadInput("vslog sweep needs Ray: install the extra vslog[sweep]")
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from vslog.cli._console import make_console
    from vslog_sim.sweep_runner import run_sweep

    console = make_console(stderr=True)
    with Progress(TextColumn("sweep"), BarColumn(), MofNCompleteColumn(), TextColumn("ETA"),
                  TimeRemainingColumn(), console=console,
                  disable=args.no_progress or not console.is_terminal) as bar:
        task = bar.add_task("runs", total=None)
        summary = run_sweep(spec, args.out, address=args.address, workers=args.workers, keep_logs=args.keep_logs,
                            force=args.force, progress=lambda k, n: bar.update(task, completed=k, total=n))
    s = summary.to_json()
    if args.json:
        print(json.dumps(s, indent=2))
    else:
        print(f"sweep: {s['runs']} runs ({s['skipped']} already done): {s['ok']} ok, {s['stopped_early']} stopped "
              f"early, {s['failed']} failed in {s['wall_s']:.1f} s on {len(s['nodes'])} node(s) -> "
              f"{s['results'] or 'no results'}")
    if summary.interrupted:
        print("vslog sweep: interrupted; the finished runs are kept (rerun the same command to go on)",
              file=sys.stderr)
        return 130
    return 1 if summary.failed else 0
