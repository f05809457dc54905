"""Benchmark of many runs at once: a Sobol' sweep and its report, the report and the viewer of 20 runs.

    uv run python benchmarks/bench_many.py [--samples 1024] [--runs 20] [--workers 2] [--json]

* ``vslog sweep`` of a Sobol' design of 3 parameters of the right camera (tilt, vertical offset,
  vertical focal length), ``samples`` N = 1024: N (D + 2) = 5120 kinematic runs of 300 steps (one
  law; the local workers' start included), then ``vslog report DIR`` on it (the Sobol' indices, the figures):
  the two commands' wall time together.
* ``vslog report`` of ``runs`` runs of 900 steps (300 + 600, kinematic, the tilt of each its
  own), figures on: the command's wall time.
* ``vslog view`` of the same runs ``--save FILE.rrd`` (the recomputed series included).

Each command runs once, as a subprocess (its imports included), in a temporary directory; the
runs are made first, outside the measurement. Beside each wall time, the command's CPU time
(user + system of it and the processes it waited for: what an idle machine would take at best,
which other jobs move less). Exit 1 when a target is missed at a load it holds at
(benchmarks/targets.py).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from targets import Target, finish

os.environ.setdefault("RERUN_ANALYTICS", "off")

TARGETS: list[Target] = [
    ("sobol.wall_s", "<=", 60.0, "a Sobol' sweep of 3 parameters, N = 1024 (5120 runs of 300 steps), and its report"),
    ("report.wall_s", "<=", 10.0, "vslog report of 20 runs of 900 steps, figures on"),
    ("view.wall_s", "<=", 10.0, "vslog view --save of 20 runs of 900 steps"),
]

SOBOL_STEPS = 300


def sobol_sweep(samples: int) -> str:
    """The Sobol' sweep file: 3 parameters of the right camera, N = ``samples``, runs of
    :data:`SOBOL_STEPS` steps."""
    from vslog.sweep import RandomParam, sweep_text

    return sweep_text({"backend": "kinematic", "calibration": "ideal", "positioning_steps": SOBOL_STEPS,
                       "secondary_steps": 0, "law": "stacked_mono"}, None, "sobol",
                      [RandomParam("scenario.true.right.rotation_offset_deg[0]", "uniform", -1.0, 1.0),
                       RandomParam("scenario.true.right.position_offset_m[1]", "uniform", -0.008, 0.008),
                       RandomParam("scenario.true.right.focal_px[1]", "uniform", 440.0, 460.0)],
                      samples=samples, seed=7)


def _cpu_children() -> float:
    u = resource.getrusage(resource.RUSAGE_CHILDREN)
    return u.ru_utime + u.ru_stime


def _vslog(*args) -> tuple[float, float, subprocess.CompletedProcess]:
    """Wall and CPU seconds of ``vslog ARGS`` as a subprocess, and the finished process."""
    env = {**os.environ, "MPLBACKEND": "Agg", "RAY_ENABLE_UV_RUN_RUNTIME_ENV": "0", "RAY_USAGE_STATS_ENABLED": "0"}
    env.pop("DISPLAY", None)
    c0, t0 = _cpu_children(), time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "vslog", *map(str, args)], capture_output=True, text=True, env=env)
    wall, cpu = time.perf_counter() - t0, _cpu_children() - c0
    if p.returncode != 0:
        raise RuntimeError(f"vslog {' '.join(map(str, args))} failed ({p.returncode}): {p.stderr.strip()[-600:]}")
    return wall, cpu, p


def bench_sobol(tmp: Path, samples: int, workers: int) -> dict:
    sweep = tmp / "sobol.toml"
    sweep.write_text(sobol_sweep(samples))
    out = tmp / "sobol"
    t_sweep, c_sweep, p = _vslog("sweep", sweep, "--out", out, "--workers", workers, "--json", "--no-progress")
    summary = json.loads(p.stdout)
    t_report, c_report, _ = _vslog("report", out, "--out", out / "report")
    report = json.loads((out / "report" / "sweep_summary.json").read_text())
    return {"samples": samples, "steps": SOBOL_STEPS, "workers": workers, "runs": summary["runs"], "ok": summary["ok"],
            "sweep_s": t_sweep, "report_s": t_report, "wall_s": t_sweep + t_report,
            "sweep_cpu_s": c_sweep, "report_cpu_s": c_report, "sobol_rows": len(report.get("sobol", []))}


def make_runs(tmp: Path, n: int) -> tuple[list[Path], int]:
    """``n`` stacked-mono runs of the default 300 + 600 steps, tilts spread over 0 to -1 deg: their
    paths and steps per run."""
    from dataclasses import replace

    from vslog.log import McapSink
    from vslog.model import StereoRig
    from vslog.scenario import load_scenario
    from vslog_sim.experiment import ExperimentConfig, run_experiment
    from vslog_sim.kinematic import KinematicBackend

    ideal = load_scenario("ideal")
    cfg = ExperimentConfig(law="stacked_mono")
    paths = []
    for i in range(n):
        tilt = -i / max(n - 1, 1)
        sc = replace(ideal, true=StereoRig.perturbed(ideal.nominal, right_rotation_deg=(tilt, 0.0, 0.0)),
                     name=f"tilt {tilt:.3f}")
        path = tmp / "runs" / f"run{i:02d}" / "stacked_mono.mcap"
        run_experiment(KinematicBackend(sc), sc, cfg, [McapSink(path, force=True)])
        paths.append(path)
    return paths, cfg.positioning_steps + cfg.secondary_steps


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--samples", type=int, default=1024, help="Sobol' N (default 1024: 5120 runs)")
    p.add_argument("--runs", type=int, default=20, help="runs of the report and the viewer (default 20)")
    p.add_argument("--workers", type=int, default=2, help="sweep workers (default 2)")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        paths, steps = make_runs(tmp, args.runs)
        res: dict = {}
        wall, cpu, _ = _vslog("report", *paths, "--out", tmp / "report")
        res["report"] = {"runs": len(paths), "steps": steps, "wall_s": wall, "cpu_s": cpu}
        wall, cpu, _ = _vslog("view", *paths, "--save", tmp / "all.rrd")
        res["view"] = {"runs": len(paths), "steps": steps, "wall_s": wall, "cpu_s": cpu,
                       "rrd_mb": (tmp / "all.rrd").stat().st_size / 1e6}
        res["sobol"] = bench_sobol(tmp, args.samples, args.workers)
    status = finish(res, TARGETS)
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        s = res["sobol"]
        print(f"Sobol' sweep, {s['runs']} runs: {s['sweep_s']:.1f} s + report {s['report_s']:.1f} s = "
              f"{s['wall_s']:.1f} s (target <= 60)")
        print(f"vslog report of {args.runs} runs: {res['report']['wall_s']:.1f} s (target <= 10)")
        print(f"vslog view --save of {args.runs} runs: {res['view']['wall_s']:.1f} s (target <= 10)")
        print(f"load average {res['load_average']}")
    return status


if __name__ == "__main__":
    sys.exit(main())
