"""A sweep on an existing Ray cluster (``address``): kinematic batches as Ray tasks, robosuite runs
on one long-lived Ray actor per worker (its MuJoCo environment reused while the world stays the
same).

The Ray driver is a child process of the sweep's (:class:`RayCluster` talks to it over a pipe):
Ray ends a driver whose raylet dies (at once, in C++, skipping every ``finally``), and the sweep
must outlive that to merge its rows and say what happened. The child's Ray output goes to
standard error, never to the sweep's standard output (its ``--json`` summary); it ignores
SIGINT (the sweep decides what stops) and ends when the sweep's process does.

The cluster must use token authentication (``RAY_AUTH_MODE=token``, Ray's default since 2.61:
whoever reaches a cluster's ports with its token can run code on it); the token is Ray's own
(``RAY_AUTH_TOKEN``, the file ``RAY_AUTH_TOKEN_PATH`` names, or ``~/.ray/auth_token``).
Each task's loss (a worker or node that died, any error out of the task body) is its own:
Ray says which task it was. A cluster with no CPU left, or one that stops answering, is lost.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import queue
import signal
import socket
import sys
import tempfile
import threading
from collections.abc import Iterator
from typing import Any

from vslog.errors import BadInput, InvalidValue

from .sweep_executor import Batch, ClusterLost, Outcome

#: How long the reachability check of ``address`` waits for the TCP handshake (s).
CONNECT_TIMEOUT_S = 3.0
#: How long the Ray driver process waits on its tasks before it looks for new batches (s).
POLL_S = 0.05
#: How long closing waits for the Ray driver process to end before it is killed (s).
CLOSE_WAIT_S = 60.0


def import_ray():
    """Ray, without its ``uv run`` hook: under ``uv run`` it would start every worker through
    ``uv run`` with the working directory packaged (seconds per worker); our workers share the
    driver's environment already."""
    os.environ.setdefault("RAY_ENABLE_UV_RUN_RUNTIME_ENV", "0")
    import ray

    return ray


def check_address(address: str) -> None:
    """``HOST:PORT`` (a head's GCS, ``ray start --head --port``), ``ray://HOST:PORT`` (a Ray
    Client server) or ``auto``; an unreachable one is refused at once (Ray itself would retry
    for half a minute)."""
    if address == "auto":
        return
    hostport = address.removeprefix("ray://")
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit() or "://" in hostport:
        raise InvalidValue("address", f"{address}: expected HOST:PORT (the head's `ray start --head --port`) "
                           "or ray://HOST:PORT")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise InvalidValue("address", f"{address}: no Ray cluster reachable there "
                           f"({exc.strerror or exc or type(exc).__name__})") from None


def require_token_auth() -> None:
    """State token authentication for this process's Ray (``RAY_AUTH_MODE=token``); a process
    told ``RAY_AUTH_MODE=disabled`` is refused: a cluster without it runs code for anyone who
    reaches its ports."""
    mode = os.environ.get("RAY_AUTH_MODE", "token")
    if mode != "token":
        raise BadInput(f"RAY_AUTH_MODE={mode}: a sweep joins only a Ray cluster with token authentication "
                       "(RAY_AUTH_MODE=token on every node and here; docs/sweeps.md)")
    os.environ["RAY_AUTH_MODE"] = "token"


@contextlib.contextmanager
def _stderr_held() -> Iterator[None]:
    """Hold what is written to file descriptor 2 within the block (Ray's C++ core writes its
    warnings there while it connects): shown after it if the block succeeds, dropped if it
    raises (a refused join is then one line saying why)."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        ok = False
        try:
            yield
            ok = True
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            if ok:
                held.seek(0)
                sys.stderr.write(held.read().decode("utf-8", "replace"))
                sys.stderr.flush()


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    return (text[0] if text else type(exc).__name__)[:300]


def _robosuite(runs: list) -> bool:
    return runs[0].options["backend"] != "kinematic"


class _RayDriver:
    """The Ray side, in the driver process: batches in by id, their outcomes out."""

    def __init__(self, address: str, workers: int | None, keep_logs: bool) -> None:
        ray = self.ray = import_ray()
        self.keep_logs = keep_logs
        self.started = not ray.is_initialized()
        if self.started:
            sigterm = signal.getsignal(signal.SIGTERM)
            try:
                with _stderr_held():
                    ray.init(address=address, include_dashboard=False, log_to_driver=False, configure_logging=False)
            except ray.exceptions.AuthenticationError:
                raise InvalidValue("address", f"{address}: the cluster refused this machine's Ray token (or it has "
                                   "none): put the head's `ray get-auth-token` in ~/.ray/auth_token, or in "
                                   "RAY_AUTH_TOKEN (docs/sweeps.md)") from None
            except Exception as exc:  # noqa: BLE001 - Ray raises many types for a cluster it cannot join
                raise InvalidValue("address", f"{address}: cannot join the Ray cluster there "
                                   f"({type(exc).__name__}: {_first_line(exc)})") from None
            finally:
                # ray.init makes SIGTERM exit the process at once: keep the process's own handling
                if sigterm is not None:
                    signal.signal(signal.SIGTERM, sigterm)
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.workers = max(1, min(workers or cpus, cpus))
        # a queue of one per worker when the cluster has no more CPUs than `workers` (Ray runs at
        # most one per CPU); exactly `workers` when that caps a larger cluster
        self.in_flight = 2 * self.workers if self.workers >= cpus else self.workers
        from .sweep_tasks import RobosuiteWorker, execute

        self._task = ray.remote(num_cpus=1, max_retries=0)(execute)
        self._actor_class = ray.remote(num_cpus=1, max_restarts=0)(RobosuiteWorker)
        self._actors: list = []
        self._idle: list = []
        self._actor_of: dict[Any, Any] = {}
        self._pending: dict[Any, int] = {}

    def submit(self, key: int, runs: list) -> None:
        if not _robosuite(runs):
            ref = self._task.remote(runs, self.keep_logs)
        else:  # the sweep sends no more robosuite runs at once than there are workers
            if not self._idle:
                self._actors.append(self._actor_class.remote())
                self._idle.append(self._actors[-1])
            actor = self._idle.pop()
            ref = actor.run.remote(runs[0], self.keep_logs)
            self._actor_of[ref] = actor
        self._pending[ref] = key

    def wait(self, timeout: float) -> tuple[list[tuple[int, list[dict] | None, dict[str, bytes], str | None]],
                                            str | None]:
        """The batches ended within ``timeout``, as (key, rows, logs, why lost), and why the
        cluster is lost (None: it is not)."""
        ray = self.ray
        if not self._pending:
            return [], None
        try:
            ready, _ = ray.wait(list(self._pending), num_returns=1, timeout=timeout)
        except Exception as exc:  # noqa: BLE001 - the driver lost its cluster
            return [], f"the Ray cluster stopped answering ({type(exc).__name__}: {_first_line(exc)})"
        ended: list[tuple[int, list[dict] | None, dict[str, bytes], str | None]] = []
        for ref in ready:
            key = self._pending.pop(ref)
            actor = self._actor_of.pop(ref, None)
            try:
                rows, logs = ray.get(ref)
            except Exception as exc:  # noqa: BLE001 - a worker or node died, or the body raised: no result
                ended.append((key, None, {}, f"{type(exc).__name__}: {_first_line(exc)}"))
                if actor is not None:
                    self._actors.remove(actor)  # a new actor takes the next robosuite run
                    with contextlib.suppress(Exception):
                        ray.kill(actor)
                continue
            if actor is not None:
                self._idle.append(actor)
            ended.append((key, rows, logs, None))
        if any(e[3] for e in ended):
            try:
                if ray.cluster_resources().get("CPU", 0) <= 0:
                    return ended, "the Ray cluster has no CPU left (its nodes died)"
            except Exception as exc:  # noqa: BLE001
                return ended, f"the Ray cluster stopped answering ({type(exc).__name__}: {_first_line(exc)})"
        return ended, None

    def close(self, cancel: bool) -> None:
        ray = self.ray
        if cancel:
            for ref in self._pending:
                with contextlib.suppress(Exception):
                    ray.cancel(ref, force=ref not in self._actor_of)  # actor tasks cannot be force-cancelled
        self._pending.clear()
        if self.started:
            with contextlib.suppress(Exception):  # a cluster already gone
                ray.shutdown()


def _driver_main(conn, address: str, workers: int | None, keep_logs: bool) -> None:
    """The Ray driver process: ``("ready", workers, in_flight)`` or ``("refused", problem)``, then
    ``("ended", [(key, rows, logs, lost), ...])`` as batches end, or ``("lost", why)``; it takes
    ``("submit", key, runs)`` and ``("close", cancel)`` (an end of the pipe: the sweep is gone)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.dup2(2, 1)  # Ray's prints (a dead raylet's last words) to stderr, not into the sweep's stdout
    try:
        driver = _RayDriver(address, workers, keep_logs)
    except InvalidValue as exc:
        conn.send(("refused", exc.problem))
        return
    conn.send(("ready", driver.workers, driver.in_flight))
    commands: queue.Queue = queue.Queue()

    def read() -> None:
        while True:
            try:
                msg = conn.recv()
            except (EOFError, OSError):
                msg = ("close", True)
            commands.put(msg)
            if msg[0] == "close":
                return

    threading.Thread(target=read, name="vslog-ray-commands", daemon=True).start()
    cancel = True
    try:
        while True:
            try:
                msg = commands.get(timeout=POLL_S) if not driver._pending else commands.get_nowait()
            except queue.Empty:
                msg = None
            if msg is not None and msg[0] == "close":
                cancel = msg[1]
                break
            if msg is not None:
                driver.submit(msg[1], msg[2])
                continue
            ended, lost = driver.wait(POLL_S)
            if ended:
                conn.send(("ended", ended))
            if lost:  # after the rows that came with it
                conn.send(("lost", lost))
                break
    except (BrokenPipeError, EOFError):  # the sweep is gone
        pass
    finally:
        driver.close(cancel)


class RayCluster:
    """Batches on the Ray cluster at ``address`` (``workers``: at most that many at once), through
    a Ray driver process of its own (see the module's docstring)."""

    attributable = True

    def __init__(self, address: str, workers: int | None, keep_logs: bool = False) -> None:
        check_address(address)
        require_token_auth()
        import_ray()  # the uv hook's switch, in the environment the driver process inherits
        ctx = multiprocessing.get_context("spawn")
        self._conn, theirs = ctx.Pipe()
        self._proc = ctx.Process(target=_driver_main, args=(theirs, address, workers, keep_logs),
                                 name="vslog-ray-driver")
        self._proc.start()
        theirs.close()
        msg = self._recv()
        if msg is None or msg[0] != "ready":
            self._proc.join()
            raise InvalidValue("address", msg[1] if msg is not None else
                               f"{address}: the Ray driver process ended while joining (exit code "
                               f"{self._proc.exitcode})")
        self.workers, self.in_flight = msg[1], msg[2]
        self._batches: dict[int, Batch] = {}
        self._keys = iter(range(1 << 62))

    def _recv(self):
        try:
            return self._conn.recv()
        except (EOFError, OSError):
            return None

    def can_take(self, batch: Batch) -> bool:
        if not _robosuite(batch.runs):
            return True
        return sum(_robosuite(b.runs) for b in self._batches.values()) < self.workers

    def submit(self, batch: Batch) -> None:
        key = next(self._keys)
        self._batches[key] = batch
        try:
            self._conn.send(("submit", key, batch.runs))
        except OSError:  # the driver process is gone: the next wait says so
            pass

    def pending(self) -> int:
        return len(self._batches)

    def wait(self) -> list[Outcome]:
        msg = self._recv()
        if msg is None:
            self._proc.join(CLOSE_WAIT_S)
            raise ClusterLost(f"the Ray driver process ended (exit code {self._proc.exitcode}): the cluster went "
                              "away under it (Ray ends a driver whose raylet died)")
        if msg[0] == "lost":
            raise ClusterLost(msg[1])
        return [Outcome(self._batches.pop(key), rows, logs, lost) for key, rows, logs, lost in msg[1]]

    def close(self, cancel: bool) -> None:
        with contextlib.suppress(OSError):
            self._conn.send(("close", cancel))
        self._proc.join(CLOSE_WAIT_S)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join()
        self._conn.close()
        self._batches.clear()
