"""vslog: record-and-replay analysis toolkit for stereo visual servoing.

What a user needs, at the top level (imported when first used: ``import vslog`` loads nothing
else):

    from vslog import StereoRig, ServoLaw, RealStereoLaw, McapSink, read_run, loop_metadata, loop_step
    rig = StereoRig()                                   # the paper's nominal rig
    law = RealStereoLaw(rig, (40.0, 0.0, -40.0, 0.0))   # or your own ServoLaw subclass (docs/laws.md)
    run = read_run("runs/real_stereo.mcap")             # every step as arrays, the metadata, the images

The simulation is ``vslog_sim`` (``ExperimentConfig``, ``run_experiment``, ``KinematicBackend``),
the analysis ``vslog_analysis`` (``analyze``, ``report_json``); docs/python-api.md.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: name -> the module that defines it
_EXPORTS = {
    "StereoRig": "vslog.model", "PinholeCamera": "vslog.model",
    "ServoLaw": "vslog.control", "RealStereoLaw": "vslog.control", "StackedMonoLaw": "vslog.control",
    "ServoCommand": "vslog.control", "OrbitTask": "vslog.control", "make_law": "vslog.control",
    "resolve_law": "vslog.control",
    "Observation": "vslog.step", "ServoStep": "vslog.step", "BlobStats": "vslog.step", "Phase": "vslog.step",
    "RunSink": "vslog.sink", "MemorySink": "vslog.sink", "RunMetadata": "vslog.run_metadata",
    "Scenario": "vslog.scenario", "load_scenario": "vslog.scenario",
    "McapSink": "vslog.log", "read_run": "vslog.log", "RunLog": "vslog.log",
    "loop_metadata": "vslog.loop", "loop_step": "vslog.loop",
    "replay_run": "vslog.replay", "read_runs": "vslog.log.runs",
}

__all__ = ["BlobStats", "McapSink", "MemorySink", "Observation", "OrbitTask", "Phase", "PinholeCamera",
           "RealStereoLaw", "RunLog", "RunMetadata", "RunSink", "Scenario", "ServoCommand", "ServoLaw", "ServoStep",
           "StackedMonoLaw", "StereoRig", "__version__", "load_scenario", "loop_metadata", "loop_step", "make_law",
           "read_run", "read_runs", "replay_run", "resolve_law"]

if TYPE_CHECKING:
    from .control import (
        OrbitTask,
        RealStereoLaw,
        ServoCommand,
        ServoLaw,
        StackedMonoLaw,
        make_law,
        resolve_law,
    )
    from .log import McapSink, RunLog, read_run
    from .log.runs import read_runs
    from .loop import loop_metadata, loop_step
    from .model import PinholeCamera, StereoRig
    from .replay import replay_run
    from .run_metadata import RunMetadata
    from .scenario import Scenario, load_scenario
    from .sink import MemorySink, RunSink
    from .step import BlobStats, Observation, Phase, ServoStep


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'vslog' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # once
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
