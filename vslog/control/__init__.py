"""Control laws (paper section 3): real stereo, stacked mono and IBVS as one hybrid task function
for rigs of 1-4 cameras, the gain (constant or ViSP's adaptive one), the secondary task, and the
registry that names every law, built-in or plug-in (:mod:`vslog.control.registry`)."""

from .contract import LawFailed, check_command, probe_law
from .gain import AdaptiveGain, parse_gain
from .law import (
    DepthSource,
    IbvsLaw,
    InteractionAt,
    RealStereoLaw,
    ServoCommand,
    ServoLaw,
    StackedMonoLaw,
    depth_option,
    depth_value,
)
from .registry import BUILTIN_LAWS, ENTRY_POINT_GROUP, LawRef, law_names, make_law, resolve_law
from .secondary import OrbitTask

#: The built-in laws by name (as :data:`vslog.control.registry.BUILTIN_LAWS`).
LAWS = BUILTIN_LAWS

__all__ = ["BUILTIN_LAWS", "ENTRY_POINT_GROUP", "LAWS", "AdaptiveGain", "DepthSource", "IbvsLaw", "InteractionAt",
           "LawFailed", "LawRef", "OrbitTask", "RealStereoLaw", "ServoCommand", "ServoLaw", "StackedMonoLaw",
           "check_command", "depth_option", "depth_value", "law_names", "make_law", "parse_gain", "probe_law",
           "resolve_law"]
