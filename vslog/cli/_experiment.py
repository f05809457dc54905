"""Shared by ``vslog run`` and ``vslog bench``: a run's settings from the command line, an experiment
file (``--experiment``) and the defaults, in that order of precedence; the scenario, the target,
the start pose and the goal they give, each checked before anything runs."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from vslog import defaults
from vslog.errors import BadInput

if TYPE_CHECKING:
    from vslog.experiment_file import Experiment
    from vslog.scenario import Scenario
    from vslog.target import Target

#: ``vslog run`` options an experiment file's ``[run]`` may set: argparse dest -> (file key, default).
#: Every option is None on the command line unless given, so that a file's value can stand in.
RUN_DEFAULTS: dict[str, tuple[str, object]] = {
    "law": ("law", "both"),
    "calibration": ("calibration", "rough"),
    "backend": ("backend", "robosuite"),
    "positioning_steps": ("positioning_steps", defaults.POSITIONING_STEPS),
    "secondary_steps": ("secondary_steps", defaults.SECONDARY_STEPS),
    "gamma": ("gamma", defaults.GAMMA),
    "s_star": ("s_star", defaults.S_STAR_PX),
    "target": ("target", "point"),
    "feature": ("feature", "centroid"),
    "interaction": ("interaction", "desired"),
    "depth": ("depth", "estimated"),
    "seed": ("seed", 0),
    "feature_noise": ("feature_noise", 0.0),
    "period": ("period", None),
    "integration": ("integration", "exact"),
    "stop_sumsq": ("stop_sumsq", None),
    "stop_px": ("stop_px", None),
    "images": ("images", "jpeg"),
    "image_every": ("image_every", 1),
    "jpeg_quality": ("jpeg_quality", 90),
    # ViSP's task options (docs/laws.md)
    "projector": ("projector", "classic"),
    "projector_switch": ("projector_switch", defaults.PROJECTOR_SWITCH),
    "pinv_threshold": ("pinv_threshold", defaults.PINV_THRESHOLD),
    "joint_limit_avoidance": ("joint_limit_avoidance", False),
    "jla_rho": ("jla_rho", defaults.JOINT_LIMIT_AVOIDANCE[0]),
    "jla_rho1": ("jla_rho1", defaults.JOINT_LIMIT_AVOIDANCE[1]),
    "jla_lambda_tune": ("jla_lambda_tune", defaults.JOINT_LIMIT_AVOIDANCE[2]),
}


def add_experiment_arguments(p: argparse.ArgumentParser) -> None:
    """``--experiment`` and ``--start-pose``."""
    p.add_argument("--experiment", metavar="NAME|FILE", default=None,
                   help="an experiment file (its [run] options, scenario, target, start and goal poses; every "
                        "other option overrides it): a shipped name (paper, visp-4pts, visp-4pts-adaptive, "
                        "mvtb-ibvs, three-cameras) or a TOML file (docs/experiments.md)")
    p.add_argument("--start-pose", type=float, nargs=6, default=None, metavar=("TX", "TY", "TZ", "TUX", "TUY", "TUZ"),
                   help="the object's start pose in the first camera: translation (m), theta-u rotation (deg); "
                        "overrides the experiment's [start]")


def add_task_arguments(p: argparse.ArgumentParser) -> None:
    """ViSP's task options (:mod:`vslog.control.projector`, :mod:`vslog.control.joint_limits`)."""
    task = p.add_argument_group("ViSP's task options (docs/laws.md)")
    task.add_argument("--projector", choices=("classic", "large"), default=None,
                      help="projection operator of the secondary task: classic I - W+ W (the paper's, default), or "
                           "large (Marey & Chaumette 2010: far from the goal only |e1| is kept)")
    task.add_argument("--projector-switch", type=float, nargs=2, default=None, metavar=("E0", "E1"),
                      help="the large operator's switch to the classic one, between |e1| = E0 and E1, in e1's units "
                           "(m for real stereo, px for stacked mono and ibvs; default ViSP's 0.1 0.7)")
    task.add_argument("--pinv-threshold", type=float, default=None, metavar="X",
                      help=f"W+ drops singular values below X times the largest (default {defaults.PINV_THRESHOLD:g})")
    task.add_argument("--joint-limit-avoidance", action="store_const", const=True, default=None,
                      help="robosuite backend: ViSP's joint-limit avoidance as a secondary task (--jla-*)")
    rho, rho1, tune = defaults.JOINT_LIMIT_AVOIDANCE
    task.add_argument("--jla-rho", type=float, default=None, metavar="RHO",
                      help=f"act in the outer RHO of each joint's range (default {rho:g})")
    task.add_argument("--jla-rho1", type=float, default=None, metavar="RHO1",
                      help=f"the smooth onset over RHO1 of that band (default {rho1:g})")
    task.add_argument("--jla-lambda-tune", type=float, default=None, metavar="L",
                      help=f"the correction's extra gain (default {tune:g})")


def task_options(args: argparse.Namespace) -> dict:
    """The :class:`vslog_sim.experiment.ExperimentConfig` fields of the task options (resolved by
    :func:`resolve`); BadInput for joint-limit avoidance without joints."""
    jla = (args.jla_rho, args.jla_rho1, args.jla_lambda_tune) if args.joint_limit_avoidance else None
    if jla is not None and args.backend != "robosuite":
        raise BadInput(f"--joint-limit-avoidance needs the robosuite backend (the {args.backend} one has no joints)")
    return {"projector": args.projector, "projector_switch": tuple(float(x) for x in args.projector_switch),
            "pinv_threshold": args.pinv_threshold, "joint_limit_avoidance": jla}


@dataclass(frozen=True)
class RunSetup:
    """What a run is made of besides its config.

    Attributes:
        scenario: the scenario.
        target: the target.
        s_star: the desired features, px, 2N per point.
        p_star: with one camera, the desired points in ``F_e``, m, 3 per point (else None).
        e_T_object: the object's start pose in ``F_e``, 4x4 (None: the scenario's start point).
        experiment: the experiment file's record for the run metadata (None without ``--experiment``).
    """

    scenario: Scenario
    target: Target
    s_star: tuple[float, ...]
    p_star: tuple[float, ...] | None
    e_T_object: np.ndarray | None
    experiment: dict | None


def resolve(args: argparse.Namespace, exp: Experiment | None = None) -> Experiment | None:
    """Fill every option left unset on the command line from an experiment, else from the defaults.

    ``args.gain_option`` then names where the gain came from (``--gain``, ``--lambda`` or the
    file's key), for error messages.

    Args:
        args: the parsed command line, filled in place.
        exp: the experiment to take the options from, e.g. a logged run's settings (None: the
            ``[run]`` of ``--experiment``, if given).

    Returns:
        The experiment, or None.

    Raises:
        BadInput: ``--gain`` and ``--lambda`` both given.
    """
    from vslog.experiment_file import load_experiment

    if exp is None and getattr(args, "experiment", None):
        exp = load_experiment(args.experiment)
    opts = exp.options if exp is not None else {}
    args.given = {dest for dest in RUN_DEFAULTS if getattr(args, dest, None) is not None}
    for dest, (key, default) in RUN_DEFAULTS.items():
        if hasattr(args, dest) and getattr(args, dest) is None:
            value = opts.get(key, default)
            setattr(args, dest, tuple(value) if isinstance(value, list) else value)
    gain, lam = getattr(args, "gain", None), getattr(args, "lam", None)
    if gain is not None and lam is not None:
        raise BadInput("--gain and --lambda set the same gain: give one")
    if gain is not None:
        args.gain_value, args.gain_option = gain, "--gain"
    elif lam is not None:
        args.gain_value, args.gain_option = lam, "--lambda"
    elif "gain" in opts or "lambda" in opts:
        key = "gain" if "gain" in opts else "lambda"
        args.gain_value, args.gain_option = opts[key], f"{exp.origin}: run.{key}"  # type: ignore[union-attr]
    else:
        args.gain_value, args.gain_option = defaults.LAMBDA, "--gain"
    return exp


def parse_gain_option(args: argparse.Namespace):
    """The resolved gain as a number or an :class:`~vslog.control.AdaptiveGain`; BadInput naming its option."""
    from vslog.control import parse_gain
    from vslog.errors import InvalidValue

    try:
        return parse_gain(args.gain_value)
    except InvalidValue as exc:
        raise BadInput(f"{args.gain_option} {exc.problem}") from None


def setup(args: argparse.Namespace, exp: Experiment | None) -> RunSetup:
    """The scenario, target, start pose and goal of a run (options resolved by :func:`resolve`)."""
    from vslog.experiment_file import ExperimentError, pose_from_vector, run_poses
    from vslog.scenario import load_scenario
    from vslog.target import TargetError, load_target

    given = getattr(args, "given", set(RUN_DEFAULTS))
    if exp is not None and exp.scenario is not None and "calibration" not in given:
        scenario = exp.scenario
    else:
        scenario = load_scenario(args.calibration)  # a ScenarioError is BadInput
    try:
        target = exp.target if (exp is not None and exp.target is not None and "target" not in given) \
            else load_target(args.target)
        start = (pose_from_vector(args.start_pose, "--start-pose") if getattr(args, "start_pose", None) is not None
                 else exp.start_c_T_o if exp is not None else None)
        poses = run_poses(scenario, target, start, exp.goal_c_T_o if exp is not None else None, args.s_star)
    except (TargetError, ExperimentError) as exc:
        raise BadInput(str(exc)) from None
    except ValueError as exc:  # a marker behind a nominal camera at the desired pose
        raise BadInput(f"the goal: {exc}") from None
    return RunSetup(scenario=scenario, target=target, s_star=poses.s_star, p_star=poses.p_star,
                    e_T_object=poses.e_T_object, experiment=None if exp is None else exp.to_dict())
