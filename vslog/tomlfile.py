"""Reading the files a user hands vslog (scenarios, rules, tolerances, topics, sweeps, targets,
report JSON): every way a file can be unusable (missing, not a regular file, larger than any such
file can reasonably be, unreadable, not UTF-8, not TOML, nested beyond reason) is one
:class:`vslog.errors.BadInput` line naming the file, never a traceback, a hang or a read until
memory runs out.

Only a regular file is opened: a FIFO would block the open (and the read) until some other
process writes, a device such as ``/dev/zero`` never ends. :func:`regular_file_problem` is that
check for the readers of other files (run logs, bags).
"""

from __future__ import annotations

import json
import os
import stat
import tomllib
from pathlib import Path
from typing import Any

from .errors import BadInput

#: The largest text input read whole (bytes): 1 MiB, about a hundred times the largest file
#: vslog ships (the paper's rules, 9 KB).
MAX_TEXT_BYTES = 1 << 20

_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def regular_file_problem(mode: int) -> str | None:
    """None for a regular file's ``st_mode``, else what it is instead ("a FIFO (named pipe)", ...)."""
    if stat.S_ISREG(mode):
        return None
    return next((what for test, what in _KINDS if test(mode)), "not a regular file")


def read_bytes(path: Path, what: str, error: type[BadInput] = BadInput, max_bytes: int = MAX_TEXT_BYTES) -> bytes:
    """The bytes of a regular file.

    Args:
        path: the file.
        what: what the file is, for messages ("rules file", ...).
        error: the :class:`BadInput` class raised.
        max_bytes: the most bytes read.

    Raises:
        BadInput: an ``error`` for a missing or unreadable file, one that is not a regular file,
            or one of more than ``max_bytes``.
    """
    try:
        st = os.stat(path)  # before opening: opening a FIFO blocks until a writer comes
    except FileNotFoundError:
        raise error(f"{what} {path}: no such file") from None
    except OSError as exc:
        raise error(f"{what} {path}: cannot read it ({exc.strerror or exc})") from None
    problem = regular_file_problem(st.st_mode)
    if problem == "a directory":
        raise error(f"{what} {path}: is a directory")
    if problem is not None:
        raise error(f"{what} {path}: {problem}, not a regular file")
    try:
        # O_NONBLOCK: should the path have become a FIFO since the stat, the open still returns
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
        with os.fdopen(fd, "rb") as f:
            if regular_file_problem(os.fstat(f.fileno()).st_mode) is not None:
                raise error(f"{what} {path}: not a regular file")
            data = f.read(max_bytes + 1)
    except OSError as exc:
        raise error(f"{what} {path}: cannot read it ({exc.strerror or exc})") from None
    if len(data) > max_bytes:
        raise error(f"{what} {path}: more than {_size(max_bytes)}, the most vslog reads of such a file")
    return data


def read_text(path: Path, what: str, error: type[BadInput] = BadInput, max_bytes: int = MAX_TEXT_BYTES) -> str:
    """The UTF-8 text of a regular file: :func:`read_bytes`, with its arguments, decoded.

    Raises:
        BadInput: an ``error`` as :func:`read_bytes` says, or for a file that is not UTF-8.
    """
    data = read_bytes(path, what, error, max_bytes)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        bad = data[exc.start:exc.start + 1]
        raise error(f"{what} {path}: not a UTF-8 text file (byte {exc.start}: {bad!r})") from None


def parse_toml(text: str, origin: str, error: type[BadInput] = BadInput) -> dict:
    """``tomllib.loads`` with its failures as one line.

    Args:
        text: the TOML text.
        origin: where it comes from, naming it in messages.
        error: the :class:`BadInput` class raised.

    Raises:
        BadInput: an ``error`` naming ``origin`` for text that is not valid TOML.
    """
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{origin}: not valid TOML ({exc})") from None
    except RecursionError:  # tomllib recurses per nesting level: thousands of [[[...]]] exhaust the stack
        raise error(f"{origin}: not valid TOML (arrays or tables nested too deeply)") from None


def dump_toml(d: dict[str, Any], prefix: str = "") -> str:
    """TOML text of a table of scalars, lists of numbers, nested tables and arrays of tables (a
    scenario, a target): it parses back to the same table."""
    def val(v) -> str:
        if type(v) is float:  # the common case first (every number of a scenario table)
            return repr(v)
        if type(v) is list:
            return "[" + ", ".join(map(val, v)) + "]"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return repr(float(v)) if isinstance(v, float) else str(v)

    def is_tables(v) -> bool:
        return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)

    lines = [f"{k} = {val(v)}" for k, v in d.items() if not isinstance(v, dict) and not is_tables(v)]
    for k, v in d.items():
        if isinstance(v, dict):
            name = f"{prefix}{k}"
            lines.append(f"\n[{name}]")
            lines.append(dump_toml(v, name + "."))
    for k, v in d.items():
        if is_tables(v):
            name = f"{prefix}{k}"
            for entry in v:
                lines.append(f"\n[[{name}]]")
                lines.append(dump_toml(entry, name + "."))
    return "\n".join(x for x in lines if x != "")


def _size(n: int) -> str:
    return f"{n / (1 << 20):g} MiB" if n >= 1 << 20 else f"{n:,} bytes"
