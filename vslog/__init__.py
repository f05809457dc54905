"""vslog: record-and-replay analysis toolkit for stereo visual servoing."""

__version__ = "0.1.0"
