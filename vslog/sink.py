"""Where a run's steps go: the MCAP log, the live Rerun stream, or memory (tests, summaries).

The experiment loop calls ``begin`` once with the run metadata (a
:class:`vslog.run_metadata.RunMetadata`), ``write_step`` at every iteration with the
controller's record and the backend's observation, ``event`` for phase changes and lost
features, and ``end`` with the run summary.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Protocol, runtime_checkable

from .run_metadata import RunMetadata
from .step import Observation, ServoStep


@runtime_checkable
class RunSink(Protocol):
    def begin(self, metadata: RunMetadata) -> None: ...

    def write_step(self, step: ServoStep, obs: Observation) -> None: ...

    def event(self, sim_time: float, level: str, message: str) -> None: ...

    def end(self, summary: dict) -> None: ...


@dataclass
class Event:
    sim_time: float
    level: str  # "info", "warning", "error"
    message: str


@dataclass
class MemorySink:
    """Keeps the whole run in memory (without images unless asked)."""

    keep_images: bool = False
    metadata: RunMetadata = field(default_factory=RunMetadata)
    steps: list[ServoStep] = field(default_factory=list)
    observations: list[Observation] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    summary: dict = field(default_factory=dict)

    def begin(self, metadata: RunMetadata) -> None:
        self.metadata = metadata

    def write_step(self, step: ServoStep, obs: Observation) -> None:
        self.steps.append(step)
        if not self.keep_images and obs.images is not None:
            # a fresh encoded-image cache too: the sinks' JPEG bytes must not pile up in memory
            obs = replace(obs, images=None, _encoded={})
        self.observations.append(obs)

    def event(self, sim_time: float, level: str, message: str) -> None:
        self.events.append(Event(sim_time, level, message))

    def end(self, summary: dict) -> None:
        self.summary = summary
