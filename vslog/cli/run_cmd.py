"""``vslog run``: simulate the two-phase experiment and log each law's run to ``DIR/<law>.mcap``.

One run per directory at a time (a lock); each log is written as ``DIR/<law>.partial.mcap`` and
renamed when closed (:mod:`vslog.cli._run_dir`). SIGINT/SIGTERM finish the step, close the log
with ``stopped_reason = "interrupted"`` and exit 130 (:mod:`vslog.cli._stop_signals`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vslog import defaults
from vslog.cli._args import nonempty_path
from vslog.cli._backends import BACKENDS, require_backend
from vslog.cli._experiment import (
    add_experiment_arguments,
    add_task_arguments,
    parse_gain_option,
    resolve,
    setup,
    task_options,
)
from vslog.cli._rerun_option import add_rerun_argument
from vslog.errors import BadInput, InvalidValue

#: ExperimentConfig field (or backend argument) -> the option that sets it, for error messages.
OPTION_OF = {"lam": "--lambda", "gamma": "--gamma", "seed": "--seed", "positioning_steps": "--positioning-steps",
             "secondary_steps": "--secondary-steps", "steps": "the step count (--positioning-steps + "
             "--secondary-steps)", "interaction": "--interaction", "depth": "--depth", "law": "--law",
             "feature_noise_px": "--feature-noise", "dt": "--period", "stop_sumsq": "--stop-sumsq",
             "stop_px": "--stop-px", "projector": "--projector", "projector_switch": "--projector-switch",
             "pinv_threshold": "--pinv-threshold", "joint_limit_avoidance": "--joint-limit-avoidance",
             "rho": "--jla-rho", "rho1": "--jla-rho1", "lambda_tune": "--jla-lambda-tune"}


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_experiment_arguments(p)
    p.add_argument("--from", dest="from_log", type=nonempty_path, default=None, metavar="RUN.mcap",
                   help="every setting (scenario, target, poses, law and its options, seed, backend, log options) "
                        "from this run's log; an option given here overrides it (docs/replay.md)")
    p.add_argument("--law", default=None, metavar="LAW",
                   help="control law: both (the default: stacked_mono and real_stereo, one file each), real_stereo, "
                        "stacked_mono, ibvs (classic IBVS on the properly stacked Jacobian), an installed plug-in "
                        "(entry points vslog.laws), MODULE:CLASS or FILE.py:CLASS (docs/laws.md)")
    p.add_argument("--calibration", default=None, metavar="ideal|rough|FILE",
                   help="calibration scenario: a shipped name or a TOML file (default: rough)")
    p.add_argument("--backend", choices=BACKENDS, default=None,
                   help="robosuite: the PA-10 arm in MuJoCo with rendered cameras; kinematic: no physics, "
                        "no rendering, >100x real time (default: robosuite)")
    p.add_argument("--positioning-steps", type=int, default=None, metavar="N",
                   help=f"phase 1 iterations (default {defaults.POSITIONING_STEPS}; with a stop rule, at most; both "
                        f"phases together at most {defaults.MAX_STEPS:_})")
    p.add_argument("--secondary-steps", type=int, default=None, metavar="N",
                   help=f"phase 2 iterations (default {defaults.SECONDARY_STEPS})")
    p.add_argument("--gain", default=None, metavar="G|adaptive:L0,LINF,SLOPE0",
                   help=f"primary-task gain lambda, 1/s (default {defaults.LAMBDA:g}), or ViSP's adaptive gain "
                        "lambda(x) = (L0 - LINF) exp(-SLOPE0 x / (L0 - LINF)) + LINF at x = |W+ e1|_inf")
    p.add_argument("--lambda", dest="lam", type=float, default=None, help="the constant gain (as --gain G)")
    p.add_argument("--gamma", type=float, default=None,
                   help=f"secondary-task gain (default {defaults.GAMMA:g})")
    p.add_argument("--s-star", type=float, nargs=4, default=None, metavar=("UL", "VL", "UR", "VR"),
                   help="desired features in px from the principal point (default "
                        f"{' '.join(f'{x:g}' for x in defaults.S_STAR_PX)}); with several markers, the point "
                        "they imply is where the object origin is wanted (docs/targets.md); an experiment's "
                        "[goal] gives them instead")
    p.add_argument("--target", default=None, metavar="point|pair|triangle|square|FILE",
                   help="the markers on the object: a shipped target or a TOML file (default: point, one marker)")
    p.add_argument("--feature", choices=("centroid", "bbox_center"), default=None,
                   help="point feature of each blob: moments centroid or bounding-box centre (default: centroid; "
                        "the kinematic backend has no image and uses the projected point for both)")
    p.add_argument("--interaction", choices=("desired", "current", "mean"), default=None,
                   help="where the interaction matrix is evaluated (default: desired, as in the paper)")
    p.add_argument("--depth", default=None, metavar="estimated|true|desired|METRES",
                   help="depth at the current features: triangulated (estimated; eq. 14 on a stereo rig), ground "
                        "truth, or with one camera the goal's depth (desired) or a constant in metres "
                        "(default: estimated)")
    p.add_argument("--period", type=float, default=None, metavar="S",
                   help="control period in seconds (kinematic backend; default 1/30 s, the paper's 30 Hz)")
    p.add_argument("--integration", choices=("exact", "first_order"), default=None,
                   help="kinematic backend: the rig moves by the exact exponential of the twist (default, as "
                        "ViSP's simulator) or by MVTB's first-order step SE3.Delta")
    p.add_argument("--stop-sumsq", type=float, default=None, metavar="X",
                   help="end positioning at the first step whose error in normalised image coordinates has a sum "
                        "of squares below X (ViSP's getError().sumSquare())")
    p.add_argument("--stop-px", type=float, default=None, metavar="X",
                   help="end positioning at the first step whose pixel error |s - s*| is below X (MVTB's eterm)")
    add_task_arguments(p)
    p.add_argument("--seed", type=int, default=None, help="random seed, 0..2^32-1: a run repeats exactly for a seed")
    p.add_argument("--feature-noise", type=float, default=None, metavar="PX",
                   help="kinematic backend: Gaussian pixel noise on the features (default 0)")
    p.add_argument("--out", type=nonempty_path, default=Path("runs"), metavar="DIR",
                   help="output directory (default ./runs)")
    p.add_argument("--force", action="store_true", help="overwrite existing run files")
    p.add_argument("--images", choices=("jpeg", "png", "raw", "none"), default=None,
                   help="how camera images are logged (robosuite backend; default jpeg)")
    p.add_argument("--image-every", type=int, default=None, metavar="N", help="log every Nth frame (default 1)")
    p.add_argument("--jpeg-quality", type=int, default=None, metavar="Q", help="JPEG quality 1-100 (default 90)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_rerun_argument(p)


def _check_sink_args(args: argparse.Namespace) -> None:
    """The MCAP sink's options, checked before anything is written (the sink is made per law, later)."""
    if args.image_every < 1:
        raise BadInput(f"--image-every must be >= 1, got {args.image_every}")
    if not 1 <= args.jpeg_quality <= 100:
        raise BadInput(f"--jpeg-quality must be in 1..100, got {args.jpeg_quality}")


def make_configs(args: argparse.Namespace, scenario, s_star=None, p_star=None, extra: dict | None = None) -> list:
    """One :class:`ExperimentConfig` per law, each checked by its owner (the config, the law, the backend).

    Args:
        args: the parsed command line, resolved.
        scenario: the run's scenario.
        s_star: the desired features, px, 2N per point, from the target or the goal (None:
            ``--s-star``).
        p_star: the desired points in ``F_e``, m (one camera; None: none).
        extra: config fields without an option (the secondary task's amplitudes and
            frequencies, the lost-features timeout: ``--from``).

    Raises:
        BadInput: a refused value, naming the option.
    """
    from vslog.control import probe_law
    from vslog_sim.experiment import ExperimentConfig
    from vslog_sim.kinematic import check_feature_noise, check_period

    laws = defaults.BOTH_LAWS if args.law == "both" else (args.law,)
    s_star = tuple(float(x) for x in (args.s_star if s_star is None else s_star))
    gain = parse_gain_option(args)
    task = task_options(args)
    try:
        check_feature_noise(args.feature_noise)
        if args.period is not None:
            check_period(args.period)
        configs = [ExperimentConfig(law=law, s_star=s_star, lam=gain, gamma=args.gamma,
                                    positioning_steps=args.positioning_steps, secondary_steps=args.secondary_steps,
                                    interaction=args.interaction, depth=args.depth, seed=args.seed, p_star=p_star,
                                    stop_sumsq=args.stop_sumsq, stop_px=args.stop_px, **{**task, **(extra or {})})
                   for law in laws]
    except InvalidValue as exc:
        option = args.gain_option if exc.name == "lam" else OPTION_OF.get(exc.name, exc.name)
        raise BadInput(f"{option} {exc.problem}") from None
    for cfg in configs:  # the law's own checks (s* with a positive disparity, ...) before anything is written
        try:
            law = cfg.make_law(scenario)
            if not cfg.law_ref().builtin:
                probe_law(law)  # a plug-in's outputs at s*: the contract's shapes, finite
        except InvalidValue as exc:
            raise BadInput(f"{OPTION_OF.get(exc.name, exc.name)} {exc.problem}") from None
        except ValueError as exc:
            where = (f"--s-star {' '.join(f'{x:g}' for x in args.s_star)}" if s_star == tuple(args.s_star)
                     else "the goal")
            raise BadInput(f"{where}: {exc}") from None
    if len({cfg.law_name for cfg in configs}) < len(configs):
        raise BadInput(f"--law {args.law}: two laws of one name")
    return configs


def run(args: argparse.Namespace) -> int:
    settings = None
    if args.from_log is not None:  # the log's settings stand in for every option not given here
        from vslog.cli._from_log import read_settings

        if getattr(args, "experiment", None) is not None:
            raise BadInput("--from and --experiment both give a run's settings: give one")
        settings = read_settings(args.from_log)
        for note in settings.notes:
            print(f"vslog run: note: {note}", file=sys.stderr)
    exp = resolve(args, settings.experiment if settings is not None else None)
    _check_sink_args(args)
    require_backend(args.backend)
    if args.period is not None and args.backend != "kinematic":
        raise BadInput(f"--period {args.period:g}: the {args.backend} backend runs at the paper's 30 Hz; "
                       "another period needs --backend kinematic")
    if args.integration != "exact" and args.backend != "kinematic":
        raise BadInput(f"--integration {args.integration}: the {args.backend} backend integrates its own physics; "
                       "it needs --backend kinematic")
    run_setup = setup(args, exp)
    if settings is not None:
        run_setup = settings.setup(run_setup, args.given | ({"start_pose"} if args.start_pose is not None else set()))
    scenario = run_setup.scenario
    configs = make_configs(args, scenario, run_setup.s_star, run_setup.p_star,
                           settings.config_extra if settings is not None else None)
    paths = {cfg.law: args.out / f"{cfg.law_name}.mcap" for cfg in configs}  # spec -> DIR/<name>.mcap
    _refuse_existing(paths, args.force)
    from vslog.cli._rerun_option import live_sinks_from_args

    # --rerun checked (values, port, existing .rrd) before the run
    live = live_sinks_from_args(args, [cfg.law_name for cfg in configs])
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise BadInput(f"cannot create --out {args.out}: {exc.strerror}") from None

    from vslog.cli._console import make_console
    from vslog.cli._run_dir import locked
    from vslog.cli._run_laws import LogWriteFailed, run_laws
    from vslog.cli._stop_signals import stop_on_signals

    console = make_console()
    with locked(args.out):
        _refuse_existing(paths, args.force)  # again, under the lock: a run may have finished meanwhile
        try:
            with stop_on_signals() as stop:
                results = run_laws(args, scenario, configs, paths, console, extra_sinks=live, stop=stop.reason,
                                   target=run_setup.target, setup=run_setup)
        except LogWriteFailed as exc:
            print(f"vslog run: {exc}", file=sys.stderr)
            return exc.exit_code
        except InvalidValue as exc:  # the law failed at its first step (LawFailed), or the backend cannot
            raise BadInput(f"{OPTION_OF.get(exc.name, exc.name)} {exc.problem}") from None  # nothing written
    from vslog.cli._run_table import print_summary

    if results:
        print_summary(console, scenario, results, paths)
    if stop.signal is not None:
        return 130
    return 0 if all(r.stopped_reason is None for r in results) else 1


def _refuse_existing(paths: dict[str, Path], force: bool) -> None:
    """Refuse to overwrite the logs of a run.

    Args:
        paths: law -> the MCAP file of its log.
        force: overwrite them.

    Raises:
        BadInput: a log (or a partial log of an unfinished run) of these laws exists, without ``force``.
    """
    from vslog.cli._run_dir import partial_path
    from vslog.errors import BadInput

    existing = [str(q) for p in paths.values() for q in (p, partial_path(p)) if q.exists()]
    if existing and not force:
        raise BadInput(f"{', '.join(existing)} already exist{'s' if len(existing) == 1 else ''} "
                       "(use --force to overwrite, or --out DIR)")
