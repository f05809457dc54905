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
from vslog.cli._rerun_option import add_rerun_argument
from vslog.errors import BadInput, InvalidValue

#: ExperimentConfig field (or backend argument) -> the option that sets it, for error messages.
OPTION_OF = {"lam": "--lambda", "gamma": "--gamma", "seed": "--seed", "positioning_steps": "--positioning-steps",
             "secondary_steps": "--secondary-steps", "steps": "the step count (--positioning-steps + "
             "--secondary-steps)", "interaction": "--interaction", "depth": "--depth", "law": "--law",
             "feature_noise_px": "--feature-noise", "projector": "--projector",
             "projector_switch": "--projector-switch", "pinv_threshold": "--pinv-threshold",
             "joint_limit_avoidance": "--joint-limit-avoidance", "rho": "--jla-rho", "rho1": "--jla-rho1",
             "lambda_tune": "--jla-lambda-tune"}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--from", dest="from_log", type=nonempty_path, default=None, metavar="RUN.mcap",
                   help="every setting (scenario, target, law and its options, seed, backend, log options) from this "
                        "run's log; an option given here overrides it (docs/replay.md)")
    p.add_argument("--law", default="both", metavar="LAW",
                   help="control law: real_stereo, stacked_mono, both (one file each; the default), the name of an "
                        "installed plug-in (entry points vslog.laws), MODULE:CLASS or FILE.py:CLASS (docs/laws.md)")
    p.add_argument("--calibration", default="rough", metavar="ideal|rough|FILE",
                   help="calibration scenario: a shipped name or a TOML file (default: rough)")
    p.add_argument("--backend", choices=BACKENDS, default="robosuite",
                   help="robosuite: the PA-10 arm in MuJoCo with rendered cameras; kinematic: no physics, "
                        "no rendering, >100x real time (default: robosuite)")
    p.add_argument("--positioning-steps", type=int, default=defaults.POSITIONING_STEPS, metavar="N",
                   help=f"phase 1 iterations (default {defaults.POSITIONING_STEPS}; both phases together at most "
                        f"{defaults.MAX_STEPS:_})")
    p.add_argument("--secondary-steps", type=int, default=defaults.SECONDARY_STEPS, metavar="N",
                   help=f"phase 2 iterations (default {defaults.SECONDARY_STEPS})")
    p.add_argument("--lambda", dest="lam", type=float, default=defaults.LAMBDA,
                   help=f"primary-task gain, 1/s (default {defaults.LAMBDA:g})")
    p.add_argument("--gamma", type=float, default=defaults.GAMMA,
                   help=f"secondary-task gain (default {defaults.GAMMA:g})")
    p.add_argument("--s-star", type=float, nargs=4, default=defaults.S_STAR_PX, metavar=("UL", "VL", "UR", "VR"),
                   help="desired features in px from the principal point (default "
                        f"{' '.join(f'{x:g}' for x in defaults.S_STAR_PX)}); with several markers, the point "
                        "they imply is where the object origin is wanted (docs/targets.md)")
    p.add_argument("--target", default="point", metavar="point|pair|triangle|square|FILE",
                   help="the markers on the object: a shipped target or a TOML file (default: point, one marker)")
    p.add_argument("--feature", choices=("centroid", "bbox_center"), default="centroid",
                   help="point feature of each blob: moments centroid or bounding-box centre (default: centroid; "
                        "the kinematic backend has no image and uses the projected point for both)")
    p.add_argument("--interaction", choices=("desired", "current", "mean"), default="desired",
                   help="where the interaction matrix is evaluated (default: desired, as in the paper)")
    p.add_argument("--depth", choices=("estimated", "true"), default="estimated",
                   help="depth at the current features: disparity (eq. 14) or ground truth")
    task = p.add_argument_group("ViSP's task options (docs/laws.md#visps-task-options)")
    task.add_argument("--projector", choices=("classic", "large"), default="classic",
                      help="projection operator of the secondary task: classic I - W+ W (the paper's), or large "
                           "(Marey & Chaumette 2010: keeps only |e1| far from the goal; default classic)")
    task.add_argument("--projector-switch", type=float, nargs=2, default=defaults.PROJECTOR_SWITCH,
                      metavar=("E0", "E1"), help="the large operator's switch to the classic one, between |e1| = E0 "
                      "and E1, in e1's units (m for real stereo, px for stacked mono; default ViSP's 0.1 0.7)")
    task.add_argument("--pinv-threshold", type=float, default=defaults.PINV_THRESHOLD, metavar="X",
                      help=f"W+ drops singular values below X times the largest (default {defaults.PINV_THRESHOLD:g})")
    task.add_argument("--joint-limit-avoidance", action="store_true",
                      help="robosuite backend: ViSP's joint-limit avoidance as a secondary task (--jla-*)")
    rho, rho1, tune = defaults.JOINT_LIMIT_AVOIDANCE
    task.add_argument("--jla-rho", type=float, default=rho, metavar="RHO",
                      help=f"act in the outer RHO of each joint's range (default {rho:g})")
    task.add_argument("--jla-rho1", type=float, default=rho1, metavar="RHO1",
                      help=f"the smooth onset over RHO1 of that band (default {rho1:g})")
    task.add_argument("--jla-lambda-tune", type=float, default=tune, metavar="L",
                      help=f"the correction's extra gain (default {tune:g})")
    p.add_argument("--seed", type=int, default=0, help="random seed, 0..2^32-1: a run repeats exactly for a seed")
    p.add_argument("--feature-noise", type=float, default=0.0, metavar="PX",
                   help="kinematic backend: Gaussian pixel noise on the features (default 0)")
    p.add_argument("--out", type=nonempty_path, default=Path("runs"), metavar="DIR",
                   help="output directory (default ./runs)")
    p.add_argument("--force", action="store_true", help="overwrite existing run files")
    p.add_argument("--images", choices=("jpeg", "png", "raw", "none"), default="jpeg",
                   help="how camera images are logged (robosuite backend; default jpeg)")
    p.add_argument("--image-every", type=int, default=1, metavar="N", help="log every Nth frame (default 1)")
    p.add_argument("--jpeg-quality", type=int, default=90, metavar="Q", help="JPEG quality 1-100 (default 90)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_rerun_argument(p)


def _check_sink_args(args: argparse.Namespace) -> None:
    """The MCAP sink's options, checked before anything is written (the sink is made per law, later)."""
    if args.image_every < 1:
        raise BadInput(f"--image-every must be >= 1, got {args.image_every}")
    if not 1 <= args.jpeg_quality <= 100:
        raise BadInput(f"--jpeg-quality must be in 1..100, got {args.jpeg_quality}")


def load_run_target(args: argparse.Namespace, scenario, target=None):
    """The ``--target`` (or ``target``, a :class:`vslog.target.Target`) and the desired features
    ``s*`` (4k,) it gives, checked before the run: every marker in view of the true cameras at
    the start and of the nominal ones at the desired pose (:mod:`vslog.target`)."""
    from vslog.target import TargetError, check_in_view, load_target

    try:
        target = load_target(args.target) if target is None else target
        if target.k > 1 or target.points_o().any():
            check_in_view(target, scenario.true, target.points_e(scenario.object_in_e), "at the start")
        s_star = target.desired_features(scenario.nominal, args.s_star)
    except TargetError as exc:
        raise BadInput(str(exc)) from None
    return target, s_star


def make_configs(args: argparse.Namespace, scenario, s_star=None, extra: dict | None = None) -> list:
    """One :class:`ExperimentConfig` per law, each checked by its owner (the config, the law, the
    backend); a refused value is BadInput naming the option. ``s_star``: the desired features
    (4k, from the target; default ``--s-star``); ``extra``: config fields without an option
    (the secondary task's amplitudes and frequencies, the lost-features timeout: ``--from``)."""
    from vslog.control import probe_law
    from vslog_sim.experiment import ExperimentConfig
    from vslog_sim.kinematic import check_feature_noise

    laws = defaults.BOTH_LAWS if args.law == "both" else (args.law,)
    s_star = tuple(float(x) for x in (args.s_star if s_star is None else s_star))
    jla = (args.jla_rho, args.jla_rho1, args.jla_lambda_tune) if getattr(args, "joint_limit_avoidance", False) \
        else None
    if jla is not None and args.backend != "robosuite":
        raise BadInput(f"--joint-limit-avoidance needs the robosuite backend (the {args.backend} one has no joints)")
    task = {"projector": getattr(args, "projector", "classic"),
            "projector_switch": tuple(getattr(args, "projector_switch", defaults.PROJECTOR_SWITCH)),
            "pinv_threshold": getattr(args, "pinv_threshold", defaults.PINV_THRESHOLD), "joint_limit_avoidance": jla}
    try:
        check_feature_noise(args.feature_noise)
        configs = [ExperimentConfig(law=law, s_star=s_star, lam=args.lam, gamma=args.gamma,
                                    positioning_steps=args.positioning_steps, secondary_steps=args.secondary_steps,
                                    interaction=args.interaction, depth=args.depth, seed=args.seed,
                                    **{**task, **(extra or {})})
                   for law in laws]
    except InvalidValue as exc:
        raise BadInput(f"{OPTION_OF.get(exc.name, exc.name)} {exc.problem}") from None
    for cfg in configs:  # the law's own checks (s* with a positive disparity, ...) before anything is written
        try:
            law = cfg.make_law(scenario)
            if not cfg.law_ref().builtin:
                probe_law(law)  # a plug-in's outputs at s*: the contract's shapes, finite
        except InvalidValue as exc:
            raise BadInput(f"{OPTION_OF.get(exc.name, exc.name)} {exc.problem}") from None
        except ValueError as exc:
            raise BadInput(f"--s-star {' '.join(f'{x:g}' for x in args.s_star)}: {exc}") from None
    if len({cfg.law_name for cfg in configs}) < len(configs):
        raise BadInput(f"--law {args.law}: two laws of one name")
    return configs


def run(args: argparse.Namespace) -> int:
    from vslog.scenario import load_scenario

    settings, given = None, set()
    if args.from_log is not None:  # the log's settings for every option not given here
        from vslog.cli._from_log import apply, given_options, read_settings

        settings = read_settings(args.from_log)
        argv = list(getattr(args, "_argv", []))
        given = given_options(add_arguments, argv[argv.index("run") + 1:] if "run" in argv else argv)
        apply(args, settings, given)
        for note in settings.notes:
            print(f"vslog run: note: {note}", file=sys.stderr)
    _check_sink_args(args)
    require_backend(args.backend)
    if settings is not None and "calibration" not in given:
        scenario = settings.scenario
    else:
        scenario = load_scenario(args.calibration)  # a ScenarioError is BadInput
    if settings is not None and not given & {"target", "s_star", "calibration"}:
        target, s_star = settings.target, settings.s_star
    else:
        target, s_star = load_run_target(args, scenario, settings.target if settings and "target" not in given
                                         else None)
    configs = make_configs(args, scenario, s_star, settings.config_extra if settings is not None else None)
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
                                   target=target)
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
    """BadInput when a log (or a partial log of an unfinished run) of these laws exists, unless ``force``."""
    from vslog.cli._run_dir import partial_path
    from vslog.errors import BadInput

    existing = [str(q) for p in paths.values() for q in (p, partial_path(p)) if q.exists()]
    if existing and not force:
        raise BadInput(f"{', '.join(existing)} already exist{'s' if len(existing) == 1 else ''} "
                       "(use --force to overwrite, or --out DIR)")
