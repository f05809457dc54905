"""Benchmark of the control loop: ``vslog bench --backend all --json`` as a user runs it.

    uv run python benchmarks/bench_loop.py [--steps 600] [--json]

A fresh process (its start-up is real): robosuite (the main job: MCAP log with JPEG frames)
then kinematic (log on). Targets (each holds at the load benchmarks/targets.py says):
robosuite ``real_time_factor`` >= 4 (wall clock over the whole loop), ``ratio_to_floor`` <= 0.8
(the loop's wall time per iteration over bare MuJoCo's physics + serial render),
``startup_s`` <= 3; kinematic wall-clock factor >= 0.8 x its median-based factor.

``chain_over_floor`` (robosuite) is the lower bound of ``ratio_to_floor`` that the loop's data
dependencies set: the control at step k needs the blobs of step k's images, and the images of
step k+1 need the physics that control drives, so the floor's two renders, one camera's vision,
the law, the twist and the physics run one after the other whatever the threads do (the loop's
own medians for all but the renders), over ``floor_ms``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

from targets import Target, finish

TARGETS: list[Target] = [
    ("robosuite.real_time_factor", ">=", 4.0, "robosuite, wall clock"),
    ("robosuite.ratio_to_floor", "<=", 0.8, "loop wall time / bare MuJoCo floor"),
    ("robosuite.startup_s", "<=", 3.0, "imports and environment before the first iteration"),
    ("kinematic.wall_over_median", ">=", 0.8, "kinematic: wall-clock factor / median-based factor"),
]


def measure(steps: int) -> dict:
    cmd = [sys.executable, "-c", "import sys; from vslog.cli import main; sys.exit(main())",
           "bench", "--backend", "all", "--json", "--steps", str(steps)]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"vslog bench failed ({proc.returncode}): {proc.stderr.strip()[-600:]}")
    out = json.loads(proc.stdout)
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
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=600, help="iterations per backend (default 600)")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    args = ap.parse_args(argv)
    res = measure(args.steps)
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
    return code


if __name__ == "__main__":
    sys.exit(main())
