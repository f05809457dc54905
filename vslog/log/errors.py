"""Errors of the run log. Both are :class:`vslog.errors.BadInput`: the CLI prints one line, exit 2."""

from __future__ import annotations

from vslog.errors import BadInput, OutputExists


class LogError(BadInput):
    """A file that cannot be read as a run log: missing, empty, not MCAP, corrupt (CRC errors,
    lengths that disagree with the file, duplicate or out-of-order steps, damaged metadata: the
    message names the byte offset), or no ``/servo/step`` messages. (A truncated file, from a
    crashed run, is *not* an error: :func:`vslog.log.read_run` reads what is there and says
    so in ``completeness``.)"""


class RunExists(OutputExists):
    """The log file exists and overwriting it was not asked for (``force=True``)."""


class LogWriteError(BadInput):
    """The log cannot be written: no space left on the device, no permission, ... The message
    names the file."""
