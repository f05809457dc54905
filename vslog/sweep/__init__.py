"""Sweeps: many runs of the experiment over calibration errors and run options (``vslog sweep``).

This package parses, expands and writes sweep files; the runs are executed by ``vslog_sim.sweep_runner``.
"""

from .spec import LAWS, RUN_OPTIONS, Axis, RandomParam, RunSpec, SweepSpec, load_sweep, parse_sweep, sweep_text

__all__ = ["LAWS", "RUN_OPTIONS", "Axis", "RandomParam", "RunSpec", "SweepSpec", "load_sweep", "parse_sweep",
           "sweep_text"]
