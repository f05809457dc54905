"""``vslog bench``: what one iteration of the loop costs, per stage, and the real-time factor.

Runs the real loop (backend, blob vision, control law, MCAP logging with images) for a short
experiment and reports the median and 90th percentile of each stage per iteration. The
real-time factor is ``dt / median(iteration)``: > 1 means faster than the 30 Hz loop needs.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
from pathlib import Path

from vslog.cli._backends import BACKENDS, require_backend
from vslog.defaults import LAW_NAMES, POSITIONING_STEPS
from vslog.errors import BadInput, InvalidValue


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--backend", choices=(*BACKENDS, "all"), default="robosuite",
                   help="which backend to measure (default: robosuite, the main job; all: both)")
    p.add_argument("--steps", type=int, default=300, metavar="N", help="iterations per backend (default 300)")
    p.add_argument("--law", choices=LAW_NAMES, default="real_stereo",
                   help="control law of the measured run (default: real_stereo)")
    p.add_argument("--calibration", default="rough", metavar="ideal|rough|FILE",
                   help="calibration scenario: a shipped name or a TOML file (default: rough, as vslog run)")
    p.add_argument("--images", choices=("jpeg", "png", "raw", "none"), default="jpeg",
                   help="image logging format (default jpeg, as `vslog run`)")
    p.add_argument("--no-log", action="store_true", help="measure without the MCAP writer")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")


def machine() -> dict:
    return {"cpus": os.cpu_count(), "machine": platform.machine(), "python": platform.python_version(),
            "processor": platform.processor() or platform.machine()}


def bench_backend(name: str, args: argparse.Namespace, scenario) -> dict:
    import numpy as np

    from vslog.cli._run_laws import run_laws
    from vslog_sim.experiment import ExperimentConfig

    try:
        cfg = ExperimentConfig(law=args.law, positioning_steps=min(args.steps, POSITIONING_STEPS),
                               secondary_steps=max(args.steps - POSITIONING_STEPS, 0))
    except InvalidValue as exc:
        raise BadInput(f"--steps {exc.problem}") from None
    with tempfile.TemporaryDirectory(prefix="vslog-bench-") as tmp:
        ns = argparse.Namespace(backend=name, no_progress=True, force=True, images=args.images, image_every=1,
                                jpeg_quality=90, feature_noise=0.0)
        paths = None if args.no_log else {cfg.law: Path(tmp) / f"{cfg.law}.mcap"}

        from vslog.cli._console import make_console

        with open(os.devnull, "w") as devnull:
            (result,) = run_laws(ns, scenario, [cfg], paths, make_console(file=devnull))
    samples = result.stage_samples_ms
    total = samples["backend"] + samples["control"] + samples["logging"]
    dt_ms = 1000.0 / 30.0
    stages = {k: {"median_ms": float(np.median(v)), "p90_ms": float(np.percentile(v, 90))} for k, v in samples.items()}
    stages["iteration"] = {"median_ms": float(np.median(total)), "p90_ms": float(np.percentile(total, 90))}
    return {"backend": name, "steps": int(total.size), "logging": not args.no_log, "images": args.images,
            "real_time_factor": dt_ms / float(np.median(total)),
            "real_time_factor_wall": float(result.summary["real_time_factor"]),
            "stages_ms": {k: v["median_ms"] for k, v in stages.items()}, "stages": stages}


def run(args: argparse.Namespace) -> int:
    from vslog.scenario import load_scenario

    if args.steps < 10:
        raise BadInput(f"--steps must be >= 10, got {args.steps}")
    names = BACKENDS if args.backend == "all" else (args.backend,)
    for name in names:
        require_backend(name)
    scenario = load_scenario(args.calibration)  # a ScenarioError is BadInput
    results = [bench_backend(n, args, scenario) for n in names]
    if args.json:
        # the first backend's numbers at the top level ({"real_time_factor": x, "stages_ms": ...}, docs/benchmarks.md)
        out = results[0] if len(results) == 1 else {**results[0], "backends": results}
        print(json.dumps({**out, "machine": machine()}, indent=2))
        return 0
    from rich.table import Table

    from vslog.cli._console import make_console

    console = make_console()
    for r in results:
        t = Table(title=f"vslog bench - {r['backend']} backend, {r['steps']} iterations, "
                        f"logging {'on (' + r['images'] + ')' if r['logging'] else 'off'}", title_justify="left")
        t.add_column("stage")
        t.add_column("median ms", justify="right")
        t.add_column("p90 ms", justify="right")
        for k, v in r["stages"].items():
            t.add_row(k, f"{v['median_ms']:.3f}", f"{v['p90_ms']:.3f}", style="bold" if k == "iteration" else None)
        console.print(t)
        console.print(f"real-time factor: [bold]{r['real_time_factor']:.1f}x[/] (33.3 ms / median iteration; "
                      f"wall clock over the whole run: {r['real_time_factor_wall']:.1f}x)")
    m = machine()
    console.print(f"machine: {m['cpus']} CPUs, {m['machine']}, Python {m['python']}")
    return 0
