"""The run log: every step of a run in one MCAP file that Foxglove and Rerun open as-is.

    from vslog.log import McapSink, read_run, LogError
    sink = McapSink("runs/real_stereo.mcap", image_every=1, image_format="jpeg")   # a RunSink
    run = read_run("runs/real_stereo.mcap")
    run.arrays["v_cmd"]          # (n, 6), one array per ServoStep field
    run.image("l", 0)            # RGB frame, decoded on demand

The format (topics, schemas, fields, units, frames) is documented in ``docs/log-format.md``.
"""

from .errors import LogError, RunExists
from .info import inspect
from .reader import EncodedImage, RunLog, decode_steps, read_run
from .schemas import (
    CALIBRATION_TOPICS,
    CALIBRATION_TRUE_TOPICS,
    EVENTS_TOPIC,
    IMAGE_TOPICS,
    RUN_METADATA,
    STEP_TOPIC,
    SUMMARY_METADATA,
    TF_TOPIC,
)
from .writer import IMAGE_FORMATS, McapSink, step_message

__all__ = [
    "CALIBRATION_TOPICS", "CALIBRATION_TRUE_TOPICS", "EVENTS_TOPIC", "IMAGE_FORMATS", "IMAGE_TOPICS",
    "RUN_METADATA", "STEP_TOPIC", "SUMMARY_METADATA", "TF_TOPIC", "EncodedImage", "LogError", "McapSink",
    "RunExists", "RunLog", "decode_steps", "inspect", "read_run", "step_message",
]
