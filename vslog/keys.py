"""Dotted keys into nested JSON values: ``"phases.positioning.final_error_px[1]"``.

The one reader of such keys for everything that names a number of a report or a result: the
rules of ``vslog check``, the report's own notes of what is not available, the benchmarks'
targets; and their writer (:func:`flatten`): a sweep's result columns, a run's configuration
keys (``vslog.log.runs``). (A sweep's keys name slots of a scenario table to write, not values to read:
:mod:`vslog.sweep.spec` parses those.)
"""

from __future__ import annotations

import re
from typing import Any

_SEGMENT = re.compile(r"^([^\[\]]+)((?:\[-?\d+\])*)$")
_INDEX = re.compile(r"\[(-?\d+)\]")


def split_key(key: str) -> list[str | int]:
    """``"a.b[1].c"`` -> ``["a", "b", 1, "c"]``; ValueError on an empty or malformed segment."""
    parts: list[str | int] = []
    for seg in key.split("."):
        m = _SEGMENT.match(seg)
        if not m:
            raise ValueError(f"malformed key segment {seg!r} (write a.b.c, or a.b[1] for a list element)")
        parts.append(m.group(1))
        parts.extend(int(i) for i in _INDEX.findall(m.group(2)))
    return parts


def lookup(value: Any, key: str) -> Any:
    """The value at a dotted key; KeyError with a message saying where the path stops."""
    node: Any = value
    done: list[str] = []
    for part in split_key(key):
        if isinstance(part, int):
            if not isinstance(node, list):
                raise KeyError(f"{'.'.join(done) or 'the report'} is not a list, cannot take [{part}]")
            if not -len(node) <= part < len(node):
                raise KeyError(f"index [{part}] out of range: {'.'.join(done)} has {len(node)} elements")
            node = node[part]
            done[-1] += f"[{part}]"
        else:
            if not isinstance(node, dict) or part not in node:
                here = ".".join(done) or "the report"
                known = sorted(node) if isinstance(node, dict) else []
                hint = f" (it has {', '.join(known)})" if known else f" ({here} is not a table)"
                raise KeyError(f"no {part!r} in {here}{hint}")
            node = node[part]
            done.append(part)
    return node


def get(value: Any, key: str, default: Any = None) -> Any:
    """The value at a dotted key, or ``default`` where the path stops."""
    try:
        return lookup(value, key)
    except KeyError:
        return default


def flatten(d: Any, prefix: str = "", out: dict[str, Any] | None = None) -> dict[str, Any]:
    """Every scalar of a JSON value, keyed by its dotted path (``phases.positioning.final_error_px[0]``).
    A list of strings (``notes``) becomes one string joined by "; ". (``out``: the dict filled, in
    place of one dict per level merged upwards.)"""
    out = {} if out is None else out
    if isinstance(d, dict):
        for k, v in d.items():
            key = f"{prefix}.{k}" if prefix else str(k)
            if isinstance(v, (dict, list)):
                flatten(v, key, out)
            else:  # a scalar: no call for it (a report holds hundreds)
                out[key] = v
    elif isinstance(d, list):
        if d and all(isinstance(x, str) for x in d):
            out[prefix] = "; ".join(d)
        elif not d:
            out[prefix] = None
        else:
            for i, v in enumerate(d):
                if isinstance(v, (dict, list)):
                    flatten(v, f"{prefix}[{i}]", out)
                else:
                    out[f"{prefix}[{i}]"] = v
    else:
        out[prefix] = d
    return out
