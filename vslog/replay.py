"""``vslog replay``: what another law would have commanded at every step of a logged run.

Open loop: at each logged step the law is evaluated at the logged features ``s`` (with the
logged ``v_sec`` and, for ``depth='true'``, the logged ``p_e_true``), on the log's nominal rig,
with the log's ``s*`` and options unless overridden. The result is a run log of the same schema
(``/servo/step``, ``/events``, the calibrations), its steps the source's with the law's
``e1``, ``L``, ``W``, rank, kernel, command and its kernel components in place of the
source's, and a ``replay`` record in its run metadata (the source's path and SHA-256, its law,
the overridden options): ``report``, ``view``, ``check`` and ``compare`` read it as any run.
Replaying a run with its own law and options gives back its logged commands (to rounding).

A law evaluated at the desired features (the default) has constant matrices: the whole run is
a few matrix products and one batch encoding of the steps (:mod:`vslog.log.step_encoding`);
at the current or mean features the law is evaluated step by step.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import numpy as np

from . import __version__, defaults
from .errors import BadInput, InvalidValue, OutputExists
from .model import Rig, StereoRig
from .run_metadata import ReplayRecord, RunMetadata

if TYPE_CHECKING:
    from .control import LawRef, ServoLaw
    from .log import RunLog

#: The law options a replay takes from the log unless given (the names of ``ExperimentConfig``).
OPTIONS = ("lam", "gamma", "interaction", "depth", "s_star", "projector", "projector_switch", "pinv_threshold")
#: Step arrays a replay cannot do without.
NEEDED = ("iteration", "sim_time", "phase", "valid", "s")


@dataclass(frozen=True)
class ReplayResult:
    path: Path
    law: str
    steps: int
    source: Path
    options: dict[str, Any]


def _options(meta: dict, given: dict[str, Any], imported: bool) -> dict[str, Any]:
    """The law's options: given ones, else the log's config, else the paper's defaults."""
    cfg: dict = meta["config"] if isinstance(meta.get("config"), dict) else {}
    logged = {"lam": cfg.get("lambda"), "gamma": cfg.get("gamma"), "interaction": cfg.get("interaction"),
              "depth": cfg.get("depth"), "s_star": cfg.get("s_star"), "projector": cfg.get("projector"),
              "projector_switch": cfg.get("projector_switch"), "pinv_threshold": cfg.get("pinv_threshold")}
    fallback = {"lam": defaults.LAMBDA, "gamma": defaults.GAMMA, "interaction": "desired", "depth": "estimated",
                "s_star": None, "projector": "classic", "projector_switch": defaults.PROJECTOR_SWITCH,
                "pinv_threshold": defaults.PINV_THRESHOLD}
    out = {}
    for k in OPTIONS:
        v = given.get(k)
        out[k] = v if v is not None else logged[k] if logged[k] is not None else fallback[k]
    if out["s_star"] is None:
        raise BadInput("the log's config has no s_star: give the desired features")
    out["s_star"] = tuple(float(x) for x in np.asarray(out["s_star"], dtype=float).reshape(-1))
    out["projector_switch"] = tuple(float(x) for x in np.asarray(out["projector_switch"], dtype=float))
    return out


def replay_run(source: str | os.PathLike, law: str, out_dir: str | os.PathLike, *, force: bool = False,
               command_line: list[str] | None = None, **given: Any) -> ReplayResult:
    """Replay a logged run with a law into ``out_dir/<law name>.mcap``.

    Args:
        source: the run log replayed.
        law: the law, a name or spec (:mod:`vslog.control.registry`).
        out_dir: the directory of the replay's log.
        force: overwrite an existing replay log.
        command_line: the command line the replay's metadata records (None: ``sys.argv``).
        **given: law options overriding the log's (:data:`OPTIONS`: ``lam``, ``gamma``,
            ``interaction``, ``depth``, ``s_star``, ...; None: the log's).

    Raises:
        BadInput: naming what is wrong or missing, before anything is written.
        InvalidValue: ``("law", ...)`` for a law that does not import or breaks the contract.
        TypeError: an option not in :data:`OPTIONS`.
    """
    from .control.registry import resolve_law

    source = Path(source)
    if not source.is_file():
        raise BadInput(f"{source}: no such file")
    unknown = set(given) - set(OPTIONS)
    if unknown:
        raise TypeError(f"replay_run() got unknown options {sorted(unknown)}")
    log, rig = _read_source(source)
    meta, a = dict(log.metadata), log.arrays
    imported = isinstance(meta.get("imported"), dict)
    opts = _options(meta, given, imported)
    ref = resolve_law(law)
    law_obj = _make_law(ref, rig, opts, meta)
    p_true = _true_points(source, log, law_obj)
    out_dir = Path(out_dir)
    out = out_dir / f"{ref.name}.mcap"
    if out.resolve() == source.resolve():
        raise InvalidValue("out_dir", f"{out_dir}: the replay {out.name} would overwrite its source")
    if out.exists() and not force:
        raise OutputExists(out)
    steps = _commands(law_obj, a, p_true, imported)
    replay_meta = _metadata(meta, law_obj, ref, opts, given, source, log.law, imported, command_line)
    from .log.step_encoding import encode_steps

    try:
        datas = encode_steps(steps, ref.name)
    except ValueError:  # a layout the bulk encoder does not write (a rig of 1, 3 or 4 cameras): step by step
        datas = _encode_each(log, steps, ref.name)
    _write(out, replay_meta, log, datas, f"replay of {source} (law {log.law}) with law {ref.name}: open loop")
    return ReplayResult(out, ref.name, len(datas), source, {k: v for k, v in opts.items()})


def _read_source(source: Path) -> tuple[RunLog, Rig]:
    """The source log and its nominal rig: BadInput for a log without the steps or the rig a
    replay needs."""
    from .log import LogError, read_run

    try:
        log = read_run(source)
    except LogError as exc:
        msg = str(exc)
        raise BadInput(msg if msg.startswith(str(source)) else f"{source}: {msg}") from None
    meta, a = log.metadata, log.arrays
    missing = [k for k in NEEDED if k not in a]
    if missing or log.n_steps == 0:
        raise BadInput(f"{source}: cannot replay: the log has no servo steps with {', '.join(missing or NEEDED)}")
    if not isinstance(meta.get("nominal_rig"), dict):
        raise BadInput(f"{source}: cannot replay: the run metadata has no nominal_rig (the law needs the rig)")
    try:
        rig = Rig.from_dict(meta["nominal_rig"])
    except (KeyError, TypeError, ValueError) as exc:
        raise BadInput(f"{source}: cannot replay: nominal_rig is not a stereo rig ({exc})") from None
    return log, rig


def _make_law(ref: LawRef, rig: Rig, opts: dict[str, Any], meta: dict[str, Any]) -> ServoLaw:
    """The replayed law on the log's nominal rig, with the options and, for one camera, the
    logged goal points; a plug-in probed against the law contract."""
    from .control import probe_law
    from .control.projector import Projector
    from .control.registry import make_law

    task: dict[str, Any] = {}  # ViSP's task options, passed only when set (a plug-in may not take them)
    if opts["projector"] != "classic":
        task["projector"] = Projector(opts["projector"], *opts["projector_switch"])
    if opts["pinv_threshold"] != defaults.PINV_THRESHOLD:
        task["rtol"] = float(opts["pinv_threshold"])
    p_star = (meta.get("config") or {}).get("p_star")
    if p_star is not None and rig.n_cameras == 1:  # one camera: the goal's points, as logged
        task["p_star"] = np.asarray(p_star, dtype=float).reshape(-1, 3)
    law_obj = make_law(ref, rig, opts["s_star"], lam=opts["lam"], gamma=opts["gamma"],
                       interaction=opts["interaction"], depth=opts["depth"], **task)
    if not ref.builtin:
        probe_law(law_obj)
    return law_obj


def _true_points(source: Path, log: RunLog, law: ServoLaw) -> np.ndarray:
    """The logged ``p_e_true`` (n, 3k), (n, 0) without it; BadInput when the log's features do not
    fit the law's ``s*``, or when depth 'true' has no ground truth to read."""
    from .control import depth_value

    s = np.asarray(log.arrays["s"], dtype=float)
    if s.shape[1] != law.s_star.size:
        raise BadInput(f"{source}: cannot replay: the log's s has {s.shape[1]} features, s* {law.s_star.size}")
    p_true = np.asarray(log.arrays.get("p_e_true", np.full((log.n_steps, 0), np.nan)), dtype=float)
    no_truth = p_true.shape[1] != 3 * law.n_points or not np.isfinite(p_true).any()
    if depth_value(law.depth) == "true" and no_truth:
        raise BadInput(f"{source}: cannot replay with depth 'true': the log has no ground truth p_e_true")
    return p_true


def _write(out: Path, replay_meta: RunMetadata, log: RunLog, datas: list[bytes], first_event: str) -> None:
    """The replay's log at ``out``: written as ``<name>.partial.mcap`` and renamed when whole (a
    failed write leaves nothing); the source's events after ``first_event``, its stop reason."""
    from .log import McapSink

    partial = out.with_name(out.stem + ".partial.mcap")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        sink = McapSink(partial, force=True, image_format="none", background=False)
        sink.begin(replay_meta)
        t = np.asarray(log.arrays["sim_time"], dtype=float)
        sink.event(float(t[0]), "info", first_event)
        for e in log.events or ():
            sink.event(*e)
        sink.write_encoded_steps(t.tolist(), datas)
        stopped = log.stopped_reason or ("the source log is truncated" if log.truncated else None)
        sink.end({"steps": len(datas), "stopped_reason": stopped, "replay": True})
        partial.replace(out)
    except OSError as exc:
        partial.unlink(missing_ok=True)
        raise BadInput(f"{out}: cannot write the replay: {exc.strerror or exc}") from None


def _encode_each(log, steps: dict[str, np.ndarray], law: str) -> list[bytes]:
    """The replay's payloads one message at a time: the source's steps with the law's fields."""
    from dataclasses import replace

    from .log import step_message

    fields = ("e1", "z_hat", "v_cmd", "v_sec", "L", "W", "W_singular_values", "W_rank", "v_ker", "v_range", "s_star")
    out = []
    for i, step in enumerate(log.iter_steps()):
        rank = int(steps["W_rank"][i])
        new = {k: (float(steps[k][i]) if k == "z_hat" else rank if k == "W_rank" else np.asarray(steps[k][i]))
               for k in fields}
        out.append(step_message(replace(step, law=law, W_kernel=np.asarray(steps["W_kernel"][i])[:, :6 - rank],
                                        v_jla=np.zeros(0), **new)).SerializeToString())
    return out


def _commands(law, a: dict[str, np.ndarray], p_true: np.ndarray, imported: bool) -> dict[str, np.ndarray]:
    """The replay's step arrays: the source's, with the law's outputs at its features."""
    n = len(a["iteration"])
    s = np.asarray(a["s"], dtype=float)
    valid = np.asarray(a["valid"], dtype=bool) & np.isfinite(s).all(1)
    v_sec = np.asarray(a.get("v_sec", np.zeros((n, 6))), dtype=float)
    if imported or v_sec.shape != (n, 6) or not np.isfinite(v_sec).all():
        v_sec = np.zeros((n, 6))  # a recording's secondary task is not known: none
    # the law's outputs are replaced; a joint-limit avoidance twist (the source loop's, in joint space) is not
    # the replayed law's
    out = {k: v for k, v in a.items() if k not in ("e1", "z_hat", "v_cmd", "v_sec", "L", "W", "W_singular_values",
                                                     "W_rank", "W_kernel", "v_ker", "v_range", "s_star", "v_jla")}
    out["valid"] = np.asarray(a["valid"], dtype=bool)
    out["v_sec"] = v_sec
    out["s_star"] = np.broadcast_to(law.s_star, (n, law.s_star.size))
    for k in ("z_true", "v_meas"):
        if k not in out:
            out[k] = np.full((n,) if k == "z_true" else (n, 6), np.nan)
    for k in ("q", "qdot"):
        out.setdefault(k, np.zeros((n, 0)))
    out.setdefault("p_e_true", p_true)
    at_star = law.command(law.s_star, None, p_e_true=law.p_star.reshape(-1))  # lost steps record the law at s*
    per = law.rig.features_per_point
    if isinstance(law.rig, StereoRig):  # eq. 14 on the first point, as the law computes it
        d = s[:, 0] - s[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            z_hat = np.where(valid & (d > 0), law.rig.baseline * law.rig.fu / d, np.nan)
    else:
        z_hat = np.array([law._z_hat(s[i].reshape(-1, per), p_true[i] if p_true.shape[1] else None) if valid[i]
                          else np.nan for i in range(n)])
    if law.interaction.value == "desired":
        lin = law._linearize(law.s_star.reshape(-1, per), None)  # the law's constant matrices at s*
        e1 = (np.where(valid[:, None], s, law.s_star) - law.s_star) @ lin.E.T
        if law.projector.classic:
            v_sec_p = v_sec @ lin.P.T
        else:  # the large operator varies with e1: one per step (NaN rows of lost steps: zeroed below)
            v_sec_p = np.einsum("nij,nj->ni", law.projector.matrix(lin.W, e1, lin.P), v_sec)
        v = -law.lam * (e1 @ lin.W_pinv.T) + law.gamma * v_sec_p
        v[~valid] = 0.0
        v_ker = v @ lin.P.T
        e1[~valid] = np.nan
        m, r = lin.W.shape[0], lin.rank
        out.update(e1=e1, v_cmd=v, v_ker=v_ker, v_range=v - v_ker, z_hat=z_hat,
                   L=np.broadcast_to(lin.L, (n, *lin.L.shape)), W=np.broadcast_to(lin.W, (n, m, 6)),
                   W_singular_values=np.broadcast_to(lin.sv, (n, lin.sv.size)), W_rank=np.full(n, r, dtype=np.int64),
                   W_kernel=np.broadcast_to(lin.K, (n, 6, 6 - r)))
        return out
    cmds = []
    for i in range(n):
        if valid[i]:
            cmds.append(law.command(s[i], v_sec[i], p_true[i] if p_true.shape[1] else None))
        else:
            cmds.append(at_star)
    width = max(c.W_kernel.shape[1] for c in cmds)
    kernel = np.full((n, 6, width), np.nan)
    for i, c in enumerate(cmds):
        kernel[i, :, :c.W_kernel.shape[1]] = c.W_kernel
    v = np.stack([c.v for c in cmds])
    v[~valid] = 0.0
    v_ker = np.stack([c.v_ker for c in cmds])
    v_ker[~valid] = 0.0
    e1 = np.stack([c.e1 for c in cmds])
    e1[~valid] = np.nan
    out.update(e1=e1, v_cmd=v, v_ker=v_ker, v_range=v - v_ker, z_hat=z_hat, L=np.stack([c.L for c in cmds]),
               W=np.stack([c.W for c in cmds]), W_singular_values=np.stack([c.W_singular_values for c in cmds]),
               W_rank=np.array([c.W_rank for c in cmds], dtype=np.int64), W_kernel=kernel)
    return out


def _metadata(meta: dict[str, Any], law, ref, opts: dict, given: dict, source: Path, source_law: str,
              imported: bool, command_line: list[str] | None) -> RunMetadata:
    """The replay's run metadata: the source's (its scenario, rigs, backend, target), with the
    law, its options and controller, and the ``replay`` record."""
    from .control import depth_value
    from .control.registry import file_sha256

    # the source's record as its writer wrote it (the reader checked the keys the commands use)
    out = cast(RunMetadata, {k: v for k, v in meta.items()
                             if k not in ("law_plugin", "imported", "log", "versions", "command_line")})
    cfg = dict(meta.get("config") or {})
    cfg.update({"law": ref.spec, "lambda": law.lam, "gamma": law.gamma, "interaction": law.interaction.value,
                "depth": depth_value(law.depth), "s_star": law.s_star.tolist()})
    for key in ("projector", "projector_switch", "pinv_threshold", "joint_limit_avoidance"):
        cfg.pop(key, None)  # the replayed law's, when not the defaults
    if not law.projector.classic:
        cfg.update(projector=law.projector.kind, projector_switch=[law.projector.e0, law.projector.e1])
    if law.rtol != defaults.PINV_THRESHOLD:
        cfg["pinv_threshold"] = law.rtol
    if imported:  # the recording's secondary task is unknown: the replay has none
        cfg["secondary"] = {"amplitude_m": [0.0, 0.0], "omega_rad_s": list(defaults.ORBIT_OMEGA_RAD_S)}
    out.update({"law": ref.name, "config": cfg, "controller": law.describe(), "vslog_version": __version__,
                "command_line": list(sys.argv if command_line is None else command_line)})
    plugin = ref.metadata()
    if plugin is not None:
        out["law_plugin"] = plugin
    replay: ReplayRecord = {
        "source": str(source.resolve()), "source_sha256": file_sha256(source), "source_law": source_law,
        "source_imported": imported, "closed_loop": False,
        "overridden": sorted(k for k in OPTIONS if given.get(k) is not None),
    }
    if imported:
        replay["source_imported_record"] = meta["imported"]
    out["replay"] = replay
    return out

