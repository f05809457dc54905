"""Benchmark of the run log: what logging adds to the control loop, and how fast a run loads.

    uv run python benchmarks/bench_log.py [--steps 300] [--load-steps 10000] [--json]

Targets: logging a step with two 640x480 JPEG images adds <= 3 ms to the loop; loading the
``/servo/step`` data of a 10,000-step run runs at >= 50,000 steps/s.

The loop is timed with a stand-in for the simulation step, with and without logging, in two
flavours: ``sleep`` (the simulator runs in C without the GIL, like MuJoCo stepping and EGL
rendering) and ``cpu`` (it holds the GIL the whole time: the worst case for the writer
thread's Python parts).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from targets import Target, finish

from vslog.log import McapSink, read_run
from vslog.log.synthetic import synthetic_metadata, synthetic_run

LOG_TARGET_MS = 3.0
LOAD_TARGET_STEPS_S = 50_000.0

TARGETS: list[Target] = [
    ("log.added_ms_median", "<=", LOG_TARGET_MS, "ms added per step by logging two JPEG frames (worst workload)"),
    ("load.steps_per_s", ">=", LOAD_TARGET_STEPS_S, "loading the /servo/step arrays of a 10,000-step run"),
]


def _work(kind: str, ms: float) -> None:
    if kind == "sleep":
        time.sleep(ms / 1e3)
        return
    end = time.perf_counter() + ms / 1e3
    x = 0.0
    while time.perf_counter() < end:  # pure Python: holds the GIL
        for i in range(200):
            x += i * 1e-9


def _loop(pairs, sink: McapSink | None, kind: str, work_ms: float) -> tuple[np.ndarray, np.ndarray]:
    """Per-iteration wall times of (work + logging) and of the write_step call alone, ms."""
    loop, call = [], []
    for st, ob in pairs:
        t0 = time.perf_counter()
        _work(kind, work_ms)
        t1 = time.perf_counter()
        if sink is not None:
            sink.write_step(st, ob)
        t2 = time.perf_counter()
        loop.append(t2 - t0)
        call.append(t2 - t1)
    return np.array(loop) * 1e3, np.array(call) * 1e3


def bench_logging(n_steps: int = 300, *, work_ms: float = 15.0, width: int = 640, height: int = 480,
                  image_format: str = "jpeg", jpeg_quality: int = 90, kinds=("sleep", "cpu"),
                  directory: str | Path | None = None) -> dict:
    """Median ms added per step by logging two images per step, per workload kind."""
    pairs = list(synthetic_run(n_steps, with_images=image_format != "none", width=width, height=height))
    out: dict = {"n_steps": n_steps, "work_ms": work_ms, "image_size": [width, height],
                 "image_format": image_format, "jpeg_quality": jpeg_quality, "kinds": {}}
    with tempfile.TemporaryDirectory(dir=directory) as d:
        for kind in kinds:
            base, _ = _loop(pairs, None, kind, work_ms)
            sink = McapSink(Path(d) / f"{kind}.mcap", image_format=image_format, jpeg_quality=jpeg_quality)
            sink.begin(synthetic_metadata())
            loop, call = _loop(pairs, sink, kind, work_ms)
            t = time.perf_counter()
            sink.end({})
            end_ms = (time.perf_counter() - t) * 1e3
            st = sink.stats
            out["kinds"][kind] = {
                "loop_ms_median_without_log": float(np.median(base)),
                "loop_ms_median_with_log": float(np.median(loop)),
                "added_ms_median": float(np.median(loop) - np.median(base)),
                "write_step_ms_median": float(np.median(call)),
                "write_step_ms_p95": float(np.percentile(call, 95)),
                "image_encode_ms_mean": 1e3 * st.encode_s / max(st.images, 1),
                "image_kb_mean": st.image_bytes / max(st.images, 1) / 1e3,
                "end_ms": end_ms,
                "max_queue": st.max_queue,
            }
    worst = max(v["added_ms_median"] for v in out["kinds"].values())
    out["added_ms_median"] = worst
    out["target_ms"] = LOG_TARGET_MS
    out["ok"] = worst <= LOG_TARGET_MS
    return out


def bench_loading(n_steps: int = 10_000, *, image_every: int = 10, width: int = 640, height: int = 480,
                  repeats: int = 3, directory: str | Path | None = None) -> dict:
    """Steps/s of ``read_run`` (arrays of every ServoStep field) on an ``n_steps`` run that also
    holds camera frames (every ``image_every`` steps) and transforms."""
    with tempfile.TemporaryDirectory(dir=directory) as d:
        path = Path(d) / "load.mcap"
        sink = McapSink(path, image_every=image_every)
        sink.begin(synthetic_metadata())
        for st, ob in synthetic_run(n_steps, with_images=image_every > 0, width=width, height=height):
            sink.write_step(st, ob)
        sink.end({})
        times = []
        for _ in range(repeats):
            t = time.perf_counter()
            run = read_run(path)
            times.append(time.perf_counter() - t)
            assert run.n_steps == n_steps
        size = path.stat().st_size
    best, med = min(times), float(np.median(times))
    return {"n_steps": n_steps, "file_mb": size / 1e6, "load_s_median": med, "load_s_best": best,
            "steps_per_s": n_steps / med, "target_steps_per_s": LOAD_TARGET_STEPS_S,
            "ok": n_steps / med >= LOAD_TARGET_STEPS_S}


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

    res = {"log": bench_logging(args.steps, work_ms=args.work_ms, image_format=args.format),
           "load": bench_loading(args.load_steps)}
    code = finish(res, TARGETS)
    if args.json:
        print(json.dumps(res, indent=2))
        return code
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
                  f"{load['steps_per_s']:,.0f} steps/s (median of 3; target >= "
                  f"{load['target_steps_per_s']:,.0f}) {mark(load['ok'])}")
    return code


if __name__ == "__main__":
    sys.exit(main())
