"""A local sweep's workers: processes of this machine, fed over pipes (no network socket).

A :class:`concurrent.futures.ProcessPoolExecutor`, one process per worker, forked by
multiprocessing's fork server (started once, with a batch's imports loaded once: :data:`PRELOAD`;
a fresh pool after a break starts in milliseconds; the server talks to the driver over a
Unix-domain socket in a private temporary directory). Each worker keeps what it builds from
batch to batch (a robosuite run's environment,
:func:`vslog_sim.sweep_tasks.execute`). A worker that dies (killed, out of memory) breaks the
whole pool: every batch in it is reported lost, and a fresh pool is started. Which batch killed
it is not known then, so the losses are not attributable (the driver runs those batches again
one at a time). Each worker process ignores SIGINT (the driver decides what stops), runs numpy
on one thread (one core each, as Ray's workers do) and ends itself as soon as the driver's
process is gone (a killed driver leaves nothing running).

This module is the workers' entry point and imports nothing heavy (no Ray); numpy is loaded by
the fork server, which starts with ``OMP_NUM_THREADS=1`` (unless the caller set it).
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import signal
import threading
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from multiprocessing.connection import Connection

from .sweep_executor import Batch, ClusterLost, Outcome

#: Fresh pools tried after a break before the machinery counts as broken.
START_ATTEMPTS = 2


#: What the fork server imports once, for every worker it forks: a batch's body and its imports.
PRELOAD = ["vslog_sim.sweep_tasks", "vslog_sim.kinematic_batch", "vslog_analysis"]


def init_worker(driver_alive: Connection) -> None:
    """Each worker process's initializer (see the module's docstring). ``driver_alive``: the
    read end of a pipe whose only write end the driver holds: it reads the end of the pipe when
    the driver's process is gone, however it ended."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        with contextlib.suppress(EOFError, OSError):
            while True:
                driver_alive.recv_bytes()  # nothing is ever sent: this returns only at the end
        os._exit(1)  # the driver died: nothing waits for this worker's results

    threading.Thread(target=watch, name="vslog-driver-watch", daemon=True).start()


@contextlib.contextmanager
def _environment(**values: str) -> Iterator[None]:
    """``os.environ`` with ``values`` within the block (what a process started there inherits)."""
    old = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _describe(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}".replace("\n", " ")[:500]


class LocalPool:
    """Batches on ``workers`` worker processes of this machine."""

    attributable = False

    def __init__(self, workers: int, keep_logs: bool = False) -> None:
        self.workers = workers
        self.in_flight = 2 * workers  # a queue of one batch per worker: none waits for the driver
        self.keep_logs = keep_logs
        self.restarts = 0
        self._ctx = multiprocessing.get_context("forkserver")
        self._ctx.set_forkserver_preload(PRELOAD)
        # the workers' end of the driver's life (the fork server is no watch: every worker it forks
        # keeps it alive)
        self._alive_r, self._alive_w = self._ctx.Pipe(duplex=False)
        self._futures: dict[Future, Batch] = {}
        self._stranded: list[Batch] = []  # batches a broken pool refused
        self._broken: BaseException | None = None
        self._failed: ClusterLost | None = None  # no worker can start: raised by the next wait
        self._pool = self._new_pool()

    def _new_pool(self) -> ProcessPoolExecutor:
        """A pool with its workers starting (each submit spawns one: no batch waits for a start)."""
        pool = ProcessPoolExecutor(self.workers, mp_context=self._ctx, initializer=init_worker,
                                   initargs=(self._alive_r,))
        # the fork server starts with the first worker and loads numpy once for all: on one thread
        with _environment(OMP_NUM_THREADS=os.environ.get("OMP_NUM_THREADS", "1")):
            for _ in range(self.workers):
                pool.submit(os.getpid)
        return pool

    def can_take(self, batch: Batch) -> bool:
        return True

    def submit(self, batch: Batch) -> None:
        from .sweep_tasks import execute

        if self._failed is not None:  # no pool any more: the next wait says so
            self._stranded.append(batch)
            return
        try:
            self._futures[self._pool.submit(execute, batch.runs, self.keep_logs)] = batch
        except BrokenProcessPool as exc:  # a worker died since the last wait: reported by the next
            self._stranded.append(batch)
            self._broken = exc

    def pending(self) -> int:
        return len(self._futures) + len(self._stranded)

    def wait(self) -> list[Outcome]:
        if self._failed is not None:
            raise self._failed
        outcomes: list[Outcome] = []
        lost, broken = self._stranded, self._broken
        self._stranded, self._broken = [], None
        if broken is None:
            done, _ = wait(list(self._futures), return_when=FIRST_COMPLETED)
        else:
            done, _ = wait(list(self._futures))
        while done:
            for f in done:
                batch = self._futures.pop(f)
                exc = f.exception()
                if exc is None:
                    rows, logs = f.result()
                    outcomes.append(Outcome(batch, rows, logs))
                elif isinstance(exc, BrokenProcessPool):
                    broken = exc
                    lost.append(batch)
                else:  # the body itself raised (it records every run's own error): not a run's result
                    outcomes.append(Outcome(batch, lost=_describe(exc)))
            # a broken pool fails every batch in it, at once: collect them all before starting anew
            done = wait(list(self._futures))[0] if broken is not None and self._futures else set()
        if broken is not None:
            why = f"a worker process died ({_describe(broken)})"
            outcomes += [Outcome(b, lost=why, attributable=len(lost) == 1) for b in lost]
            try:
                self._restart()
            except ClusterLost as exc:  # the rows that came with the break are still stored
                self._failed = exc
        return outcomes

    def _restart(self) -> None:
        """A fresh pool, checked with a trivial task (ClusterLost if none can start)."""
        self._pool.shutdown(wait=True, cancel_futures=True)
        self.restarts += 1
        for _ in range(START_ATTEMPTS):
            self._pool = self._new_pool()
            try:
                self._pool.submit(os.getpid).result()
                return
            except BrokenProcessPool as exc:
                self._pool.shutdown(wait=True)
                why = _describe(exc)
        raise ClusterLost(f"no local worker process can start ({why})")

    def close(self, cancel: bool) -> None:
        """End the workers. They hold nothing the driver still needs (every result it waits for
        has come, or ``cancel`` drops it), so they are terminated rather than asked to finish:
        a worker still starting, or a robosuite worker's renderer, then costs no time. (The
        standard library has no public way to end a pool's processes before Python 3.14.)"""
        for proc in list((getattr(self._pool, "_processes", None) or {}).values()):
            proc.terminate()
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._futures.clear()
        self._stranded.clear()
        self._alive_r.close()
        self._alive_w.close()
