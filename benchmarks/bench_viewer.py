"""Benchmark of the Rerun viewer: ms the live stream adds to an iteration of the control loop,
and the speed of a replay (both laws, images included) to an .rrd, as a multiple of real time.

    uv run python benchmarks/bench_viewer.py [--runs A.mcap B.mcap] [--repeats 5] [--json]

Live: the loop with and without ``live_sink("save")``: kinematic (900 steps, as fast as it
goes), the same with two synthetic 640x480 frames per step (the JPEG encoding runs on the sink's
worker thread: a loop of 0.2 ms per step waits for it, so this is the encoder's throughput, not
what a rendering backend pays), and robosuite (300 steps, two rendered frames: the real case).
The sink streams every 3rd frame (its default, 10 Hz). The added cost is the wall
time difference per iteration (the sink sends blocks of 10 steps: the per-step median would hide
the block sends), median over repeats. Replay: ``replay_runs`` of the given MCAPs (default: both
laws of a 900-step kinematic run logged with 640x480 JPEG frames, written here first); real-time
factor = simulated seconds of all runs / replay wall seconds, median over repeats.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from targets import Target, finish

os.environ.setdefault("RERUN_ANALYTICS", "off")

LIVE_TARGET_MS = 2.0
REPLAY_TARGET_X = 10.0
TARGETS: list[Target] = [
    ("live.added_ms_per_iteration", "<=", LIVE_TARGET_MS, "live stream, added per iteration (worst case)"),
    ("replay.real_time_factor", ">=", REPLAY_TARGET_X, "replay of both laws with images to an .rrd"),
]


def _image_backend(scenario, frames):
    from vslog_sim.kinematic import KinematicBackend

    class ImageBackend(KinematicBackend):
        def _observe(self, v_meas):
            obs = super()._observe(v_meas)
            obs.images = {"l": frames[0], "r": frames[1]}
            return obs

    return ImageBackend(scenario)


def _frames():
    from vslog.log.synthetic import synthetic_image

    return synthetic_image(0.0, 640, 480, seed=1), synthetic_image(1.0, 640, 480, seed=2)


def bench_live(repeats: int, steps: int, tmp: Path, robosuite_steps: int = 0) -> dict:
    from vslog.scenario import load_scenario
    from vslog.viewer import live_sink
    from vslog_sim.experiment import ExperimentConfig, run_experiment
    from vslog_sim.kinematic import KinematicBackend

    scenario = load_scenario("rough")
    cfg = ExperimentConfig(law="stacked_mono", positioning_steps=steps // 3, secondary_steps=steps - steps // 3)
    frames = _frames()
    kinds = {"kinematic, no images": lambda: KinematicBackend(scenario),
             "kinematic + 2 synthetic 640x480 frames": lambda: _image_backend(scenario, frames)}
    if robosuite_steps:
        # the real case: rendering and the sink's JPEG worker share the two cores. One simulator per
        # process (robosuite): reset, not rebuilt, between runs.
        from vslog_sim.robosuite.backend import RobosuiteBackend

        rs = RobosuiteBackend(scenario)
        kinds["robosuite (2 rendered 640x480 frames)"] = lambda: rs
        # what `vslog run --rerun` pays: the MCAP log runs in both arms, and the two sinks share
        # each frame's JPEG encoding (Observation.encoded_image)
        kinds["robosuite + MCAP log (vslog run --rerun)"] = lambda: rs
    out = {}
    for kind, make in kinds.items():
        from vslog.log import McapSink

        def logs(tag: str, kind: str = kind) -> list:  # kind bound now: the loop moves on
            return [McapSink(tmp / f"{tag}.mcap", force=True)] if "MCAP" in kind else []

        if kind.startswith("robosuite"):
            cfg = ExperimentConfig(law="stacked_mono", positioning_steps=robosuite_steps // 3,
                                   secondary_steps=robosuite_steps - robosuite_steps // 3)
        added, block_ms = [], []
        run_experiment(make(), scenario, cfg, [live_sink("save", tmp / "warmup.rrd", cfg)])  # imports, first use
        for r in range(repeats):
            t0 = time.perf_counter()
            base = run_experiment(make(), scenario, cfg, logs("base"))
            t1 = time.perf_counter()
            res = run_experiment(make(), scenario, cfg, [*logs("with"), live_sink("save", tmp / f"live{r}.rrd", cfg)])
            t2 = time.perf_counter()
            n = len(res.steps)
            added.append(1000.0 * ((t2 - t1) - (t1 - t0)) / n)
            block_ms.append(float(np.max(res.stage_samples_ms["logging"])))
            del base
        out[kind] = {"added_ms_per_iteration": float(np.median(added)), "all_ms": added,
                     "slowest_write_step_ms": float(np.median(block_ms)), "steps": n}
    worst = max(v["added_ms_per_iteration"] for v in out.values())
    return {"kinds": out, "added_ms_per_iteration": worst, "target_ms": LIVE_TARGET_MS, "ok": worst <= LIVE_TARGET_MS}


def make_default_runs(tmp: Path, steps: int) -> list[Path]:
    """Both laws, ``steps`` iterations, 640x480 JPEG frames every step (the default run's shape)."""
    from vslog.log import McapSink
    from vslog.scenario import load_scenario
    from vslog_sim.experiment import ExperimentConfig, run_experiment

    scenario = load_scenario("rough")
    frames = _frames()
    paths = []
    for law in ("stacked_mono", "real_stereo"):
        cfg = ExperimentConfig(law=law, positioning_steps=steps // 3, secondary_steps=steps - steps // 3)
        path = tmp / f"{law}.mcap"
        run_experiment(_image_backend(scenario, frames), scenario, cfg, [McapSink(path, force=True)])
        paths.append(path)
    return paths


def bench_replay(paths: list[Path], repeats: int, tmp: Path) -> dict:
    from vslog.log import read_run
    from vslog.viewer.replay import replay_runs

    sim_s, images = 0.0, 0
    for p in paths:
        run = read_run(p)
        dt = float(run.metadata.get("config", {}).get("dt", 1 / 30))
        sim_s += run.n_steps * dt
        images += run.n_images("l") + run.n_images("r")
    walls = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        replay_runs(paths, "save", save_path=tmp / "replay.rrd")
        walls.append(time.perf_counter() - t0)
    wall = float(np.median(walls))
    x = sim_s / wall
    return {"runs": [str(p) for p in paths], "sim_s": sim_s, "images": images, "wall_s": wall, "all_wall_s": walls,
            "rrd_mb": (tmp / "replay.rrd").stat().st_size / 1e6, "real_time_factor": x,
            "target_x": REPLAY_TARGET_X, "ok": x >= REPLAY_TARGET_X}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", nargs="+", type=Path, metavar="RUN.mcap", help="runs to replay (default: make two)")
    p.add_argument("--repeats", type=int, default=5, help="repeats per measurement (default 5)")
    p.add_argument("--steps", type=int, default=900, help="steps of the live runs and the made runs (default 900)")
    p.add_argument("--robosuite-steps", type=int, default=300,
                   help="steps of the live runs on the robosuite backend (0: skip it; default 300)")
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    if args.repeats < 1 or args.steps < 30:
        p.error("--repeats must be >= 1 and --steps >= 30")
    with tempfile.TemporaryDirectory(prefix="vslog-bench-viewer-") as d:
        tmp = Path(d)
        live = bench_live(args.repeats, args.steps, tmp, args.robosuite_steps)
        runs = args.runs or make_default_runs(tmp, args.steps)
        replay = bench_replay(runs, args.repeats, tmp)
    res = {"live": live, "replay": replay}
    code = finish(res, TARGETS)
    if args.json:
        print(json.dumps(res, indent=2))
        return code
    mark = lambda ok: "ok" if ok else "MISSED"  # noqa: E731
    for kind, v in live["kinds"].items():
        print(f"live ({kind}): +{v['added_ms_per_iteration']:.3f} ms/iteration (median of {args.repeats}; "
              f"slowest write_step {v['slowest_write_step_ms']:.2f} ms: a block send)")
    print(f"live: {live['added_ms_per_iteration']:.3f} ms/iteration worst case, target <= {LIVE_TARGET_MS:g} "
          f"{mark(live['ok'])}")
    print(f"replay: {len(replay['runs'])} runs, {replay['sim_s']:.1f} s simulated, {replay['images']} images -> "
          f"{replay['rrd_mb']:.1f} MB .rrd in {replay['wall_s']:.2f} s (median of {args.repeats}): "
          f"{replay['real_time_factor']:.1f}x real time, target >= {REPLAY_TARGET_X:g}x {mark(replay['ok'])}")
    return code


if __name__ == "__main__":
    sys.exit(main())
