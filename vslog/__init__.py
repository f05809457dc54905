"""vslog: record-and-replay analysis toolkit for stereo visual servoing."""

__version__ = "0.1.0"


def __getattr__(name: str):
    # vslog.read_runs without loading the log reader for every ``import vslog``
    if name == "read_runs":
        from .log.runs import read_runs

        return read_runs
    raise AttributeError(f"module 'vslog' has no attribute {name!r}")
