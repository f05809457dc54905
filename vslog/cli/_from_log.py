"""``vslog run --from RUN.mcap``: every setting of a logged run, read from its metadata.

The scenario and the target come back from their logged TOML text, the law from its spec (a
plug-in's source hash compared with the logged one), the rest from the ``config``, ``backend``
and ``log`` records. :func:`apply` then sets every option the command line did not give.
A log that was not made by ``vslog run`` (an imported recording, a replay, a log of one's own
loop) cannot be repeated: BadInput with the reason.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vslog.errors import BadInput

#: argparse dest -> where the run metadata holds it (record, key)
OPTIONS: dict[str, tuple[str, str]] = {
    "law": ("config", "law"), "positioning_steps": ("config", "positioning_steps"),
    "secondary_steps": ("config", "secondary_steps"), "lam": ("config", "lambda"), "gamma": ("config", "gamma"),
    "interaction": ("config", "interaction"), "depth": ("config", "depth"), "seed": ("config", "seed"),
    "backend": ("backend", "name"), "feature_noise": ("backend", "feature_noise_px"),
    "feature": ("backend", "feature"), "images": ("log", "image_format"), "image_every": ("log", "image_every"),
    "jpeg_quality": ("log", "jpeg_quality"), "projector": ("config", "projector"),
    "projector_switch": ("config", "projector_switch"), "pinv_threshold": ("config", "pinv_threshold"),
}
#: ExperimentConfig fields with no option of their own, taken from the log as they are
CONFIG_FIELDS = ("amplitude_m", "omega_rad_s", "lost_timeout_s")


@dataclass
class FromLog:
    """What a logged run was made with."""

    path: Path
    values: dict[str, Any]  # argparse dest -> value
    scenario: Any
    target: Any
    s_star: tuple[float, ...]
    config_extra: dict[str, Any]
    notes: list[str] = field(default_factory=list)  # what may make the new run differ


def read_settings(path: Path) -> FromLog:
    """The settings of the run logged at ``path`` (BadInput if it cannot be repeated)."""
    from vslog import __version__
    from vslog.log import LogError, read_run
    from vslog.scenario import parse_scenario
    from vslog.target import TargetError, load_target, parse_target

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
    sc = meta.get("scenario", {})
    if not missing and not isinstance(sc.get("toml"), str):
        missing.append("scenario.toml")
    if missing:
        raise BadInput(f"--from {path}: the log does not say how it was made (no {', '.join(missing)} in its "
                       "run metadata: not a vslog run)")
    records = {"config": meta["config"], "backend": meta["backend"], "log": meta.get("log") or {}}
    values = {dest: records[rec][key] for dest, (rec, key) in OPTIONS.items() if key in records[rec]}
    jla = meta["config"].get("joint_limit_avoidance")
    if jla is not None:
        values.update(joint_limit_avoidance=True, jla_rho=jla[0], jla_rho1=jla[1], jla_lambda_tune=jla[2])
    values.setdefault("feature", "centroid")
    values.setdefault("feature_noise", 0.0)
    plugin = meta.get("law_plugin")
    if isinstance(plugin, dict) and isinstance(plugin.get("spec"), str):
        values["law"] = plugin["spec"]
    try:
        scenario = parse_scenario(sc["toml"], str(sc.get("name", "the logged scenario")))
    except BadInput as exc:
        raise BadInput(f"--from {path}: the logged scenario does not parse ({exc})") from None
    t = meta.get("target")
    try:
        target = parse_target(t["toml"], str(t.get("name", "target"))) if isinstance(t, dict) else load_target("point")
    except TargetError as exc:
        raise BadInput(f"--from {path}: the logged target does not parse ({exc})") from None
    cfg = meta["config"]
    out = FromLog(path=path, values=values, scenario=scenario, target=target,
                  s_star=tuple(float(x) for x in cfg.get("s_star", ())),
                  config_extra={k: (tuple(cfg[k]) if isinstance(cfg[k], list) else cfg[k])
                                for k in CONFIG_FIELDS if k in cfg})
    logged = meta.get("vslog_version")
    if logged != __version__:
        out.notes.append(f"the log was written by vslog {logged}, this is vslog {__version__}: the run may differ "
                         "(vslog compare --exact shows where)")
    if isinstance(plugin, dict):
        from vslog.control import resolve_law
        from vslog.errors import InvalidValue

        try:
            ref = resolve_law(plugin["spec"])
            if plugin.get("sha256") and ref.sha256 != plugin["sha256"]:
                out.notes.append(f"the source of law {ref.name} ({ref.source}) changed since the run")
        except InvalidValue:
            pass  # said, as bad input, when the run's law is made
    return out


def given_options(add_arguments, argv: list[str]) -> set[str]:
    """The dests of the options ``argv`` gives (those a ``--from`` log must not override)."""
    p = argparse.ArgumentParser(add_help=False, exit_on_error=False)
    add_arguments(p)
    for action in p._actions:
        action.default = argparse.SUPPRESS
    try:
        ns, _ = p.parse_known_args(argv)
    except (argparse.ArgumentError, SystemExit):
        return set()
    return set(vars(ns))


def apply(args: argparse.Namespace, settings: FromLog, given: set[str]) -> None:
    """Set every option of ``args`` that the command line did not give from the log."""
    for dest, value in settings.values.items():
        if dest not in given and hasattr(args, dest):
            setattr(args, dest, value)
