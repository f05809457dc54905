"""Benchmark of the control loop: ``vslog bench --backend all --json`` as a user runs it.

    uv run python benchmarks/bench_loop.py [--steps 600] [--repeats 3] [--json]

A fresh process (its start-up is real): robosuite (the main job: MCAP log with JPEG frames)
then kinematic (log on). Targets (each holds at the load benchmarks/targets.py says):
robosuite ``real_time_factor`` >= 4 (wall clock over the whole loop), ``ratio_to_floor`` <= 0.8
(the loop's wall time per iteration over bare MuJoCo's physics + serial render),
``startup_s`` <= 3; kinematic wall-clock factor >= 0.8 x its median-based factor.

``one_camera``: the kinematic loop, log on, of the stereo one-point default and of ``visp-4pts``
at the desired and at the current features (ViSP's own setting: an SVD a step), each run
``--repeats`` times in turn (one after the other, so a busy minute slows all three alike); the
median over the repeats of each run's median iteration, and their ratios to the stereo loop's.
No target: what one camera and four points were asked to match is the stereo loop of the release
before them, which this script cannot run (docs/benchmarks.md gives that comparison).

``chain_over_floor`` (robosuite) is the lower bound of ``ratio_to_floor`` that the loop's data
dependencies set: the control at step k needs the blobs of step k's images, and the images of
step k+1 need the physics that control drives, so the floor's two renders, one camera's vision,
the law, the twist and the physics run one after the other whatever the threads do (the loop's
own medians for all but the renders), over ``floor_ms``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys

from targets import Target, finish

TARGETS: list[Target] = [
    ("robosuite.real_time_factor", ">=", 4.0, "robosuite, wall clock"),
    ("robosuite.ratio_to_floor", "<=", 0.8, "loop wall time / bare MuJoCo floor"),
    ("robosuite.startup_s", "<=", 3.0, "imports and environment before the first iteration"),
    ("kinematic.wall_over_median", ">=", 0.8, "kinematic: wall-clock factor / median-based factor"),
]
#: the runs of ``one_camera``: ``vslog bench --backend kinematic`` options
ONE_CAMERA = {"stereo": (), "desired": ("--experiment", "visp-4pts", "--interaction", "desired"),
              "current": ("--experiment", "visp-4pts", "--interaction", "current")}


def _bench(steps: int, *options: str) -> dict:
    cmd = [sys.executable, "-c", "import sys; from vslog.cli import main; sys.exit(main())",
           "bench", "--json", "--steps", str(steps), *options]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"vslog bench failed ({proc.returncode}): {proc.stderr.strip()[-600:]}")
    return json.loads(proc.stdout)


def one_camera(steps: int, repeats: int) -> dict:
    """The median iteration (ms) of each run of :data:`ONE_CAMERA`, interleaved, and the ratios
    of the one-camera runs to the stereo one (module docstring)."""
    iterations: dict[str, list[float]] = {name: [] for name in ONE_CAMERA}
    for _ in range(repeats):
        for name, options in ONE_CAMERA.items():
            out = _bench(steps, "--backend", "kinematic", *options)
            iterations[name].append(out["stages_ms"]["iteration"])
    res: dict = {"repeats": repeats, "iterations_ms": iterations}
    for name, values in iterations.items():
        res[f"{name}_iteration_ms"] = statistics.median(values)
    for name in ("desired", "current"):
        res[f"{name}_over_stereo"] = res[f"{name}_iteration_ms"] / res["stereo_iteration_ms"]
    return res


def measure(steps: int, repeats: int) -> dict:
    out = _bench(steps, "--backend", "all")
    res = {b["backend"]: b for b in out["backends"]}
    k = res["kinematic"]
    k["wall_over_median"] = k["real_time_factor"] / k["real_time_factor_median"]
    r = res["robosuite"]
    med = {name: st["median_ms"] for name, st in r["stages"].items()}
    r["chain_ms"] = (r["floor"]["render_ms"] + max(med["vision_l"], med["vision_r"]) + med["control"] + med["twist"]
                     + med["physics"])
    r["chain_over_floor"] = r["chain_ms"] / r["floor_ms"]
    # measured in one run, the two backends' factors move together with the load: their ratio is
    # what a page can quote
    res["kinematic_over_robosuite"] = k["real_time_factor"] / res["robosuite"]["real_time_factor"]
    res["machine"] = out["machine"]
    res["one_camera"] = one_camera(steps, repeats)
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=600, help="iterations per backend (default 600)")
    ap.add_argument("--repeats", type=int, default=3, help="runs of each one-camera comparison (default 3)")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    args = ap.parse_args(argv)
    res = measure(args.steps, args.repeats)
    code = finish(res, TARGETS)
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        r, k = res["robosuite"], res["kinematic"]
        print(f"robosuite: {r['real_time_factor']:.2f}x wall ({r['real_time_factor_median']:.2f}x median), "
              f"ratio to floor {r['ratio_to_floor']:.2f} (floor {r['floor_ms']:.2f} ms), "
              f"start-up {r['startup_s']:.2f} s")
        print(f"kinematic: {k['real_time_factor']:.0f}x wall, {k['real_time_factor_median']:.0f}x median "
              f"(ratio {k['wall_over_median']:.2f}; CPU per wall second {k['cpu_per_wall']:.2f}); "
              f"load average {res['machine']['load_average']}")
        print(f"kinematic / robosuite, wall clock: {res['kinematic_over_robosuite']:.0f}x")
        o = res["one_camera"]
        print(f"kinematic, one camera and four points: {o['desired_iteration_ms']:.3f} ms per iteration (desired), "
              f"{o['current_iteration_ms']:.3f} ms (current), stereo one point {o['stereo_iteration_ms']:.3f} ms: "
              f"{o['desired_over_stereo']:.2f}x and {o['current_over_stereo']:.2f}x")
    return code


if __name__ == "__main__":
    sys.exit(main())
