"""What a sweep's workers run: a batch of runs in, one row per run out.

* kinematic runs: a batch sharing a controller, simulated at once by
  :func:`vslog_sim.kinematic_batch.run_batch` (:func:`run_kinematic_batch`);
* robosuite runs: one at a time on a long-lived :class:`RobosuiteWorker` holding its MuJoCo
  environment, reused from run to run while the world (true rig, object start) stays the same.

Each run's numbers are its report JSON (:func:`vslog_analysis.analyze`, the code of
``vslog report --json``; a kinematic batch's through :func:`vslog_analysis.analyze_many`, the
same numbers with one recomputation for the batch), flattened with dots. A run that raises is a
``failed`` row with its error: the run's own result. The same body runs wherever the batch does
(a local worker process, a Ray task or actor), so a run's row does not depend on where it ran
(but for ``node``, which names it).
"""

from __future__ import annotations

import functools
import os
import signal
import socket
import sys
from pathlib import Path
from typing import Any

from vslog import defaults
from vslog.keys import flatten
from vslog.sweep.spec import RunSpec, make_scenario

#: Row columns before the swept keys and the report's numbers.
BASE_COLUMNS = ("run_id", "law", "seed", "status", "error", "node", "run_index")

#: Fault injection for the tests of machinery failures: ``INDEX`` makes the worker that is given
#: run ``INDEX`` kill itself (SIGKILL) before running it, every time; ``INDEX:FILE`` only the
#: first time (the file marks it done). Never set outside tests.
KILL_HOOK = "VSLOG_SWEEP_TEST_KILL_RUN"


# -- rows -----------------------------------------------------------------------------------------
def experiment_config(spec: RunSpec, scenario=None):
    """The run's :class:`ExperimentConfig`; a run of an experiment file (``run.experiment``)
    takes its desired features from the experiment's goal (``scenario``: the run's)."""
    from vslog.control import parse_gain

    from .experiment import ExperimentConfig

    o = spec.options
    s_star, p_star = tuple(float(x) for x in o["s_star"]), None
    if "experiment" in o:
        poses = _experiment_poses(spec, make_scenario(spec.scenario) if scenario is None else scenario)
        s_star, p_star = poses.s_star, poses.p_star
    return ExperimentConfig(law=spec.law, s_star=s_star, lam=parse_gain(o["gain"]) if "gain" in o
                            else float(o["lambda"]), gamma=float(o["gamma"]),
                            positioning_steps=int(o["positioning_steps"]), secondary_steps=int(o["secondary_steps"]),
                            interaction=o["interaction"], depth=o["depth"], seed=spec.seed, p_star=p_star,
                            stop_sumsq=o.get("stop_sumsq"), stop_px=o.get("stop_px"), **task_options(o))


def task_options(o: dict) -> dict:
    """The ExperimentConfig fields of ViSP's task options a run's options set (docs/laws.md)."""
    rho, rho1, tune = defaults.JOINT_LIMIT_AVOIDANCE
    e0, e1 = o.get("projector_switch", defaults.PROJECTOR_SWITCH)
    jla = (float(o.get("jla_rho", rho)), float(o.get("jla_rho1", rho1)), float(o.get("jla_lambda_tune", tune)))
    return {"projector": o.get("projector", "classic"), "projector_switch": (float(e0), float(e1)),
            "pinv_threshold": float(o.get("pinv_threshold", defaults.PINV_THRESHOLD)),
            "joint_limit_avoidance": jla if o.get("joint_limit_avoidance") else None}


def task_option_args(o: dict) -> list[str]:
    """``vslog run``'s options for the ViSP task options a run sets."""
    out: list[str] = []
    for key, option in (("projector", "--projector"), ("pinv_threshold", "--pinv-threshold"),
                        ("jla_rho", "--jla-rho"), ("jla_rho1", "--jla-rho1"), ("jla_lambda_tune", "--jla-lambda-tune")):
        if key in o:
            out += [option, o[key] if isinstance(o[key], str) else repr(float(o[key]))]
    if "projector_switch" in o:
        out += ["--projector-switch", *(repr(float(x)) for x in o["projector_switch"])]
    if o.get("joint_limit_avoidance"):
        out.append("--joint-limit-avoidance")
    return out


@functools.lru_cache(maxsize=16)
def _experiment(name: str):
    from vslog.experiment_file import load_experiment

    return load_experiment(name)


def _experiment_target(spec: RunSpec):
    from vslog.target import load_target

    o = spec.options
    exp = _experiment(o["experiment"]) if "experiment" in o else None
    if "target" in o:
        return load_target(o["target"])
    return exp.target if exp is not None and exp.target is not None else None


def _experiment_poses(spec: RunSpec, scenario):
    from vslog.experiment_file import run_poses
    from vslog.target import load_target

    exp = _experiment(spec.options["experiment"])
    target = _experiment_target(spec) or load_target("point")
    return run_poses(scenario, target, exp.start_c_T_o, exp.goal_c_T_o, spec.options.get("s_star"))


def kinematic_backend(spec: RunSpec, scenario):
    """The kinematic backend of one run (an experiment's target, start pose and period)."""
    from .backend import DT
    from .kinematic import KinematicBackend

    o = spec.options
    if "experiment" not in o and "period" not in o:
        return KinematicBackend(scenario, feature_noise_px=o["feature_noise"])
    target = _experiment_target(spec)
    poses = _experiment_poses(spec, scenario) if "experiment" in o else None
    return KinematicBackend(scenario, feature_noise_px=o["feature_noise"], target=target,
                            dt=float(o.get("period", DT)), e_T_object=None if poses is None else poses.e_T_object,
                            integration=o.get("integration", "exact"))


def command_line(spec: RunSpec) -> list[str]:
    """The ``vslog run`` command that repeats this run alone (its calibration: ``scenario.toml``)."""
    o = spec.options
    exp = ["--experiment", o["experiment"]] if "experiment" in o else []
    return ["vslog", "run", *exp, "--backend", o["backend"], "--law", spec.law, "--calibration", "scenario.toml",
            "--positioning-steps", str(o["positioning_steps"]), "--secondary-steps", str(o["secondary_steps"]),
            "--lambda", repr(float(o["lambda"])), "--gamma", repr(float(o["gamma"])),
            "--s-star", *(repr(float(x)) for x in o["s_star"]), "--interaction", o["interaction"],
            "--depth", o["depth"], "--seed", str(spec.seed), "--feature-noise", repr(float(o["feature_noise"])),
            *task_option_args(o)]


def _row(spec: RunSpec, node: str, report: dict | None = None, *, status: str | None = None,
         error: str | None = None) -> dict[str, Any]:
    row: dict[str, Any] = {"run_id": spec.run_id, "law": spec.law, "seed": spec.seed, "node": node,
                           "run_index": spec.index}
    row.update(spec.values)
    if report is None:
        row.update(status="failed", error=error)
        return row
    row.update(status=status or ("ok" if report.get("stopped_reason") is None else "stopped_early"), error=None)
    row["law"] = report.get("law", spec.law)  # the law's name (a plug-in's spec names it in command_line)
    for k, v in flatten(report).items():
        row.setdefault(k, v)
    return row


def _report(run_data) -> dict:
    from vslog_analysis import analyze

    return analyze(run_data).json


def _node_id() -> str:
    """The Ray node running this when it runs on Ray, else the host (a local worker process, a
    task body called in a test). Ray is never imported here: a process that has not loaded it
    is not a Ray worker, and asking Ray's runtime context there would start a local Ray instance."""
    ray = sys.modules.get("ray")
    if ray is not None:
        try:
            if ray.is_initialized():
                return ray.get_runtime_context().get_node_id()
        except Exception:  # noqa: BLE001 - Ray not answering: the host
            pass
    return socket.gethostname()


def _fault_hook(specs: list[RunSpec]) -> None:
    """:data:`KILL_HOOK` (tests only)."""
    hook = os.environ.get(KILL_HOOK)
    if not hook:
        return
    index, _, once = hook.partition(":")
    if any(s.index == int(index) for s in specs):
        if once:
            try:
                fd = os.open(once, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                return
            os.close(fd)
        os.kill(os.getpid(), signal.SIGKILL)


def _error(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}".replace("\n", " ")[:2000]


def _single_run(spec: RunSpec, backend, scenario, keep_logs: bool, tmp_dir: str) -> tuple[dict, bytes | None]:
    """One run through the ordinary loop (``vslog run``'s), optionally logged to MCAP."""
    from vslog_analysis import RunData

    from .experiment import run_experiment

    cfg = experiment_config(spec, scenario)
    sinks: list = []
    path = None
    if keep_logs:
        from vslog.log import McapSink

        from .backend import releases_gil

        path = Path(tmp_dir) / f"{spec.run_id}.mcap"
        sinks.append(McapSink(path, force=True, image_format=spec.options["images"],
                              image_every=spec.options["image_every"], jpeg_quality=spec.options["jpeg_quality"],
                              background=releases_gil(backend)))
    result = run_experiment(backend, scenario, cfg, sinks, command_line=command_line(spec))
    row = _row(spec, _node_id(), _report(RunData.from_result(result)))
    data = None
    if path is not None:
        data = path.read_bytes()
        path.unlink()
    return row, data


def batch_run_data(batch, b: int, command_line: list[str] | None = None):
    """Run ``b`` of a :class:`vslog_sim.kinematic_batch.BatchResult` as the analysis' input, as
    :meth:`vslog_analysis.RunData.from_result` makes it for the single run."""
    from vslog_analysis import RunData

    stopped = batch.stopped_reason[b]
    return RunData(arrays=batch.run_arrays(b), metadata=batch.metadata(b, command_line), law=batch.law.name,
                   stopped_reason=stopped, completeness="complete" if stopped is None else "stopped_early").validated()


def run_kinematic_batch(specs: list[RunSpec], keep_logs: bool = False) -> tuple[list[dict], dict[str, bytes]]:
    """A kinematic batch's body: the batch through the batched engine (or, with logs, or for what
    that engine does not simulate, one by one)."""
    import tempfile

    from .kinematic_batch import BatchRun, run_batch

    _fault_hook(specs)
    node = _node_id()
    rows: list[dict] = []
    logs: dict[str, bytes] = {}
    todo: list[tuple[RunSpec, Any]] = []
    for spec in specs:
        try:
            todo.append((spec, make_scenario(spec.scenario)))
        except Exception as exc:  # noqa: BLE001 - a drawn value that makes no valid scenario
            rows.append(_row(spec, node, error=_error(exc)))
    from .kinematic_batch import batchable

    alone = [(spec, sc) for spec, sc in todo if "experiment" in spec.options or "period" in spec.options
             or not batchable(sc, experiment_config(spec, sc))]
    if alone and not keep_logs:  # what the batched engine does not simulate: the ordinary loop, run by run
        for spec, sc in alone:
            try:
                rows.append(_single_run(spec, kinematic_backend(spec, sc), sc, False, "")[0])
            except Exception as exc:  # noqa: BLE001
                rows.append(_row(spec, node, error=_error(exc)))
        todo = [x for x in todo if x not in alone]
        if not todo:
            return rows, logs
    if keep_logs:
        with tempfile.TemporaryDirectory() as tmp:
            for spec, sc in todo:
                try:
                    row, data = _single_run(spec, kinematic_backend(spec, sc), sc, True, tmp)
                    rows.append(row)
                    if data is not None:
                        logs[spec.run_id] = data
                except Exception as exc:  # noqa: BLE001
                    rows.append(_row(spec, node, error=_error(exc)))
        return rows, logs
    try:
        br = run_batch([BatchRun(sc, experiment_config(spec), float(spec.options["feature_noise"]))
                        for spec, sc in todo])
    except Exception:  # noqa: BLE001 - one run broke the batch: run them alone to find which
        for spec, sc in todo:
            try:
                rows.append(_single_run(spec, kinematic_backend(spec, sc), sc, False, "")[0])
            except Exception as exc:  # noqa: BLE001
                rows.append(_row(spec, node, error=_error(exc)))
        return rows, logs
    rows.extend(_reports(br, [spec for spec, _ in todo], node))
    return rows, logs


def _reports(batch, specs: list[RunSpec], node: str) -> list[dict]:
    """The rows of a batch's runs: their report JSON, made together
    (:func:`vslog_analysis.iter_analyze_many`: the numbers of ``analyze``, one recomputation per
    stack of runs; one thread: each worker has its CPU). Each run's input is made as the
    analysis asks for it and dropped with its row (a batch's inputs are never all held at once);
    a run whose input or analysis raises is a failed row (the rest then run by run)."""
    from vslog_analysis import iter_analyze_many

    rows: dict[int, dict] = {}
    given: list[int] = []

    def inputs():
        for b, spec in enumerate(specs):
            try:
                data = batch_run_data(batch, b, command_line(spec))
            except Exception as exc:  # noqa: BLE001
                rows[b] = _row(spec, node, error=_error(exc))
                continue
            given.append(b)
            yield data

    try:
        for i, a in iter_analyze_many(inputs(), threads=1):
            rows[given[i]] = _row(specs[given[i]], node, a.json)
    except Exception:  # noqa: BLE001 - one run broke its stack: the rest one by one
        for b, spec in enumerate(specs):
            if b not in rows:
                try:
                    rows[b] = _row(spec, node, _report(batch_run_data(batch, b, command_line(spec))))
                except Exception as exc:  # noqa: BLE001
                    rows[b] = _row(spec, node, error=_error(exc))
    return [rows[b] for b in sorted(rows)]


class RobosuiteWorker:
    """Holds one robosuite environment and reuses it while the world stays the same (a new true
    rig or object start is a new MuJoCo model: the environment is rebuilt)."""

    def __init__(self) -> None:
        os.environ.setdefault("MUJOCO_GL", "egl")
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
        self.backend: Any = None
        self.world: str | None = None
        self.builds = 0

    def run(self, spec: RunSpec, keep_logs: bool = False) -> tuple[list[dict], dict[str, bytes]]:
        import tempfile

        _fault_hook([spec])
        try:
            sc = make_scenario(spec.scenario)
            world = sc.source
            if self.world != world:
                if self.backend is not None:
                    self.backend.close()
                    self.backend = None
                from .robosuite.backend import RobosuiteBackend

                self.backend = RobosuiteBackend(sc, render=True)
                self.world = world
                self.builds += 1
            with tempfile.TemporaryDirectory() as tmp:
                row, data = _single_run(spec, self.backend, sc, keep_logs, tmp)
            row["env_builds"] = self.builds
            return [row], ({spec.run_id: data} if data is not None else {})
        except Exception as exc:  # noqa: BLE001
            self.world = None  # a failed run may leave the simulator in any state: rebuild it next time
            return [_row(spec, _node_id(), error=_error(exc))], {}


_worker: RobosuiteWorker | None = None


def execute(specs: list[RunSpec], keep_logs: bool = False) -> tuple[list[dict], dict[str, bytes]]:
    """A batch's body in a worker process: a kinematic batch, or one robosuite run on this
    process's :class:`RobosuiteWorker` (one environment per process, kept from batch to batch)."""
    global _worker
    if specs[0].options["backend"] == "kinematic":
        return run_kinematic_batch(specs, keep_logs)
    if _worker is None:
        _worker = RobosuiteWorker()
    return _worker.run(specs[0], keep_logs)
