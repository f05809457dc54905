"""``vslog run``: simulate the two-phase experiment and log each law's run to ``DIR/<law>.mcap``.

One run per directory at a time (a lock); each log is written as ``DIR/<law>.partial.mcap`` and
renamed when closed (:mod:`vslog.cli._run_dir`). SIGINT/SIGTERM finish the step, close the log
with ``stopped_reason = "interrupted"`` and exit 130 (:mod:`vslog.cli._stop_signals`).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

LAW_CHOICES = ("real_stereo", "stacked_mono", "both")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--law", choices=LAW_CHOICES, default="both", help="control law (default: both, one file each)")
    p.add_argument("--calibration", default="rough", metavar="ideal|rough|FILE",
                   help="calibration scenario: a shipped name or a TOML file (default: rough)")
    p.add_argument("--backend", choices=("robosuite", "kinematic"), default="robosuite",
                   help="robosuite: the PA-10 arm in MuJoCo with rendered cameras; kinematic: no physics, "
                        "no rendering, >100x real time (default: robosuite)")
    p.add_argument("--positioning-steps", type=int, default=300, metavar="N", help="phase 1 iterations (default 300)")
    p.add_argument("--secondary-steps", type=int, default=600, metavar="N", help="phase 2 iterations (default 600)")
    p.add_argument("--lambda", dest="lam", type=float, default=1.0, help="primary-task gain (default 1)")
    p.add_argument("--gamma", type=float, default=0.2, help="secondary-task gain (default 1/5)")
    p.add_argument("--s-star", type=float, nargs=4, default=(40.0, 0.0, -40.0, 0.0), metavar=("UL", "VL", "UR", "VR"),
                   help="desired features in px from the principal point (default 40 0 -40 0)")
    p.add_argument("--interaction", choices=("desired", "current", "mean"), default="desired",
                   help="where the interaction matrix is evaluated (default: desired, as in the paper)")
    p.add_argument("--depth", choices=("estimated", "true"), default="estimated",
                   help="depth at the current features: disparity (eq. 14) or ground truth")
    p.add_argument("--seed", type=int, default=0, help="random seed: a run repeats exactly for a seed")
    p.add_argument("--feature-noise", type=float, default=0.0, metavar="PX",
                   help="kinematic backend: Gaussian pixel noise on the features (default 0)")
    p.add_argument("--out", type=Path, default=Path("runs"), metavar="DIR", help="output directory (default ./runs)")
    p.add_argument("--force", action="store_true", help="overwrite existing run files")
    p.add_argument("--images", choices=("jpeg", "png", "raw", "none"), default="jpeg",
                   help="how camera images are logged (robosuite backend; default jpeg)")
    p.add_argument("--image-every", type=int, default=1, metavar="N", help="log every Nth frame (default 1)")
    p.add_argument("--jpeg-quality", type=int, default=90, metavar="Q", help="JPEG quality 1-100 (default 90)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    from vslog.viewer import add_rerun_argument

    add_rerun_argument(p)


def _check_args(args: argparse.Namespace) -> None:
    from vslog.errors import BadInput

    if args.positioning_steps < 0 or args.secondary_steps < 0:
        raise BadInput("--positioning-steps and --secondary-steps must be >= 0")
    if args.positioning_steps + args.secondary_steps == 0:
        raise BadInput("a run needs at least one step")
    if not (math.isfinite(args.lam) and args.lam > 0):
        raise BadInput(f"--lambda must be a finite number > 0, got {args.lam:g}")
    if not math.isfinite(args.gamma):
        raise BadInput(f"--gamma must be finite, got {args.gamma:g}")
    if args.image_every < 1:
        raise BadInput(f"--image-every must be >= 1, got {args.image_every}")
    if not 1 <= args.jpeg_quality <= 100:
        raise BadInput(f"--jpeg-quality must be in 1..100, got {args.jpeg_quality}")
    if args.feature_noise < 0:
        raise BadInput(f"--feature-noise must be >= 0, got {args.feature_noise:g}")


def make_backend(name: str, scenario, feature_noise_px: float = 0.0, render: bool = True):
    """The backend by name; robosuite is imported only when asked for."""
    if name == "kinematic":
        from vslog_sim.kinematic import KinematicBackend

        return KinematicBackend(scenario, feature_noise_px=feature_noise_px)
    from vslog_sim.robosuite.backend import RobosuiteBackend

    return RobosuiteBackend(scenario, render=render)


def run(args: argparse.Namespace) -> int:
    from vslog.errors import BadInput
    from vslog.scenario import ScenarioError, load_scenario

    _check_args(args)
    try:
        scenario = load_scenario(args.calibration)
    except ScenarioError as exc:
        raise BadInput(str(exc)) from None
    laws = ("stacked_mono", "real_stereo") if args.law == "both" else (args.law,)

    from vslog_sim.experiment import ExperimentConfig

    configs = [ExperimentConfig(law=law, s_star=tuple(args.s_star), lam=args.lam, gamma=args.gamma,
                                positioning_steps=args.positioning_steps, secondary_steps=args.secondary_steps,
                                interaction=args.interaction, depth=args.depth, seed=args.seed) for law in laws]
    for cfg in configs:  # the law's own checks (s* with a positive disparity, ...) before anything is written
        try:
            cfg.make_law(scenario)
        except ValueError as exc:
            raise BadInput(f"--s-star {' '.join(f'{x:g}' for x in args.s_star)}: {exc}") from None
    paths = {law: args.out / f"{law}.mcap" for law in laws}
    _refuse_existing(paths, args.force)
    from vslog.viewer import live_sinks_from_args

    live = live_sinks_from_args(args)  # --rerun checked (values, port, existing .rrd) before the run
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BadInput(f"cannot create --out {args.out}: {exc.strerror}") from None

    from rich.console import Console

    from vslog.cli._run_dir import locked
    from vslog.cli._run_laws import LogWriteFailed, run_laws
    from vslog.cli._stop_signals import stop_on_signals

    console = Console(stderr=False)
    with locked(args.out):
        _refuse_existing(paths, args.force)  # again, under the lock: a run may have finished meanwhile
        try:
            with stop_on_signals() as stop:
                results = run_laws(args, scenario, configs, paths, console, extra_sinks=live, stop=stop.reason)
        except LogWriteFailed as exc:
            print(f"vslog run: {exc}", file=sys.stderr)
            return exc.exit_code
    from vslog.cli._run_table import print_summary

    if results:
        print_summary(console, scenario, results, paths)
    if stop.signal is not None:
        return 130
    return 0 if all(r.stopped_reason is None for r in results) else 1


def _refuse_existing(paths: dict[str, Path], force: bool) -> None:
    """BadInput when a log (or a partial log of an unfinished run) of these laws exists, unless ``force``."""
    from vslog.cli._run_dir import partial_path
    from vslog.errors import BadInput

    existing = [str(q) for p in paths.values() for q in (p, partial_path(p)) if q.exists()]
    if existing and not force:
        raise BadInput(f"{', '.join(existing)} already exist{'s' if len(existing) == 1 else ''} "
                       "(use --force to overwrite, or --out DIR)")
