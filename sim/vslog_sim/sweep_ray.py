"""A sweep on an existing Ray cluster (``address``): kinematic batches as Ray tasks, robosuite runs
on one long-lived Ray actor per worker (its MuJoCo environment reused while the world stays the
same).

The cluster must use token authentication (``RAY_AUTH_MODE=token``, Ray's default since 2.61:
whoever reaches a cluster's ports with its token can run code on it); the token is Ray's own
(``RAY_AUTH_TOKEN``, the file ``RAY_AUTH_TOKEN_PATH`` names, or ``~/.ray/auth_token``).
Each task's loss (a worker or node that died, any error out of the task body) is its own:
Ray says which task it was. A cluster with no CPU left, or one that stops answering, is lost.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import sys
import tempfile
from collections.abc import Iterator
from typing import Any

from vslog.errors import BadInput, InvalidValue

from .sweep_executor import Batch, ClusterLost, Outcome

#: How long the reachability check of ``address`` waits for the TCP handshake (s).
CONNECT_TIMEOUT_S = 3.0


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


class RayCluster:
    """Batches on the Ray cluster at ``address`` (``workers``: at most that many at once)."""

    attributable = True

    def __init__(self, address: str, workers: int | None, keep_logs: bool = False) -> None:
        check_address(address)
        require_token_auth()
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
                # ray.init makes SIGTERM exit the process at once: keep the caller's handling
                # (vslog sweep: like Ctrl-C, the finished rows merged)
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
        self._pending: dict[Any, Batch] = {}

    def _robosuite(self, batch: Batch) -> bool:
        return batch.runs[0].options["backend"] != "kinematic"

    def can_take(self, batch: Batch) -> bool:
        return not self._robosuite(batch) or bool(self._idle) or len(self._actors) < self.workers

    def submit(self, batch: Batch) -> None:
        if not self._robosuite(batch):
            ref = self._task.remote(batch.runs, self.keep_logs)
        else:
            if not self._idle:
                self._actors.append(self._actor_class.remote())
                self._idle.append(self._actors[-1])
            actor = self._idle.pop()
            ref = actor.run.remote(batch.runs[0], self.keep_logs)
            self._actor_of[ref] = actor
        self._pending[ref] = batch

    def pending(self) -> int:
        return len(self._pending)

    def wait(self) -> list[Outcome]:
        ray = self.ray
        try:
            ready, _ = ray.wait(list(self._pending), num_returns=1)
        except Exception as exc:  # noqa: BLE001 - the driver lost its cluster
            raise ClusterLost(f"the Ray cluster stopped answering ({type(exc).__name__}: {_first_line(exc)})") from None
        outcomes: list[Outcome] = []
        for ref in ready:
            batch = self._pending.pop(ref)
            actor = self._actor_of.pop(ref, None)
            try:
                rows, logs = ray.get(ref)
            except Exception as exc:  # noqa: BLE001 - a worker or node died, or the body raised: no result
                outcomes.append(Outcome(batch, lost=f"{type(exc).__name__}: {_first_line(exc)}"))
                if actor is not None:
                    self._actors.remove(actor)  # a new actor takes the next robosuite run
                    try:
                        ray.kill(actor)
                    except Exception:  # noqa: BLE001 - already dead
                        pass
                continue
            if actor is not None:
                self._idle.append(actor)
            outcomes.append(Outcome(batch, rows, logs))
        if any(o.lost for o in outcomes):
            try:
                cpus = ray.cluster_resources().get("CPU", 0)
            except Exception as exc:  # noqa: BLE001
                raise ClusterLost(f"the Ray cluster stopped answering ({type(exc).__name__}: "
                                  f"{_first_line(exc)})") from None
            if cpus <= 0:
                raise ClusterLost("the Ray cluster has no CPU left (its nodes died)")
        return outcomes

    def close(self, cancel: bool) -> None:
        ray = self.ray
        if cancel:
            for ref in self._pending:
                try:
                    ray.cancel(ref, force=ref not in self._actor_of)  # actor tasks cannot be force-cancelled
                except Exception:  # noqa: BLE001
                    pass
        self._pending.clear()
        if self.started:
            try:
                ray.shutdown()
            except Exception:  # noqa: BLE001 - a cluster already gone
                pass
