"""Reading the TOML files a user hands vslog (scenarios, rules, tolerances): every way a file
can be unusable (missing, unreadable, not UTF-8, not TOML, nested beyond reason) is one
:class:`vslog.errors.BadInput` line naming the file, never a traceback."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Any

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
