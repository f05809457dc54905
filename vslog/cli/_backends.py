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


def make_backend(name: str, scenario, feature_noise_px: float = 0.0, render: bool = True):
    """The backend by name (``BACKENDS``)."""
    require_backend(name)
    if name == "kinematic":
        from vslog_sim.kinematic import KinematicBackend

        return KinematicBackend(scenario, feature_noise_px=feature_noise_px)
    from vslog_sim.robosuite.backend import RobosuiteBackend

    return RobosuiteBackend(scenario, render=render)
