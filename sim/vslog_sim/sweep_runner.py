"""Run a sweep on Ray and write one table: ``DIR/results.parquet``, one row per run.

* kinematic runs: Ray **tasks**, each a batch of runs sharing a controller, simulated at once by
  :func:`vslog_sim.kinematic_batch.run_batch`;
* robosuite runs: one long-lived Ray **actor** per worker holding its MuJoCo environment, reused
  from run to run while the world (true rig, object start) stays the same.

Each run's numbers are its report JSON (:func:`vslog_analysis.analyze`, the code of
``vslog report --json``; a kinematic batch's through :func:`vslog_analysis.analyze_many`, the
same numbers with one recomputation for the batch), flattened with dots. Crash-safe and
resumable: every finished batch is written at once as its own small file
``DIR/parts/<batch>.parquet`` (written whole, then renamed); the parts are merged into
``results.parquet`` at the end (streamed, one part at a time); a rerun on the same DIR skips the
runs already in a part. A run that raises is a ``failed`` row with its
error. Ctrl-C cancels what is running and merges what is done.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import shutil
import socket
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vslog import defaults
from vslog.errors import BadInput
from vslog.keys import flatten
from vslog.sweep.spec import RunSpec, SweepSpec, make_scenario

#: Row columns before the swept keys and the report's numbers.
BASE_COLUMNS = ("run_id", "law", "seed", "status", "error", "node")
#: Runs per kinematic task (memory ~ 60 kB per run of 600 steps while it runs).
MAX_BATCH = 256
#: Unfinished kinematic batches held at once while a sweep is expanded.
MAX_OPEN = 64
RESULTS = "results.parquet"
PARTS = "parts"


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
    row: dict[str, Any] = {"run_id": spec.run_id, "law": spec.law, "seed": spec.seed, "node": node}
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
    """The Ray node running this (outside Ray, e.g. a task body called in a test: the host; asking
    Ray's runtime context there would start a local Ray instance)."""
    try:
        ray = import_ray()  # not a bare import: Ray reads the uv hook's switch once, when imported
        if ray.is_initialized():
            return ray.get_runtime_context().get_node_id()
    except Exception:  # noqa: BLE001 - Ray missing or not answering: the host
        pass
    return socket.gethostname()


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
    """A Ray task's body: the batch through the batched engine (or, with logs, one by one)."""
    import tempfile

    from .kinematic_batch import BatchRun, run_batch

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
    stack of runs; one thread: each Ray worker has its CPU). Each run's input is made as the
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


# -- planning -------------------------------------------------------------------------------------
def _controller_key(spec: RunSpec) -> str:
    o = {k: v for k, v in spec.options.items() if k not in ("seed", "feature_noise")}
    nominal = spec.scenario.get("nominal", spec.scenario.get("camera"))  # a stereo rig's, or a camera list
    return repr((sorted(o.items()), json.dumps(nominal, sort_keys=True)))


def plan_batches(spec: SweepSpec, done: set[str], batch_size: int) -> Iterator[list[RunSpec]]:
    """The runs not yet done, in batches sharing a controller, lazily: at most ``MAX_OPEN``
    unfinished batches are held (a sweep over a controller option, e.g. random gains, would
    otherwise keep one open batch per run); the oldest is sent out when one more is needed."""
    open_: dict[str, list[RunSpec]] = {}
    for run in spec.runs():
        if run.run_id in done:
            continue
        if run.options["backend"] != "kinematic":
            yield [run]
            continue
        key = _controller_key(run)
        if key not in open_ and len(open_) >= MAX_OPEN:
            yield open_.pop(next(iter(open_)))
        bucket = open_.setdefault(key, [])
        bucket.append(run)
        if len(bucket) >= batch_size:
            yield open_.pop(key)
    yield from open_.values()


# -- the output directory -------------------------------------------------------------------------
def prepare_out_dir(spec: SweepSpec, out: Path, force: bool) -> set[str]:
    """Check DIR (a different sweep's results: BadInput unless ``force``), write ``sweep.toml``,
    and return the run ids already done."""
    import tomllib

    if out.exists() and not out.is_dir():
        raise BadInput(f"--out {out}: exists and is not a directory")
    copy = out / "sweep.toml"
    has_results = (out / RESULTS).exists() or (out / PARTS).is_dir()
    if copy.exists() or has_results:
        same = False
        if copy.exists():
            try:
                same = tomllib.loads(copy.read_text()) == tomllib.loads(spec.source)
            except (OSError, tomllib.TOMLDecodeError):
                same = False
        if not same:
            if not force:
                raise BadInput(f"--out {out}: holds the results of a different sweep (use --force to replace "
                               "them, or another --out)")
            for name in (RESULTS, PARTS, "logs", "sweep.toml"):
                p = out / name
                if p.is_dir():
                    shutil.rmtree(p)
                elif p.exists():
                    p.unlink()
    try:
        (out / PARTS).mkdir(parents=True, exist_ok=True)
        if not copy.exists():
            copy.write_text(spec.source)
    except OSError as exc:
        raise BadInput(f"cannot write to --out {out}: {exc.strerror or exc}") from None
    return done_run_ids(out)


def done_run_ids(out: Path) -> set[str]:
    import pyarrow.parquet as pq

    done: set[str] = set()
    for part in sorted((out / PARTS).glob("*.parquet")):
        try:
            done.update(pq.read_table(part, columns=["run_id"]).column("run_id").to_pylist())
        except Exception:  # noqa: BLE001 - a part cut short by a crash: its runs are run again
            part.unlink()
    return done


def write_part(out: Path, rows: list[dict], columns: list[str]) -> Path:
    """One finished batch: written to a temporary name, then renamed (never a half-written part)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    names = list(dict.fromkeys([*columns, *(k for r in rows for k in r)]))
    table = pa.table({k: [r.get(k) for r in rows] for k in names})  # by column: cheaper than from_pylist
    digest = hashlib.sha256("".join(r["run_id"] for r in rows).encode()).hexdigest()[:16]
    path = out / PARTS / f"{digest}.parquet"
    tmp = path.with_suffix(".tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)
    return path


def merge_parts(out: Path, columns: list[str]) -> int:
    """Merge every part into ``results.parquet`` (one row group per part, streamed); rows."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    parts = sorted((out / PARTS).glob("*.parquet"))
    if not parts:
        return 0
    schemas = [pq.read_schema(p) for p in parts]
    unified = pa.unify_schemas(schemas, promote_options="permissive")
    order = list(dict.fromkeys([*(c for c in columns if c in unified.names), *unified.names]))
    schema = pa.schema([unified.field(n) for n in order])
    tmp = out / (RESULTS + ".tmp")
    n = 0
    with pq.ParquetWriter(tmp, schema) as writer:
        for p in parts:
            t = pq.read_table(p)
            cols = [t.column(name).cast(schema.field(name).type) if name in t.column_names
                    else pa.nulls(t.num_rows, schema.field(name).type) for name in schema.names]
            writer.write_table(pa.Table.from_arrays(cols, schema=schema))
            n += t.num_rows
    os.replace(tmp, out / RESULTS)
    return n


# -- Ray ------------------------------------------------------------------------------------------
def import_ray():
    """Ray, without its ``uv run`` hook: under ``uv run`` it would start every worker through
    ``uv run`` with the working directory packaged (seconds per worker); our workers share the
    driver's environment already."""
    os.environ.setdefault("RAY_ENABLE_UV_RUN_RUNTIME_ENV", "0")
    import ray

    return ray


def check_address(address: str) -> None:
    """An unreachable ``--address`` is bad input (checked before Ray is asked: it would wait)."""
    if address == "auto" or "://" in address:
        return
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise BadInput(f"--address {address}: expected HOST:PORT (the head's `ray start --head --port`)")
    try:
        socket.create_connection((host, int(port)), timeout=3).close()
    except OSError as exc:
        raise BadInput(f"--address {address}: no Ray cluster reachable there ({exc.strerror or exc})") from None


@dataclass
class SweepSummary:
    runs: int = 0  # in the sweep
    skipped: int = 0  # already done in DIR
    ok: int = 0
    stopped_early: int = 0
    failed: int = 0
    run_steps: int = 0
    wall_s: float = 0.0
    nodes: list[str] = field(default_factory=list)
    interrupted: bool = False
    results: str = ""

    def to_json(self) -> dict:
        done = self.ok + self.stopped_early + self.failed
        return {"runs": self.runs, "done_now": done, "skipped": self.skipped, "ok": self.ok,
                "stopped_early": self.stopped_early, "failed": self.failed, "wall_s": self.wall_s,
                "run_steps_per_s": self.run_steps / self.wall_s if self.wall_s > 0 else None,
                "nodes": self.nodes, "interrupted": self.interrupted, "results": self.results}


def run_sweep(spec: SweepSpec, out: Path, *, address: str | None = None, workers: int | None = None,
              keep_logs: bool = False, force: bool = False,
              progress: Callable[[int, int], None] | None = None) -> SweepSummary:
    """Run every run of ``spec`` not yet in ``out`` on Ray; merge; return the summary.
    ``progress(done, total)`` is called as runs finish."""
    t0 = time.perf_counter()
    if address:
        check_address(address)
    if workers is not None and workers < 1:
        raise BadInput(f"--workers must be >= 1, got {workers}")
    done = prepare_out_dir(spec, out, force)
    total = len(spec)
    summary = SweepSummary(runs=total, skipped=sum(1 for r in spec.runs() if r.run_id in done) if done else 0)
    todo = total - summary.skipped
    columns = [*BASE_COLUMNS, *spec.keys]
    ray = import_ray()

    started = not ray.is_initialized()
    if started:
        if address:
            ray.init(address=address, include_dashboard=False, log_to_driver=False, configure_logging=False)
        else:
            ray.init(num_cpus=workers or os.cpu_count() or 1, include_dashboard=False, log_to_driver=False,
                     configure_logging=False, _node_ip_address="127.0.0.1")
    nodes: set[str] = set()
    pending: dict[Any, None] = {}
    try:
        cpus = int(ray.cluster_resources().get("CPU", 1))
        n_workers = max(1, min(workers or cpus, cpus))
        batch = max(1, min(MAX_BATCH, math.ceil(max(todo, 1) / (4 * n_workers))))
        # tasks submitted at once: a queue of one per worker when the cluster has no more CPUs than
        # --workers (Ray runs at most one per CPU); exactly --workers when it caps a larger cluster
        in_flight = 2 * n_workers if n_workers >= cpus else n_workers
        task = ray.remote(num_cpus=1, max_retries=0)(run_kinematic_batch)
        actors: list = []
        idle: list = []
        actor_of: dict[Any, Any] = {}
        runs_of: dict[Any, list[RunSpec]] = {}
        finished = 0
        if progress:
            progress(0, todo)
        batches = plan_batches(spec, done, batch)

        def submit(runs: list[RunSpec]) -> None:
            if runs[0].options["backend"] == "kinematic":
                ref = task.remote(runs, keep_logs)
            else:
                if not idle:
                    actors.append(ray.remote(num_cpus=1, max_restarts=0)(RobosuiteWorker).remote())
                    idle.append(actors[-1])
                actor = idle.pop()
                ref = actor.run.remote(runs[0], keep_logs)
                actor_of[ref] = actor
            pending[ref] = None
            runs_of[ref] = runs

        exhausted = False
        while True:
            while not exhausted and len(pending) < in_flight:
                nxt = next(batches, None)
                if nxt is None:
                    exhausted = True
                    break
                if nxt[0].options["backend"] != "kinematic" and not idle and len(actors) >= n_workers:
                    # every actor is busy: wait for one (the run waits at the head of the queue)
                    batches = _prepend(nxt, batches)
                    break
                submit(nxt)
            if not pending:
                break
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                pending.pop(ref)
                runs = runs_of.pop(ref)
                actor = actor_of.pop(ref, None)
                try:
                    rows, logs = ray.get(ref)
                    if actor is not None:
                        idle.append(actor)
                except Exception as exc:  # noqa: BLE001 - the worker died (killed, out of memory): failed rows
                    node = "unknown"
                    rows = [_row(r, node, error=f"the Ray worker died: {_error(exc)}") for r in runs]
                    logs = {}
                    if actor is not None:
                        actors.remove(actor)  # a dead actor is replaced on the next robosuite run
                write_part(out, rows, columns)
                for run_id, data in logs.items():
                    law = next(r["law"] for r in rows if r["run_id"] == run_id)
                    d = out / "logs" / run_id
                    d.mkdir(parents=True, exist_ok=True)
                    (d / f"{law}.mcap").write_bytes(data)
                for r in rows:
                    status = r["status"]
                    setattr(summary, status, getattr(summary, status) + 1)
                    summary.run_steps += int(r.get("steps") or 0)
                    nodes.add(str(r["node"]))
                finished += len(rows)
                if progress:
                    progress(finished, todo)
    except KeyboardInterrupt:
        summary.interrupted = True
        for ref in pending:
            try:
                ray.cancel(ref, force=True)
            except Exception:  # noqa: BLE001 - actor tasks cannot be force-cancelled
                pass
    finally:
        if started:
            ray.shutdown()
        n_rows = merge_parts(out, columns)
        summary.results = str(out / RESULTS) if n_rows else ""
        summary.nodes = sorted(nodes)
        summary.wall_s = time.perf_counter() - t0
    return summary


def _prepend(first, rest: Iterator) -> Iterator:
    yield first
    yield from rest
