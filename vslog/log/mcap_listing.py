"""``list_recording``: what any MCAP file or rosbag2 directory holds (topics, schemas, message
counts, time range): what ``vslog info`` prints for a file that is not a vslog run log."""

from __future__ import annotations

import os
from pathlib import Path

from vslog.errors import BadInput

from .schemas import STEP_TOPIC


def list_recording(path: str | os.PathLike) -> dict:
    """A JSON-able listing of an MCAP file (read with the ``mcap`` library) or a rosbag2 directory
    (read with ``rosbags``); BadInput when it cannot be read. ``vslog_log`` says whether it has
    ``/servo/step`` (then ``vslog.log.inspect_log`` describes it fully)."""
    path = Path(path)
    if not path.exists():
        raise BadInput(f"{path}: no such file")
    topics, extra = _rosbag2(path) if path.is_dir() else _mcap(path)
    t0 = [t["first_ns"] for t in topics if t["first_ns"] is not None]
    t1 = [t["last_ns"] for t in topics if t["last_ns"] is not None]
    start, end = (min(t0), max(t1)) if t0 and t1 else (extra.pop("start_ns", None), extra.pop("end_ns", None))
    extra.pop("start_ns", None), extra.pop("end_ns", None)
    for t in topics:
        t.pop("first_ns"), t.pop("last_ns")
    return {"path": str(path), "vslog_log": any(t["topic"] == STEP_TOPIC for t in topics), **extra,
            "messages": sum(t["messages"] for t in topics),
            "start_time_ns": start, "end_time_ns": end,
            "duration_s": (end - start) / 1e9 if start is not None and end is not None else None,
            "topics": topics}


def _mcap(path: Path) -> tuple[list[dict], dict]:
    from mcap.reader import make_reader

    from .reader import open_mcap, scan
    from .rosbag2_reader import one_line

    # the structure and the summary CRC first, as every reader of run logs checks them: the mcap
    # library reads the summary as it is, and one flipped bit there renames a topic
    f, size = open_mcap(path)  # a regular MCAP file (a FIFO is refused, not opened)
    with f:
        scan(path, f, size, check_data_crc=False)
    try:
        with open(path, "rb") as f:
            reader = make_reader(f)
            header = reader.get_header()
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:  # no summary: count by reading
                counts: dict[int, int] = {}
                first: dict[int, int] = {}
                last: dict[int, int] = {}
                schemas, channels = {}, {}
                for schema, channel, message in reader.iter_messages(log_time_order=False):
                    channels[channel.id] = channel
                    if schema is not None:
                        schemas[schema.id] = schema
                    counts[channel.id] = counts.get(channel.id, 0) + 1
                    first[channel.id] = min(first.get(channel.id, message.log_time), message.log_time)
                    last[channel.id] = max(last.get(channel.id, message.log_time), message.log_time)
                meta_names: list[str] = []
            else:
                schemas, channels = summary.schemas, summary.channels
                counts = dict(summary.statistics.channel_message_counts)
                first, last = {}, {}
                meta_names = sorted({m.name for m in summary.metadata_indexes})
                start, end = summary.statistics.message_start_time, summary.statistics.message_end_time
    except Exception as exc:  # the mcap library raises its own errors, struct.error, ... on garbage
        raise BadInput(f"{path}: not a readable MCAP file ({one_line(exc)})") from None
    topics = []
    for cid, ch in sorted(channels.items()):
        s = schemas.get(ch.schema_id)
        topics.append({"topic": ch.topic, "schema": s.name if s else "", "schema_encoding": s.encoding if s else "",
                       "encoding": ch.message_encoding, "messages": int(counts.get(cid, 0)),
                       "first_ns": first.get(cid), "last_ns": last.get(cid)})
    extra = {"kind": "mcap", "size_bytes": path.stat().st_size, "profile": header.profile, "library": header.library,
             "metadata": meta_names}
    if summary is not None and summary.statistics is not None:
        extra |= {"start_ns": start, "end_ns": end}
    return topics, extra


def _rosbag2(path: Path) -> tuple[list[dict], dict]:
    from .rosbag2_reader import one_line, open_bag

    reader = open_bag(path)
    try:
        topics = [{"topic": t, "schema": info.msgtype or "", "schema_encoding": "ros2msg", "encoding": "cdr",
                   "messages": int(info.msgcount), "first_ns": None, "last_ns": None}
                  for t, info in sorted(reader.topics.items())]
        extra = {"kind": "rosbag2", "size_bytes": sum(p.stat().st_size for p in path.rglob("*") if p.is_file()),
                 "ros_distro": reader.ros_distro, "start_ns": reader.start_time if reader.message_count else None,
                 "end_ns": reader.end_time if reader.message_count else None}
    except Exception as exc:  # rosbags raises ReaderError, but also KeyError/ValueError on garbage
        raise BadInput(f"{path}: cannot read the bag ({one_line(exc)})") from None
    finally:
        reader.close()
    return topics, extra
