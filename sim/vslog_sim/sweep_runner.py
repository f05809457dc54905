"""Run a sweep and write one table: ``DIR/results.parquet``, one row per run.

The driver plans batches (runs sharing a controller, :func:`plan_batches`), hands them to an
executor and stores each finished batch at once as a part (:mod:`vslog_sim.sweep_store`):

* without ``address``: worker processes of this machine (:class:`vslog_sim.sweep_pool.LocalPool`),
  which open no socket;
* with ``address``: a Ray cluster (:class:`vslog_sim.sweep_ray.RayCluster`), token-authenticated.

What a run does is in :mod:`vslog_sim.sweep_tasks`; its row does not depend on the executor.

A row is a run's own result: ``ok``, ``stopped_early``, or ``failed`` when the run raised. A batch
the machinery lost (its worker died, its node went away) has no result: it is run again, each run
at most :data:`MAX_ATTEMPTS` times by its own doing (a local batch alone, so that a death is
known to be its own; a batch that kills its worker again is run one run at a time, to find the
run that does); a run given up is not recorded, and a rerun tries it again. When the executor
cannot go on, or the machinery loses batch after batch with none finishing, the sweep stops at
once. Every way of ending (done, interrupted, stopped, a full disk) merges the finished parts.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from vslog.errors import InvalidValue
from vslog.outputs import write_error
from vslog.sweep.spec import RunSpec, SweepSpec

from .sweep_executor import Batch, ClusterLost, Executor, Outcome
from .sweep_tasks import BASE_COLUMNS

if TYPE_CHECKING:
    import numpy as np

#: Runs per kinematic batch (memory ~ 60 kB per run of 600 steps while it runs).
MAX_BATCH = 256
#: Unfinished kinematic batches held at once while a sweep is expanded.
MAX_OPEN = 64
#: Times a run may be lost by its own doing (its worker died under it) before it is given up.
MAX_ATTEMPTS = 3
#: Batches lost in a row, none finishing, that stop the sweep: the machinery is broken, not a run
#: (the bound leaves room for every batch in flight to be lost and retried, and one run's retries).
LOSSES_PER_BATCH_IN_FLIGHT = 3
LOSSES_FLOOR = 10


# -- planning -------------------------------------------------------------------------------------
def _controller_key(spec: RunSpec) -> str:
    o = {k: v for k, v in spec.options.items() if k not in ("seed", "feature_noise")}
    nominal = spec.scenario.get("nominal", spec.scenario.get("camera"))  # a stereo rig's, or a camera list
    return repr((sorted(o.items()), json.dumps(nominal, sort_keys=True)))


def batch_size(todo: int, workers: int) -> int:
    """Runs per kinematic batch: four batches per worker (the last ones spread the end over the
    workers), at most :data:`MAX_BATCH`."""
    return max(1, min(MAX_BATCH, math.ceil(max(todo, 1) / (4 * workers))))


def plan_batches(spec: SweepSpec, done, batch_size: int) -> Iterator[list[RunSpec]]:
    """The runs not yet done (``done``: their indices, any order; they are not expanded), in
    batches sharing a controller, lazily: at most ``MAX_OPEN`` unfinished batches are held (a
    sweep over a controller option, e.g. random gains, would otherwise keep one open batch per
    run); the oldest is sent out when one more is needed."""
    open_: dict[str, list[RunSpec]] = {}
    for run in spec.runs(skip=done):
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


# -- the summary ----------------------------------------------------------------------------------
@dataclass
class SweepSummary:
    runs: int = 0  # in the sweep
    skipped: int = 0  # already done in DIR
    ok: int = 0
    stopped_early: int = 0
    failed: int = 0
    lost: int = 0  # given up: their worker died MAX_ATTEMPTS times under them (not recorded)
    retries: int = 0  # batches run again after the machinery lost them
    run_steps: int = 0
    wall_s: float = 0.0
    nodes: list[str] = field(default_factory=list)
    interrupted: bool = False
    stopped: str | None = None  # why the sweep stopped before its end (the cluster, the disk)
    lost_runs: list[str] = field(default_factory=list)  # "run INDEX (RUN_ID): why", of each run lost
    results: str = ""

    def to_json(self) -> dict:
        done = self.ok + self.stopped_early + self.failed
        return {"runs": self.runs, "done_now": done, "skipped": self.skipped, "ok": self.ok,
                "stopped_early": self.stopped_early, "failed": self.failed, "lost": self.lost,
                "retries": self.retries, "wall_s": self.wall_s,
                "run_steps_per_s": self.run_steps / self.wall_s if self.wall_s > 0 else None,
                "nodes": self.nodes, "interrupted": self.interrupted, "stopped": self.stopped,
                "results": self.results}


# -- the driver -----------------------------------------------------------------------------------
def run_sweep(spec: SweepSpec, out: Path, *, address: str | None = None, workers: int | None = None,
              keep_logs: bool = False, force: bool = False,
              progress: Callable[[int, int], None] | None = None) -> SweepSummary:
    """Run every run of ``spec`` not yet in ``out``; merge; return the summary.

    Args:
        spec: the sweep.
        out: its directory (created; one sweep at a time: :class:`vslog.dir_lock.DirectoryInUse`).
        address: a Ray cluster to join; None: worker processes of this machine.
        workers: at most this many batches at once (default: every CPU this process may use,
            or the cluster's).
        keep_logs: also keep each run's MCAP log in ``out/logs/<run_id>/``.
        force: replace the results of another sweep in ``out``
            (:class:`vslog_sim.sweep_store.DifferentSweep` otherwise).
        progress: ``progress(done, total)``, called as runs finish.
    """
    from vslog.dir_lock import locked

    from . import sweep_store as store

    t0 = time.perf_counter()
    if workers is not None and workers < 1:
        raise InvalidValue("workers", f"must be >= 1, got {workers}")
    # the workers first: a cluster that cannot be joined is refused before anything is written,
    # and local workers start while the driver reads what is done
    executor: Executor
    if address:
        from .sweep_ray import RayCluster

        executor = RayCluster(address, workers, keep_logs)
    else:
        from .sweep_pool import LocalPool

        executor = LocalPool(workers or _local_cpus(), keep_logs)
    with contextlib.ExitStack() as stack:
        try:
            store.make_out_dir(out)
            stack.enter_context(locked(out, "vslog sweep"))
            done = store.prepare_out_dir(spec, out, force)
        except BaseException:
            executor.close(cancel=True)
            raise
        summary = SweepSummary(runs=len(spec), skipped=len(done))
        columns = [*BASE_COLUMNS, *spec.keys]
        nodes: set[str] = set()
        cancel = False
        try:
            _drive(spec, out, done, executor, summary, columns, nodes, progress)
        except KeyboardInterrupt:
            summary.interrupted = cancel = True
        except (ClusterLost, _StoreFailed) as exc:
            summary.stopped = str(exc)
            cancel = True
        finally:
            try:
                executor.close(cancel)
            finally:
                try:
                    n_rows = store.merge_parts(out, columns)
                except OSError as exc:
                    n_rows = 0
                    unmerged = f"the finished rows are in {out / store.PARTS}, not merged"
                    summary.stopped = (f"{summary.stopped}; {unmerged}" if summary.stopped
                                       else f"{write_error(out / store.RESULTS, exc)}: {unmerged}")
                else:
                    if summary.stopped:
                        summary.stopped += f"; the finished rows are merged into {out / store.RESULTS}"
                summary.results = str(out / store.RESULTS) if n_rows else ""
                summary.nodes = sorted(nodes)
                summary.wall_s = time.perf_counter() - t0
    return summary


class _StoreFailed(RuntimeError):
    """A finished batch could not be stored (a full disk): the sweep stops."""


def _local_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def _drive(spec: SweepSpec, out: Path, done: np.ndarray, executor: Executor, summary: SweepSummary,
           columns: list[str], nodes: set[str], progress: Callable[[int, int], None] | None) -> None:
    """Submit, wait, store, retry, until every batch has ended (see the module's docstring)."""
    from . import sweep_store as store

    todo = summary.runs - summary.skipped
    plan = (Batch(runs) for runs in plan_batches(spec, done, batch_size(todo, executor.workers)))
    retry: deque[Batch] = deque()  # lost batches, run again before anything new
    held: Batch | None = None  # the next new batch, waiting for a free worker
    losses = 0  # lost in a row, none finishing
    why = ""  # the last loss
    limit = max(LOSSES_FLOOR, LOSSES_PER_BATCH_IN_FLIGHT * executor.in_flight)
    finished = 0
    writer = False  # the parts' writer loaded
    if progress:
        progress(0, todo)
    while True:
        held = _submit(executor, retry, plan, held)
        if not executor.pending():
            break
        if not writer:
            store.load_writer()  # while the first batches run
            writer = True
        again: list[Batch] = []
        for outcome in executor.wait():
            if outcome.rows is None:
                losses += 1
                why = outcome.lost or why
                again += _after_loss(outcome, summary)
                continue
            losses = 0
            _store(out, outcome.rows, outcome.logs, columns, summary, nodes)
            finished += len(outcome.rows)
            if progress:
                progress(finished, todo)
        if losses >= limit:
            raise ClusterLost(f"{losses} batches lost in a row, none finished: the machinery is failing, "
                              f"not the runs ({why})")
        retry.extendleft(reversed(again))
        summary.retries += len(again)


def _submit(executor: Executor, retry: deque[Batch], plan: Iterator[Batch], held: Batch | None) -> Batch | None:
    """Hand batches to the executor while it has room: lost ones first (a suspect alone when
    losses are not attributable), then new ones from ``plan``. Returns the new batch held back
    (no worker can take it yet), or None."""
    while executor.pending() < executor.in_flight:
        if retry:
            if not executor.attributable and executor.pending():
                break  # a suspect runs alone: then a death is its own
            if not executor.can_take(retry[0]):
                break
            executor.submit(retry.popleft())
            if not executor.attributable:
                break
            continue
        if held is None:
            held = next(plan, None)
            if held is None:
                break
        if not executor.can_take(held):
            break
        executor.submit(held)
        held = None
    return held


def _store(out: Path, rows: list[dict], logs: dict[str, bytes], columns: list[str], summary: SweepSummary,
           nodes: set[str]) -> None:
    """Store a finished batch as a part (its rows and its kept logs) and count its runs in
    ``summary`` and its nodes in ``nodes``; a failed write stops the sweep (:class:`_StoreFailed`)."""
    from . import sweep_store as store

    try:
        store.write_part(out, rows, columns)
        store.write_logs(out, rows, logs)
    except OSError as exc:
        raise _StoreFailed(str(write_error(out / store.PARTS, exc))) from None
    for r in rows:
        status = r["status"]
        setattr(summary, status, getattr(summary, status) + 1)
        summary.run_steps += int(r.get("steps") or 0)
        nodes.add(str(r["node"]))


def _after_loss(outcome: Outcome, summary: SweepSummary) -> list[Batch]:
    """What to run again of a lost batch: all of it (not its own loss, or not yet often), its runs
    one by one (lost too often: find the run that kills its worker), or nothing (a run lost too
    often: given up, not recorded)."""
    batch = outcome.batch
    if not outcome.attributable:
        return [batch]
    batch.attempts += 1
    if batch.attempts < MAX_ATTEMPTS:
        return [batch]
    if len(batch.runs) > 1:
        return [Batch([run]) for run in batch.runs]
    run = batch.runs[0]
    summary.lost += 1
    summary.lost_runs.append(f"run {run.index} ({run.run_id}): {outcome.lost}")
    return []
