"""Your own servo loop, logged as ``vslog run`` logs one: the run metadata of a law and a
:class:`vslog.step.ServoStep` per iteration, from the law's :class:`vslog.control.ServoCommand`.

    sink.begin(loop_metadata(law, dt=1 / 30, positioning_steps=300))
    cmd = law.command(s, v_sec)
    sink.write_step(*loop_step(law, cmd, iteration=k, sim_time=t, s=s, v_sec=v_sec))

A log written this way is read by every command as a simulated run's (``report`` rebuilds or
re-imports the law, ``check``, ``view``, ``compare``, ``replay``); it holds what the loop knows:
no ground truth unless given (``p_e_true``), no images.
"""

from __future__ import annotations

import platform
import sys
from collections.abc import Sequence
from typing import Any, cast

import numpy as np

from . import __version__
from .control import OrbitTask, ServoCommand, ServoLaw, depth_value
from .control.registry import law_ref_of
from .run_metadata import RunMetadata
from .step import BlobStats, Observation, Phase, ServoStep


def loop_metadata(law: ServoLaw, *, dt: float, positioning_steps: int, secondary_steps: int = 0,
                  secondary: OrbitTask | None = None, name: str = "own loop", **extra: Any) -> RunMetadata:
    """The ``vslog.run`` metadata of a loop running a law.

    It holds the nominal rig, the law's spec, options and controller, and the phases.

    Args:
        law: the law the loop runs.
        dt: the control period, s (> 0).
        positioning_steps: the steps of the positioning phase.
        secondary_steps: the steps of the secondary phase, after it.
        secondary: the secondary task (None: none).
        name: the scenario's name.
        **extra: keys added as they are (e.g. ``true_rig``, ``seed``).

    Raises:
        ValueError: ``dt`` not a number of seconds > 0.
    """
    if not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a number of seconds > 0, got {dt!r}")
    task = secondary if secondary is not None else OrbitTask(0.0, 0.0)
    ref = law_ref_of(type(law))
    known: RunMetadata = {
        "law": law.name,
        "scenario": {"name": name},
        "backend": {"name": "own loop"},
        "nominal_rig": law.rig.to_dict(),
        "config": {"law": ref.spec, "s_star": law.s_star.tolist(), "lambda": law.lam, "gamma": law.gamma,
                   "interaction": law.interaction.value, "depth": depth_value(law.depth), "dt": float(dt),
                   "positioning_steps": int(positioning_steps), "secondary_steps": int(secondary_steps),
                   "secondary": task.to_dict()},
        "controller": law.describe(),
        "vslog_version": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "command_line": list(sys.argv),
    }
    # the caller's keys, unchecked: what it adds is its own (RunMetadata's keys, or others a reader keeps)
    meta = cast(RunMetadata, {**known, **extra})
    plugin = ref.metadata()
    if plugin is not None:
        meta["law_plugin"] = plugin
    return meta


def servo_step(law: ServoLaw, cmd: ServoCommand, *, iteration: int, sim_time: float, phase: Phase, valid: bool,
               s: np.ndarray, v_sec: np.ndarray, v_cmd: np.ndarray, z_true: float, blobs: tuple[BlobStats, ...],
               v_meas: np.ndarray, q: np.ndarray, qdot: np.ndarray, p_e_true: np.ndarray,
               extra_blobs: tuple[tuple[BlobStats, ...], ...] = (), v_ker: np.ndarray | None = None,
               v_jla: np.ndarray | None = None) -> ServoStep:
    """The record of one iteration: the law's command and the twist applied.

    While the features are lost the twist applied is zero and ``cmd`` is the law at s*, for the
    record: its task error and kernel components are not logged as the loop's.

    Args:
        law: the law.
        cmd: the law's command.
        iteration: the iteration's index, from 0.
        sim_time: its time, s.
        phase: its phase.
        valid: whether the features were seen (the command applied).
        s: the measured features, px, (2Nn,).
        v_sec: the secondary task's twist before projection, (6,).
        v_cmd: the twist applied, (6,) in ``F_e``.
        z_true: marker 0's true depth, m.
        blobs: marker 0's blob in each camera.
        v_meas: the measured twist of ``F_e``, (6,).
        q: the joint positions (empty without joints).
        qdot: the joint velocities (empty without joints).
        p_e_true: the true points in ``F_e``, m, (3n,).
        extra_blobs: markers 1..n-1's blobs, one tuple per marker.
        v_ker: the part of ``v_cmd`` in ``ker W`` when ``v_cmd`` is not ``cmd.v`` alone (None:
            the command's).
        v_jla: the joint-limit avoidance's twist, added to ``v_cmd`` (None: the option is off).
    """
    if v_ker is None:
        v_ker = cmd.v_ker if valid else np.zeros(6)
    extra = {} if v_jla is None else {"v_jla": v_jla}
    return ServoStep(
        iteration=iteration, sim_time=sim_time, phase=phase, law=law.name, valid=valid,
        s=np.asarray(s, dtype=float).copy(), s_star=law.s_star.copy(),
        e1=cmd.e1 if valid else np.full_like(cmd.e1, np.nan),
        z_hat=cmd.z_hat if valid else float("nan"), z_true=z_true, blobs=blobs, v_cmd=v_cmd, v_meas=v_meas,
        v_sec=v_sec, L=cmd.L, W=cmd.W, W_singular_values=cmd.W_singular_values, W_rank=cmd.W_rank,
        W_kernel=cmd.W_kernel, v_ker=v_ker, v_range=v_cmd - v_ker if v_jla is not None else
        (cmd.v_range if valid else np.zeros(6)), q=q, qdot=qdot,
        p_e_true=np.asarray(p_e_true, dtype=float).copy(), extra_blobs=extra_blobs, **extra)


def loop_step(law: ServoLaw, cmd: ServoCommand | None, *, iteration: int, sim_time: float, s: Sequence[float],
              v_sec: Sequence[float] | None = None, phase: Phase = Phase.POSITIONING,
              p_e_true: Sequence[float] | None = None, v_meas: Sequence[float] | None = None,
              q: Sequence[float] = (), qdot: Sequence[float] = ()) -> tuple[ServoStep, Observation]:
    """``(step, observation)`` for ``sink.write_step`` of one iteration of one's own loop.

    Args:
        law: the law.
        cmd: the law's command at ``s`` (None: the features were lost this iteration, the rig
            held still).
        iteration: the iteration's index, from 0.
        sim_time: its time, s.
        s: the measured features, px, 2N per point.
        v_sec: the secondary task's twist before projection, (6,) (None: zero).
        phase: the iteration's phase.
        p_e_true: the true object point(s) in ``F_e``, m, if known (None: NaN, no ground truth).
        v_meas: the measured twist of ``F_e``, (6,) (None: NaN, not measured).
        q: the joint positions (empty: no joints).
        qdot: the joint velocities (empty: no joints).
    """
    s_arr = np.asarray(s, dtype=float).reshape(-1)
    valid = cmd is not None and bool(np.isfinite(s_arr).all())
    if cmd is None:
        cmd = law.command(law.s_star, None, p_e_true=law.p_star.reshape(-1))
    v_sec_arr = np.zeros(6) if v_sec is None else np.asarray(v_sec, dtype=float)
    p = np.full(3 * law.n_points, np.nan) if p_e_true is None else np.asarray(p_e_true, dtype=float).reshape(-1)
    n_cam, per = law.rig.n_cameras, law.rig.features_per_point
    seen = tuple(BlobStats(True, s_arr[2 * c], s_arr[2 * c + 1]) if valid else BlobStats.lost("not seen")
                 for c in range(n_cam))
    extra = tuple(tuple(BlobStats(valid, s_arr[per * m + 2 * c], s_arr[per * m + 2 * c + 1]) for c in range(n_cam))
                  for m in range(1, law.n_points))
    vm = np.full(6, np.nan) if v_meas is None else np.asarray(v_meas, dtype=float)
    qa, qda = np.asarray(q, dtype=float), np.asarray(qdot, dtype=float)
    step = servo_step(law, cmd, iteration=int(iteration), sim_time=float(sim_time), phase=Phase(phase), valid=valid,
                      s=s_arr, v_sec=v_sec_arr, v_cmd=cmd.v if valid else np.zeros(6), z_true=float(p[2]),
                      blobs=seen, v_meas=vm, q=qa, qdot=qda, p_e_true=p, extra_blobs=extra)
    return step, Observation(sim_time=float(sim_time), s=s_arr, blobs=seen, p_e_true=p, v_meas=vm, q=qa, qdot=qda,
                             extra_blobs=extra)
