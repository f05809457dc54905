"""Targets of the benchmarks: each script states its own, checks them the same way, and exits 1
when it misses one (``missed`` lists them in its JSON too).

A target is ``(key, op, value, what)`` or ``(key, op, value, what, load_per_core)``: ``key`` a
dotted path into the script's result, ``op`` ``"<="`` or ``">="``, and the load it holds at: the
1-minute load average per core (this benchmark's own process included) up to which the target is
claimed, :data:`LOAD_PER_CORE` unless given. A speed target missed while the machine was busier
than that is **not judged** (listed under ``not_judged``, exit 0): on a shared machine the same
benchmark moves by 30-50 % from minute to minute and by 5x at a load of 10, and a target that
fails whenever a neighbour runs says nothing about the code. Targets that are not speeds (memory,
tracking accuracy) hold at any load: ``math.inf``.
"""

from __future__ import annotations

import math
import os
import sys

from vslog.keys import get

Target = tuple[str, str, float, str] | tuple[str, str, float, str, float]

#: Default load a speed target holds at: one process per core (on 2 cores: a load average of 2,
#: this benchmark and one other job).
LOAD_PER_CORE = 1.0
ANY_LOAD = math.inf

#: the 1-minute load average when the script started (a benchmark imports this module first)
_LOAD_AT_START = os.getloadavg()[0]


def load_text() -> str:
    """The 1, 5 and 15-minute load averages now, as the blocks and the scripts print them."""
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def load_during() -> dict[str, float]:
    """The 1-minute load average at the start and now, the cores, and the larger per core."""
    end, cores = os.getloadavg()[0], os.cpu_count() or 1
    return {"start": _LOAD_AT_START, "end": end, "cores": cores, "per_core": max(_LOAD_AT_START, end) / cores}


def _misses(result: dict, targets: list[Target]) -> list[tuple[str, float]]:
    """``("key value (target op value: what)", load_per_core)`` for each target ``result`` misses;
    a missing or non-numeric value misses too."""
    out = []
    for key, op, target, what, *held in targets:
        v = get(result, key)
        ok = isinstance(v, int | float) and (v <= target if op == "<=" else v >= target)
        if not ok:
            shown = f"{v:.4g}" if isinstance(v, int | float) else repr(v)
            out.append((f"{key} {shown} (target {op} {target:g}: {what})", held[0] if held else LOAD_PER_CORE))
    return out


def missed(result: dict, targets: list[Target]) -> list[str]:
    """Every target ``result`` misses, whatever the load."""
    return [m for m, _ in _misses(result, targets)]


def described(targets: list[Target]) -> dict[str, dict]:
    """The targets as the JSON states them, by key: ``op``, ``value``, ``what`` and
    ``load_per_core``, the load the target holds at (``None``: any load)."""
    out = {}
    for key, op, value, what, *held in targets:
        per_core = held[0] if held else LOAD_PER_CORE
        out[key] = {"op": op, "value": value, "what": what, "load_per_core": None if math.isinf(per_core) else per_core}
    return out


def finish(result: dict, targets: list[Target], load: dict[str, float] | None = None) -> int:
    """Record the targets (``result["targets"]``: :func:`described`), the load
    (``result["load_average"]``; ``load``: :func:`load_during` unless given), the misses judged
    at it (``missed``, printed ``MISSED ...`` on stderr) and those the load was too high to judge
    (``not_judged``, printed ``NOT JUDGED ...``); return the exit code: 1 when a judged target is
    missed, else 0."""
    result["targets"] = described(targets)
    load = result["load_average"] = load_during() if load is None else load
    result["missed"], result["not_judged"] = [], []
    for m, held in _misses(result, targets):
        if load["per_core"] > held:
            result["not_judged"].append(f"{m} at load {load['per_core']:.2f} per core, above the {held:g} it holds at")
        else:
            result["missed"].append(m)
    for m in result["missed"]:
        print(f"MISSED {m}", file=sys.stderr)
    for m in result["not_judged"]:
        print(f"NOT JUDGED {m}", file=sys.stderr)
    return 1 if result["missed"] else 0
