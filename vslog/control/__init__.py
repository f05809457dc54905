"""Control laws (paper section 3): real stereo and stacked mono as one hybrid task function,
and the registry that names every law, built-in or plug-in (:mod:`vslog.control.registry`)."""

from .contract import LawFailed, check_command, probe_law
from .law import DepthSource, InteractionAt, RealStereoLaw, ServoCommand, ServoLaw, StackedMonoLaw
from .registry import BUILTIN_LAWS, ENTRY_POINT_GROUP, LawRef, law_names, make_law, resolve_law
from .secondary import OrbitTask

#: The built-in laws by name (as :data:`vslog.control.registry.BUILTIN_LAWS`).
LAWS = BUILTIN_LAWS

__all__ = ["BUILTIN_LAWS", "ENTRY_POINT_GROUP", "LAWS", "DepthSource", "InteractionAt", "LawFailed", "LawRef",
           "OrbitTask", "RealStereoLaw", "ServoCommand", "ServoLaw", "StackedMonoLaw", "check_command", "law_names",
           "make_law", "probe_law", "resolve_law"]
