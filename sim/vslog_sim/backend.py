"""What a simulator offers the experiment loop.

A backend owns the world: it moves the rig with the commanded twist for one control period
``dt`` and observes the object through the *true* cameras of the scenario. The controller never
sees the true rig; it gets :class:`vslog.step.Observation` s.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from vslog.step import Observation

#: Control period of the paper's loop: 30 Hz exactly.
DT = 1.0 / 30.0

#: The point feature of a blob: its moments centroid (the paper's) or the centre of its bounding box.
FEATURES = ("centroid", "bbox_center")


def releases_gil(backend: object) -> bool:
    """Whether the backend's step runs mostly outside the GIL (MuJoCo stepping, EGL rendering,
    OpenCV), so that the log's writer thread overlaps with it. A backend that holds the GIL
    (pure Python and numpy: the kinematic one) says ``releases_gil = False``; its log is then
    written on the loop's thread, where a writer thread would only compete for the GIL."""
    return bool(getattr(backend, "releases_gil", True))


@runtime_checkable
class Backend(Protocol):
    """What the loop needs of a simulator. A backend with joints may also offer joint-limit
    avoidance (:mod:`vslog.control.joint_limits`): ``joint_jacobian() -> J_e`` (6, n), with
    ``v_e = J_e q_dot``, and ``step(v_e, qdot_null=q2)`` adding the part of the joint velocities
    ``q2`` in the null space of ``J_e`` (the robosuite backend does)."""

    name: str
    dt: float

    def reset(self, seed: int) -> Observation:
        """Start a run: rig at its start pose, object in view.

        Args:
            seed: the run's seed (a run is deterministic for a seed).
        """

    def step(self, v_e: np.ndarray) -> Observation:
        """Apply a twist for ``dt`` seconds; observe.

        Args:
            v_e: the twist of ``F_e``, in ``F_e``, (6,).
        """

    def describe(self) -> dict:
        """Facts for the run metadata (simulator, versions, timesteps, robot, ...)."""

    def close(self) -> None:
        """Release the simulator."""
