"""The simulation: the experiment loop, the ``Backend`` protocol, the kinematic backend.

    from vslog_sim import ExperimentConfig, KinematicBackend, run_experiment
    result = run_experiment(KinematicBackend(scenario), scenario, ExperimentConfig(law="real_stereo"), [sink])

The robosuite backend (the ``vslog[sim]`` extra) is ``vslog_sim.robosuite.backend.RobosuiteBackend``,
imported on its own: importing ``vslog_sim`` loads no simulator.
"""

from .backend import Backend
from .experiment import ExperimentConfig, RunResult, run_experiment
from .kinematic import KinematicBackend

__all__ = ["Backend", "ExperimentConfig", "KinematicBackend", "RunResult", "run_experiment"]
