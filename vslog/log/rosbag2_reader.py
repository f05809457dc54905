"""``open_bag``: a ROS 2 recording (a rosbag2 directory, or its ``.mcap`` / ``.db3`` file) opened
for reading with ``rosbags``, for ``vslog info`` and ``vslog import``. Every way a bag cannot be
opened is one :class:`vslog.errors.BadInput` line naming it: a path that is not a regular file or
a directory of them (a FIFO would block the open), a ``metadata.yaml`` that is not YAML or holds
a ``message_count`` that is not a count, a storage file that is not a bag."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from vslog.errors import BadInput
from vslog.tomlfile import regular_file_problem

#: The largest ``metadata.yaml`` opened (bytes): a few hundred bytes per topic and per storage file.
MAX_METADATA_BYTES = 16 << 20


def one_line(exc: BaseException) -> str:
    """``Type: message`` of an exception on one line (YAML errors quote the file over several)."""
    return f"{type(exc).__name__}: {' '.join(str(exc).split())}"


def _check_files(path: Path) -> None:
    """A bag is a regular file, or a directory whose files (what ``rosbags`` may open) are regular."""
    try:
        st = path.stat()
    except OSError as exc:
        raise BadInput(f"{path}: cannot read the bag ({exc.strerror or exc})") from None
    if not path.is_dir():
        problem = regular_file_problem(st.st_mode)
        if problem is not None:
            raise BadInput(f"{path}: {problem}, not a bag")
        return
    try:
        entries = list(os.scandir(path))
        for entry in entries:
            problem = regular_file_problem(entry.stat().st_mode) if not entry.is_dir() else None
            if problem is not None:
                raise BadInput(f"{path}: {entry.name} is {problem}, not a file of a bag")
    except OSError as exc:
        raise BadInput(f"{path}: cannot read the bag ({exc.strerror or exc})") from None
    meta = path / "metadata.yaml"
    if meta.is_file() and meta.stat().st_size > MAX_METADATA_BYTES:
        raise BadInput(f"{meta}: more than {MAX_METADATA_BYTES >> 20} MiB, not a bag's metadata")


def _is_count(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool) and x >= 0


def open_bag(path: str | os.PathLike) -> Any:
    """An open ``rosbags.rosbag2.Reader`` of ``path`` (close it); BadInput when it cannot be read."""
    from rosbags.rosbag2 import Reader

    path = Path(path)
    if not path.exists():
        raise BadInput(f"{path}: no such bag (a rosbag2 directory or its .mcap file)")
    _check_files(path)
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:  # rosbags raises ReaderError, but also KeyError/ValueError on garbage
        raise BadInput(f"{path}: cannot read the bag ({one_line(exc)})") from None
    # metadata.yaml is taken as written: a count that is not a number would fail later, in a sum
    bad = [(c.topic, c.msgcount) for c in reader.connections if not _is_count(c.msgcount)]
    if not bad and not _is_count(reader.message_count):
        bad = [("the bag", reader.message_count)]
    if bad:
        reader.close()
        topic, count = bad[0]
        raise BadInput(f"{path}: metadata.yaml gives {topic} a message_count of {count!r}, not a count of messages")
    return reader
