"""Benchmark of k-point targets on the robosuite backend: one ``RobosuiteBackend.step`` (physics,
two rendered cameras, the vision) for the one-point object against the four-marker ``square``.

    uv run python benchmarks/bench_targets.py [--steps 150] [--repeats 3] [--target square] [--json]

Exit 1 when the target below is missed at a load it holds at (benchmarks/targets.py).

The two backends alternate (one GL context at a time), ``--repeats`` times each, after one
discarded warm-up (the first renderer of a process is several times slower); the numbers are
medians over the steps of a repeat, then the best (smallest) repeat: on a shared machine other
jobs stall the software renderer for whole repeats (5.6 ms becomes 17-20 ms for either target),
and the least disturbed repeat is the one that measures the code. ``ratio`` is the k-point target's
real-time factor over the one-point one (``point_ms / target_ms``): the target is >= 0.9 (the
vision finds every marker in one pass over each image). Other jobs on the machine inflate every
stage, so compare the two columns of one run, never runs on different days.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np
from targets import Target, finish

RATIO_TARGET = 0.9


def bench(target_name: str, steps: int) -> dict:
    from vslog.scenario import load_scenario
    from vslog.target import load_target
    from vslog_sim.robosuite.backend import RobosuiteBackend

    b = RobosuiteBackend(load_scenario("rough"), target=load_target(target_name))
    try:
        b.reset(0)
        v = np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.005])  # a slow drift: the markers stay in view
        for _ in range(10):
            b.step(v)
        ts = []
        for _ in range(steps):
            t0 = time.perf_counter()
            b.step(v)
            ts.append(time.perf_counter() - t0)
        return {"step_ms": 1e3 * float(np.median(ts)), "stages_ms": b.stage_medians()}
    finally:
        b.close()


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--steps", type=int, default=150)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--target", default="square")
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    runs: dict[str, list[dict]] = {"point": [], args.target: []}
    bench("point", 30)  # discarded: the first renderer of a process is slow (llvmpipe warming up)
    for _ in range(args.repeats):
        for name in runs:
            runs[name].append(bench(name, args.steps))
    # the cameras render and measure concurrently (one thread each): per camera, then both at once
    out: dict = {name: {"step_ms": float(min(r["step_ms"] for r in rs)),
                        "vision_ms": float(min(r["stages_ms"]["vision_l"] for r in rs)),
                        "render_ms": float(min(r["stages_ms"]["render_l"] for r in rs)),
                        "cameras_ms": float(min(r["stages_ms"]["cameras"] for r in rs)),
                        "step_ms_repeats": [r["step_ms"] for r in rs]} for name, rs in runs.items()}
    out["ratio"] = out["point"]["step_ms"] / out[args.target]["step_ms"]
    out.update(target=args.target, steps=args.steps, repeats=args.repeats)
    targets: list[Target] = [("ratio", ">=", RATIO_TARGET,
                              f"real-time factor of {args.target} over the one-point object's")]
    status = finish(out, targets)
    if args.json:
        print(json.dumps(out, indent=2))
        return status
    for name in runs:
        o = out[name]
        print(f"{name:>8}: step {o['step_ms']:.2f} ms (both cameras {o['cameras_ms']:.2f}; left camera: render "
              f"{o['render_ms']:.2f}, vision {o['vision_ms']:.2f})")
    print(f"real-time factor of {args.target} / point: {out['ratio']:.3f} (target >= {RATIO_TARGET:g}); "
          f"load average {out['load_average']['start']:.1f} at the start, {out['load_average']['end']:.1f} at the end")
    return status


if __name__ == "__main__":
    sys.exit(main())
