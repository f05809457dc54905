"""Benchmarks of `vslog sweep` (docs/sweeps.md, "Speed"); exits 1 when a target is missed.

    uv run python benchmarks/bench_sweep.py [--runs 10000] [--workers 2] [--skip-robosuite] [--json]

1. the batched kinematic engine alone (``run_batch``, 1000 runs x 600 steps, one law):
   target >= 2,000,000 run-steps/s;
2. the whole ``vslog sweep`` command (a subprocess, Ray start-up included) on ``--runs``
   kinematic runs of 600 steps, one law, ``--workers`` workers: target <= 15 s wall for 10,000;
3. robosuite: the single-run real-time factor, then a sweep of robosuite runs over the same world
   on ``--workers`` actors (environments reused): target >= 90 % of workers x the single-run factor.
   A single run renders its two cameras on two threads and uses every core; each sweep worker gets
   one. The reference is therefore the single run pinned to one core (``sched_setaffinity``: the
   resources of one worker); the single run on every core is reported beside it.

The load average is printed beside the numbers: on a shared machine they are only comparable
within one run of this script.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

ENGINE_TARGET = 2_000_000  # run-steps/s
COMMAND_TARGET_S = 15.0  # for 10,000 runs on 2 cores
ROBOSUITE_TARGET = 0.9  # of workers x single-run real-time factor


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def bench_engine(n_runs: int = 1000, steps: int = 600) -> dict:
    from vslog.scenario import load_scenario
    from vslog_sim.experiment import ExperimentConfig
    from vslog_sim.kinematic_batch import BatchRun, run_batch

    sc = load_scenario("rough")
    cfg = ExperimentConfig(law="stacked_mono", positioning_steps=steps // 2, secondary_steps=steps - steps // 2)
    runs = [BatchRun(sc, replace(cfg, seed=i), 0.5) for i in range(n_runs)]
    run_batch(runs[:10])  # warm-up
    t0 = time.perf_counter()
    run_batch(runs)
    wall = time.perf_counter() - t0
    rate = n_runs * steps / wall
    return {"runs": n_runs, "steps": steps, "wall_s": wall, "run_steps_per_s": rate, "target": ENGINE_TARGET,
            "ok": rate >= ENGINE_TARGET, "load": load()}


SWEEP = """
[run]
backend = "kinematic"
calibration = "rough"
positioning_steps = 300
secondary_steps = 300
law = "stacked_mono"
feature_noise = 0.5

[random]
samples = {samples}
seed = 1
[[random.param]]
key = "scenario.true.right.rotation_offset_deg[0]"
uniform = [-1.0, 0.0]
"""


def bench_command(n_runs: int, workers: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "bench.toml"
        p.write_text(SWEEP.format(samples=n_runs))
        t0 = time.perf_counter()
        r = subprocess.run([sys.executable, "-m", "vslog", "sweep", str(p), "--out", str(Path(tmp) / "out"),
                            "--workers", str(workers), "--json", "--no-progress"], capture_output=True, text=True,
                           env={**os.environ, "RAY_ENABLE_UV_RUN_RUNTIME_ENV": "0"})
        wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"vslog sweep failed: {r.stderr[-2000:]}")
    s = json.loads(r.stdout)
    target = COMMAND_TARGET_S * n_runs / 10_000
    return {"runs": n_runs, "workers": workers, "wall_s": wall, "sweep_wall_s": s["wall_s"],
            "run_steps_per_s": s["run_steps_per_s"], "target_s": target, "ok": wall <= target, "load": load()}


def bench_robosuite(workers: int, runs_per_worker: int = 4, steps: int = 150) -> dict:
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    from vslog.scenario import load_scenario
    from vslog.sweep import parse_sweep
    from vslog_sim.experiment import ExperimentConfig, run_experiment
    from vslog_sim.robosuite.backend import RobosuiteBackend
    from vslog_sim.sweep_runner import import_ray, run_sweep

    sc = load_scenario("rough")
    cfg = ExperimentConfig(law="stacked_mono", positioning_steps=steps, secondary_steps=0)

    def single_rtf(cpus: set[int] | None) -> float:
        """The real-time factor of one run; ``cpus``: pinned to those CPUs (the thread that builds
        the backend, and so its camera and llvmpipe threads: the whole run)."""
        before = os.sched_getaffinity(0)
        if cpus is not None:
            os.sched_setaffinity(0, cpus)
        try:
            backend = RobosuiteBackend(sc, render=True)
            run_experiment(backend, sc, replace(cfg, positioning_steps=10))  # warm-up
            t0 = time.perf_counter()
            run_experiment(backend, sc, cfg)
            wall = time.perf_counter() - t0
            backend.close()
        finally:
            os.sched_setaffinity(0, before)
        return steps * backend.dt / wall

    # A single run renders its two cameras on two threads (and llvmpipe's own): alone it uses every
    # core. A sweep worker gets one core; the fair reference is the single run on one core.
    single_all = single_rtf(None)
    single_one = single_rtf({min(os.sched_getaffinity(0))})
    n = workers * runs_per_worker
    text = f"""
[run]
backend = "robosuite"
calibration = "rough"
positioning_steps = {steps}
secondary_steps = 0
law = "stacked_mono"
[[grid]]
key = "run.gamma"
values = [{", ".join(str(0.2 + 0.01 * i) for i in range(n))}]
"""
    ray = import_ray()
    ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False, configure_logging=False,
             _node_ip_address="127.0.0.1")
    try:
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            s = run_sweep(parse_sweep(text), Path(tmp) / "out", workers=workers)
            wall = time.perf_counter() - t0
    finally:
        ray.shutdown()
    if s.failed:
        raise SystemExit("robosuite sweep runs failed")
    sweep_rtf = n * steps * RobosuiteBackend.dt / wall
    ratio = sweep_rtf / (workers * single_one)
    return {"workers": workers, "runs": n, "steps": steps, "single_rtf": single_one, "single_rtf_all_cores": single_all,
            "sweep_rtf": sweep_rtf, "ratio": ratio, "ratio_vs_all_cores": sweep_rtf / (workers * single_all),
            "target": ROBOSUITE_TARGET, "ok": ratio >= ROBOSUITE_TARGET, "load": load(),
            "note": "single_rtf: one run pinned to one core (what a worker gets); wall of the sweep with Ray "
                    "already up; each worker builds its environment once (included)"}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=10_000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--skip-robosuite", action="store_true")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    out = {"engine": bench_engine()}
    print(f"engine: {out['engine']['run_steps_per_s']:,.0f} run-steps/s (target {ENGINE_TARGET:,}) "
          f"load {out['engine']['load']}", file=sys.stderr)
    out["command"] = bench_command(args.runs, args.workers)
    c = out["command"]
    print(f"vslog sweep: {args.runs} runs in {c['wall_s']:.1f} s (target {c['target_s']:.1f} s) load {c['load']}",
          file=sys.stderr)
    if not args.skip_robosuite:
        out["robosuite"] = bench_robosuite(args.workers)
        r = out["robosuite"]
        print(f"robosuite: single RTF {r['single_rtf']:.2f} on one core ({r['single_rtf_all_cores']:.2f} on all), "
              f"sweep RTF {r['sweep_rtf']:.2f} on {r['workers']} workers = {100 * r['ratio']:.0f} % of workers x "
              f"single on one core (target 90 %; {100 * r['ratio_vs_all_cores']:.0f} % against all cores) "
              f"load {r['load']}", file=sys.stderr)
    if args.json:
        print(json.dumps(out, indent=2))
    return 0 if all(v["ok"] for v in out.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
