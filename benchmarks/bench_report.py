"""Benchmark of the offline report (``vslog report``): recompute speed, numbers of a long run,
the full report of the default experiment.

    uv run python benchmarks/bench_report.py [--steps 100000] [--repeats 5] [--json]

Measures (median of ``--repeats``):

* ``recompute_steps_per_s``: :func:`vslog_analysis.recompute` on the long run already in memory
  (wall clock, default threads); ``recompute_single_thread_cpu_s`` its CPU time on one thread
  (other jobs on the machine inflate wall times, not this);
* ``numbers_s``: ``read_run`` of the long run's MCAP + every number of the report
  (:func:`vslog_analysis.analyze`, no figures): the "report numbers of a 100,000-step run" target;
* ``default_report_s``: ``vslog report stacked_mono.mcap real_stereo.mcap`` of the default
  experiment (900 steps per law, rough calibration) with all figures, as a subprocess (imports
  included).

The long run is a real kinematic run (positioning 300 iterations, then the secondary task for
the rest), logged with McapSink without images.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from targets import Target, finish

TARGETS: list[Target] = [
    ("recompute_steps_per_s", ">=", 100_000.0, "recompute of the long run"),
    ("numbers_s", "<=", 4.0, "the report's numbers for the long run, loading included"),
    ("default_report_s", "<=", 10.0, "the whole report with figures, default experiment, both laws"),
]


def _median(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _log(path: Path, law: str, steps: int | None) -> None:
    from vslog.log import McapSink
    from vslog.scenario import load_scenario
    from vslog_sim.experiment import ExperimentConfig, run_experiment
    from vslog_sim.kinematic import KinematicBackend

    sc = load_scenario("rough")
    cfg = ExperimentConfig(law=law) if steps is None else ExperimentConfig(law=law, secondary_steps=steps - 300)
    run_experiment(KinematicBackend(sc), sc, cfg, [McapSink(path, image_format="none", force=True)])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=100_000, help="steps of the long run (default 100000)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    args = ap.parse_args(argv)

    from vslog.log import read_run
    from vslog_analysis import RunData, analyze, recompute

    with tempfile.TemporaryDirectory(prefix="bench_report_") as tmp:
        d = Path(tmp)
        long = d / "long.mcap"
        t0 = time.perf_counter()
        _log(long, "stacked_mono", args.steps)
        gen_s = time.perf_counter() - t0
        run = RunData.from_log(long)
        recompute(run)  # warm-up (imports, caches)
        rec_s = _median(lambda: recompute(run), args.repeats)
        c0 = time.process_time()
        recompute(run, threads=1)
        rec_cpu_s = time.process_time() - c0  # CPU time of one thread: what a loaded machine cannot take away
        read_s = _median(lambda: read_run(long), args.repeats)
        analyze(long)
        numbers_s = _median(lambda: analyze(long), args.repeats)
        for law in ("stacked_mono", "real_stereo"):
            _log(d / f"{law}.mcap", law, None)

        def report() -> None:
            out = d / "report"
            subprocess.run([sys.executable, "-m", "vslog", "report", str(d / "stacked_mono.mcap"),
                            str(d / "real_stereo.mcap"), "--out", str(out), "--force"], check=True,
                           capture_output=True)

        report_s = _median(report, max(1, min(args.repeats, 3)))

    res = {"steps": args.steps, "generate_long_run_s": gen_s, "recompute_s": rec_s,
           "recompute_steps_per_s": args.steps / rec_s,
           "recompute_single_thread_cpu_s": rec_cpu_s, "read_run_s": read_s, "numbers_s": numbers_s,
           "default_report_s": report_s, "repeats": args.repeats}
    code = finish(res, TARGETS)
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        print(f"{'quantity':34s} {'value':>14s}  target")
        rows = [("long run steps", f"{args.steps:d}", ""),
                ("recompute (s)", f"{rec_s:.3f}", ""),
                ("recompute (steps/s)", f"{res['recompute_steps_per_s']:,.0f}", ">= 100,000"),
                ("recompute, 1 thread, CPU (s)", f"{rec_cpu_s:.3f}", ""),
                ("read_run of the long run (s)", f"{read_s:.3f}", ""),
                ("numbers incl. load (s)", f"{numbers_s:.3f}", "<= 4"),
                ("default report, figures (s)", f"{report_s:.3f}", "<= 10")]
        for name, val, tgt in rows:
            print(f"{name:34s} {val:>14s}  {tgt}")
    return code


if __name__ == "__main__":
    sys.exit(main())
