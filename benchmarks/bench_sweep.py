"""Benchmarks of `vslog sweep` (docs/sweeps.md, "Speed"); exits 1 when a target is missed at a load
it holds at (benchmarks/targets.py).

    uv run python benchmarks/bench_sweep.py [--runs 10000] [--workers 2] [--engine-runs 1000]
        [--task-runs 256] [--robosuite-steps 600] [--skip-robosuite] [--against CHECKOUT] [--json]

1. the batched kinematic engine alone (``run_batch``, 1000 runs x 600 steps, one law; median of 3):
   target >= 2,000,000 run-steps/s;
2. the whole ``vslog sweep`` command (a subprocess on local worker processes, their start
   included) on ``--runs`` kinematic runs of 600 steps, one law, ``--workers`` workers: target
   <= 15 s wall for 10,000; beside it, where the time goes: the same command on one 2-step run
   per worker (its fixed cost: interpreter, imports, the workers' start and end, merge; and its
   first-row latency: from the command's start to its first part file, target <= 1 s; and when
   run 0 reaches a worker, marked by the tests' fault-injection hook), and one
   task body's cost per run (``run_kinematic_batch`` on 256 runs in this process: simulation,
   reports, rows) against the budget the target leaves a run (``task_body_over_budget``: above 1,
   the target is out of reach on this many workers), and the report's SVDs per matrix (numpy's
   LAPACK against the stacked Jacobi SVD, on a run's ``L_st``);
3. robosuite: the single-run real-time factor, then sweeps of robosuite runs over the same world
   on ``--workers`` worker processes (environments reused), of 2 and 4 runs of 600 steps per worker: the
   steady-state throughput is the second sweep's extra runs over its extra wall time (the workers'
   start and environment builds, once per worker in each sweep, cancel out): target >= 90 % of
   workers x the single-run factor; the larger sweep's whole-wall share is reported beside it, and
   so is the machine's own scaling: ``--workers`` separate processes, one pinned run per core, at
   once, without a sweep (what two workers could reach at best).
   A single run renders its two cameras on two threads and uses every core; each sweep worker gets
   one. The reference is therefore the single run pinned to one core (``sched_setaffinity``: the
   resources of one worker); the single run on every core is reported beside it.

``--against CHECKOUT`` also times the command of another checkout (its own ``.venv``) against this
one's, alternating and swapping the order every round (a comparison of two versions in the same
minutes). The load average is printed beside the numbers: on a shared machine they are only
comparable within one run of this script.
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

sys.path.insert(0, str(Path(__file__).resolve().parent))

from targets import Target, finish, load_text  # noqa: E402

ENGINE_TARGET = 2_000_000  # run-steps/s
COMMAND_TARGET_S = 15.0  # for 10,000 runs on 2 cores
FIRST_ROW_TARGET_S = 1.0  # from the command's start to its first stored row (an upper bound of the first run's start)
ROBOSUITE_TARGET = 0.9  # of workers x single-run real-time factor


def bench_engine(n_runs: int = 1000, steps: int = 600) -> dict:
    from vslog.scenario import load_scenario
    from vslog_sim.experiment import ExperimentConfig
    from vslog_sim.kinematic_batch import BatchRun, run_batch

    sc = load_scenario("rough")
    cfg = ExperimentConfig(law="stacked_mono", positioning_steps=steps // 2, secondary_steps=steps - steps // 2)
    runs = [BatchRun(sc, replace(cfg, seed=i), 0.5) for i in range(n_runs)]
    run_batch(runs[:10])  # warm-up
    walls = []
    for _ in range(3):
        t0 = time.perf_counter()
        run_batch(runs)
        walls.append(time.perf_counter() - t0)
    wall = sorted(walls)[1]  # the median of three
    rate = n_runs * steps / wall
    return {"runs": n_runs, "steps": steps, "wall_s": wall, "run_steps_per_s": rate, "load": load_text()}


def benchmark_sweep(n_runs: int, steps: int = 600) -> str:
    """The benchmark's sweep file: ``n_runs`` kinematic runs of ``steps`` steps, one law, noise on,
    a random right-camera tilt (every run its own true rig)."""
    from vslog.sweep import RandomParam, sweep_text

    return sweep_text({"backend": "kinematic", "calibration": "rough", "positioning_steps": steps // 2,
                       "secondary_steps": steps // 2, "law": "stacked_mono", "feature_noise": 0.5}, None, "random",
                      [RandomParam("scenario.true.right.rotation_offset_deg[0]", "uniform", -1.0, 0.0)],
                      samples=n_runs, seed=1)


def bench_task_body(n_runs: int = 256, steps: int = 600, repeats: int = 3) -> dict:
    """One batch's body (``run_kinematic_batch``: scenarios, the batched simulation, every run's
    report, the rows) on ``n_runs`` runs, in this process: milliseconds per run (median of
    ``repeats`` after a warm-up). The cost a worker pays per run, without the sweep around it."""
    import statistics

    from vslog.sweep import parse_sweep
    from vslog_sim.sweep_tasks import run_kinematic_batch

    runs = list(parse_sweep(benchmark_sweep(n_runs * (repeats + 1), steps)).runs())
    walls = []
    for k in range(repeats + 1):
        t0 = time.perf_counter()
        rows, _ = run_kinematic_batch(runs[k * n_runs:(k + 1) * n_runs])
        walls.append(time.perf_counter() - t0)
        if any(r["status"] != "ok" for r in rows):
            raise SystemExit("a benchmark run did not finish ok")
    ms = statistics.median(walls[1:]) / n_runs * 1e3
    return {"runs": n_runs, "steps": steps, "ms_per_run": ms, "load": load_text()}


def bench_svd(steps: int = 600, repeats: int = 5) -> dict:
    """The SVDs of the recomputation on a real run's ``L_st`` (``steps`` steps, rough rig, noise),
    repeated to one chunk of the recomputation (``CHUNK`` matrices: a sweep's stacks fill it):
    microseconds per 4x6 matrix, numpy's batched LAPACK ``np.linalg.svd`` against the stacked
    Jacobi SVD (``vslog.model.svd_rows``, preconditioned by the left singular vectors at ``s*``
    as the recomputation does, and without), medians of ``repeats``."""
    import statistics

    import numpy as np

    from vslog.model import svd_rows
    from vslog.scenario import load_scenario
    from vslog_analysis import RunData
    from vslog_analysis.batched import CHUNK, _desired, recompute
    from vslog_sim.experiment import ExperimentConfig, run_experiment
    from vslog_sim.kinematic import KinematicBackend

    sc = load_scenario("rough")
    cfg = ExperimentConfig(law="stacked_mono", positioning_steps=steps // 2, secondary_steps=steps - steps // 2)
    run = RunData.from_result(run_experiment(KinematicBackend(sc, feature_noise_px=0.5), sc, cfg))
    rec = recompute(run)
    one = rec.L_st[rec.analysable]
    L = np.resize(one, (max(CHUNK, len(one)), 4, 6))
    U0 = _desired(run.nominal_rig, run.law, run.s_star).U0_st  # the recomputation's preconditioner

    def us(f) -> float:
        walls = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            f()
            walls.append(time.perf_counter() - t0)
        return statistics.median(walls) / len(L) * 1e6

    return {"matrices": len(L), "lapack_us": us(lambda: np.linalg.svd(L)),
            "jacobi_us": us(lambda: svd_rows(L, U0=U0)), "jacobi_unpreconditioned_us": us(lambda: svd_rows(L)),
            "load": load_text()}


def bench_command(n_runs: int, workers: int, steps: int = 600, checkout: Path | None = None,
                  mark_first_run: bool = False) -> dict:
    """The whole ``vslog sweep`` command in a subprocess (interpreter start, imports, the workers'
    start and end, the runs, the merge), and the time from its start to its first part file (the
    first batch stored: an upper bound of when the first run started). ``checkout``: the command
    of another checkout of vslog (its own environment), for a comparison in the same minutes.
    ``mark_first_run``: also when run 0 reaches a worker (the tests' fault-injection hook in its
    once mode marks it, and the worker then dies once: its batch is run again)."""
    python = sys.executable if checkout is None else str(checkout / ".venv" / "bin" / "python")
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "bench.toml"
        p.write_text(benchmark_sweep(n_runs, steps))
        parts = Path(tmp) / "out" / "parts"
        mark = Path(tmp) / "first-run"
        env = {**os.environ, "RAY_ENABLE_UV_RUN_RUNTIME_ENV": "0"}
        if mark_first_run:
            env["VSLOG_SWEEP_TEST_KILL_RUN"] = f"0:{mark}"
        start, t0 = time.time(), time.perf_counter()
        proc = subprocess.Popen([python, "-m", "vslog", "sweep", str(p), "--out", str(Path(tmp) / "out"),
                                 "--workers", str(workers), "--json", "--no-progress"], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, env=env, cwd=checkout)
        first = None
        while proc.poll() is None:
            if first is None and parts.is_dir() and any(not q.name.startswith(".") for q in parts.iterdir()):
                first = time.perf_counter() - t0
            time.sleep(0.002)
        wall = time.perf_counter() - t0
        stdout, stderr = proc.communicate()
        first_run = mark.stat().st_mtime - start if mark_first_run and mark.exists() else None
    if proc.returncode != 0:
        raise SystemExit(f"vslog sweep failed: {stderr[-2000:]}")
    s = json.loads(stdout)
    return {"runs": n_runs, "steps": steps, "workers": workers, "wall_s": wall, "sweep_wall_s": s["wall_s"],
            "first_row_s": first if first is not None else wall, "first_run_s": first_run,
            "run_steps_per_s": s["run_steps_per_s"], "load": load_text()}


def bench_against(checkout: Path, n_runs: int, workers: int, rounds: int = 2) -> list[dict]:
    """This checkout's command and ``checkout``'s, alternating, the order swapped every round:
    the fixed cost (one 2-step run per worker) and ``n_runs`` runs of each."""
    out = []
    for r in range(rounds):
        trees = [("this", None), ("against", checkout)]
        for kind, n, steps in (("fixed", workers, 2), ("command", n_runs, 600)):
            for name, tree in trees if r % 2 == 0 else trees[::-1]:
                m = bench_command(n, workers, steps, checkout=tree)
                out.append({"round": r, "what": kind, "code": name, **m})
                print(f"round {r} {kind} {name}: {m['wall_s']:.2f} s, first row {m['first_row_s']:.2f} s, "
                      f"load {m['load']}", file=sys.stderr)
    return out


def single_run_rtf(steps: int, cpus: set[int] | None = None) -> float:
    """The real-time factor of one robosuite run (rough rig, stacked mono, ``steps`` iterations);
    ``cpus``: pinned to those CPUs (the thread that builds the backend, and so its camera and
    llvmpipe threads: the whole run), the process's affinity restored after."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    from vslog.scenario import load_scenario
    from vslog_sim.experiment import ExperimentConfig, run_experiment
    from vslog_sim.robosuite.backend import RobosuiteBackend

    sc = load_scenario("rough")
    cfg = ExperimentConfig(law="stacked_mono", positioning_steps=steps, secondary_steps=0)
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


def independent_rtfs(workers: int, steps: int) -> list[float]:
    """The machine's own scaling, without a sweep: ``workers`` separate processes, each one run pinned to
    its own core, all at once (they share the caches and memory bus, and maybe the physical core)."""
    cpus = sorted(os.sched_getaffinity(0))
    code = (f"import sys; sys.path.insert(0, {str(Path(__file__).resolve().parent)!r}); import bench_sweep; "
            f"print(bench_sweep.single_run_rtf({int(steps)}, {{int(sys.argv[1])}}))")
    procs = [subprocess.Popen([sys.executable, "-c", code, str(cpus[i % len(cpus)])], stdout=subprocess.PIPE,
                              text=True) for i in range(workers)]
    outs = [p.communicate()[0] for p in procs]
    if any(p.returncode for p in procs):
        raise SystemExit("an independent pinned run failed")
    return [float(o.strip().splitlines()[-1]) for o in outs]


def bench_robosuite(workers: int, runs_per_worker: int = 2, steps: int = 600) -> dict:
    """The single-run real-time factor, then two robosuite sweeps on ``workers`` workers: ``runs_per_worker``
    and twice as many runs per worker. The second sweep's extra runs over its extra wall time is the
    steady-state throughput (every worker's start, robosuite import and environment build cancel out:
    each sweep has them once per worker); the target is on it, the whole-sweep share is beside it."""
    from vslog.sweep import parse_sweep, sweep_text
    from vslog_sim.robosuite.backend import RobosuiteBackend
    from vslog_sim.sweep_runner import run_sweep

    # A single run renders its two cameras on two threads (and llvmpipe's own): alone it uses every
    # core. A sweep worker gets one core; the fair reference is the single run on one core.
    single_all = single_run_rtf(steps)
    single_one = single_run_rtf(steps, {min(os.sched_getaffinity(0))})
    independent = independent_rtfs(workers, steps)

    def sweep_wall(n: int) -> float:
        text = sweep_text({"backend": "robosuite", "calibration": "rough", "positioning_steps": steps,
                           "secondary_steps": 0, "law": "stacked_mono"},
                          {"run.gamma": [0.2 + 0.01 * i for i in range(n)]})
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            s = run_sweep(parse_sweep(text), Path(tmp) / "out", workers=workers)
            wall = time.perf_counter() - t0
        if s.failed:
            raise SystemExit("robosuite sweep runs failed")
        return wall

    n_a, n_b = workers * runs_per_worker, 2 * workers * runs_per_worker
    wall_a, wall_b = sweep_wall(n_a), sweep_wall(n_b)
    dt = RobosuiteBackend.dt
    sweep_rtf = n_b * steps * dt / wall_b
    steady_rtf = (n_b - n_a) * steps * dt / (wall_b - wall_a)
    ratio = steady_rtf / (workers * single_one)
    return {"workers": workers, "steps": steps, "runs": [n_a, n_b], "wall_s": [wall_a, wall_b],
            "single_rtf": single_one, "single_rtf_all_cores": single_all,
            "sweep_rtf": sweep_rtf, "whole_sweep_ratio": sweep_rtf / (workers * single_one),
            "steady_rtf": steady_rtf, "ratio": ratio, "ratio_vs_all_cores": steady_rtf / (workers * single_all),
            "independent_rtfs": independent,
            "independent_ratio": sum(independent) / (workers * single_one),
            "start_up_s_per_sweep": wall_b - n_b * steps * dt / steady_rtf, "load": load_text(),
            "note": "single_rtf: one run pinned to one core (what a worker gets); steady_rtf: the larger sweep's "
                    "extra runs over its extra wall time (worker start and environment build cancel out); "
                    "sweep_rtf: the larger sweep as a whole, its workers' start and environment builds included"}


def targets_for(n_runs: int, robosuite: bool) -> list[Target]:
    """The targets of a run of this benchmark: the command's scales with its number of runs."""
    out: list[Target] = [
        ("engine.run_steps_per_s", ">=", ENGINE_TARGET, "the batched kinematic engine alone"),
        ("first_row.first_row_s", "<=", FIRST_ROW_TARGET_S, "from the command's start to its first stored row"),
        ("command.wall_s", "<=", COMMAND_TARGET_S * n_runs / 10_000,
         f"vslog sweep of {n_runs} kinematic runs of 600 steps (15 s for 10,000)"),
    ]
    if robosuite:
        out.append(("robosuite.ratio", ">=", ROBOSUITE_TARGET,
                    "robosuite sweep, steady state, over workers x the single run on one core"))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=10_000, help="runs of the whole command (default 10000)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--engine-runs", type=int, default=1000, help="runs of the engine alone (default 1000)")
    ap.add_argument("--task-runs", type=int, default=256, help="runs of the task body (default 256)")
    ap.add_argument("--robosuite-steps", type=int, default=600, help="steps of each robosuite run (default 600)")
    ap.add_argument("--skip-robosuite", action="store_true")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--against", type=Path, metavar="CHECKOUT",
                    help="also run the command of another checkout of vslog (with its .venv), alternating")
    args = ap.parse_args()
    if min(args.runs, args.workers, args.engine_runs, args.task_runs) < 1 or args.robosuite_steps < 10:
        ap.error("--runs, --workers, --engine-runs and --task-runs must be >= 1, --robosuite-steps >= 10")
    out: dict = {"engine": bench_engine(args.engine_runs)}
    print(f"engine: {out['engine']['run_steps_per_s']:,.0f} run-steps/s (target {ENGINE_TARGET:,}) "
          f"load {out['engine']['load']}", file=sys.stderr)
    out["svd"] = svd = bench_svd()
    print(f"SVD of a run's L_st (4x6): LAPACK {svd['lapack_us']:.2f} us a matrix, Jacobi {svd['jacobi_us']:.2f} us "
          f"({svd['jacobi_unpreconditioned_us']:.2f} without the preconditioner) load {svd['load']}", file=sys.stderr)
    body = bench_task_body(args.task_runs)
    fixed = bench_command(args.workers, args.workers, steps=2)
    marked = bench_command(args.workers, args.workers, steps=2, mark_first_run=True)
    out["first_row"] = {"first_row_s": fixed["first_row_s"], "first_run_s": marked["first_run_s"],
                        "load": fixed["load"], "first_run_load": marked["load"]}
    out["command"] = bench_command(args.runs, args.workers)
    c = out["command"]
    targets = targets_for(args.runs, not args.skip_robosuite)
    target_s = next(t[2] for t in targets if t[0] == "command.wall_s")
    # where the command's time goes: a fixed cost (the same command on one 2-step run per worker:
    # interpreter, imports, the workers' start and end, merge) and the workers' cost per run; the
    # budget a run has is what the target leaves after the fixed cost, spread over the workers
    budget_ms = (target_s - fixed["wall_s"]) * args.workers / args.runs * 1e3
    c.update(fixed_s=fixed["wall_s"], task_body_ms_per_run=body["ms_per_run"], task_body_runs=body["runs"],
             task_body_load=body["load"],
             runs_s_if_perfectly_parallel=args.runs * body["ms_per_run"] / 1e3 / args.workers,
             budget_ms_per_run=budget_ms,
             task_body_over_budget=body["ms_per_run"] / budget_ms if budget_ms > 0 else None)
    print(f"vslog sweep: {args.runs} runs in {c['wall_s']:.1f} s (target {target_s:.1f} s) load {c['load']}; "
          f"fixed cost {fixed['wall_s']:.1f} s, first row after {fixed['first_row_s']:.2f} s (target "
          f"{FIRST_ROW_TARGET_S:.0f} s; load {fixed['load']}), first run at a worker after "
          f"{marked['first_run_s'] or float('nan'):.2f} s (load {marked['load']}); a task body "
          f"{body['ms_per_run']:.2f} ms per run (load {body['load']}): "
          f"{c['runs_s_if_perfectly_parallel']:.1f} s of runs on {args.workers} workers",
          file=sys.stderr)
    if not args.skip_robosuite:
        out["robosuite"] = bench_robosuite(args.workers, steps=args.robosuite_steps)
        r = out["robosuite"]
        print(f"robosuite: single RTF {r['single_rtf']:.2f} on one core ({r['single_rtf_all_cores']:.2f} on all); "
              f"on {r['workers']} workers, steady state {r['steady_rtf']:.2f} = {100 * r['ratio']:.0f} % of workers "
              f"x single on one core (target 90 %; {100 * r['ratio_vs_all_cores']:.0f} % against all cores), "
              f"whole sweep of {r['runs'][1]} runs {r['sweep_rtf']:.2f} = {100 * r['whole_sweep_ratio']:.0f} % "
              f"({r['start_up_s_per_sweep']:.1f} s of start-up); {r['workers']} independent pinned runs at once, "
              f"no sweep: {100 * r['independent_ratio']:.0f} %; load {r['load']}", file=sys.stderr)
    if args.against:
        out["against"] = {"checkout": str(args.against), "rows": bench_against(args.against, args.runs, args.workers)}
    status = finish(out, targets)
    if args.json:
        print(json.dumps(out, indent=2))
    return status


if __name__ == "__main__":
    sys.exit(main())
