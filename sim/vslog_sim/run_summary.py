"""The end-of-run summary, accumulated step by step: memory stays flat however long the run.

Per phase, over its valid steps: the final feature error ``s - s*`` (px), its RMS over the
phase, the mean ``|W_z|`` of the commanded twist (the roll rate) and its mean over the last 100
valid steps, under the report's names for the same numbers (``vslog_analysis.summary``).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from vslog.defaults import LAST_N_STEPS
from vslog.run_metadata import RunMetadata
from vslog.step import Observation, Phase, ServoStep


@dataclass
class _PhaseStats:
    steps: int = 0
    last_error: np.ndarray | None = None  # s - s* of the last valid step
    sum_abs_wz: float = 0.0
    sum_sq_error: float = 0.0
    n_error: int = 0
    last_wz: deque = field(default_factory=lambda: deque(maxlen=LAST_N_STEPS))

    def add(self, step: ServoStep) -> None:
        err = step.s - step.s_star  # a few microseconds a step: this runs in the control loop
        wz = abs(float(step.v_cmd[5]))
        self.steps += 1
        self.last_error = err
        self.sum_abs_wz += wz
        self.sum_sq_error += float(err @ err)
        self.n_error += err.size
        self.last_wz.append(wz)

    def to_dict(self) -> dict:
        assert self.last_error is not None  # a phase is recorded from its first valid step on
        return {"steps": self.steps, "final_error_px": np.asarray(self.last_error, dtype=float).tolist(),
                "roll_rate_rad_s_mean_abs": self.sum_abs_wz / self.steps,
                "roll_rate_rad_s_last_100": float(np.mean(self.last_wz)),
                "error_px_rms": float(np.sqrt(self.sum_sq_error / self.n_error))}


class SummarySink:
    """A :class:`vslog.sink.RunSink` that keeps only what the summary needs (O(1) memory)."""

    def __init__(self) -> None:
        self.steps = 0
        self._phases: dict[Phase, _PhaseStats] = {}

    def begin(self, metadata: RunMetadata) -> None:
        pass

    def write_step(self, step: ServoStep, obs: Observation | None = None) -> None:
        self.steps += 1
        if step.valid:
            self._phases.setdefault(Phase(step.phase), _PhaseStats()).add(step)

    def event(self, sim_time: float, level: str, message: str) -> None:
        pass

    def end(self, summary: dict) -> None:
        pass

    def summary(self, wall_s: float, dt: float) -> dict:
        """``{"steps", "wall_s", "real_time_factor", <phase>: {...}}``; ``wall_s`` the time the
        steps took (the real-time factor is their simulated time over it)."""
        out: dict = {"steps": self.steps, "wall_s": wall_s,
                     "real_time_factor": (self.steps * dt / wall_s) if wall_s > 0 else float("inf")}
        for phase in Phase:
            if phase in self._phases:
                out[phase.label] = self._phases[phase].to_dict()
        return out


def summarize(steps: list[ServoStep], wall_s: float, dt: float) -> dict:
    """The summary of a list of steps (what :class:`SummarySink` gives for them)."""
    acc = SummarySink()
    for s in steps:
        acc.write_step(s)
    return acc.summary(wall_s, dt)
