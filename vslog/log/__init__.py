"""The run log: every step of a run in one MCAP file that Foxglove and Rerun open as-is.

    from vslog.log import McapSink, read_run, LogError
    sink = McapSink("runs/real_stereo.mcap", image_every=1, image_format="jpeg")   # a RunSink
    run = read_run("runs/real_stereo.mcap")   # LogError for a corrupt file, naming the byte
    run.completeness             # "complete" | "truncated" | "stopped_early" (run.stopped_reason: why)
    run.arrays["v_cmd"]          # (n, 6), one array per ServoStep field
    run.image("l", 0)            # RGB frame, decoded on demand

The format (topics, schemas, fields, units, frames) and the verdicts are documented in
``docs/log-format.md``. Inside: ``_records`` (the MCAP record layout), ``_lane_writer`` and
``writer`` (writing), ``messages`` (the protobuf messages), ``_scanner``, ``_chunk_reader``,
``step_decoding`` and ``reader`` (reading), ``info`` (``vslog info``).
"""

from .errors import LogError, LogWriteError, RunExists
from .info import inspect_log
from .messages import step_message
from .reader import COMPLETENESS, EncodedImage, RunLog, read_run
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
from .step_decoding import decode_steps
from .writer import IMAGE_FORMATS, McapSink

__all__ = [
    "CALIBRATION_TOPICS", "CALIBRATION_TRUE_TOPICS", "COMPLETENESS", "EVENTS_TOPIC", "IMAGE_FORMATS",
    "IMAGE_TOPICS", "RUN_METADATA", "STEP_TOPIC", "SUMMARY_METADATA", "TF_TOPIC", "EncodedImage", "LogError",
    "LogWriteError", "McapSink", "RunExists", "RunLog", "decode_steps", "inspect_log", "read_run", "step_message",
]
