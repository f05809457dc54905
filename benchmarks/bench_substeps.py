"""The physics timestep against the twist tracking: how large a step the joint-velocity loop allows.

    uv run python benchmarks/bench_substeps.py [--substeps 20 15 12 10] [--json]

For each number of physics substeps per 1/30 s control period (20 is the default: a 1/600 s
timestep), the main job (rough rig, positioning then the secondary task, both laws) runs on the
robosuite backend without rendering (the features are the true projections, so only the
physics differs), and per run we measure:

* the twist tracking error ``|v_meas(k+1) - v_cmd(k)|`` (the twist the rig made over a control
  period against the one commanded for it), RMS and maximum, linear (mm/s) and angular (mrad/s);
* what it does to the result: the feature error at the end of positioning and stacked mono's
  roll rate over the last 100 iterations of each phase, and the largest feature difference
  (px) from the default's run;
* the median ``physics`` stage (ms): what the larger step saves.

Target (exit 1 when missed): at the default, RMS tracking error <= 1 mm/s and <= 2 mrad/s.
``largest_tracking_timestep_s`` is the largest timestep tried whose RMS errors stay within twice
the default's.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np
from targets import ANY_LOAD, Target, finish, load_text

TARGETS: list[Target] = [
    ("default.linear_rms_mm_s", "<=", 1.0, "twist tracking at the default timestep, linear", ANY_LOAD),
    ("default.angular_rms_mrad_s", "<=", 2.0, "twist tracking at the default timestep, angular", ANY_LOAD),
]
LAWS = ("real_stereo", "stacked_mono")


def tracking(steps) -> dict:
    """RMS / max of ``|v_meas(k+1) - v_cmd(k)|`` over a run (``v_meas`` of step k+1 is the
    motion over the period that step k's command drove)."""
    v_cmd = np.array([s.v_cmd for s in steps])
    v_meas = np.array([s.v_meas for s in steps])
    err = v_meas[1:] - v_cmd[:-1]
    lin, ang = np.linalg.norm(err[:, :3], axis=1) * 1e3, np.linalg.norm(err[:, 3:], axis=1) * 1e3
    return {"linear_rms_mm_s": float(np.sqrt(np.mean(lin**2))), "linear_max_mm_s": float(lin.max()),
            "angular_rms_mrad_s": float(np.sqrt(np.mean(ang**2))), "angular_max_mrad_s": float(ang.max())}


def run(substeps: int) -> dict:
    from vslog.scenario import load_scenario
    from vslog_sim.experiment import ExperimentConfig, run_experiment
    from vslog_sim.robosuite.backend import RobosuiteBackend

    sc = load_scenario("rough")
    backend = RobosuiteBackend(sc, render=False, substeps=substeps)
    out: dict = {"substeps": substeps, "timestep_s": float(backend.model.opt.timestep)}
    physics_ms, worst = [], {}
    for law in LAWS:
        cfg = ExperimentConfig(law=law)
        res = run_experiment(backend, sc, cfg, [])
        steps = res.steps
        physics_ms.append(float(np.median(np.asarray(backend.timings["physics"]))))
        t = tracking(steps)
        for k, v in t.items():
            worst[k] = max(worst.get(k, 0.0), v)
        n_pos = cfg.positioning_steps
        wz = np.array([s.v_meas[5] for s in steps])
        out[law] = {**t, "final_error_px": float(np.linalg.norm(steps[n_pos - 1].s - steps[n_pos - 1].s_star)),
                    "roll_rate_rad_s_last_100": {"positioning": float(np.mean(wz[n_pos - 100:n_pos])),
                                                 "secondary": float(np.mean(wz[-100:]))},
                    "s": np.array([s.s for s in steps])}
    out.update(worst)
    out["physics_ms"] = float(np.median(physics_ms))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--substeps", type=int, nargs="+", default=[20, 15, 12, 10], metavar="N",
                    help="substeps per control period to try; the first is the reference (default 20 15 12 10)")
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    args = ap.parse_args(argv)
    if any(n < 1 for n in args.substeps):
        print("bench_substeps: --substeps must be >= 1", file=sys.stderr)
        return 2
    rows = [run(n) for n in args.substeps]
    ref = rows[0]
    for r in rows:
        for law in LAWS:
            r[law]["max_feature_diff_px"] = float(np.nanmax(np.abs(r[law]["s"] - ref[law]["s"])))
    for r in rows:
        for law in LAWS:
            del r[law]["s"]
    ok = [r for r in rows if r["linear_rms_mm_s"] <= 2 * ref["linear_rms_mm_s"]
          and r["angular_rms_mrad_s"] <= 2 * ref["angular_rms_mrad_s"]]
    result = {"default": ref, "runs": rows,
              "largest_tracking_timestep_s": max(r["timestep_s"] for r in ok),
              "load": load_text()}
    code = finish(result, TARGETS)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"{'substeps':>8} {'timestep':>9} {'physics ms':>10} {'lin RMS':>8} {'lin max':>8} {'ang RMS':>8} "
              f"{'ang max':>8} {'SM roll pos':>11} {'max ds px':>9}")
        for r in rows:
            sm = r["stacked_mono"]
            print(f"{r['substeps']:>8} 1/{1 / r['timestep_s']:<7.0f} {r['physics_ms']:>10.3f} "
                  f"{r['linear_rms_mm_s']:>8.2f} {r['linear_max_mm_s']:>8.2f} {r['angular_rms_mrad_s']:>8.2f} "
                  f"{r['angular_max_mrad_s']:>8.2f} {sm['roll_rate_rad_s_last_100']['positioning']:>11.4f} "
                  f"{max(r[law]['max_feature_diff_px'] for law in LAWS):>9.3f}")
        print(f"largest timestep that tracks: 1/{1 / result['largest_tracking_timestep_s']:.0f} s; "
              f"load average {result['load']}")
    return code


if __name__ == "__main__":
    sys.exit(main())
