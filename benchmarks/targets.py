"""Targets of the benchmarks: each script states its own, checks them the same way, and exits 1
when it misses one (``missed`` lists them in its JSON too).

A target is ``(key, op, value, what)``: ``key`` a dotted path into the script's result,
``op`` ``"<="`` or ``">="``.
"""

from __future__ import annotations

import sys
from typing import Any

Target = tuple[str, str, float, str]


def lookup(result: dict, key: str) -> Any:
    """``result["a"]["b"]`` for ``key = "a.b"`` (None where a part is missing)."""
    value: Any = result
    for part in key.split("."):
        if not isinstance(value, dict) or part not in value:
            return None
        value = value[part]
    return value


def missed(result: dict, targets: list[Target]) -> list[str]:
    """``"key value (target op value: what)"`` for each target ``result`` misses; a missing or
    non-numeric value misses too."""
    out = []
    for key, op, target, what in targets:
        v = lookup(result, key)
        ok = isinstance(v, int | float) and (v <= target if op == "<=" else v >= target)
        if not ok:
            shown = f"{v:.4g}" if isinstance(v, int | float) else repr(v)
            out.append(f"{key} {shown} (target {op} {target:g}: {what})")
    return out


def finish(result: dict, targets: list[Target]) -> int:
    """Record the misses in ``result["missed"]``, print them (``MISSED ...``) on stderr, and
    return the exit code: 0 when every target is met, else 1."""
    result["missed"] = missed(result, targets)
    for m in result["missed"]:
        print(f"MISSED {m}", file=sys.stderr)
    return 1 if result["missed"] else 0
