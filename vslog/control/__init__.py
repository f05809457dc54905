"""Control laws (paper section 3): real stereo, stacked mono and IBVS as one hybrid task function
for rigs of 1-4 cameras, the gain (constant or ViSP's adaptive one), the secondary task."""

from .gain import AdaptiveGain, parse_gain
from .law import (
    LAWS,
    DepthSource,
    IbvsLaw,
    InteractionAt,
    RealStereoLaw,
    ServoCommand,
    ServoLaw,
    StackedMonoLaw,
    depth_option,
    depth_value,
    make_law,
)
from .secondary import OrbitTask

__all__ = ["LAWS", "AdaptiveGain", "DepthSource", "IbvsLaw", "InteractionAt", "OrbitTask", "RealStereoLaw",
           "ServoCommand", "ServoLaw", "StackedMonoLaw", "depth_option", "depth_value", "make_law", "parse_gain"]
