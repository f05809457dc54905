"""Every benchmark, and the tables of ``docs/benchmarks.md`` regenerated from what they measure.

    uv run python benchmarks/run_all.py            # loop, log, report, viewer (~5 min idle)
    uv run python benchmarks/run_all.py --memory   # and the one-hour run (20-40 min more)

Runs each script of this folder with ``--json`` in its own process, notes the load average
before and after it, keeps what they measured in ``benchmarks/results/last_run.json``,
rewrites the generated blocks of ``docs/benchmarks.md`` (between ``<!-- generated: NAME -->``
and ``<!-- end generated: NAME -->``; the prose around them is kept), and exits 1 when any
benchmark missed a target (each one lists its misses). Without ``--memory`` the memory block
is rebuilt from ``benchmarks/results/memory.json``, the last one-hour run, with the date and
load of that run.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
DOC = HERE.parent / "docs" / "benchmarks.md"
MEMORY_JSON = HERE / "results" / "memory.json"
MEMORY_PNG = HERE.parent / "docs" / "figures" / "memory.png"
LAST_RUN_JSON = HERE / "results" / "last_run.json"
SCRIPTS = ("bench_loop", "bench_substeps", "bench_log", "bench_report", "bench_viewer")


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def now() -> str:
    return dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC")


def run_script(name: str, *extra: str) -> dict:
    """``python NAME.py --json`` in a fresh process: its JSON, exit code and the load around it."""
    before, started = load(), now()
    proc = subprocess.run([sys.executable, str(HERE / f"{name}.py"), "--json", *extra], capture_output=True,
                          text=True, cwd=HERE.parent)
    if proc.returncode not in (0, 1) or not proc.stdout.strip():
        raise RuntimeError(f"{name} failed ({proc.returncode}): {proc.stderr.strip()[-800:]}")
    res = json.loads(proc.stdout)
    res["_run"] = {"date": started, "load_before": before, "load_after": load(), "exit_code": proc.returncode}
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
    r = res["_run"]
    return f"*Measured {r['date']}; load average {r['load_before']} before, {r['load_after']} after.*"


def mark(res: dict, key: str) -> str:
    """met, **missed**, or not judged (the load was above the one the target holds at)."""
    if any(m.startswith(key + " ") for m in res.get("missed", [])):
        return "**missed**"
    if any(m.startswith(key + " ") for m in res.get("not_judged", [])):
        return f"not judged (load {res['load_average']['per_core']:.2f} per core)"
    return "met"


def table(header: tuple[str, ...], rows: list[tuple]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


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
    out = [when(res), "", f"robosuite backend, {r['steps']} iterations, MCAP log with JPEG frames:", "",
           table(("stage", "thread", "median ms", "p90 ms"), rows), "",
           table(("number", "measured", "target", ""), [
               ("`real_time_factor` (wall clock, whole loop)", f"{r['real_time_factor']:.2f}x", ">= 4",
                mark(res, "robosuite.real_time_factor")),
               ("`real_time_factor_median`", f"{r['real_time_factor_median']:.2f}x", "", ""),
               ("`ratio_to_floor`", f"{r['ratio_to_floor']:.2f}", "<= 0.8", mark(res, "robosuite.ratio_to_floor")),
               ("`startup_s`", f"{r['startup_s']:.2f} s", "<= 3 s", mark(res, "robosuite.startup_s")),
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
           table(("number", "measured", "target", ""), [
               ("`real_time_factor` (wall clock)", f"{k['real_time_factor']:.0f}x", "", ""),
               ("`real_time_factor_median`", f"{k['real_time_factor_median']:.0f}x", "", ""),
               ("wall-clock / median factor", f"{k['wall_over_median']:.2f}", ">= 0.8",
                mark(res, "kinematic.wall_over_median")),
               *([("CPU seconds per wall second of the loop (the rest went to other jobs)",
                   f"{k['cpu_per_wall']:.2f}", "", "")] if "cpu_per_wall" in k else []),
               ("**kinematic over robosuite**, wall-clock factors of this run",
                f"**{res['kinematic_over_robosuite']:.0f}x**", "", "")])]
    return "\n".join(out)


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
    return "\n".join([when(res), "", table(("substeps", "timestep", "physics ms", "linear error RMS / max, mm/s",
                                            "angular error RMS / max, mrad/s",
                                            "stacked mono roll, last 100 (pos. / sec.), rad/s",
                                            "largest feature difference from 20, px"), rows), "",
                      f"Largest timestep that tracks (RMS errors within twice the default's): "
                      f"1/{1 / res['largest_tracking_timestep_s']:.0f} s. Target at the default: RMS <= 1 mm/s "
                      f"and <= 2 mrad/s ({mark(res, 'default.linear_rms_mm_s')}, "
                      f"{d['linear_rms_mm_s']:.2f} mm/s and {d['angular_rms_mrad_s']:.2f} mrad/s)."])


def log_block(res: dict) -> str:
    log, ld = res["log"], res["load"]
    kinds = log["kinds"]
    rows = [(f"added to a loop step by logging two {log['image_size'][0]}x{log['image_size'][1]} "
             f"{log['image_format'].upper()} frames (simulator releases the GIL / holds it)",
             " / ".join(f"{kinds[k]['added_ms_median']:.2f}" for k in ("sleep", "cpu") if k in kinds) + " ms",
             f"<= {log['target_ms']:g} ms", mark(res, "log.added_ms_median")),
            (f"loading the `/servo/step` arrays of a {ld['n_steps']:,}-step run", f"{ld['steps_per_s']:,.0f} steps/s",
             f">= {ld['target_steps_per_s']:,.0f}", mark(res, "load.steps_per_s"))]
    return "\n".join([when(res), "", table(("quantity", "measured", "target", ""), rows)])


def report_block(res: dict) -> str:
    rows = [(f"recompute (batched SVDs of L_st, L_sm, W; kernels; angles), {res['steps']:,} steps",
             f"{res['recompute_steps_per_s']:,.0f} steps/s", ">= 100,000", mark(res, "recompute_steps_per_s")),
            (f"the report's numbers for a {res['steps']:,}-step run, loading included", f"{res['numbers_s']:.2f} s",
             "<= 4 s", mark(res, "numbers_s")),
            ("the whole report with figures, default experiment, both laws", f"{res['default_report_s']:.2f} s",
             "<= 10 s", mark(res, "default_report_s"))]
    return "\n".join([when(res), "", table(("quantity", "measured", "target", ""), rows)])


def viewer_block(res: dict) -> str:
    live, rep = res["live"], res["replay"]
    rows = [(f"live stream added per iteration: {kind}", f"{v['added_ms_per_iteration']:.2f} ms", "", "")
            for kind, v in live["kinds"].items()]
    rows += [("live stream, worst case", f"{live['added_ms_per_iteration']:.2f} ms", "<= 2 ms",
              mark(res, "live.added_ms_per_iteration")),
             (f"replay of {len(rep['runs'])} runs ({rep['images']} JPEG frames) to an `.rrd`",
              f"{rep['real_time_factor']:.0f}x real time", ">= 10x", mark(res, "replay.real_time_factor"))]
    return "\n".join([when(res), "", table(("quantity", "measured", "target", ""), rows)])


def memory_block(res: dict) -> str:
    rows = [(f"`vslog run` RSS, whole run ({res['steps']:,} iterations, JPEG every {res['image_every']}th frame)",
             f"{res['run_rss_max_mb']:.0f} MB (first sample {res['run_rss_first_mb']:.0f} MB)", "<= 600 MB",
             mark(res, "run_rss_max_mb")),
            ("`vslog report` on that log: peak RSS", f"{res['report_rss_max_mb']:.0f} MB", "<= 1.5 GB",
             mark(res, "report_rss_max_mb")),
            ("`vslog report` on that log: wall time", f"{res['report_s']:.1f} s", "<= 60 s", mark(res, "report_s")),
            ("the run's wall time; its log", f"{res['wall_s'] / 60:.1f} min ({res['real_time_factor']:.2f}x); "
             f"{res['log_mb']:.0f} MB", "", "")]
    return "\n".join([when(res), "", table(("quantity", "measured", "target", ""), rows), "",
                      "![RSS against iteration](figures/memory.png)"])


def replace_block(text: str, name: str, body: str) -> str:
    pattern = re.compile(rf"(<!-- generated: {name} -->\n).*?(\n<!-- end generated: {name} -->)", re.S)
    if not pattern.search(text):
        raise KeyError(f"docs/benchmarks.md has no generated block {name!r}")
    return pattern.sub(lambda m: m.group(1) + body + m.group(2), text)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--memory", action="store_true", help="also the one-hour run (20-40 min)")
    ap.add_argument("--no-write", action="store_true", help="measure and check, leave docs/benchmarks.md alone")
    ap.add_argument("--from-last-run", action="store_true",
                    help=f"measure nothing: rewrite the doc from {LAST_RUN_JSON.relative_to(HERE.parent)}")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(HERE))
    if args.from_last_run:
        results = json.loads(LAST_RUN_JSON.read_text())
    else:
        results = {name: run_script(name) for name in SCRIPTS}
        LAST_RUN_JSON.parent.mkdir(exist_ok=True)
        LAST_RUN_JSON.write_text(json.dumps(results, indent=1) + "\n")
    if args.memory:
        with tempfile.TemporaryDirectory(prefix="vslog-bench-memory-") as tmp:
            mem = run_script("bench_memory", "--out", tmp)
            MEMORY_JSON.parent.mkdir(exist_ok=True)
            shutil.copy(Path(tmp) / "memory.png", MEMORY_PNG)
        mem.pop("log", None)
        MEMORY_JSON.write_text(json.dumps(mem, indent=1) + "\n")
    if MEMORY_JSON.exists():
        results["bench_memory"] = json.loads(MEMORY_JSON.read_text())
    if not args.no_write:
        text = DOC.read_text()
        text = replace_block(text, "machine", f"{machine()}; generated {now()} by `benchmarks/run_all.py`.")
        for name, block in (("loop", loop_block(results["bench_loop"])),
                            ("substeps", substeps_block(results["bench_substeps"])),
                            ("log", log_block(results["bench_log"])),
                            ("report", report_block(results["bench_report"])),
                            ("viewer", viewer_block(results["bench_viewer"])),
                            ("memory", memory_block(results["bench_memory"]) if "bench_memory" in results
                             else "(not measured yet: `uv run python benchmarks/run_all.py --memory`)")):
            text = replace_block(text, name, block)
        DOC.write_text(text)
    bad = {name: res.get("missed", []) for name, res in results.items() if res.get("missed")}
    unjudged = {name: res.get("not_judged", []) for name, res in results.items() if res.get("not_judged")}
    for name, misses in bad.items():
        for m in misses:
            print(f"MISSED {name}: {m}")
    for name, misses in unjudged.items():
        for m in misses:
            print(f"NOT JUDGED {name}: {m}")
    n_unjudged = sum(map(len, unjudged.values()))
    print(("all judged targets met" if not bad else f"{sum(map(len, bad.values()))} target(s) missed")
          + (f"; {n_unjudged} not judged (the machine was busier than they hold at)" if n_unjudged else ""))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
