"""Control laws (paper section 3): real stereo and stacked mono as one hybrid task function."""

from .law import LAWS, DepthSource, InteractionAt, RealStereoLaw, ServoCommand, ServoLaw, StackedMonoLaw, make_law
from .secondary import OrbitTask

__all__ = ["LAWS", "DepthSource", "InteractionAt", "OrbitTask", "RealStereoLaw", "ServoCommand", "ServoLaw",
           "StackedMonoLaw", "make_law"]
