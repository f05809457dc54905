"""What the sweep's driver asks of whatever runs its batches (worker processes of this machine,
a Ray cluster), and what it gets back.

An executor takes :class:`Batch` es and reports an :class:`Outcome` for each: its rows, or that
the machinery lost it (the worker died under it, the node went away): then the batch has no
result, and the driver runs it again. :class:`ClusterLost`: the executor cannot run anything
any more; the sweep stops.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    from vslog.sweep.spec import RunSpec


@dataclass(eq=False)
class Batch:
    """Runs sent out together; ``attempts``: how often a worker died under it, by its own doing
    as far as the executor can tell."""

    runs: list[RunSpec]
    attempts: int = 0


@dataclass
class Outcome:
    """A batch's end: ``rows`` (and its runs' ``logs``), or ``lost`` saying how the machinery
    lost it. ``attributable``: the loss is this batch's own (it ran alone, or the executor knows
    which worker ran it); otherwise the batch merely shared a pool with the one that died."""

    batch: Batch
    rows: list[dict] | None = None
    logs: dict[str, bytes] = field(default_factory=dict)
    lost: str | None = None
    attributable: bool = True


class ClusterLost(RuntimeError):
    """The executor cannot go on (the cluster is gone, no worker process can start)."""


class Executor(Protocol):
    #: batches run at once
    workers: int
    #: batches submitted at once
    in_flight: int
    #: whether a loss is always attributable to its batch (else the driver runs suspects alone)
    attributable: bool

    def can_take(self, batch: Batch) -> bool:
        """Whether ``batch`` can be submitted now (a robosuite run may wait for a free worker)."""
        ...

    def submit(self, batch: Batch) -> None: ...

    def pending(self) -> int:
        """Batches submitted and not yet reported."""
        ...

    def wait(self) -> list[Outcome]:
        """Block until at least one submitted batch ends; their outcomes (ClusterLost: none will)."""
        ...

    def close(self, cancel: bool) -> None:
        """Release the workers; ``cancel``: stop what is still running (its batches are dropped)."""
        ...
