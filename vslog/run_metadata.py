"""``RunMetadata``: the shape of the ``vslog.run`` metadata record, what a run's sinks are given
(:meth:`vslog.sink.RunSink.begin`) and what the log writer stores, key by key as
docs/log-format.md describes it.

Every key is optional to the type: what a run holds depends on who wrote it (``vslog run``,
one's own loop, ``vslog import``, ``vslog replay``); every one of them gives ``law``, and the
log writer adds ``versions`` and ``log``. The records whose keys depend on the backend, the
rig or the law (``backend``, ``scenario``, the rigs, ``config``, ``controller``, ``target``,
``experiment``, ``law_plugin``) are JSON objects; the ones vslog alone writes are typed here.
"""

from __future__ import annotations

from typing import Any, TypedDict

__all__ = ["ImportedCamera", "ImportedFrames", "ImportedRecord", "LogSettings", "ReplayRecord", "RunMetadata"]


class LogSettings(TypedDict):
    """``log``: the writer's settings (:class:`vslog.log.McapSink`)."""

    format_version: int
    image_every: int
    image_format: str
    jpeg_quality: int
    chunk_size: int
    flush_interval_s: float


class ImportedCamera(TypedDict):
    """One camera's frames in ``imported.frames.cameras``: read, dropped unmatched, skipped."""

    frames: int
    dropped: int
    undecodable: int


class ImportedFrames(TypedDict, total=False):
    """``imported.frames``: what ``vslog import`` kept of a recording's frames and topics.

    A stereo pair's (``[left]``/``[right]``) per side: ``left_frames`` ... ``undecodable_right``,
    ``pairs_used``, ``pairs_before_first_twist``; a camera list's (``[[camera]]``): ``cameras``
    (name -> :class:`ImportedCamera`), ``sets_used``, ``sets_before_first_twist``; both: the
    robot's topics' counts."""

    left_frames: int
    right_frames: int
    pairs_used: int
    left_dropped: int
    right_dropped: int
    pairs_before_first_twist: int
    undecodable_left: int
    undecodable_right: int
    cameras: dict[str, ImportedCamera]
    sets_used: int
    sets_before_first_twist: int
    twists: int
    measured_twists: int
    joint_states: int


class _ImportedRequired(TypedDict):
    source_bag: str
    topics: dict[str, str]  # role -> topic
    ground_truth: bool
    frames: ImportedFrames
    frame_period_s: float | None
    first_pair_stamp_ns: int  # the ROS stamp of sim time 0
    blob_hsv: dict[str, int]
    blob_min_area: float


# (NotRequired is not seen through this module's postponed annotations by Python 3.11's TypedDict:
# the optional keys are in a total=False subclass, as ReplayRecord's)
class ImportedRecord(_ImportedRequired, total=False):
    """``imported``: where an imported run comes from (a ROS 2 recording, :mod:`vslog.ros`)."""

    markers_hsv: list[dict[str, int]]  # a target of k > 1 markers: each one's HSV box


class _ReplayRequired(TypedDict):
    source: str  # the source log's absolute path
    source_sha256: str
    source_law: str
    source_imported: bool
    closed_loop: bool
    overridden: list[str]  # the law options given instead of the log's


class ReplayRecord(_ReplayRequired, total=False):
    """``replay``: the source of a replayed run (:mod:`vslog.replay`); ``source_imported_record``,
    the source's ``imported`` record, only when the source was imported."""

    source_imported_record: dict[str, Any]


class RunMetadata(TypedDict, total=False):
    """The ``vslog.run`` metadata record (docs/log-format.md, "Metadata records")."""

    law: str  # the law's name
    seed: int | None
    vslog_version: str
    backend: dict[str, Any]  # name, and the backend's facts
    scenario: dict[str, Any]  # name, ...
    nominal_rig: dict[str, Any]  # Rig.to_dict()
    true_rig: dict[str, Any]
    config: dict[str, Any]  # gains, steps, s_star, dt, interaction, depth, secondary task, ...
    controller: dict[str, Any]  # ServoLaw.describe()
    experiment: dict[str, Any]  # vslog run --experiment: the experiment file's record
    target: dict[str, Any]  # a target other than the one-point "point"
    law_plugin: dict[str, Any]  # a law that is not built in: LawRef.metadata()
    imported: ImportedRecord
    replay: ReplayRecord
    command_line: list[str]
    python: str  # the interpreter's version
    numpy: str
    versions: dict[str, str]  # package -> version, added by the writer when not given
    log: LogSettings  # added by the writer
