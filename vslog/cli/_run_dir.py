"""The run directory of ``vslog run``: one run at a time, and no log that looks finished unless it is.

- An exclusive lock (:mod:`vslog.dir_lock`, ``DIR/.vslog.lock``) for the whole run: a second
  ``vslog run`` (or a ``vslog sweep``) into the same directory exits 2 naming the process that
  holds it (the lock file keeps its pid).
- Each law is logged to ``DIR/<law>.partial.mcap`` and renamed to ``DIR/<law>.mcap`` once its
  file is closed with the summary and footer. A killed run leaves its readable partial log under
  the ``.partial.mcap`` name; an existing ``<law>.mcap`` is replaced only at that rename.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

from vslog import dir_lock
from vslog.errors import BadInput
from vslog.run_metadata import RunMetadata

LOCK_NAME = dir_lock.LOCK_NAME
PARTIAL_SUFFIX = ".partial.mcap"


def partial_path(path: Path) -> Path:
    """``DIR/<law>.mcap`` -> ``DIR/<law>.partial.mcap``: where the log is while the run goes on."""
    return path.with_name(path.name.removesuffix(".mcap") + PARTIAL_SUFFIX)


@contextlib.contextmanager
def locked(directory: Path) -> Iterator[Path]:
    """Hold the exclusive lock of a run directory (:func:`vslog.dir_lock.locked`) until the block ends.

    The lock file stays (removing it would race with a waiting run); the lock itself dies with
    the process, however it ends.

    Args:
        directory: the run directory (it must exist; the lock file is created in it).

    Raises:
        BadInput: another process holds the lock (a ``vslog run`` or a ``vslog sweep``), or the
            lock file cannot be made.
    """
    try:
        with dir_lock.locked(directory, "vslog run") as lock_path:
            yield lock_path
    except dir_lock.DirectoryInUse as exc:
        raise BadInput(f"{directory} is in use by another vslog run or sweep ({exc.holder}); "
                       "wait for it, or use another --out DIR") from None


def publish(partial: Path, final: Path) -> None:
    """Rename a closed log into place (atomic within the directory, replaces ``final``)."""
    os.replace(partial, final)


class PublishOnEnd:
    """A run sink that forwards to an MCAP writer and, once its ``end`` has closed the file, renames it.

    A live sink failing after it does not leave a finished log under the partial name.
    """

    def __init__(self, sink, final: Path) -> None:
        """Forward to ``sink``, publish to ``final``.

        Args:
            sink: the MCAP writer of the partial log (its ``path``).
            final: where the log is renamed to.
        """
        self.sink, self.final = sink, final

    def begin(self, metadata: RunMetadata) -> None:
        self.sink.begin(metadata)

    def write_step(self, step, obs) -> None:
        self.sink.write_step(step, obs)

    def event(self, sim_time: float, level: str, message: str) -> None:
        self.sink.event(sim_time, level, message)

    def end(self, summary: dict) -> None:
        self.sink.end(summary)
        publish(self.sink.path, self.final)
