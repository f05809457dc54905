"""Every benchmark, and the tables of ``docs/benchmarks.md`` regenerated from what they measure.

    uv run python benchmarks/run_all.py            # every benchmark but the one-hour run
    uv run python benchmarks/run_all.py --memory   # and the one-hour run (20-40 min more)
    uv run python benchmarks/run_all.py --quick    # small sizes: a first look, docs untouched
    uv run python benchmarks/run_all.py --only bench_sweep bench_many   # those again, the rest kept

Runs each script of this folder with ``--json`` in its own process, notes the load average
before and after it, keeps what they measured in ``benchmarks/results/last_run.json``,
rewrites the generated blocks of ``docs/benchmarks.md`` (between ``<!-- generated: NAME -->``
and ``<!-- end generated: NAME -->``; the prose around them is kept), and exits 1 when any
benchmark missed a target at a load it holds at (each one lists its misses). Without
``--memory`` the memory block is rebuilt from ``benchmarks/results/memory.json``, the last
one-hour run, with the date and load of that run. ``--only`` runs the scripts named and keeps
the others' last results (each block carries its own date and load). ``--quick`` runs every
script at the small sizes of :data:`QUICK` and prints the blocks instead of writing the doc:
the doc's blocks are only ever written from the full sizes.
"""

from __future__ import annotations

import argparse
import datetime as dt
import importlib.util
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from targets import described, load_text  # noqa: E402

DOC = HERE.parent / "docs" / "benchmarks.md"
MEMORY_JSON = HERE / "results" / "memory.json"
MEMORY_PNG = HERE.parent / "docs" / "figures" / "memory.png"
LAST_RUN_JSON = HERE / "results" / "last_run.json"
QUICK_JSON = HERE / "results" / "quick_run.json"
SCRIPTS = ("bench_loop", "bench_substeps", "bench_targets", "bench_log", "bench_report", "bench_viewer",
           "bench_ros_import", "bench_replay", "bench_sweep", "bench_many")
#: the small sizes of ``--quick``: every part of every script runs, in seconds rather than minutes
QUICK: dict[str, tuple[str, ...]] = {
    "bench_loop": ("--steps", "60", "--repeats", "1"),
    "bench_substeps": ("--substeps", "20", "12"),
    "bench_targets": ("--steps", "20", "--repeats", "1"),
    "bench_log": ("--steps", "30", "--load-steps", "1000"),
    "bench_report": ("--steps", "3000", "--repeats", "1"),
    "bench_viewer": ("--repeats", "1", "--steps", "90", "--robosuite-steps", "30"),
    "bench_ros_import": ("--pairs", "20", "40"),
    "bench_replay": ("--steps", "3000", "--repeats", "1"),
    "bench_sweep": ("--runs", "200", "--engine-runs", "50", "--task-runs", "16", "--robosuite-steps", "30"),
    "bench_many": ("--samples", "16", "--runs", "3"),
    "bench_memory": ("--steps", "600"),
}


def now() -> str:
    return dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC")


def run_script(name: str, *extra: str) -> dict:
    """``python NAME.py --json`` in a fresh process: its JSON, exit code, wall time and the load around it."""
    before, started, t0 = load_text(), now(), time.perf_counter()
    proc = subprocess.run([sys.executable, str(HERE / f"{name}.py"), "--json", *extra], capture_output=True,
                          text=True, cwd=HERE.parent)
    if proc.returncode not in (0, 1) or not proc.stdout.strip():
        raise RuntimeError(f"{name} failed ({proc.returncode}): {proc.stderr.strip()[-800:]}")
    res = json.loads(proc.stdout)
    res["_run"] = {"date": started, "load_before": before, "load_after": load_text(), "exit_code": proc.returncode,
                   "wall_s": round(time.perf_counter() - t0, 1), "args": list(extra)}
    sys.stderr.write(proc.stderr)
    return res


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return (f"{os.cpu_count()} cores ({cpu}), Python {platform.python_version()}, "
            f"{platform.system()} {platform.release()}")


def when(res: dict) -> str:
    """The block's first line: when it was measured, the load average (1, 5, 15 min) around it,
    the per-core load its targets were judged at, and how long the script took."""
    r = res["_run"]
    per_core = res.get("load_average", {}).get("per_core")
    judged = f" ({per_core:.2f} per core, the larger of its start and end)" if per_core is not None else ""
    took = f"; it took {r['wall_s']:.0f} s" if "wall_s" in r else ""
    sizes = f" Quick sizes ({' '.join(r['args'])}): not the doc's." if r.get("quick") else ""
    return (f"*Measured {r['date']}; load average {r['load_before']} before, {r['load_after']} after"
            f"{judged}{took}.{sizes}*")


def _number(v: float) -> str:
    return f"{int(v):,}" if float(v).is_integer() else f"{v:g}"


def target(res: dict, key: str, unit: str = "") -> str:
    """The target on ``key`` as the script stated it, and the load it holds at."""
    t = res.get("targets", {}).get(key)
    if t is None:
        return ""
    held = t["load_per_core"]
    at = "any load" if held is None else f"load <= {held:g} per core"
    sep = "" if unit in ("", "x") else " "
    return f"{t['op']} {_number(t['value'])}{sep}{unit} ({at})"


def mark(res: dict, key: str) -> str:
    """met, **missed**, or not judged (the load was above the one the target holds at)."""
    if any(m.startswith(key + " ") for m in res.get("missed") or []):
        return "**missed**"
    if any(m.startswith(key + " ") for m in res.get("not_judged") or []):
        return f"not judged (load {res['load_average']['per_core']:.2f} per core)"
    return "met"


def judged(res: dict, key: str, unit: str = "") -> tuple[str, str]:
    """The target and the verdict columns of a row."""
    return target(res, key, unit), mark(res, key)


def table(header: tuple[str, ...], rows: list[tuple]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def numbers(rows: list[tuple]) -> str:
    return table(("number", "measured", "target", ""), rows)


def loop_block(res: dict) -> str:
    from vslog.cli.bench_cmd import KINEMATIC_ROWS, ROBOSUITE_ROWS

    r, k = res["robosuite"], res["kinematic"]
    rows = [("&nbsp;&nbsp;" * indent + stage, thread, f"{r['stages'][stage]['median_ms']:.3f}",
             f"{r['stages'][stage]['p90_ms']:.3f}") for stage, thread, indent in ROBOSUITE_ROWS if stage in r["stages"]]
    rows += [("**iteration**", "control", f"**{r['stages']['iteration']['median_ms']:.3f}**",
              f"{r['stages']['iteration']['p90_ms']:.3f}"),
             ("**wall per iteration** (whole loop)", "", f"**{r['wall_ms_per_iteration']:.3f}**", ""),
             (f"floor: bare physics ({r['floor']['substeps']} mj_step of 1/600 s)", "fresh process",
              f"{r['floor']['physics_ms']:.3f}", ""),
             ("floor: bare render, 2 cameras one after the other", "fresh process",
              f"{r['floor']['render_ms']:.3f}", ""),
             ("**floor_ms**", "", f"**{r['floor_ms']:.3f}**", "")]
    chain = ([("lower bound of `ratio_to_floor`: floor render + one camera's vision + control + twist + physics, "
               "over the floor", f"{r['chain_over_floor']:.2f}", "", "")] if "chain_over_floor" in r else [])
    out = [when(res), "", f"robosuite backend, {r['steps']} iterations, MCAP log with JPEG frames:", "",
           table(("stage", "thread", "median ms", "p90 ms"), rows), "",
           numbers([
               ("`real_time_factor` (wall clock, whole loop)", f"{r['real_time_factor']:.2f}x",
                *judged(res, "robosuite.real_time_factor")),
               ("`real_time_factor_median`", f"{r['real_time_factor_median']:.2f}x", "", ""),
               ("`ratio_to_floor`", f"{r['ratio_to_floor']:.2f}", *judged(res, "robosuite.ratio_to_floor")),
               *chain,
               ("`startup_s`", f"{r['startup_s']:.2f} s", *judged(res, "robosuite.startup_s", "s")),
               ("both cameras (render + vision) at once / one after the other",
                f"{r['cameras_ms']['concurrent']:.2f} / {r['cameras_ms']['serial']:.2f} ms", "", "")]), "",
           f"kinematic backend, {k['steps']} iterations, MCAP log written on the "
           f"{k.get('log_writer') or 'writer thread'} (`logging`: the whole log):", "",
           table(("stage", "thread", "median ms", "p90 ms"),
                 [("&nbsp;&nbsp;" * indent + stage, thread, f"{k['stages'][stage]['median_ms']:.4f}",
                   f"{k['stages'][stage]['p90_ms']:.4f}")
                  for stage, thread, indent in KINEMATIC_ROWS if stage in k["stages"]]
                 + [("**iteration**", "control", f"**{k['stages']['iteration']['median_ms']:.4f}**", ""),
                    ("**wall per iteration**", "", f"**{k['wall_ms_per_iteration']:.4f}**", "")]), "",
           numbers([
               ("`real_time_factor` (wall clock)", f"{k['real_time_factor']:.0f}x", "", ""),
               ("`real_time_factor_median`", f"{k['real_time_factor_median']:.0f}x", "", ""),
               ("wall-clock / median factor", f"{k['wall_over_median']:.2f}",
                *judged(res, "kinematic.wall_over_median")),
               *([("CPU seconds per wall second of the loop (the rest went to other jobs)",
                   f"{k['cpu_per_wall']:.2f}", "", "")] if "cpu_per_wall" in k else []),
               ("**kinematic over robosuite**, wall-clock factors of this run",
                f"**{res['kinematic_over_robosuite']:.0f}x**", "", "")])]
    if "one_camera" in res:
        out += ["", one_camera_rows(res)]
    return "\n".join(out)


def one_camera_rows(res: dict) -> str:
    """The one-camera loop beside the stereo one (bench_loop's ``one_camera``)."""
    o = res["one_camera"]
    return "\n".join([
        f"kinematic backend, log on, median iteration (the median of {o['repeats']} runs of each, in turn): "
        "stereo one point, and one camera with four points (`--experiment visp-4pts`) at the desired and at the "
        "current features:", "",
        numbers([("stereo, one point", f"{o['stereo_iteration_ms']:.4f} ms", "", ""),
                 ("one camera, four points, `--interaction desired`", f"{o['desired_iteration_ms']:.4f} ms", "", ""),
                 ("one camera, four points, `--interaction current` (an SVD a step)",
                  f"{o['current_iteration_ms']:.4f} ms", "", ""),
                 ("**one camera (desired) / stereo**", f"**{o['desired_over_stereo']:.2f}**", "", ""),
                 ("one camera (current) / stereo", f"{o['current_over_stereo']:.2f}", "", "")])])


def substeps_block(res: dict) -> str:
    rows = []
    for r in res["runs"]:
        sm = r["stacked_mono"]["roll_rate_rad_s_last_100"]
        rows.append((r["substeps"], f"1/{1 / r['timestep_s']:.0f} s", f"{r['physics_ms']:.3f}",
                     f"{r['linear_rms_mm_s']:.2f} / {r['linear_max_mm_s']:.1f}",
                     f"{r['angular_rms_mrad_s']:.2f} / {r['angular_max_mrad_s']:.1f}",
                     f"{sm['positioning']:.4f} / {sm['secondary']:.4f}",
                     f"{max(r[law]['max_feature_diff_px'] for law in ('real_stereo', 'stacked_mono')):.3f}"))
    d = res["default"]
    ref = res["runs"][0]["substeps"]
    return "\n".join([when(res), "", table(("substeps", "timestep", "physics ms", "linear error RMS / max, mm/s",
                                            "angular error RMS / max, mrad/s",
                                            "stacked mono roll, last 100 (pos. / sec.), rad/s",
                                            f"largest feature difference from {ref}, px"), rows), "",
                      f"Largest timestep that tracks (RMS errors within twice the default's): "
                      f"1/{1 / res['largest_tracking_timestep_s']:.0f} s.", "",
                      numbers([("linear tracking error RMS at the default", f"{d['linear_rms_mm_s']:.2f} mm/s",
                                *judged(res, "default.linear_rms_mm_s", "mm/s")),
                               ("angular tracking error RMS at the default", f"{d['angular_rms_mrad_s']:.2f} mrad/s",
                                *judged(res, "default.angular_rms_mrad_s", "mrad/s")),
                               *([("physics of the fastest setting that tracks over the default's",
                                   f"{fastest_tracking(res):.2f}", "", "")] if len(res["runs"]) > 1 else [])])])


def fastest_tracking(res: dict) -> float:
    """The physics stage of the largest timestep that tracks over the default's (one run's medians)."""
    r = next(r for r in res["runs"] if r["timestep_s"] == res["largest_tracking_timestep_s"])
    return r["physics_ms"] / res["default"]["physics_ms"]


def targets_block(res: dict) -> str:
    name = res["target"]
    p, q = res["point"], res[name]
    rows = [("step (median of the best repeat)", f"{p['step_ms']:.2f} ms", f"{q['step_ms']:.2f} ms"),
            ("both cameras (render + vision, concurrently)", f"{p['cameras_ms']:.2f} ms", f"{q['cameras_ms']:.2f} ms"),
            ("left camera: render / vision", f"{p['render_ms']:.2f} / {p['vision_ms']:.2f} ms",
             f"{q['render_ms']:.2f} / {q['vision_ms']:.2f} ms")]
    return "\n".join([when(res), "", f"`RobosuiteBackend.step`, {res['steps']} steps a repeat, {res['repeats']} "
                      "repeats per target (the best one):", "", table(("", "point", name), rows), "",
                      numbers([(f"**real-time factor, {name} / point**", f"**{res['ratio']:.2f}**",
                                *judged(res, "ratio"))])])


def log_block(res: dict) -> str:
    log, ld = res["log"], res["load"]
    kinds = log["kinds"]
    rows = [(f"added to a loop step by logging two {log['image_size'][0]}x{log['image_size'][1]} "
             f"{log['image_format'].upper()} frames (simulator releases the GIL / holds it; {log['n_steps']} steps)",
             " / ".join(f"{kinds[k]['added_ms_median']:.2f}" for k in ("sleep", "cpu") if k in kinds) + " ms",
             *judged(res, "log.added_ms_median", "ms")),
            (f"loading the `/servo/step` arrays of a {ld['n_steps']:,}-step run", f"{ld['steps_per_s']:,.0f} steps/s",
             *judged(res, "load.steps_per_s", "steps/s"))]
    return "\n".join([when(res), "", numbers(rows)])


def report_block(res: dict) -> str:
    rows = [(f"recompute (batched SVDs of L_st, L_sm, W; kernels; angles), {res['steps']:,} steps",
             f"{res['recompute_steps_per_s']:,.0f} steps/s", *judged(res, "recompute_steps_per_s", "steps/s")),
            (f"the report's numbers for a {res['steps']:,}-step run, loading included", f"{res['numbers_s']:.2f} s",
             *judged(res, "numbers_s", "s")),
            ("the whole report with figures, default experiment, both laws", f"{res['default_report_s']:.2f} s",
             *judged(res, "default_report_s", "s"))]
    return "\n".join([when(res), "", numbers(rows)])


def viewer_block(res: dict) -> str:
    live, rep = res["live"], res["replay"]
    rows = [(f"live stream added per iteration: {kind} ({v['steps']} steps)", f"{v['added_ms_per_iteration']:.2f} ms",
             "", "") for kind, v in live["kinds"].items()]
    rows += [("live stream, worst case", f"{live['added_ms_per_iteration']:.2f} ms",
              *judged(res, "live.added_ms_per_iteration", "ms")),
             (f"replay of {len(rep['runs'])} runs ({rep['images']} JPEG frames) to an `.rrd`",
              f"{rep['real_time_factor']:.0f}x real time", *judged(res, "replay.real_time_factor", "x"))]
    return "\n".join([when(res), "", numbers(rows)])


def ros_import_block(res: dict) -> str:
    rows = [(f"{r['pairs']:,} ({r['bag_mb']:.1f} MB)",
             f"{r['with_images_s']:.1f} s, {r['with_images_pairs_per_s']:.0f} pairs/s",
             f"{r['no_images_s']:.1f} s, {r['no_images_pairs_per_s']:.0f} pairs/s",
             f"{r['with_images_s'] / r['no_images_s']:.2f}",
             f"{r['with_images_peak_rss_mb']:.0f} / {r['no_images_peak_rss_mb']:.0f} MB") for r in res["sizes"]]
    big, small = res["sizes"][-1]["pairs"], res["sizes"][0]["pairs"]
    return "\n".join([when(res), "", table(("pairs (bag)", "with the frames copied into the log", "`--no-images`",
                                            "time with / without", "peak memory (with / without)"), rows), "",
                      numbers([(f"peak memory of the {big:,}-pair import over the {small:,}-pair one (the larger "
                                "of the two kinds)", f"{res['peak_rss_growth']:.2f}",
                                *judged(res, "peak_rss_growth"))])])


def replay_block(res: dict) -> str:
    rp, c = res["replay"], res["control"]
    rs, pl = rp["real_stereo"], rp["plugin"]
    runs = ", ".join(f"{w:.2f}" for w in rs["wall_all_s"])
    rows = [(f"replay of {res['steps']:,} steps, `real_stereo`",
             f"{rs['wall_s']:.2f} s wall ({rs['cpu_s']:.2f} s CPU; runs {runs} s)",
             *judged(res, "replay.real_stereo.wall_s", "s")),
            (f"replay of {res['steps']:,} steps, the plug-in", f"{pl['wall_s']:.2f} s wall ({pl['cpu_s']:.2f} s CPU)",
             "", "")]
    for interaction, what in (("desired", "desired features (the law evaluated once)"),
                              ("current", "current features (every step)")):
        v = c[interaction]
        rows.append((f"`control` per step, {what}: plug-in / built-in",
                     f"{v['plugin_ms']:.3f} / {v['builtin_ms']:.3f} ms, ratio {v['ratio']:.2f}",
                     *judged(res, f"control.{interaction}.ratio")))
    return "\n".join([when(res), "", f"A kinematic stacked-mono run of {res['steps']:,} iterations "
                      f"({res['source_mb']} MB log); medians of {res['repeats']} replays per law and of "
                      f"{res['repeats']} runs of `vslog bench --backend kinematic --steps {res['control_steps']}` "
                      "per law and interaction:", "", numbers(rows)])


def sweep_block(res: dict) -> str:
    e, svd, fr, c = res["engine"], res["svd"], res["first_row"], res["command"]
    over = c.get("task_body_over_budget")
    rows = [(f"batched engine alone, {e['runs']:,} runs x {e['steps']} steps, one law (median of 3)",
             f"{e['run_steps_per_s']:,.0f} run-steps/s", *judged(res, "engine.run_steps_per_s", "run-steps/s")),
            (f"SVD of a run's 4x6 `L_st`, per matrix ({svd['matrices']:,} at once): numpy's LAPACK / stacked Jacobi "
             "/ Jacobi without the preconditioner",
             f"{svd['lapack_us']:.2f} / {svd['jacobi_us']:.2f} / {svd['jacobi_unpreconditioned_us']:.2f} us "
             f"(LAPACK over Jacobi: {svd['lapack_us'] / svd['jacobi_us']:.1f})", "", ""),
            (f"`vslog sweep`, {c['runs']:,} kinematic runs x {c['steps']} steps, {c['workers']} workers",
             f"{c['wall_s']:.1f} s", *judged(res, "command.wall_s", "s")),
            ("its fixed cost: the same command on one 2-step run per worker", f"{c['fixed_s']:.2f} s", "", ""),
            ("first row stored, from the command's start", f"{fr['first_row_s']:.2f} s",
             *judged(res, "first_row.first_row_s", "s")),
            ("first run at a worker, from the command's start",
             f"{fr['first_run_s']:.2f} s" if fr.get("first_run_s") is not None else "not seen", "", ""),
            (f"one task body, per run ({c['task_body_runs']} runs: scenarios, simulation, reports, rows)",
             f"{c['task_body_ms_per_run']:.2f} ms", "", ""),
            (f"the runs if perfectly parallel: runs x task body / {c['workers']} workers",
             f"{c['runs_s_if_perfectly_parallel']:.1f} s", "", ""),
            ("task body over the budget the target leaves a run: (target - fixed cost) x workers / runs",
             f"{over:.2f}" if over is not None else "no budget: the fixed cost alone is over the target", "", "")]
    if "robosuite" in res:
        r = res["robosuite"]
        n_a, n_b = r["runs"]
        rows += [(f"robosuite: a single run of {r['steps']} steps, pinned to one core / on every core",
                  f"{r['single_rtf']:.2f}x / {r['single_rtf_all_cores']:.2f}x", "", ""),
                 (f"robosuite sweep on {r['workers']} workers, steady state: the {n_b}-run sweep's extra "
                  f"{n_b - n_a} runs over its extra wall time against the {n_a}-run one",
                  f"{r['steady_rtf']:.2f}x", "", ""),
                 ("**steady state over workers x the single run on one core**", f"**{r['ratio']:.2f}**",
                  *judged(res, "robosuite.ratio")),
                 (f"the whole {n_b}-run sweep over the same (start-up included)",
                  f"{r['whole_sweep_ratio']:.2f} ({r['start_up_s_per_sweep']:.1f} s of start-up)", "", ""),
                 (f"the machine's own ceiling: {r['workers']} separate processes, one pinned run each, at once, "
                  "no sweep, over the same", f"{r['independent_ratio']:.2f}", "", "")]
    else:
        rows.append(("robosuite sweep", "not measured in this run (`--skip-robosuite`)", "", ""))
    return "\n".join([when(res), "", numbers(rows)])


def many_block(res: dict) -> str:
    s, r, v = res["sobol"], res["report"], res["view"]
    rows = [(f"Sobol' sweep, N = {s['samples']} ({s['runs']} kinematic runs of {s['steps']} steps, {s['workers']} "
             "workers): `vslog sweep` + `vslog report`",
             f"{s['sweep_s']:.1f} s + {s['report_s']:.1f} s = {s['wall_s']:.1f} s "
             f"(CPU {s['sweep_cpu_s']:.1f} s + {s['report_cpu_s']:.1f} s)", *judged(res, "sobol.wall_s", "s")),
            (f"`vslog report` of {r['runs']} runs of {r['steps']} steps, figures on",
             f"{r['wall_s']:.1f} s (CPU {r['cpu_s']:.1f} s)", *judged(res, "report.wall_s", "s")),
            (f"`vslog view --save` of {v['runs']} runs of {v['steps']} steps",
             f"{v['wall_s']:.1f} s (CPU {v['cpu_s']:.1f} s; {v['rrd_mb']:.1f} MB)", *judged(res, "view.wall_s", "s"))]
    return "\n".join([when(res), "", numbers(rows)])


def memory_block(res: dict) -> str:
    rows = [(f"`vslog run` RSS, whole run ({res['steps']:,} iterations, JPEG every {res['image_every']}th frame)",
             f"{res['run_rss_max_mb']:.0f} MB (first sample {res['run_rss_first_mb']:.0f} MB)",
             *judged(res, "run_rss_max_mb", "MB")),
            ("`vslog report` on that log: peak RSS", f"{res['report_rss_max_mb']:.0f} MB",
             *judged(res, "report_rss_max_mb", "MB")),
            ("`vslog report` on that log: wall time", f"{res['report_s']:.1f} s", *judged(res, "report_s", "s")),
            ("the run's wall time; its log", f"{res['wall_s'] / 60:.1f} min ({res['real_time_factor']:.2f}x); "
             f"{res['log_mb']:.0f} MB", "", "")]
    return "\n".join([when(res), "", numbers(rows), "", "![RSS against iteration](figures/memory.png)"])


#: block name -> (script, renderer); the doc's generated blocks are these and ``machine``
BLOCKS: dict[str, tuple[str, Callable[[dict], str]]] = {
    "loop": ("bench_loop", loop_block), "substeps": ("bench_substeps", substeps_block),
    "targets": ("bench_targets", targets_block), "log": ("bench_log", log_block),
    "report": ("bench_report", report_block), "viewer": ("bench_viewer", viewer_block),
    "ros_import": ("bench_ros_import", ros_import_block), "replay": ("bench_replay", replay_block),
    "sweep": ("bench_sweep", sweep_block), "many": ("bench_many", many_block), "memory": ("bench_memory", memory_block),
}


def stated_targets(name: str, res: dict) -> dict:
    """``res`` with its ``targets`` (a result written before the scripts recorded them takes the
    script's ``TARGETS``, when it has a fixed list)."""
    if "targets" in res:
        return res
    spec = importlib.util.spec_from_file_location(name, HERE / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return {**res, "targets": described(getattr(module, "TARGETS", []))}


def machine_block(results: dict[str, dict]) -> str | None:
    """The machine the scripts ran on, when, and how long they took in all (the one-hour run
    apart); ``None`` for results that did not record their machine."""
    m = results.get("_machine")
    if m is None:
        return None
    walls = [res["_run"]["wall_s"] for name, res in results.items()
             if name in SCRIPTS and "wall_s" in res.get("_run", {})]
    took = f"; the scripts took {sum(walls) / 60:.1f} min in all (the one-hour run apart)" if walls else ""
    return f"{m['machine']}; generated {m['date']} by `benchmarks/run_all.py`{took}."


def render(results: dict[str, dict]) -> dict[str, str]:
    """Every block of the doc from ``results`` (script name -> its JSON, ``_machine`` -> where and
    when); a script missing from them gets a block that says how to measure it."""
    out = {}
    if (m := machine_block(results)) is not None:
        out["machine"] = m
    for block, (script, renderer) in BLOCKS.items():
        if script in results:
            out[block] = renderer(stated_targets(script, results[script]))
        elif script == "bench_memory":
            out[block] = "(not measured yet: `uv run python benchmarks/run_all.py --memory`)"
        else:
            out[block] = f"(not measured yet: `uv run python benchmarks/run_all.py --only {script}`)"
    return out


def replace_block(text: str, name: str, body: str) -> str:
    pattern = re.compile(rf"(<!-- generated: {name} -->\n).*?(\n<!-- end generated: {name} -->)", re.S)
    if not pattern.search(text):
        raise KeyError(f"docs/benchmarks.md has no generated block {name!r}")
    return pattern.sub(lambda m: m.group(1) + body + m.group(2), text)


def write_doc(results: dict[str, dict], scripts: tuple[str, ...] | None = None) -> None:
    """Rewrite the doc's blocks from ``results``: all of them, or the machine and those of
    ``scripts`` (the other blocks stay as they are, from their own run)."""
    doc = DOC
    if scripts is not None:
        results = {name: res for name, res in results.items() if name in scripts or name.startswith("_")}
    text = doc.read_text()
    for name, body in render(results).items():
        if scripts is None or name == "machine" or BLOCKS[name][0] in scripts:
            text = replace_block(text, name, body)
    doc.write_text(text)


def measure(names: list[str], quick: bool) -> dict[str, dict]:
    results = {}
    for name in names:
        extra = QUICK[name] if quick else ()
        print(f"{name} {' '.join(extra)}".rstrip() + f" (load {load_text()})", file=sys.stderr, flush=True)
        results[name] = run_script(name, *extra)
        results[name]["_run"]["quick"] = quick
    return results


def measure_memory(quick: bool) -> dict:
    """The one-hour run (or its quick size); the full size is kept in ``memory.json`` with its figure."""
    with tempfile.TemporaryDirectory(prefix="vslog-bench-memory-") as tmp:
        mem = run_script("bench_memory", "--out", tmp, *(QUICK["bench_memory"] if quick else ()))
        mem["_run"]["quick"] = quick
        if not quick:
            shutil.copy(Path(tmp) / "memory.png", MEMORY_PNG)
    mem.pop("log", None)
    if not quick:
        MEMORY_JSON.parent.mkdir(exist_ok=True)
        MEMORY_JSON.write_text(json.dumps(mem, indent=1) + "\n")
    return mem


def shown(path: Path) -> Path:
    return path.relative_to(HERE.parent) if path.is_relative_to(HERE.parent) else path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--memory", action="store_true", help="also the one-hour run (its wall time: the memory block)")
    ap.add_argument("--quick", action="store_true",
                    help=f"small sizes: print the blocks, keep the results in {shown(QUICK_JSON)}, "
                         "leave the doc and the last full run alone")
    ap.add_argument("--only", nargs="+", choices=SCRIPTS, metavar="SCRIPT",
                    help="run these scripts only; the others' blocks come from the last full run")
    ap.add_argument("--no-write", action="store_true", help="measure and check, leave docs/benchmarks.md alone")
    ap.add_argument("--from-last-run", action="store_true",
                    help=f"measure nothing: rewrite the doc from {shown(LAST_RUN_JSON)}")
    args = ap.parse_args(argv)
    if args.from_last_run and (args.quick or args.only or args.memory):
        ap.error("--from-last-run measures nothing: it takes no --quick, --only or --memory")
    sys.path.insert(0, str(HERE))
    t0 = time.perf_counter()
    if args.from_last_run:
        results = json.loads(LAST_RUN_JSON.read_text())
        now_measured = [name for name in results if not name.startswith("_")]
    else:
        now_measured = list(args.only or SCRIPTS)
        out = QUICK_JSON if args.quick else LAST_RUN_JSON
        kept = json.loads(out.read_text()) if args.only and out.exists() else {}
        results = {**kept, **measure(now_measured, args.quick), "_machine": {"machine": machine(), "date": now()}}
        out.parent.mkdir(exist_ok=True)
        out.write_text(json.dumps(results, indent=1) + "\n")
    if args.memory:
        results["bench_memory"] = measure_memory(args.quick)
        now_measured.append("bench_memory")
    elif MEMORY_JSON.exists() and not args.quick:
        results["bench_memory"] = json.loads(MEMORY_JSON.read_text())
    if args.quick:
        for name, body in render(results).items():
            if name == "machine" or BLOCKS[name][0] in results:
                print(f"\n## {name}\n\n{body}")
    elif not args.no_write:
        write_doc(results, scripts=(*args.only, *(["bench_memory"] if args.memory else [])) if args.only else None)
    # the verdicts of what this command measured (or, from the last run, of all it holds)
    verdicts = {name: results[name] for name in now_measured}
    bad = {name: res.get("missed") or [] for name, res in verdicts.items() if res.get("missed")}
    unjudged = {name: res.get("not_judged") or [] for name, res in verdicts.items() if res.get("not_judged")}
    for name, misses in bad.items():
        for m in misses:
            print(f"MISSED {name}: {m}")
    for name, misses in unjudged.items():
        for m in misses:
            print(f"NOT JUDGED {name}: {m}")
    n_unjudged = sum(map(len, unjudged.values()))
    print(("all judged targets met" if not bad else f"{sum(map(len, bad.values()))} target(s) missed")
          + (f"; {n_unjudged} not judged (the machine was busier than they hold at)" if n_unjudged else "")
          + (" (quick sizes: the targets are set for the full ones)" if args.quick else "")
          + f"; {time.perf_counter() - t0:.0f} s, load average {load_text()}")
    return 1 if bad and not args.quick else 0


if __name__ == "__main__":
    sys.exit(main())
