"""Experiment files: one TOML holds a whole experiment (docs/experiments.md).

    name, description
    [run]          vslog run options by long name ('-' written '_'), as in a sweep file
    scenario       a shipped scenario name, a path (relative to the file), or an inline [scenario] table
    target         a shipped target name, a path, or an inline [target] table
    [start]        object_in_camera = [tx, ty, tz, tux, tuy, tuz]: the object's pose in the first
                   camera (cMo; m, then a theta-u rotation vector in degrees)
    [goal]         object_in_camera = [...]: the desired pose (cdMo); s* is the markers' projection
                   through the nominal rig there

Without ``[start]`` the object starts where the scenario says (``start.object_in_e_m``, the
target's axes as at the paper's start); without ``[goal]`` the desired features are
``--s-star`` (and the target's ``[desired]``) as for a plain ``vslog run``. Several ship with
vslog (:data:`SHIPPED`, in ``vslog/data/experiments/``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from .errors import BadInput
from .model import Rig, invert, make_transform, so3_exp, transform_points
from .run_options import RUN_OPTIONS
from .scenario import Scenario, ScenarioError, load_scenario, scenario_from_table
from .target import Target, TargetError, check_in_view, check_markers_in_view, load_target, parse_target
from .tomlfile import dump_toml, parse_toml, read_text

SHIPPED = ("paper", "visp-4pts", "visp-4pts-adaptive", "mvtb-ibvs", "three-cameras")
TOP_KEYS = ("name", "description", "run", "scenario", "target", "start", "goal")
POSE_KEYS = ("object_in_camera",)


class ExperimentError(BadInput):
    """An experiment file that cannot be read or holds a bad value (bad input: one line, exit 2)."""


def pose_from_vector(x, where: str = "pose") -> np.ndarray:
    """A 4x4 transform: ViSP's ``vpHomogeneousMatrix(tx, ty, tz, tux, tuy, tuz)`` with the angles in deg.

    Args:
        x: ``[tx, ty, tz, tux, tuy, tuz]``: m, then a theta-u rotation vector in degrees.
        where: what the vector is, for the message.

    Raises:
        ValueError: ``x`` not 6 finite numbers.
    """
    v = np.asarray(x, dtype=float)
    if v.shape != (6,) or not np.isfinite(v).all():
        raise ValueError(f"{where} must be 6 finite numbers (tx, ty, tz in m, theta-u in deg), got {x!r}")
    return make_transform(so3_exp(np.deg2rad(v[3:])), v[:3])


@dataclass(frozen=True)
class Experiment:
    """A parsed experiment: its ``[run]`` options, scenario, target and poses.

    Attributes:
        name: the experiment's name (default: the file's stem).
        description: its description.
        options: its ``[run]`` options.
        scenario: its scenario (None: the file names none; ``--calibration`` or the default decides).
        target: its target (None: the file names none).
        start_c_T_o: the object in the first camera at the start, 4x4 (None: the file has none).
        goal_c_T_o: the object in the first camera at the goal, 4x4 (None: the file has none).
        source: the TOML text.
        origin: where it comes from (a shipped name or a path).
    """

    name: str
    description: str
    options: dict
    scenario: Scenario | None  # None: the file names none (--calibration or the default decides)
    target: Target | None
    start_c_T_o: np.ndarray | None
    goal_c_T_o: np.ndarray | None
    source: str
    origin: str

    def to_dict(self) -> dict:
        return {"name": self.name, "description": self.description, "run": dict(self.options),
                "start_object_in_camera": None if self.start_c_T_o is None else self.start_c_T_o.tolist(),
                "goal_object_in_camera": None if self.goal_c_T_o is None else self.goal_c_T_o.tolist(),
                "toml": self.source}


def e_T_object(rig: Rig, c_T_o: np.ndarray) -> np.ndarray:
    """The object's pose in ``F_e`` from its pose in the rig's first camera: ``e_T_c0 c0_T_o``."""
    return rig.cameras[0].e_T_c @ c_T_o


def object_in_camera(rig: Rig, e_T_o: np.ndarray) -> np.ndarray:
    """The inverse of :func:`e_T_object`: ``c0_T_e e_T_o``."""
    return invert(rig.cameras[0].e_T_c) @ e_T_o


def markers_in_e(target: Target | None, e_T_o: np.ndarray) -> np.ndarray:
    """(k, 3) the target's markers (the object origin alone without a target) in ``F_e``."""
    points_o = np.zeros((1, 3)) if target is None else target.points_o()
    return transform_points(e_T_o, points_o)


def load_experiment(name_or_path: str | Path) -> Experiment:
    """A shipped experiment by name (:data:`SHIPPED`) or a TOML file by path."""
    key = str(name_or_path)
    if key in SHIPPED and not Path(key).is_file():
        text = resources.files("vslog.data.experiments").joinpath(f"{key}.toml").read_text(encoding="utf-8")
        return parse_experiment(text, key, base_dir=None)
    path = Path(key)
    if not path.is_file():
        raise ExperimentError(f"experiment {key!r}: not one of {', '.join(SHIPPED)} and no such file")
    return parse_experiment(read_text(path, "experiment", ExperimentError), str(path), base_dir=path.parent)


def _named_or_inline(value, what: str, origin: str, base_dir: Path | None):
    """A scenario or target by shipped name, by path (relative to the file), or an inline table."""
    if isinstance(value, dict):
        return value
    if not isinstance(value, str) or not value:
        raise ExperimentError(f"{origin}: {what} must be a name, a path or a [{what}] table, got {value!r}")
    if base_dir is not None and not Path(value).is_absolute() and (base_dir / value).is_file():
        return str(base_dir / value)
    return value


def _run_table(d: dict, origin: str) -> dict:
    """The ``[run]`` table: every key a known option with a valid value."""
    run = d.get("run", {})
    if not isinstance(run, dict):
        raise ExperimentError(f"{origin}: [run] must be a table")
    for k, v in run.items():
        if k not in RUN_OPTIONS or k == "experiment":
            known = ", ".join(k for k in RUN_OPTIONS if k != "experiment")
            raise ExperimentError(f"{origin}: unknown key 'run.{k}' (known: {known})")
        check, what, _ = RUN_OPTIONS[k]
        if not check(v):
            raise ExperimentError(f"{origin}: run.{k} must be {what}, got {v!r}")
    for k, top in (("calibration", "scenario"), ("target", "target")):
        if k in run and top in d:
            raise ExperimentError(f"{origin}: run.{k} and the top-level {top} both name one: give it once")
    return run


def _scenario(raw, origin: str, base_dir: Path | None) -> Scenario | None:
    """The experiment's scenario: a shipped name, a file, or an inline ``[scenario]`` table."""
    if raw is None:
        return None
    sc = _named_or_inline(raw, "scenario", origin, base_dir)
    try:
        return (scenario_from_table(sc, dump_toml(sc), f"{origin} [scenario]") if isinstance(sc, dict)
                else load_scenario(sc))
    except ScenarioError as exc:
        raise ExperimentError(str(exc)) from None


def _target(raw, origin: str, base_dir: Path | None) -> Target | None:
    """The experiment's target: a shipped name, a file, or an inline ``[target]`` table."""
    if raw is None:
        return None
    tg = _named_or_inline(raw, "target", origin, base_dir)
    try:
        return parse_target(dump_toml(tg), f"{origin} [target]") if isinstance(tg, dict) else load_target(tg)
    except TargetError as exc:
        raise ExperimentError(str(exc)) from None


def _pose(table, key: str, origin: str) -> np.ndarray | None:
    """``[start]`` or ``[goal]``: the object's pose in the first camera (None: not given)."""
    if table is None:
        return None
    if not isinstance(table, dict) or set(table) - set(POSE_KEYS) or "object_in_camera" not in table:
        raise ExperimentError(f"{origin}: [{key}] takes object_in_camera = [tx, ty, tz, tux, tuy, tuz] only, "
                              f"got {table!r}")
    v = table["object_in_camera"]
    if not (isinstance(v, list) and len(v) == 6 and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                        and math.isfinite(x) for x in v)):
        raise ExperimentError(f"{origin}: {key}.object_in_camera must be 6 finite numbers "
                              f"(tx, ty, tz in m, theta-u in deg), got {v!r}")
    return pose_from_vector(v, f"{key}.object_in_camera")


def parse_experiment(text: str, origin: str = "<string>", base_dir: Path | None = None) -> Experiment:
    """An experiment from its TOML text; every problem is one :class:`ExperimentError` naming the key.

    Args:
        text: the TOML text (logged verbatim in the run metadata).
        origin: where it comes from, for the messages (a path, or a shipped name).
        base_dir: where relative scenario and target paths are looked up first (the file's folder).
    """
    d = parse_toml(text, origin, ExperimentError)
    unknown = sorted(set(d) - set(TOP_KEYS))
    if unknown:
        raise ExperimentError(f"{origin}: unknown key(s) {unknown}; the known ones are {', '.join(TOP_KEYS)}")
    run = _run_table(d, origin)
    scenario = _scenario(d.get("scenario", run.get("calibration")), origin, base_dir)
    target = _target(d.get("target", run.get("target")), origin, base_dir)
    start, goal = (_pose(d.get(key), key, origin) for key in ("start", "goal"))
    options = {k: v for k, v in run.items() if k not in ("calibration", "target")}
    return Experiment(name=str(d.get("name", Path(origin).stem)), description=str(d.get("description", "")),
                      options=options, scenario=scenario, target=target, start_c_T_o=start,
                      goal_c_T_o=goal, source=text, origin=origin)


@dataclass(frozen=True)
class RunPoses:
    """What a run's poses give (:func:`run_poses`).

    Attributes:
        s_star: the desired features, px, 2N per point.
        p_star: the desired points in ``F_e``, m, 3 per point (one camera only, else None).
        e_T_object: the object's start pose in ``F_e``, 4x4 (None: the scenario's start point).
    """

    s_star: tuple[float, ...]
    p_star: tuple[float, ...] | None
    e_T_object: np.ndarray | None


def run_poses(scenario: Scenario, target: Target, start_c_T_o: np.ndarray | None, goal_c_T_o: np.ndarray | None,
              s_star_pair=None) -> RunPoses:
    """The desired features and the start of a run, every marker checked in front of every camera and inside its image.

    Args:
        scenario: the run's scenario (its true and nominal rigs).
        target: the run's target.
        start_c_T_o: the object's start pose, taken in the *true* first camera (where the object
            is), 4x4 (None: the scenario's start point).
        goal_c_T_o: the goal, taken in the *nominal* first camera (what the controller is asked
            to reach), 4x4 (None: ``s_star_pair`` and the target's ``[desired]``).
        s_star_pair: a stereo pair's 4 features (``--s-star``), px, used without a goal.

    Raises:
        ExperimentError: any problem, as one error (or the target's :class:`TargetError`).
    """
    names = tuple(m.name for m in target.markers)
    e_T_o = None
    if start_c_T_o is not None:
        e_T_o = e_T_object(scenario.true, start_c_T_o)
        check_markers_in_view(scenario.true, markers_in_e(target, e_T_o), "at the start", names, error=ExperimentError)
    elif target.k > 1 or target.points_o().any():
        check_in_view(target, scenario.true, target.points_e(scenario.object_in_e), "at the start")
    nominal = scenario.nominal
    p_star = None
    if goal_c_T_o is not None:
        p = markers_in_e(target, e_T_object(nominal, goal_c_T_o))
        check_markers_in_view(nominal, p, "at the goal", names, error=ExperimentError)
        s_star = tuple(float(x) for x in nominal.project(p).ravel())
        if nominal.n_cameras == 1:
            p_star = tuple(float(x) for x in p.ravel())
    elif nominal.n_cameras == 2 and s_star_pair is not None:
        if len(s_star_pair) != 4:
            raise ExperimentError(f"s_star must be 4 numbers (u_0, v_0, u_1, v_1), got {len(s_star_pair)}")
        try:
            s_star = tuple(float(x) for x in target.desired_features(nominal, s_star_pair))
        except ValueError as exc:
            raise ExperimentError(f"the goal: {exc}") from None
    else:
        raise ExperimentError(f"a rig of {nominal.n_cameras} camera{'s' if nominal.n_cameras > 1 else ''} needs a "
                              "goal pose (an experiment file's [goal]): s_star gives a stereo pair's features only")
    return RunPoses(s_star=s_star, p_star=p_star, e_T_object=e_T_o)
