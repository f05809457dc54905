"""One writer per output directory: an exclusive lock (``flock``) on ``DIR/.vslog.lock``.

``vslog run`` and ``vslog sweep`` hold it for as long as they write into their directory; a
second one into the same directory is refused (:class:`DirectoryInUse`, naming the process that
holds it: the lock file keeps its pid and command). The lock file stays after the lock is
released (removing it would race with a process waiting for it); the lock itself dies with its
process, however that ends.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Iterator
from pathlib import Path

from .errors import BadInput

LOCK_NAME = ".vslog.lock"


class DirectoryInUse(BadInput):
    """Another process holds the directory's lock; ``holder`` says which (``"pid 123, vslog sweep"``)."""

    def __init__(self, directory: Path, holder: str) -> None:
        super().__init__(f"{directory} is in use by another process ({holder})")
        self.directory, self.holder = directory, holder


def holder_of(lock_path: Path) -> str:
    """Who holds the lock, as its file says: ``"pid 123, vslog sweep"`` (``"pid unknown"``)."""
    try:
        pid, _, what = lock_path.read_text(encoding="ascii").strip().partition(" ")
    except (OSError, UnicodeDecodeError):
        pid, what = "", ""
    if not pid.isdigit():
        return "pid unknown"
    return f"pid {pid}, {what}" if what else f"pid {pid}"


@contextlib.contextmanager
def locked(directory: Path, what: str) -> Iterator[Path]:
    """Hold the exclusive lock of ``directory`` (which must exist) until the block ends.

    Args:
        directory: the output directory.
        what: who holds it, written into the lock file for the next process's message
            (``"vslog sweep"``).

    Raises:
        DirectoryInUse: another process holds the lock.
        BadInput: the lock file cannot be created.
    """
    lock_path = directory / LOCK_NAME
    try:
        # not inheritable (Python's default): a child process never keeps the lock alive
        fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise BadInput(f"cannot lock {directory}: {exc.strerror or exc}") from None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise DirectoryInUse(directory, holder_of(lock_path)) from None
        with contextlib.suppress(OSError):  # the pid is a courtesy to the next process: a full disk may refuse it
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()} {what}\n".encode("ascii", "replace"))
        yield lock_path
    finally:
        os.close(fd)  # releases the lock
