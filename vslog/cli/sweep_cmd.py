"""``vslog sweep SWEEP.toml --out DIR``: every run of a sweep file, one table
``DIR/results.parquet`` (docs/sweeps.md): on worker processes of this machine, or on a Ray cluster
(``--address``). Exit 0: done; 1: some runs failed (their rows say why), some runs were lost
(their worker kept dying; a rerun runs them), or the sweep stopped (its cluster or its disk
failed; the finished rows are kept); 2: bad input (nothing run); 130: interrupted by Ctrl-C or
SIGTERM (the finished rows are kept; rerun to go on).
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("sweep", metavar="SWEEP.toml", help="the sweep file (docs/sweeps.md), or a shipped sweep by name: "
                   "right_camera_errors, right_camera_monte_carlo, right_camera_sobol")
    p.add_argument("--out", type=Path, required=True, metavar="DIR",
                   help="results directory; a rerun on the same DIR skips the runs already done")
    p.add_argument("--address", metavar="HOST:PORT",
                   help="join this Ray cluster, with token authentication (default: worker processes of this machine)")
    p.add_argument("--workers", type=int, metavar="N", help="at most N runs at once (default: every CPU)")
    p.add_argument("--keep-logs", action="store_true", help="also write each run's MCAP log to DIR/logs/<run_id>/")
    p.add_argument("--force", action="store_true", help="replace the results of a different sweep in DIR")
    p.add_argument("--json", action="store_true", help="print a JSON summary (runs, ok, failed, lost, wall_s, ...)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    import json
    import signal
    import sys

    from vslog.cli._stop_signals import interrupt_on
    from vslog.control import resolve_law
    from vslog.dir_lock import DirectoryInUse
    from vslog.errors import BadInput, InvalidValue
    from vslog.sweep import load_sweep

    spec = load_sweep(args.sweep)
    for law in spec.law_specs():  # a plug-in that does not import is bad input before anything runs
        try:
            resolve_law(law)
        except InvalidValue as exc:
            raise BadInput(f"{args.sweep}: run.law {exc.problem}") from None
    import importlib.util

    if args.address and importlib.util.find_spec("ray") is None:
        raise BadInput("vslog sweep --address needs Ray: install the extra vslog[sweep]")
    if spec.design is not None and importlib.util.find_spec("SALib") is None:
        raise BadInput(f"{args.sweep}: a [{spec.design.method}] design needs SALib: install the extra vslog[sweep]")
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    from vslog.cli._console import make_console
    from vslog_sim.sweep_runner import MAX_ATTEMPTS, run_sweep
    from vslog_sim.sweep_store import DifferentSweep

    console = make_console(stderr=True)
    try:
        # SIGTERM (and a closed terminal's SIGHUP) as Ctrl-C: the finished rows merged, exit 130
        with interrupt_on(signal.SIGTERM, signal.SIGHUP), \
                Progress(TextColumn("sweep"), BarColumn(), MofNCompleteColumn(), TextColumn("ETA"),
                         TimeRemainingColumn(), console=console,
                         disable=args.no_progress or not console.is_terminal) as bar:
            task = bar.add_task("runs", total=None)
            summary = run_sweep(spec, args.out, address=args.address, workers=args.workers,
                                keep_logs=args.keep_logs, force=args.force,
                                progress=lambda k, n: bar.update(task, completed=k, total=n))
    except DifferentSweep as exc:
        raise BadInput(f"--out {exc.problem}; use --force to replace them, or another --out") from None
    except DirectoryInUse as exc:
        raise BadInput(f"--out {exc.directory} is in use by another vslog sweep or run ({exc.holder}); wait for it, "
                       "or use another --out") from None
    s = summary.to_json()
    if args.json:
        print(json.dumps(s, indent=2))
    else:
        lost = f", {s['lost']} lost" if s["lost"] else ""
        print(f"sweep: {s['runs']} runs ({s['skipped']} already done): {s['ok']} ok, {s['stopped_early']} stopped "
              f"early, {s['failed']} failed{lost} in {s['wall_s']:.1f} s on {len(s['nodes'])} node(s) -> "
              f"{s['results'] or 'no results'}")
    if summary.interrupted:
        print("vslog sweep: interrupted; the finished runs are kept (rerun the same command to go on)",
              file=sys.stderr)
        return 130
    if summary.stopped:
        print(f"vslog sweep: stopped: {summary.stopped}; rerun the same command to go on", file=sys.stderr)
        return 1
    if summary.lost:
        first = summary.lost_runs[0]
        print(f"vslog sweep: {summary.lost} run(s) not run: their worker died {MAX_ATTEMPTS} times under each "
              f"(first: {first}); they are not recorded: rerun the same command to try them again", file=sys.stderr)
        return 1
    return 1 if summary.failed else 0

