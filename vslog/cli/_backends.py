"""The simulators ``vslog run`` and ``vslog bench`` can drive, by name; robosuite is imported
only when asked for, and without the ``sim`` extra it is one line of bad input."""

from __future__ import annotations

import importlib.util

from vslog.errors import BadInput

BACKENDS = ("robosuite", "kinematic")
#: What the robosuite backend needs beyond the base install (the ``vslog[sim]`` extra).
SIM_EXTRA_MODULES = ("robosuite", "mujoco")


def require_backend(name: str) -> None:
    """BadInput when the backend's packages are not installed (checked before anything is written)."""
    if name == "robosuite" and any(importlib.util.find_spec(m) is None for m in SIM_EXTRA_MODULES):
        raise BadInput("--backend robosuite needs the sim extra: pip install 'vslog[sim]'")


def make_backend(name: str, scenario, feature_noise_px: float = 0.0, render: bool = True, target=None,
                 feature: str = "centroid", period: float | None = None, e_T_object=None,
                 integration: str = "exact"):
    """The backend by name.

    Args:
        name: one of ``BACKENDS``.
        scenario: the run's scenario.
        feature_noise_px: the standard deviation of the pixel noise on every feature (kinematic).
        render: render the cameras (robosuite; False: features from projecting the true points).
        target: the markers (:mod:`vslog.target`; None: the one object point).
        feature: the blob's point feature (``centroid`` or ``bbox_center``).
        period: the control period, s (kinematic; None: 1/30 s).
        e_T_object: the object's start pose in ``F_e``, 4x4 (None: the scenario's start point).
        integration: the kinematic backend's (``exact`` or ``first_order``).

    Raises:
        BadInput: the backend's packages are not installed.
    """
    require_backend(name)
    if name == "kinematic":
        from vslog_sim.backend import DT
        from vslog_sim.kinematic import KinematicBackend

        return KinematicBackend(scenario, feature_noise_px=feature_noise_px, target=target, feature=feature,
                                dt=DT if period is None else period, e_T_object=e_T_object,
                                integration=integration)
    from vslog_sim.robosuite.backend import RobosuiteBackend

    if e_T_object is not None:
        return RobosuiteBackend(scenario, render=render, target=target, feature=feature, e_T_object=e_T_object)
    return RobosuiteBackend(scenario, render=render, target=target, feature=feature)
