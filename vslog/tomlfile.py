"""Reading the TOML files a user hands vslog (scenarios, rules, tolerances): every way a file
can be unusable (missing, unreadable, not UTF-8, not TOML, nested beyond reason) is one
:class:`vslog.errors.BadInput` line naming the file, never a traceback."""

from __future__ import annotations

import tomllib
from pathlib import Path

from .errors import BadInput


def read_text(path: Path, what: str, error: type[BadInput] = BadInput) -> str:
    """The UTF-8 text of ``path``; ``what`` names the file in messages ("rules file", ...)."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise error(f"{what} {path}: no such file") from None
    except IsADirectoryError:
        raise error(f"{what} {path}: is a directory") from None
    except OSError as exc:
        raise error(f"{what} {path}: cannot read it ({exc.strerror or exc})") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        bad = data[exc.start:exc.start + 1]
        raise error(f"{what} {path}: not a UTF-8 text file (byte {exc.start}: {bad!r})") from None


def parse_toml(text: str, origin: str, error: type[BadInput] = BadInput) -> dict:
    """``tomllib.loads`` with its failures as ``error`` naming ``origin``."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{origin}: not valid TOML ({exc})") from None
    except RecursionError:  # tomllib recurses per nesting level: thousands of [[[...]]] exhaust the stack
        raise error(f"{origin}: not valid TOML (arrays or tables nested too deeply)") from None
