"""``vslog run --from RUN.mcap``: every setting of a logged run, read from its metadata.

The log's settings become an experiment (:class:`vslog.experiment_file.Experiment`) that
:func:`vslog.cli._experiment.resolve` reads as it reads ``--experiment``: every option the
command line does not give comes from the log. The scenario and the target come back from their
logged TOML text, the start and goal poses from the logged experiment record, the law from its
spec (a plug-in's source hash compared with the logged one), the rest from the ``config``,
``backend`` and ``log`` records. A log that was not made by ``vslog run`` (an imported recording,
a replay, a log of one's own loop) cannot be repeated: BadInput with the reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from vslog.errors import BadInput

if TYPE_CHECKING:
    from vslog.scenario import Scenario
    from vslog.target import Target

#: experiment [run] key -> where the run metadata holds it (record, key)
LOGGED: dict[str, tuple[str, str]] = {
    "law": ("config", "law"), "positioning_steps": ("config", "positioning_steps"),
    "secondary_steps": ("config", "secondary_steps"), "gamma": ("config", "gamma"),
    "interaction": ("config", "interaction"), "depth": ("config", "depth"), "seed": ("config", "seed"),
    "stop_sumsq": ("config", "stop_sumsq"), "stop_px": ("config", "stop_px"),
    "projector": ("config", "projector"), "projector_switch": ("config", "projector_switch"),
    "pinv_threshold": ("config", "pinv_threshold"),
    "backend": ("backend", "name"), "feature_noise": ("backend", "feature_noise_px"),
    "feature": ("backend", "feature"), "images": ("log", "image_format"), "image_every": ("log", "image_every"),
    "jpeg_quality": ("log", "jpeg_quality"),
}
#: ExperimentConfig fields with no option of their own, taken from the log as they are
CONFIG_FIELDS = ("amplitude_m", "omega_rad_s", "lost_timeout_s")
#: Options that, given, make the run's goal another than the log's (its s* and p* then come from them)
GOAL_OPTIONS = {"s_star", "target", "calibration", "start_pose"}


@dataclass
class FromLog:
    """What a logged run was made with.

    Attributes:
        path: the run log.
        experiment: its settings, for :func:`vslog.cli._experiment.resolve`.
        s_star: its desired features, px, as logged.
        p_star: its desired points in ``F_e``, m, as logged (one camera; else None).
        record: the logged experiment record (the run metadata's "experiment").
        config_extra: the config fields without an option (:data:`CONFIG_FIELDS`).
        notes: what may make the new run differ (another vslog version, a plug-in's changed source).
    """

    path: Path
    experiment: Any
    s_star: tuple[float, ...]
    p_star: tuple[float, ...] | None
    record: dict | None  # the logged experiment record (the run metadata's "experiment")
    config_extra: dict[str, Any]
    notes: list[str] = field(default_factory=list)

    def setup(self, run_setup, given: set[str]):
        """The run's setup with the log's goal (its ``s*`` and ``p*``, as logged) and experiment record.

        Args:
            run_setup: the :class:`~vslog.cli._experiment.RunSetup` made from the options.
            given: the options given on the command line: one of :data:`GOAL_OPTIONS` keeps the
                setup's goal.
        """
        if given & GOAL_OPTIONS:
            return replace(run_setup, experiment=self.record)
        return replace(run_setup, s_star=self.s_star, p_star=self.p_star, experiment=self.record)


def _gain_option(cfg: dict) -> dict:
    gain = cfg.get("gain")
    if isinstance(gain, dict) and gain.get("kind") == "adaptive":
        from vslog.control.gain import AdaptiveGain

        g = AdaptiveGain.from_dict(gain)
        return {"gain": f"adaptive:{g.at_zero!r},{g.at_infinity!r},{g.slope_at_zero!r}"}
    return {"lambda": cfg["lambda"]} if cfg.get("lambda") is not None else {}


def read_settings(path: Path) -> FromLog:
    """The settings of the run logged at ``path`` (BadInput if it cannot be repeated).

    Args:
        path: the run log.
    """
    from vslog.experiment_file import Experiment

    meta = _run_metadata(path)
    cfg = meta["config"]
    options = _options(meta)
    scenario, target = _scenario_and_target(meta, path)
    record = meta.get("experiment") if isinstance(meta.get("experiment"), dict) else None
    poses = _poses(record)
    exp = Experiment(name=f"from {path.name}", description="", options=options, scenario=scenario, target=target,
                     start_c_T_o=poses["start"], goal_c_T_o=poses["goal"], source="", origin=f"--from {path}")
    p_star = cfg.get("p_star")
    out = FromLog(path=path, experiment=exp, s_star=tuple(float(x) for x in cfg.get("s_star", ())),
                  p_star=None if p_star is None else tuple(float(x) for x in p_star), record=record,
                  config_extra={k: (tuple(cfg[k]) if isinstance(cfg[k], list) else cfg[k])
                                for k in CONFIG_FIELDS if k in cfg})
    out.notes.extend(_notes(meta))
    return out


def _run_metadata(path: Path) -> dict[str, Any]:
    """The run metadata of a log ``vslog run`` wrote (BadInput for another log: an imported
    recording, a replay, one without the records a run is made of)."""
    from vslog.log import LogError, read_run

    if not path.is_file():
        raise BadInput(f"--from {path}: no such file")
    try:
        meta = read_run(path).metadata
    except LogError as exc:
        raise BadInput(f"--from {exc}") from None
    if isinstance(meta.get("imported"), dict):
        raise BadInput(f"--from {path}: an imported recording (vslog import) cannot be run again: the robot's "
                       "world is not in it (vslog replay evaluates another law on it)")
    if isinstance(meta.get("replay"), dict):
        raise BadInput(f"--from {path}: a replay (vslog replay) is not a run: repeat its source "
                       f"{meta['replay'].get('source')} or replay it again")
    missing = [k for k in ("config", "scenario", "backend") if not isinstance(meta.get(k), dict)]
    if not missing and not isinstance(meta["scenario"].get("toml"), str):
        missing.append("scenario.toml")
    if missing:
        raise BadInput(f"--from {path}: the log does not say how it was made (no {', '.join(missing)} in its "
                       "run metadata: not a vslog run)")
    return meta


def _options(meta: dict[str, Any]) -> dict[str, Any]:
    """The experiment's ``[run]`` options: :data:`LOGGED`, the gain, a plug-in law's spec, the
    joint-limit avoidance and the kinematic backend's period and integration."""
    cfg, backend = meta["config"], meta["backend"]
    records = {"config": cfg, "backend": backend, "log": meta.get("log") or {}}
    options: dict[str, Any] = {key: records[rec][k] for key, (rec, k) in LOGGED.items() if k in records[rec]}
    options.update(_gain_option(cfg))
    plugin = meta.get("law_plugin")
    if isinstance(plugin, dict) and isinstance(plugin.get("spec"), str):
        options["law"] = plugin["spec"]
    jla = cfg.get("joint_limit_avoidance")
    if jla is not None:
        options.update(joint_limit_avoidance=True, jla_rho=jla[0], jla_rho1=jla[1], jla_lambda_tune=jla[2])
    dt = cfg.get("dt")
    if options.get("backend") == "kinematic":
        if isinstance(dt, (int, float)) and not math.isclose(dt, 1 / 30, rel_tol=0, abs_tol=1e-15):
            options["period"] = dt
        if str(backend.get("integration", "")).startswith("first order"):
            options["integration"] = "first_order"
    return options


def _scenario_and_target(meta: dict[str, Any], path: Path) -> tuple[Scenario, Target]:
    """The scenario and the target, from their logged TOML text (no logged target: the point)."""
    from vslog.scenario import parse_scenario
    from vslog.target import TargetError, load_target, parse_target

    sc = meta["scenario"]
    try:
        scenario = parse_scenario(sc["toml"], str(sc.get("name", "the logged scenario")))
    except BadInput as exc:
        raise BadInput(f"--from {path}: the logged scenario does not parse ({exc})") from None
    t = meta.get("target")
    try:
        target = parse_target(t["toml"], str(t.get("name", "target"))) if isinstance(t, dict) else load_target("point")
    except TargetError as exc:
        raise BadInput(f"--from {path}: the logged target does not parse ({exc})") from None
    return scenario, target


def _poses(record: dict | None) -> dict[str, np.ndarray | None]:
    """The start and goal poses ``c_T_o`` of the logged experiment record (4x4; a 6-vector
    made a pose), None where it has none."""
    from vslog.experiment_file import pose_from_vector

    poses: dict[str, np.ndarray | None] = {}
    for key in ("start", "goal"):
        v = (record or {}).get(f"{key}_object_in_camera")  # c_T_o, 4x4, as the record holds it
        pose = None if v is None else np.asarray(v, dtype=float)
        poses[key] = pose_from_vector(v, f"{key}_object_in_camera") if pose is not None and pose.shape == (6,) \
            else pose
    return poses


def _notes(meta: dict[str, Any]) -> list[str]:
    """What may make the new run differ: another vslog version, a plug-in law's changed source."""
    from vslog import __version__

    notes = []
    logged = meta.get("vslog_version")
    if logged != __version__:
        notes.append(f"the log was written by vslog {logged}, this is vslog {__version__}: the run may differ "
                     "(vslog compare --exact shows where)")
    plugin = meta.get("law_plugin")
    if isinstance(plugin, dict):
        from vslog.control import resolve_law
        from vslog.errors import InvalidValue

        try:
            ref = resolve_law(plugin["spec"])
            if plugin.get("sha256") and ref.sha256 != plugin["sha256"]:
                notes.append(f"the source of law {ref.name} ({ref.source}) changed since the run")
        except InvalidValue:
            pass  # said, as bad input, when the run's law is made
    return notes
