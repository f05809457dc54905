"""``vslog export RUN.mcap --ros2 OUT_BAG | --parquet OUT.parquet | --csv OUT.csv``: a run log as a
ROS 2 bag (rosbag2, MCAP storage, with the ``topics.toml`` that imports it back) or as a table
of one row per step; ``vslog export RUN... | DIR [--where EXPR] --parquet F``: many runs as one
long table (``vslog.read_runs``). See ``docs/export.md``."""

from __future__ import annotations

import argparse

from vslog.cli._args import nonempty_path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from vslog.cli._runs import add_where

    parser.add_argument("runs", nargs="+", metavar="RUN", type=nonempty_path,
                        help="a run log; with --parquet or --csv, also several logs, run directories or a sweep's "
                             "directory (its kept logs): one table of all their steps")
    out = parser.add_mutually_exclusive_group(required=True)
    out.add_argument("--ros2", metavar="OUT_BAG", type=nonempty_path, help="write a rosbag2 directory (MCAP storage)")
    out.add_argument("--parquet", metavar="OUT.parquet", type=nonempty_path, help="write one row per step as Parquet")
    out.add_argument("--csv", metavar="OUT.csv", type=nonempty_path, help="write one row per step as CSV")
    parser.add_argument("--force", action="store_true", help="overwrite an existing output")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar (--ros2)")
    add_where(parser)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from vslog.errors import BadInput

    one_file = len(args.runs) == 1 and not Path(args.runs[0]).is_dir() and args.where is None
    if args.ros2 is not None and not one_file:
        raise BadInput("--ros2 exports one run: give one RUN.mcap (no directory, no --where)")
    if args.ros2 is not None:
        from vslog.cli._progress import progress_bar
        from vslog.ros import export_bag

        with progress_bar("export: frames and steps", disabled=args.no_progress) as progress:
            counts = export_bag(args.runs[0], args.ros2, force=args.force, progress=progress)
        print(f"{args.ros2}: {sum(counts.values())} messages on {len(counts)} topics "
              f"(import back with --topics {args.ros2}/topics.toml)")
        return 0
    from vslog.log.tables import check_output, write_arrow

    path, fmt = (args.parquet, "parquet") if args.parquet is not None else (args.csv, "csv")
    check_output(path, fmt, args.force)  # before reading the runs
    if one_file:
        from vslog.log import read_run

        rows, cols = write_arrow(read_run(args.runs[0]).to_arrow(), path, fmt, force=args.force)
        print(f"{path}: {rows} rows x {cols} columns")
        return 0
    from vslog.cli._runs import select_runs

    runs = select_runs(args.runs, args.where)
    rows, cols = write_arrow(runs.to_arrow(), path, fmt, force=args.force)
    print(f"{path}: {rows} rows x {cols} columns from {len(runs)} runs")
    return 0
