"""The two-phase experiment of the paper (section 4): positioning, then the secondary task.

One loop for every backend and law: observe, evaluate the law on the nominal rig, log, apply.
A stop rule (:mod:`vslog.control.stop`) may end positioning early, at the first step where it
holds (ViSP's and MVTB's convergence tests); the secondary phase, if any, follows.
"""

from __future__ import annotations

import copy
import math
import platform
import sys
import time
from array import array
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields, replace

import numpy as np

import vslog
from vslog import defaults
from vslog.control import (
    AdaptiveGain,
    InteractionAt,
    OrbitTask,
    ServoCommand,
    ServoLaw,
    check_command,
    depth_option,
    depth_value,
)
from vslog.control.contract import failure
from vslog.control.joint_limits import JointLimitAvoidance
from vslog.control.projector import Projector
from vslog.control.registry import LawRef, law_ref_of, make_law, resolve_law
from vslog.control.stop import StopRule
from vslog.errors import InvalidValue
from vslog.loop import servo_step
from vslog.model import pinv
from vslog.run_metadata import RunMetadata
from vslog.scenario import Scenario
from vslog.sink import MemorySink, RunSink
from vslog.step import Observation, Phase, ServoStep

from .backend import Backend
from .run_summary import SummarySink, summarize

__all__ = ["ExperimentConfig", "RunResult", "run_experiment", "run_metadata", "summarize"]

#: Seeds are 32-bit: every backend's generator (numpy, MuJoCo, robosuite) takes them.
MAX_SEED = 2**32 - 1


@dataclass(frozen=True)
class ExperimentConfig:
    """The experiment's settings; the defaults are the paper's (section 4; :mod:`vslog.defaults`).

    Every field is checked here, once, when the config is made: a bad one is an
    :class:`vslog.errors.InvalidValue` naming the field (the CLI names the option instead).
    ``lam``: a constant gain or an :class:`~vslog.control.AdaptiveGain`. ``depth``: ``estimated``,
    ``true``, ``desired`` or a depth in metres (one camera). ``p_star``: the desired points in
    ``F_e`` (3 per point), needed with one camera. ``stop_sumsq`` / ``stop_px``: the stop rules
    of positioning (:mod:`vslog.control.stop`; at most one). ``projector``, ``projector_switch``,
    ``pinv_threshold``, ``joint_limit_avoidance``: ViSP's task options (docs/laws.md). The fields
    after ``lost_timeout_s`` are written in the run metadata only when set (the task options:
    when not their defaults), so that the logs of the paper's runs stay as they were.
    """

    law: str = "real_stereo"  # a law name or spec (vslog.control.registry); a file spec is made absolute
    s_star: tuple[float, ...] = defaults.S_STAR_PX
    lam: float | AdaptiveGain = defaults.LAMBDA
    gamma: float = defaults.GAMMA
    positioning_steps: int = defaults.POSITIONING_STEPS
    secondary_steps: int = defaults.SECONDARY_STEPS
    amplitude_m: tuple[float, float] = defaults.ORBIT_AMPLITUDE_M
    omega_rad_s: tuple[float, float] = defaults.ORBIT_OMEGA_RAD_S
    interaction: str = "desired"
    depth: str | float = "estimated"
    seed: int = 0
    lost_timeout_s: float = 1.0  # features lost longer than this: the run stops cleanly
    p_star: tuple[float, ...] | None = None
    stop_sumsq: float | None = None
    stop_px: float | None = None
    # ViSP's task options (vslog.control.projector, vslog.control.joint_limits)
    projector: str = "classic"  # the secondary task's projection operator: classic or large
    projector_switch: tuple[float, float] = defaults.PROJECTOR_SWITCH  # the large one's switch, in e1's units
    pinv_threshold: float = defaults.PINV_THRESHOLD  # W+ drops singular values below this times the largest
    joint_limit_avoidance: tuple[float, float, float] | None = None  # (rho, rho1, lambda_tune); None: off

    def __post_init__(self) -> None:
        object.__setattr__(self, "law", resolve_law(self.law).spec)  # InvalidValue("law", ...) naming it
        self._check_counts()
        self._check_law_options()
        self._check_stop_rules()
        self._check_task_options()

    def _check_counts(self) -> None:
        """The step counts and the seed: integers >= 0, the seed 32-bit, at least one step in all
        and at most :data:`vslog.defaults.MAX_STEPS`."""
        for name in ("positioning_steps", "secondary_steps", "seed"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool):
                raise InvalidValue(name, f"must be an integer, got {value!r}")
            if value < 0:
                raise InvalidValue(name, f"must be >= 0, got {value!r}")
        if self.seed > MAX_SEED:
            raise InvalidValue("seed", f"must be in 0..{MAX_SEED} (2^32 - 1), got {self.seed!r}")
        if self.steps == 0:
            raise InvalidValue("steps", "must be > 0: a run needs at least one step "
                                        "(positioning_steps + secondary_steps)")
        if self.steps > defaults.MAX_STEPS:
            raise InvalidValue("steps", f"must be at most {defaults.MAX_STEPS:_} (positioning_steps + "
                                        f"secondary_steps), got {self.steps:_}")

    def _check_law_options(self) -> None:
        """The law's gains (:meth:`vslog.control.ServoLaw.check_gains`; an adaptive gain's at
        zero), where its matrices are evaluated, and its depth (kept as the log records it)."""
        if isinstance(self.lam, AdaptiveGain):
            ServoLaw.check_gains(self.lam.at_zero, self.gamma)
        else:
            ServoLaw.check_gains(self.lam, self.gamma)
        known = [m.value for m in InteractionAt]
        if self.interaction not in known:
            raise InvalidValue("interaction", f"must be one of {', '.join(known)}, got {self.interaction!r}")
        object.__setattr__(self, "depth", depth_value(depth_option(self.depth)))

    def _check_stop_rules(self) -> None:
        """At most one stop rule, and a valid one (:class:`vslog.control.stop.StopRule` checks it)."""
        if self.stop_sumsq is not None and self.stop_px is not None:
            raise InvalidValue("stop_px", "and stop_sumsq exclude each other: give one stop rule")
        for kind in ("sumsq", "px"):
            if getattr(self, f"stop_{kind}") is not None:
                StopRule(kind, getattr(self, f"stop_{kind}"))

    def _check_task_options(self) -> None:
        """ViSP's task options: the projection operator, W+'s threshold, the joint-limit avoidance."""
        self.projection()  # InvalidValue("projector" / "projector_switch", ...)
        t = self.pinv_threshold
        if not (isinstance(t, (int, float)) and not isinstance(t, bool) and 0 < t < 1):
            raise InvalidValue("pinv_threshold", f"must be a number in (0, 1), got {t!r}")
        if self.joint_limit_avoidance is not None:
            JointLimitAvoidance(*self.joint_limit_avoidance)  # InvalidValue naming rho, rho1 or lambda_tune

    @property
    def stop_rule(self) -> StopRule | None:
        """The positioning phase's stop rule, if any."""
        if self.stop_sumsq is not None:
            return StopRule("sumsq", self.stop_sumsq)
        if self.stop_px is not None:
            return StopRule("px", self.stop_px)
        return None

    @property
    def steps(self) -> int:
        return self.positioning_steps + self.secondary_steps

    def secondary_task(self) -> OrbitTask:
        return OrbitTask(*self.amplitude_m, *self.omega_rad_s)

    def law_ref(self) -> LawRef:
        """The law this config names, resolved (:func:`vslog.control.registry.resolve_law`)."""
        return resolve_law(self.law)

    @property
    def law_name(self) -> str:
        """The law's own name (its log is ``<law_name>.mcap``)."""
        return self.law_ref().name

    def projection(self) -> Projector:
        """The secondary task's projection operator (:mod:`vslog.control.projector`)."""
        return Projector(self.projector, *self.projector_switch)

    def make_law(self, scenario: Scenario) -> ServoLaw:
        extra: dict[str, object] = {} if self.p_star is None else {
            "p_star": np.asarray(self.p_star, dtype=float).reshape(-1, 3)}
        if self.projector != "classic":  # a plug-in written before the option takes what it took
            extra["projector"] = self.projection()
        if self.pinv_threshold != defaults.PINV_THRESHOLD:
            extra["rtol"] = self.pinv_threshold
        return make_law(self.law, scenario.nominal, self.s_star, lam=self.lam, gamma=self.gamma,
                        interaction=self.interaction, depth=self.depth, **extra)

    def with_law(self, law: ServoLaw) -> ExperimentConfig:
        """This config with ``law``'s spec and its options (gains, interaction, depth, ``s*``):
        what the log then records is what the law does."""
        return replace(self, law=law_ref_of(type(law)).spec, lam=law.gain if law.gain is not None else law.lam,
                       gamma=law.gamma, interaction=law.interaction.value, depth=depth_value(law.depth),
                       s_star=tuple(float(x) for x in law.s_star))

    def to_dict(self) -> dict:
        # the fields one by one (asdict's deep copy of every tuple costs more than the run's
        # other metadata); a mutable value is still copied, as asdict would
        d = {f.name: copy.deepcopy(v) if isinstance(v := getattr(self, f.name), (list, dict)) else v
             for f in fields(self) if f.name not in _ONLY_WHEN_SET or getattr(self, f.name) is not None}
        lam = d.pop("lam")
        if isinstance(lam, AdaptiveGain):
            d["lambda"], d["gain"] = lam.at_zero, lam.to_dict()
        else:
            d["lambda"] = lam
        for name, default in _TASK_OPTION_DEFAULTS.items():  # a default run's record as it was
            if d[name] == default:
                del d[name]
        return d


#: ExperimentConfig fields written in the metadata only when set (the paper's logs stay as they were).
_ONLY_WHEN_SET = ("p_star", "stop_sumsq", "stop_px")
#: ViSP's task options and their defaults: a config's record leaves them out when they are default.
_TASK_OPTION_DEFAULTS: dict[str, object] = {"projector": "classic", "projector_switch": defaults.PROJECTOR_SWITCH,
                                            "pinv_threshold": defaults.PINV_THRESHOLD,
                                            "joint_limit_avoidance": None}


@dataclass
class RunResult:
    """A finished run: its steps in memory and the summary printed at the end."""

    config: ExperimentConfig
    memory: MemorySink
    summary: dict
    stopped_reason: str | None = None  # None: ran to the end
    stage_ms: dict[str, float] = field(default_factory=dict)  # mean per iteration
    stage_samples_ms: dict[str, np.ndarray] = field(default_factory=dict)  # one value per iteration
    startup_s: float = 0.0  # the backend's reset and the sinks' begin, before the first iteration
    loop_s: float = 0.0  # the iterations, first to last (what the real-time factor is of)
    finish_s: float = 0.0  # the sinks' end (the log's last chunks and summary written)

    @property
    def steps(self) -> list[ServoStep]:
        return self.memory.steps

    def array(self, name: str) -> np.ndarray:
        """One field of every step, stacked: ``result.array("v_cmd")`` is (n, 6)."""
        return np.stack([np.asarray(getattr(s, name)) for s in self.memory.steps])


def run_metadata(config: ExperimentConfig, scenario: Scenario, backend: Backend, law: ServoLaw,
                 command_line: list[str] | None = None, law_ref: LawRef | None = None) -> RunMetadata:
    """What the ``vslog.run`` metadata record holds (``target``: only for a target other than
    the shipped one-point ``point``, so that one-point logs stay as they were; ``law_plugin``:
    only for a law that is not built in, :meth:`vslog.control.registry.LawRef.metadata`).
    ``law_ref``: how the law was named (default: the config's law)."""
    meta: RunMetadata = {
        "law": law.name,
        "seed": config.seed,
        "vslog_version": vslog.__version__,
        "backend": backend.describe(),
        "scenario": {**scenario.to_dict(), "toml": scenario.source},
        "nominal_rig": scenario.nominal.to_dict(),
        "true_rig": scenario.true.to_dict(),
        "config": {**config.to_dict(), "dt": backend.dt, "secondary": config.secondary_task().to_dict()},
        "controller": law.describe(),
        "command_line": list(sys.argv if command_line is None else command_line),
        "python": platform.python_version(),
        "numpy": np.__version__,
    }
    plugin = (law_ref or config.law_ref()).metadata()
    if plugin is not None:  # a built-in law's log stays as it was
        meta["law_plugin"] = plugin
    target = getattr(backend, "target", None)
    if target is not None and (target.k > 1 or target.name != "point"):
        meta["target"] = {**target.to_dict(), "toml": target.source}
    return meta


def _command(law: ServoLaw, obs: Observation, v_sec: np.ndarray, valid: bool) -> ServoCommand:
    """The law's command at the observation (``valid``: its features seen, ``obs.valid``); lost
    features: the law's matrices at s* (p* stands in for the ground truth of depth='true'), for
    the record. A non-finite twist is the law's failure (ValueError)."""
    if valid:
        cmd = law.command(obs.s, v_sec, obs.p_e_true)
        v = np.asarray(cmd.v, dtype=float).tolist()  # six floats: checked without numpy's calls
        if not all(map(math.isfinite, v)):
            raise ValueError(f"the law commanded a non-finite twist {v}")
        return cmd
    return law.command(law.s_star, None, p_e_true=law.p_star.reshape(-1))


def _joint_limit_avoidance(jla: JointLimitAvoidance, law: ServoLaw, cmd: ServoCommand, backend: Backend,
                           obs: Observation) -> tuple[np.ndarray, np.ndarray]:
    """ViSP's joint-limit avoidance (:mod:`vslog.control.joint_limits`): ``(q2, J_e q2)``, the
    secondary joint velocity and its twist. In joint space the task's Jacobian is ``J1 = W J_e``,
    its projection operator the law's (classic ``I - J1+ J1``, or large), the primary joint
    velocity ``J_e+ v``. The backend realises ``J_e+ (v + J_e q2) + (I - J_e+ J_e) q2 = J_e+ v + q2``."""
    J_e: np.ndarray = backend.joint_jacobian()  # type: ignore[attr-defined]  # an optional method
    J1 = cmd.W @ J_e
    P = law.projector.matrix(J1, cmd.e1, np.eye(J_e.shape[1]) - pinv(J1, law.rtol) @ J1)
    q_limits = obs.q_limits
    if q_limits is None:
        raise ValueError("joint-limit avoidance: the backend gives no joint limits")
    q2 = jla.joint_velocity(obs.q, pinv(J_e) @ cmd.v, q_limits, P)
    return q2, J_e @ q2


def _first_command(law: ServoLaw, obs: Observation, v_sec: np.ndarray) -> ServoCommand:
    """The command of iteration 0, checked against the law contract: a failure is
    :class:`vslog.control.LawFailed` (bad input: nothing has been written yet)."""
    try:
        cmd = _command(law, obs, v_sec, obs.valid)
        check_command(law, cmd)
    except Exception as exc:  # noqa: BLE001 - whatever the law did, it is named
        raise failure(law, exc, "at the first step") from None
    return cmd


def _resolve_law(config: ExperimentConfig, scenario: Scenario,
                 law: ServoLaw | None) -> tuple[ServoLaw, LawRef, ExperimentConfig]:
    """``(law, ref, config)``: the law to run, how it is named, and the config the log records:
    the config's own law, or the instance given, whose spec and options the config then takes."""
    if law is None:
        ref = config.law_ref()
        return config.make_law(scenario), ref, config
    if not isinstance(law, ServoLaw):
        raise InvalidValue("law", f"must be a vslog.control.ServoLaw, got {type(law).__name__}")
    return law, law_ref_of(type(law)), config.with_law(law)


def _joint_limit_task(config: ExperimentConfig, backend: Backend) -> JointLimitAvoidance | None:
    """The joint-limit avoidance the config asks for, if any: it needs the backend's joint
    Jacobian (:func:`_joint_limit_avoidance`)."""
    if config.joint_limit_avoidance is None:
        return None
    if not callable(getattr(backend, "joint_jacobian", None)):
        raise InvalidValue("joint_limit_avoidance", f"needs a backend with joints and their Jacobian "
                                                    f"(robosuite), not {getattr(backend, 'name', 'this one')}")
    return JointLimitAvoidance(*config.joint_limit_avoidance)


def _why_lost(obs: Observation, cameras: Sequence[str]) -> str:
    """Which blobs are lost and why, ``camera: reason`` each (``marker i camera: reason`` with
    several markers); empty when every blob is seen (the features are then not finite)."""
    many = len(obs.extra_blobs) > 0
    return "; ".join(f"{f'marker {i} ' if many else ''}{side}: {b.reason}"
                     for i, pair in enumerate(obs.marker_blobs)
                     for side, b in zip(cameras, pair, strict=True) if not b.valid)


class _Loop:
    """One run's iterations and their state: where positioning ends (a stop rule moves it), how
    long the features have been lost, why the run stopped, and each stage's cost per iteration."""

    def __init__(self, backend: Backend, config: ExperimentConfig, law: ServoLaw,
                 jla: JointLimitAvoidance | None, sinks: Sequence[RunSink], cameras: Sequence[str]) -> None:
        self.backend, self.config, self.law, self.jla, self.sinks = backend, config, law, jla, sinks
        self.cameras = cameras
        self.dt = backend.dt
        self.secondary = config.secondary_task()
        self.rule = config.stop_rule
        self.positioning_end = config.positioning_steps  # the first secondary iteration (a stop rule moves it)
        self.n_steps = config.steps
        self.n_lost_max = int(round(config.lost_timeout_s / self.dt))
        self.lost_run = 0  # iterations the features have been lost, up to now
        self.converged: int | None = None
        self.stopped: str | None = None
        self.law_error: str | None = None
        # per-iteration cost of each stage; a backend may split its own ("physics", "render", ...)
        self.samples: dict[str, array] = {"backend": array("d"), "control": array("d"), "logging": array("d")}

    def event(self, t: float, level: str, message: str) -> None:
        for sink in self.sinks:
            sink.event(t, level, message)

    def secondary_twist(self, k: int) -> np.ndarray:
        """``v_sec`` at iteration ``k``: the orbit, timed from the first secondary iteration; zero before."""
        if k < self.positioning_end:
            return np.zeros(6)
        return self.secondary((k - self.positioning_end) * self.dt)

    def announce_positioning(self, t: float) -> None:
        """The positioning phase's event: its length, the law, the stop rule if any."""
        rule = self.rule
        self.event(t, "info", f"phase positioning: {self.config.positioning_steps} iterations, law {self.law.name}"
                   + (f", until {rule.kind} < {rule.threshold:g}" if rule is not None else ""))

    def run(self, obs: Observation, first: ServoCommand, t_backend: float,
            progress: Callable[[int, int], object] | None, stop: Callable[[], object] | None) -> None:
        """The iterations from the backend's first observation ``obs`` (``first``: the law's
        command there, already made; ``t_backend``: what the reset took) to the last, or an early stop."""
        backend, sinks = self.backend, self.sinks
        pending: ServoCommand | None = first
        k = -1
        while (k := k + 1) < self.n_steps:
            phase = Phase.POSITIONING if k < self.positioning_end else Phase.SECONDARY
            if k == self.positioning_end and k > 0:
                self.event(obs.sim_time, "info", f"phase secondary: {self.config.secondary_steps} iterations")
            tc = time.perf_counter()
            v_sec = self.secondary_twist(k)
            valid = obs.valid
            self._announce_features(obs, valid)
            if pending is None:
                cmd = self._command(k, obs, v_sec, valid)
                if cmd is None:  # the law failed: logged, the run ends before this step
                    break
            else:
                cmd, pending = pending, None
            v, v_jla, v_ker, q2 = self._twist(k, phase, obs, cmd, valid)
            step = servo_step(self.law, cmd, iteration=k, sim_time=obs.sim_time, phase=phase, valid=valid, s=obs.s,
                              v_sec=v_sec, v_cmd=v,
                              z_true=float(obs.p_e_true[2]),  # the depth eq. 14 estimates: z of the point in F_e
                              blobs=obs.blobs, v_meas=obs.v_meas, q=obs.q, qdot=obs.qdot, p_e_true=obs.p_e_true,
                              extra_blobs=obs.extra_blobs, v_ker=v_ker, v_jla=v_jla)
            tl = time.perf_counter()
            for sink in sinks:
                sink.write_step(step, obs)
            tb = time.perf_counter()
            self._time_stages(t_backend, tl - tc, tb - tl)
            if progress is not None:
                progress(k + 1, self.n_steps)
            if self._stopping(obs, stop):
                break
            obs = backend.step(v) if q2 is None else backend.step(v, qdot_null=q2)  # type: ignore[call-arg]
            t_backend = time.perf_counter() - tb

    def _announce_features(self, obs: Observation, valid: bool) -> None:
        """An event where the features are lost (why, blob by blob) or come back."""
        if valid and self.lost_run:
            self.event(obs.sim_time, "info", f"features back after {self.lost_run} iterations")
        elif not valid and self.lost_run == 0:
            why = _why_lost(obs, self.cameras)
            self.event(obs.sim_time, "warning", f"features lost ({why or 'not finite'}): holding the rig still")

    def _command(self, k: int, obs: Observation, v_sec: np.ndarray, valid: bool) -> ServoCommand | None:
        """The law's command at iteration ``k``; None when the law fails (it ends the run: the
        error is logged as an event and kept for the summary)."""
        try:
            return _command(self.law, obs, v_sec, valid)
        except Exception as exc:  # noqa: BLE001 - the law's own failure ends the run, logged
            self.law_error = f"{self.law.name} at iteration {k}: {type(exc).__name__}: {exc}"
            self.stopped = "law_error"
            self.event(obs.sim_time, "error", f"stopping: the law failed: {self.law_error}")
            return None

    def _twist(self, k: int, phase: Phase, obs: Observation, cmd: ServoCommand, valid: bool
               ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None, np.ndarray | None]:
        """``(v, v_jla, v_ker, q2)`` of iteration ``k``: the twist applied (the law's, plus the
        joint-limit avoidance's twist ``v_jla`` from the joint velocity ``q2``; zero while the
        features are lost) and its part ``v_ker`` in the kernel. Positioning's stop rule is tested here."""
        if not valid:
            self.lost_run += 1
            return np.zeros(6), None if self.jla is None else np.zeros(6), None, None
        self.lost_run = 0
        v, v_jla, v_ker, q2 = cmd.v, None, None, None
        if self.jla is not None:  # the secondary task in joint space: its twist added to the law's
            q2, v_jla = _joint_limit_avoidance(self.jla, self.law, cmd, self.backend, obs)
            v = v + v_jla
            v_ker = cmd.projector @ v
        if self.rule is not None and phase is Phase.POSITIONING:
            self._test_convergence(k, obs)
        return v, v_jla, v_ker, q2

    def _test_convergence(self, k: int, obs: Observation) -> None:
        """Positioning ends after iteration ``k`` where the stop rule holds there; the secondary
        phase, its length unchanged, follows at once."""
        law, rule = self.law, self.rule
        assert rule is not None
        if rule.reached(law.rig, obs.s, law.s_star):
            self.converged, self.positioning_end = k, k + 1
            self.n_steps = self.positioning_end + self.config.secondary_steps
            self.event(obs.sim_time, "info", f"converged at iteration {k}: {rule.kind} "
                                             f"{rule.error(law.rig, obs.s, law.s_star):.6g} < {rule.threshold:g}")

    def _time_stages(self, backend_s: float, control_s: float, logging_s: float) -> None:
        samples = self.samples
        samples["backend"].append(backend_s)
        samples["control"].append(control_s)
        samples["logging"].append(logging_s)
        for name, ms in getattr(self.backend, "last_stage_ms", {}).items():
            samples.setdefault(name, array("d")).append(ms / 1000.0)

    def _stopping(self, obs: Observation, stop: Callable[[], object] | None) -> bool:
        """Whether the run ends after this step: the features lost too long, or ``stop()`` gives a reason."""
        if self.lost_run > self.n_lost_max:
            self.stopped = f"features lost for more than {self.config.lost_timeout_s:g} s"
            self.event(obs.sim_time, "error", f"stopping: {self.stopped}")
            return True
        if stop is not None and (why := stop()):
            self.stopped = str(why)
            self.event(obs.sim_time, "warning", f"stopping: {self.stopped}")
            return True
        return False

    def summary(self, summary_sink: SummarySink, loop_s: float) -> tuple[dict, dict[str, np.ndarray]]:
        """The run's summary (the steps' statistics, why it stopped, the stop rule's outcome, each
        stage's mean cost) and each stage's cost per iteration, in ms."""
        summary = summary_sink.summary(loop_s, self.dt)
        summary["stopped_reason"] = self.stopped
        if self.law_error is not None:
            summary["law_error"] = self.law_error
        if self.rule is not None:
            summary["convergence"] = {"rule": self.rule.to_dict(), "iteration": self.converged}
        stage_samples_ms = {k: 1000.0 * np.asarray(v) for k, v in self.samples.items()}
        summary["stages_ms"] = {k: float(v.mean()) if v.size else 0.0 for k, v in stage_samples_ms.items()}
        return summary, stage_samples_ms


def run_experiment(backend: Backend, scenario: Scenario, config: ExperimentConfig,
                   sinks: Sequence[RunSink] = (), *, progress=None, command_line: list[str] | None = None,
                   stop=None, keep_steps: bool = True, extra_metadata: RunMetadata | None = None,
                   law: ServoLaw | None = None) -> RunResult:
    """Run positioning then the secondary task; every step goes to each sink.

    Lost features: the rig is held still (zero twist), an event is logged; lost longer than
    ``config.lost_timeout_s`` the run stops cleanly with everything so far logged.

    The law's first command is evaluated before any sink begins: a law that raises there, or
    gives back the wrong shapes, is :class:`vslog.control.LawFailed` with nothing written. A
    law that raises later (or commands a non-finite twist) stops the run there with
    ``stopped_reason = "law_error"`` (the error in the summary's ``law_error`` and an event),
    everything before that step logged.

    Args:
        backend: the simulator (or any :class:`vslog_sim.backend.Backend`), reset with the config's seed.
        scenario: the calibration scenario the backend simulates, recorded in the metadata; the
            config's law is made on its nominal rig.
        config: the experiment's settings.
        sinks: where the run goes besides memory (a log file, a viewer).
        progress: optional callable ``progress(iteration, n_steps)``.
        command_line: what the metadata records as the command (default: ``sys.argv``).
        keep_steps: keep every step in the result's memory; without it the memory stays flat
            and only the summary accumulates.
        stop: optional callable, asked after each logged step; a reason (e.g. "interrupted")
            ends the run there, cleanly, with ``stopped_reason`` set to it.
        extra_metadata: entries added to the run metadata (an experiment file's record).
        law: a law instance to run instead of the config's (a :class:`vslog.control.ServoLaw`
            built on the scenario's nominal rig); the config then takes its spec and options
            (:meth:`ExperimentConfig.with_law`), so that the log records them.
    """
    law, ref, config = _resolve_law(config, scenario, law)
    jla = _joint_limit_task(config, backend)
    memory, summary_sink = MemorySink(), SummarySink()
    all_sinks: list[RunSink] = [memory, summary_sink, *sinks] if keep_steps else [summary_sink, *sinks]
    loop = _Loop(backend, config, law, jla, all_sinks, scenario.true.frame_ids)
    t0 = time.perf_counter()
    obs: Observation = backend.reset(config.seed)
    t_backend = time.perf_counter() - t0
    meta = run_metadata(config, scenario, backend, law, command_line, ref)  # after reset: describe() is current
    if extra_metadata:
        meta.update(extra_metadata)
    # iteration 0's command, as the loop makes it, before any sink begins: a law failing at once writes nothing
    first = _first_command(law, obs, loop.secondary_twist(0))
    for sink in all_sinks:
        sink.begin(meta)
    loop.announce_positioning(obs.sim_time)
    t_loop = time.perf_counter()
    loop.run(obs, first, t_backend, progress, stop)
    t_end = time.perf_counter()
    summary, stage_samples_ms = loop.summary(summary_sink, t_end - t_loop)
    for sink in all_sinks:
        sink.end(summary)
    return RunResult(config=config, memory=memory, summary=summary, stopped_reason=loop.stopped,
                     stage_ms=summary["stages_ms"], stage_samples_ms=stage_samples_ms, startup_s=t_loop - t0,
                     loop_s=t_end - t_loop, finish_s=time.perf_counter() - t_end)
