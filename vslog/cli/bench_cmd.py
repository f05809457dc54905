"""``vslog bench``: the loop as ``vslog run`` runs it, stage by stage, against its own floor.

One run measures, for each backend asked for:

* ``real_time_factor``: simulated time over the wall time of the whole loop (every iteration
  and the log's finish; start-up excluded): what a user of ``vslog run`` sees;
* ``real_time_factor_median``: ``dt`` over the median iteration (what the loop can do when
  nothing else gets in the way);
* ``floor_ms`` (robosuite): bare MuJoCo in a fresh process, no vslog code: the physics of one
  control period at the model's timestep plus one ``mujoco.Renderer`` render of each camera,
  one after the other; ``ratio_to_floor`` = the loop's wall time per iteration / ``floor_ms``
  (below 1: the loop overlaps work the floor does serially);
* ``startup_s``: imports and backend creation before the first iteration;
* ``cpu_per_wall``: the process's CPU seconds (every thread) per wall second over the loop:
  for the kinematic backend's one thread, below 1 by the share of time other jobs took;
* ``stages_ms``: the median of each stage per iteration (``logging``: what the loop's thread
  spends on the sinks; ``log_writer`` says where the MCAP log is written: on the ``writer
  thread`` for robosuite, whose step releases the GIL, on the ``control thread`` for the
  kinematic backend, whose ``logging`` stage is then the whole log);
* ``cameras_ms`` (robosuite): both cameras captured at once and one after the other, in
  alternating blocks after the run: what the overlap of the two cameras gains.

The machine's load average goes with the numbers: on shared machines compare ratios measured
in one run, not absolute times across runs.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

from vslog.cli._backends import BACKENDS, require_backend
from vslog.defaults import POSITIONING_STEPS
from vslog.errors import BadInput, InvalidValue
from vslog.run_metadata import RunMetadata

#: Stages and where they run, for the table: (stage, thread, indent).
ROBOSUITE_ROWS = (
    ("backend", "control", 0), ("twist", "control", 1), ("physics", "control", 1),
    ("cameras", "control waits", 1), ("render_l", "camera-l", 2), ("vision_l", "camera-l", 2),
    ("render_r", "camera-r", 2), ("vision_r", "camera-r", 2),
    ("control", "control", 0), ("logging", "control", 0), ("step_message", "control", 1),
    ("image_encoding", "writer", 0), ("tf_message", "writer", 0), ("chunks", "writer", 0),
)
KINEMATIC_ROWS = (("backend", "control", 0), ("control", "control", 0), ("logging", "control", 0),
                  ("step_message", "control", 1), ("tf_message", "control", 1), ("chunks", "control", 1),
                  ("image_encoding", "writer", 0))
#: the log writer's parts: a total over the run, shown as the mean per iteration
WRITER_PARTS = (("image_encoding", "encode_s"), ("step_message", "step_s"), ("tf_message", "tf_s"),
                ("chunks", "chunks_s"))


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--backend", choices=(*BACKENDS, "all"), default="robosuite",
                   help="which backend to measure (default: robosuite, the main job; all: both)")
    p.add_argument("--steps", type=int, default=600, metavar="N",
                   help=f"iterations per backend: {POSITIONING_STEPS} positioning, then the secondary task "
                        "(default 600)")
    p.add_argument("--law", default=None, metavar="LAW",
                   help="control law of the measured run: a built-in or plug-in law's name, MODULE:CLASS or "
                        "FILE.py:CLASS (default: real_stereo, or the experiment's)")
    p.add_argument("--interaction", choices=("desired", "current", "mean"), default=None,
                   help="where the law's matrices are evaluated (default desired: once; current, mean: every step)")
    p.add_argument("--calibration", default=None, metavar="ideal|rough|FILE",
                   help="calibration scenario: a shipped name or a TOML file (default: rough, as vslog run)")
    p.add_argument("--target", default=None, metavar="point|pair|triangle|square|FILE",
                   help="the markers on the object (default: point; docs/targets.md)")
    p.add_argument("--experiment", metavar="NAME|FILE", default=None,
                   help="measure an experiment file's run instead (its rig, target, law, gain, period and stop "
                        "rule; --steps still bounds it; docs/experiments.md)")
    p.add_argument("--images", choices=("jpeg", "png", "raw", "none"), default="jpeg",
                   help="image logging format (default jpeg, as `vslog run`)")
    p.add_argument("--no-log", action="store_true", help="measure without the MCAP writer")
    p.add_argument("--floor-repeats", type=int, default=100, metavar="N",
                   help="repetitions of the bare-MuJoCo floor (robosuite; default 100)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")


def machine() -> dict:
    return {"cpus": os.cpu_count(), "machine": platform.machine(), "python": platform.python_version(),
            "processor": platform.processor() or platform.machine(), "load_average": list(os.getloadavg())}


def process_age_s() -> float:
    """Seconds since this process started (``/proc``; 0 where there is none)."""
    try:
        with open("/proc/self/stat") as f:
            start_ticks = int(f.read().rsplit(")", 1)[1].split()[19])
        return time.clock_gettime(time.CLOCK_BOOTTIME) - start_ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError, AttributeError):
        return 0.0


class _FirstIteration:
    """A run sink noting when the loop starts (``begin`` comes just before the first iteration),
    on the wall clock and in the process's CPU time."""

    def __init__(self) -> None:
        self.t: float | None = None
        self.cpu: float | None = None

    def begin(self, metadata: RunMetadata) -> None:
        self.t = time.perf_counter()
        self.cpu = time.process_time()

    def write_step(self, step, obs) -> None:
        pass

    def event(self, sim_time: float, level: str, message: str) -> None:
        pass

    def end(self, summary: dict) -> None:
        pass


def bench_backend(name: str, args: argparse.Namespace, startup_before_s: float = 0.0) -> dict:
    """Run the loop once on a backend and measure it (see the module docstring).

    Args:
        name: the backend.
        args: the parsed command line.
        startup_before_s: the process's start-up before this call, s, added to ``startup_s``
            (the first backend's: the imports before it).
    """
    t0 = time.perf_counter()
    import numpy as np

    from vslog.cli._backends import make_backend
    from vslog.cli._console import make_console
    from vslog.cli._experiment import parse_gain_option, resolve, setup
    from vslog.cli._run_laws import run_laws
    from vslog.log import McapSink
    from vslog_sim.backend import releases_gil
    from vslog_sim.experiment import ExperimentConfig

    ns = argparse.Namespace(experiment=args.experiment, law=args.law, calibration=args.calibration,
                            target=args.target, s_star=None, backend=name, positioning_steps=None,
                            secondary_steps=None, gamma=None, feature=None, interaction=args.interaction, depth=None,
                            seed=None,
                            feature_noise=None, period=None, stop_sumsq=None, stop_px=None, gain=None, lam=None,
                            start_pose=None, images=None, image_every=None, jpeg_quality=None)
    exp = resolve(ns)
    if ns.law == "both":
        ns.law = "real_stereo"  # one law is measured
    run_setup = setup(ns, exp)
    scenario = run_setup.scenario
    positioning = min(args.steps, ns.positioning_steps if exp is not None else POSITIONING_STEPS)
    try:
        cfg = ExperimentConfig(law=ns.law, positioning_steps=positioning,
                               secondary_steps=max(args.steps - positioning, 0) if exp is None
                               else min(ns.secondary_steps, args.steps - positioning),
                               s_star=run_setup.s_star, p_star=run_setup.p_star, lam=parse_gain_option(ns),
                               gamma=ns.gamma, interaction=ns.interaction, depth=ns.depth,
                               stop_sumsq=ns.stop_sumsq, stop_px=ns.stop_px)
    except InvalidValue as exc:
        raise BadInput(f"{'--law' if exc.name == 'law' else '--steps'} {exc.problem}") from None
    if ns.period is not None and name != "kinematic":
        raise BadInput(f"the experiment's period {ns.period:g} s needs --backend kinematic")
    backend = make_backend(name, scenario, target=run_setup.target, period=ns.period,
                           e_T_object=run_setup.e_T_object)
    target = run_setup.target
    clock = _FirstIteration()
    floor = overlap = None
    try:
        with tempfile.TemporaryDirectory(prefix="vslog-bench-") as tmp:
            log = None if args.no_log else McapSink(Path(tmp) / f"{cfg.law_name}.mcap", image_format=args.images,
                                                    background=releases_gil(backend))
            ns = argparse.Namespace(backend=name, no_progress=True)
            with open(os.devnull, "w") as devnull:
                (result,) = run_laws(ns, scenario, [cfg], None, make_console(file=devnull),
                                     extra_sinks=lambda c: [clock, *([log] if log else [])], backend=backend)
            t_done, cpu_done = time.perf_counter(), time.process_time()
        if name == "robosuite":
            overlap = backend.measure_overlap(args.floor_repeats)
            floor = backend.measure_floor(args.floor_repeats)
    finally:
        backend.close()
    samples = dict(result.stage_samples_ms)
    n = int(samples["backend"].size)
    iteration = samples["backend"] + samples["control"] + samples["logging"]
    if log is not None:
        for stage, total in WRITER_PARTS:
            if stage != "image_encoding" or log.stats.images:
                samples[stage] = np.full(n, 1e3 * getattr(log.stats, total) / n)  # mean per iteration
    wall_ms = 1e3 * (result.loop_s + result.finish_s) / n
    dt_ms = 1e3 * backend.dt
    stages = {k: {"median_ms": float(np.median(v)), "p90_ms": float(np.percentile(v, 90))} for k, v in samples.items()}
    stages["iteration"] = {"median_ms": float(np.median(iteration)), "p90_ms": float(np.percentile(iteration, 90))}
    out = {"backend": name, "target": target.name, "experiment": None if exp is None else exp.name,
           "cameras": scenario.nominal.n_cameras, "law": cfg.law, "steps": n, "logging": not args.no_log,
           "images": args.images,
           "log_writer": None if log is None else "writer thread" if log.background else "control thread",
           "real_time_factor": dt_ms / wall_ms,
           "real_time_factor_median": dt_ms / stages["iteration"]["median_ms"],
           "floor_ms": None, "ratio_to_floor": None,
           "startup_s": startup_before_s + ((clock.t or t0) - t0),
           "stages_ms": {k: v["median_ms"] for k, v in stages.items()},
           "wall_ms_per_iteration": wall_ms, "finish_s": result.finish_s, "stages": stages,
           # CPU seconds of the process (all its threads) per wall second, loop and finish: below 1
           # for a one-thread loop, the share of the time other jobs left it (compare the load average)
           "cpu_per_wall": (cpu_done - (clock.cpu or 0.0)) / max(t_done - (clock.t or t0), 1e-9)}
    if floor is not None:
        physics, render = float(np.median(floor["physics_ms"])), float(np.median(floor["render_ms"]))
        out["floor"] = {"physics_ms": physics, "render_ms": render, "substeps": int(floor["substeps"][0])}
        out["floor_ms"] = physics + render
        out["ratio_to_floor"] = wall_ms / out["floor_ms"]
    if overlap is not None:
        out["cameras_ms"] = {mode: float(np.median(v)) for mode, v in overlap.items()}
    return out


def run(args: argparse.Namespace) -> int:
    if args.steps < 10:
        raise BadInput(f"--steps must be >= 10, got {args.steps}")
    if args.floor_repeats < 10:
        raise BadInput(f"--floor-repeats must be >= 10, got {args.floor_repeats}")
    names = BACKENDS if args.backend == "all" else (args.backend,)
    for name in names:
        require_backend(name)
    results = [bench_backend(n, args, process_age_s() if i == 0 else 0.0) for i, n in enumerate(names)]
    if args.json:
        # the first backend's numbers at the top level, each backend's under "backends"
        out = results[0] if len(results) == 1 else {**results[0], "backends": results}
        print(json.dumps({**out, "machine": machine()}, indent=2))
        return 0
    print_tables(results)
    return 0


def print_tables(results: list[dict]) -> None:
    from rich.table import Table

    from vslog.cli._console import make_console

    console = make_console()
    for r in results:
        t = Table(title=f"vslog bench - {r['backend']} backend, {r['steps']} iterations, "
                        f"logging {'on (' + r['images'] + ')' if r['logging'] else 'off'}", title_justify="left")
        for col, just in (("stage", "left"), ("thread", "left"), ("median ms", "right"), ("p90 ms", "right")):
            t.add_column(col, justify=just)  # type: ignore[arg-type]
        rows = ROBOSUITE_ROWS if r["backend"] == "robosuite" else KINEMATIC_ROWS
        for stage, thread, indent in rows:
            if stage in r["stages"]:
                v = r["stages"][stage]
                t.add_row("  " * indent + stage, thread, f"{v['median_ms']:.3f}", f"{v['p90_ms']:.3f}")
        v = r["stages"]["iteration"]
        t.add_row("iteration", "control", f"{v['median_ms']:.3f}", f"{v['p90_ms']:.3f}", style="bold")
        t.add_row("wall per iteration", "", f"{r['wall_ms_per_iteration']:.3f}", "", style="bold")
        if r.get("floor"):
            f = r["floor"]
            t.add_section()
            t.add_row(f"floor: bare physics ({f['substeps']} mj_step)", "fresh process", f"{f['physics_ms']:.3f}", "")
            t.add_row("floor: bare render, 2 cameras serial", "fresh process", f"{f['render_ms']:.3f}", "")
            t.add_row("floor_ms", "", f"{r['floor_ms']:.3f}", "", style="bold")
        console.print(t)
        if r["log_writer"] == "control thread":
            console.print("logging: the whole MCAP log, written on the control thread (this backend holds the GIL: "
                          "a writer thread would only take turns with the loop)")
        if r["log_writer"] is not None:
            console.print(", ".join(s for s, _ in WRITER_PARTS if s in r["stages"])
                          + ": the log's parts, mean per iteration (chunks: compressed, indexed, written every 0.5 s "
                            "of sim time)")
        if r["backend"] == "robosuite":
            console.print("overlap: camera-l and camera-r run at once (render, then vision, each); the writer "
                          "thread encodes images while the next iterations run")
            c = r["cameras_ms"]
            console.print(f"both cameras, render + vision: {c['concurrent']:.2f} ms at once, {c['serial']:.2f} ms "
                          "one after the other (same threads, alternating blocks)")
        line = (f"real-time factor: [bold]{r['real_time_factor']:.2f}x[/] wall clock over the whole loop, "
                f"{r['real_time_factor_median']:.2f}x from the median iteration")
        if r["ratio_to_floor"] is not None:
            line += f"; ratio to floor [bold]{r['ratio_to_floor']:.2f}[/]"
        console.print(line + f"; start-up {r['startup_s']:.2f} s; CPU per wall second {r['cpu_per_wall']:.2f}")
    m = machine()
    console.print(f"machine: {m['cpus']} CPUs, {m['machine']}, Python {m['python']}, load average "
                  + " ".join(f"{x:.2f}" for x in m["load_average"]))
