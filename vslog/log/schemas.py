"""Topics, schemas and message builders of the run log (see ``docs/log-format.md``)."""

from __future__ import annotations

from typing import Any

from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from google.protobuf.descriptor import FileDescriptor
from google.protobuf.descriptor_pb2 import FileDescriptorSet

from .proto.vslog import servo_step_pb2

ServoStepMsg = servo_step_pb2.ServoStep
ServoStepColumns = servo_step_pb2.ServoStepColumns

STEP_TOPIC = "/servo/step"
TF_TOPIC = "/tf"
EVENTS_TOPIC = "/events"
CAMERAS = ("l", "r")
CAMERA_NAMES = {"l": "left", "r": "right"}
IMAGE_TOPICS = {c: f"/camera/{CAMERA_NAMES[c]}/image" for c in CAMERAS}
CALIBRATION_TOPICS = {c: f"/camera/{CAMERA_NAMES[c]}/calibration" for c in CAMERAS}
CALIBRATION_TRUE_TOPICS = {c: f"/camera/{CAMERA_NAMES[c]}/calibration_true" for c in CAMERAS}

#: the frame tree on /tf: child -> parent (a frame whose parent is not logged hangs from the world).
#: "l", "r" (a stereo rig) or "c0".."c3" (other rigs) are the true camera poses; "<frame>_nominal"
#: the poses the controller assumed.
RIG_FRAMES = ("l", "r", "c0", "c1", "c2", "c3")
FRAME_PARENTS = {"base": "world", "flange": "base", "e": "world", "l": "e", "r": "e", "object": "world",
                 "l_nominal": "e", "r_nominal": "e",
                 **{f: "e" for c in RIG_FRAMES[2:] for f in (c, f"{c}_nominal")}}
NOMINAL_FRAMES = {c: f"{c}_nominal" for c in RIG_FRAMES}
FRAMES = ("base", "flange", "e", "l", "r", "object")


def image_topic(name: str) -> str:
    """The image topic of the camera named ``name`` (``left``, ``right``, or a rig's camera name)."""
    return f"/camera/{name}/image"


def calibration_topic(name: str, true: bool = False) -> str:
    return f"/camera/{name}/calibration{'_true' if true else ''}"


def rig_cameras(rig: Any) -> tuple[tuple[str, str], ...]:
    """``(frame id, name)`` of each camera of a rig, in order: ``(("l", "left"), ("r", "right"))``
    for a stereo rig (and for a log without one)."""
    if rig is None:
        return tuple((c, CAMERA_NAMES[c]) for c in CAMERAS)
    return tuple(zip(rig.frame_ids, rig.names, strict=True))

RUN_METADATA = "vslog.run"
SUMMARY_METADATA = "vslog.summary"
PROFILE = ""  # no ROS profile: plain protobuf
FORMAT_VERSION = 1

LOG_LEVELS = {"debug": Log.DEBUG, "info": Log.INFO, "warning": Log.WARNING, "warn": Log.WARNING,
              "error": Log.ERROR, "fatal": Log.FATAL}
LEVEL_NAMES = {Log.UNKNOWN: "unknown", Log.DEBUG: "debug", Log.INFO: "info", Log.WARNING: "warning",
               Log.ERROR: "error", Log.FATAL: "fatal"}


def file_descriptor_set(message_class: Any) -> bytes:
    """The serialized FileDescriptorSet of a message class with all its dependencies, as MCAP's
    protobuf schema encoding wants it."""
    fds = FileDescriptorSet()
    seen: set[str] = set()

    def add(fd: FileDescriptor) -> None:
        for dep in fd.dependencies:
            if dep.name not in seen:
                seen.add(dep.name)
                add(dep)
        fd.CopyToProto(fds.file.add())

    add(message_class.DESCRIPTOR.file)
    return fds.SerializeToString()


__all__ = [
    "CALIBRATION_TOPICS", "CALIBRATION_TRUE_TOPICS", "CAMERAS", "EVENTS_TOPIC", "FRAMES", "FRAME_PARENTS",
    "IMAGE_TOPICS", "NOMINAL_FRAMES", "RIG_FRAMES", "RUN_METADATA", "STEP_TOPIC", "SUMMARY_METADATA", "TF_TOPIC",
    "CameraCalibration", "CompressedImage", "FrameTransforms", "Log", "RawImage", "ServoStepColumns", "ServoStepMsg",
    "calibration_topic", "file_descriptor_set", "image_topic", "rig_cameras",
]
