"""Benchmark of the run log: ms added to the control loop by logging a step with two JPEG
images, and steps/s loading the /servo/step data of a 10,000-step run.

    uv run python benchmarks/bench_log.py [--steps 300] [--load-steps 10000] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=300, help="logged steps per workload (default 300)")
    p.add_argument("--load-steps", type=int, default=10_000, help="steps of the run to load (default 10000)")
    p.add_argument("--work-ms", type=float, default=15.0, help="stand-in simulation step, ms (default 15)")
    p.add_argument("--format", default="jpeg", choices=["jpeg", "png", "raw", "none"])
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    if args.steps < 10 or args.load_steps < 10:
        p.error("--steps and --load-steps must be >= 10")

    from vslog.log.bench import bench_loading, bench_logging

    res = {"log": bench_logging(args.steps, work_ms=args.work_ms, image_format=args.format),
           "load": bench_loading(args.load_steps)}
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    from rich.console import Console
    from rich.table import Table

    log, load = res["log"], res["load"]
    t = Table(title=f"run log ({log['image_format']} {log['image_size'][0]}x{log['image_size'][1]} x2 per step, "
                    f"{log['work_ms']:g} ms stand-in sim step)")
    for col in ("workload", "loop ms (no log)", "loop ms (log)", "added ms", "write_step ms p50 / p95",
                "encode ms/img", "KB/img"):
        t.add_column(col, justify="right")
    for kind, v in log["kinds"].items():
        t.add_row(kind, f"{v['loop_ms_median_without_log']:.2f}", f"{v['loop_ms_median_with_log']:.2f}",
                  f"{v['added_ms_median']:.2f}", f"{v['write_step_ms_median']:.2f} / {v['write_step_ms_p95']:.2f}",
                  f"{v['image_encode_ms_mean']:.2f}", f"{v['image_kb_mean']:.0f}")
    console = Console()
    console.print(t)
    mark = lambda ok: "[green]ok[/]" if ok else "[red]MISSED[/]"  # noqa: E731
    console.print(f"logging adds {log['added_ms_median']:.2f} ms/step (median, worst workload; target <= "
                  f"{log['target_ms']:g}) {mark(log['ok'])}")
    console.print(f"loading {load['n_steps']} steps ({load['file_mb']:.0f} MB file): "
                  f"{load['steps_per_s']:,.0f} steps/s "
                  f"(median of 3; target >= {load['target_steps_per_s']:,.0f}) {mark(load['ok'])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
