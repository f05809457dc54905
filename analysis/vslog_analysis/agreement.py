"""Agreement check: what the controller logged against what the analysis recomputed.

The controller (``vslog.control``) and the analysis (:mod:`vslog_analysis.batched`) build ``L``,
``W``, ``e1`` and the command from the same paper equations but independently. A difference
beyond rounding means they disagree on the model (a bug on one side, or a log written by a
different model): the report says so loudly and ``vslog report`` exits 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from vslog.json_numbers import finite_or_none

from .batched import Recomputed
from .rundata import RunData

#: A logged quantity agrees when ``max |logged - recomputed| <= RTOL_AGREE * max(1, max |recomputed|)``.
#: Both sides are double precision evaluations of the same formulas: differences are ~1e-15
#: relative, so 1e-9 leaves six orders of margin and still catches a 1e-6 relative change.
RTOL_AGREE = 1e-9

# logged array -> recomputed field, and whether it is compared on every row or analysable rows only
_PAIRS = (
    ("L", "L_law", "analysable"),
    ("W", "W", "analysable"),
    ("e1", "e1", "analysable"),
    ("v_cmd", "v", "analysable"),
    ("v_ker", "v_ker_W", "analysable"),
    ("v_range", "v_range_W", "analysable"),
    ("z_hat", "z_hat", "analysable"),
    ("v_sec", "v_sec", "all"),
)


@dataclass(frozen=True)
class Item:
    name: str
    logged: bool
    max_abs_diff: float = float("nan")
    scale: float = float("nan")
    ok: bool = True
    detail: str = ""

    def to_json(self) -> dict:
        # NaN (not compared) is not JSON: null
        return {"logged": self.logged, "max_abs_diff": finite_or_none(self.max_abs_diff),
                "scale": finite_or_none(self.scale), "ok": self.ok,
                **({"detail": self.detail} if self.detail else {})}


@dataclass(frozen=True)
class Agreement:
    items: dict[str, Item] = field(default_factory=dict)
    steps_compared: int = 0
    rtol: float = RTOL_AGREE

    @property
    def ok(self) -> bool:
        return all(i.ok for i in self.items.values())

    @property
    def mismatches(self) -> list[str]:
        return [k for k, i in self.items.items() if not i.ok]

    @property
    def not_logged(self) -> list[str]:
        return [k for k, i in self.items.items() if not i.logged]

    def summary_line(self) -> str:
        if self.ok:
            what = "L, W, e1" + ("" if "v_cmd" in self.not_logged else " and the command")
            return (f"recomputed {what} agree with the logged ones on {self.steps_compared} steps "
                    f"(max abs diff {max((i.max_abs_diff for i in self.items.values() if i.logged), default=0.0):.1e})")
        parts = [f"{k} (max abs diff {self.items[k].max_abs_diff:.3g}"
                 f"{'; ' + self.items[k].detail if self.items[k].detail else ''})" for k in self.mismatches]
        return "the controller and the analysis DISAGREE on the model: " + ", ".join(parts)

    def to_json(self) -> dict:
        return {"ok": self.ok, "rtol": self.rtol, "steps_compared": self.steps_compared,
                "mismatches": self.mismatches, "items": {k: i.to_json() for k, i in self.items.items()}}


def _compare(name: str, logged: np.ndarray, ref: np.ndarray, rtol: float) -> Item:
    if logged.shape != ref.shape:
        return Item(name, True, float("inf"), float("nan"), False,
                    f"logged shape {logged.shape[1:]} vs recomputed {ref.shape[1:]}")
    if logged.size == 0:
        return Item(name, True, 0.0, 0.0, True)
    diff = np.asarray(logged, dtype=float) - ref
    np.abs(diff, out=diff)
    d = float(diff.max())
    if math.isfinite(d):
        # the common case, without masks: a finite difference everywhere means both sides are
        # finite everywhere (inf or NaN on either side makes it inf or NaN), so nothing is
        # finite on one side only, and max |ref| is max(|max ref|, |min ref|)
        scale = max(abs(float(ref.max())), abs(float(ref.min())))
        return Item(name, True, d, scale, d <= rtol * max(1.0, scale))
    bad = ~(np.isfinite(logged) == np.isfinite(ref))  # NaN on one side only
    d = float(np.nanmax(np.where(np.isfinite(diff), diff, 0.0)))
    scale = float(np.nanmax(np.abs(ref))) if np.isfinite(ref).any() else 0.0
    if bad.any():
        return Item(name, True, float("inf"), scale, False,
                    f"{int(bad.reshape(len(bad), -1).any(1).sum())} steps finite on one side only")
    return Item(name, True, d, scale, d <= rtol * max(1.0, scale))


def _compare_rows(name: str, logged: np.ndarray, ref: np.ndarray, rows: np.ndarray | None, rtol: float) -> Item:
    """:func:`_compare` of the steps ``rows`` (a mask; None: every step). Two arrays constant
    along the steps (broadcast views, stride 0: the desired law's matrices) are compared on one
    step when the difference there is finite: every step is that step."""
    n = len(logged) if rows is None else int(rows.sum())
    if n and logged.ndim and logged.shape == ref.shape and logged.strides[0] == 0 == ref.strides[0]:
        one = _compare(name, logged[:1], ref[:1], rtol)
        if math.isfinite(one.max_abs_diff):
            return one
    return _compare(name, logged if rows is None else logged[rows], ref if rows is None else ref[rows], rtol)


def check_agreement(run: RunData, rec: Recomputed, rtol: float = RTOL_AGREE) -> Agreement:
    """Compare the logged ``L``, ``W``, ``e1``, ``v_cmd``, ``v_ker``, ``v_range``, ``z_hat``,
    ``v_sec``, ``W_rank`` and ``s_star`` with their recomputation (see the module docstring)."""
    a = run.arrays
    rows = rec.analysable
    every_row = bool(rows.all())
    items: dict[str, Item] = {}
    for logged_name, rec_name, where in _PAIRS:
        if run.imported and logged_name in ("v_cmd", "v_sec"):
            # the recording's command is the data the analysis starts from: nothing to recompute
            items[logged_name] = Item(logged_name, False, detail="imported recording: the command is data")
            continue
        if logged_name not in a:
            items[logged_name] = Item(logged_name, False, detail="not in the log")
            continue
        items[logged_name] = _compare_rows(logged_name, np.asarray(a[logged_name]), np.asarray(getattr(rec, rec_name)),
                                           rows if where == "analysable" and not every_row else None, rtol)
    if "W_rank" in a:
        diff = np.asarray(a["W_rank"])[rows] != rec.W_rank[rows]
        items["W_rank"] = Item("W_rank", True, float(diff.sum()), 0.0, not diff.any(),
                               f"{int(diff.sum())} steps differ" if diff.any() else "")
    else:
        items["W_rank"] = Item("W_rank", False, detail="not in the log")
    if "s_star" in a:
        items["s_star"] = _compare_rows("s_star", np.asarray(a["s_star"], dtype=float),
                                        np.broadcast_to(run.s_star, (len(a["s_star"]), run.s_star.size)), None, rtol)
        if not items["s_star"].ok and not items["s_star"].detail:
            items["s_star"] = Item("s_star", True, items["s_star"].max_abs_diff, items["s_star"].scale, False,
                                   "logged s_star differs from the metadata config")
    return Agreement(items=items, steps_compared=int(rows.sum()), rtol=rtol)
