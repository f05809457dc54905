"""Agreement check: what the controller logged against what the analysis recomputed.

The controller (``vslog.control``) and the analysis (:mod:`vslog_analysis.batched`) build ``L``,
``W``, ``e1`` and the command from the same paper equations but independently. A difference
beyond rounding means they disagree on the model (a bug on one side, or a log written by a
different model): the report says so loudly and ``vslog report`` exits 1. A log whose metadata
records no vslog controller (``controller``, written by vslog's experiment loop: a loop of the
user's own, logged with ``McapSink``) is compared all the same, but a difference then only says
what the analysis could not confirm, not that a controller is wrong.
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


#: What a law taken from the log (law_source mode "logged") gives the analysis as data.
_LAW_FIELDS = ("L", "W", "e1")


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
    controller_recorded: bool = True  # the log says its commands came from vslog's controller of its law

    @property
    def failed(self) -> bool:
        """A disagreement with the controller the log says it ran (not: an unknown controller's
        commands that differ from vslog's rebuild)."""
        return not self.ok and self.controller_recorded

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
        if not self.controller_recorded:
            return ("not checked: the log records no vslog controller (a loop of your own?), so a difference "
                    "cannot tell another law from a defect; the logged values differ from vslog's rebuild of the "
                    "law in " + ", ".join(parts))
        return "the controller and the analysis DISAGREE on the model: " + ", ".join(parts)

    def to_json(self) -> dict:
        return {"ok": self.ok, "controller_recorded": self.controller_recorded, "rtol": self.rtol,
                "steps_compared": self.steps_compared,
                "mismatches": self.mismatches, "items": {k: i.to_json() for k, i in self.items.items()}}


def _max_diffs(logged: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``max |logged - ref|`` and ``max |ref|`` of each run of (R, ...) arrays of one shape. A
    finite difference means both sides are finite everywhere (inf or NaN on either side makes it
    inf or NaN): then nothing is finite on one side only, and the two are :func:`_compare`'s."""
    R = len(logged)
    diff = np.asarray(logged, dtype=float) - ref
    np.abs(diff, out=diff)
    ref = ref.reshape(R, -1)
    return diff.reshape(R, -1).max(1), np.maximum(np.abs(ref.max(1)), np.abs(ref.min(1)))


def _compare(name: str, logged: np.ndarray, ref: np.ndarray, rtol: float) -> Item:
    if logged.shape != ref.shape:
        return Item(name, True, float("inf"), float("nan"), False,
                    f"logged shape {logged.shape[1:]} vs recomputed {ref.shape[1:]}")
    if logged.size == 0:
        return Item(name, True, 0.0, 0.0, True)
    d_one, scale_one = _max_diffs(logged[None], ref[None])
    d = float(d_one[0])
    if math.isfinite(d):  # the common case, without masks
        scale = float(scale_one[0])
        return Item(name, True, d, scale, d <= rtol * max(1.0, scale))
    diff = np.abs(np.asarray(logged, dtype=float) - ref)
    bad = ~(np.isfinite(logged) == np.isfinite(ref))  # NaN on one side only
    d = float(np.nanmax(np.where(np.isfinite(diff), diff, 0.0)))
    scale = float(np.nanmax(np.abs(ref))) if np.isfinite(ref).any() else 0.0
    if bad.any():
        return Item(name, True, float("inf"), scale, False,
                    f"{int(bad.reshape(len(bad), -1).any(1).sum())} steps finite on one side only")
    return Item(name, True, d, scale, d <= rtol * max(1.0, scale))


def _constant(logged: np.ndarray, ref: np.ndarray) -> bool:
    """Both constant along the steps (broadcast views, stride 0: the desired law's matrices)."""
    return bool(logged.ndim) and logged.shape == ref.shape and logged.strides[0] == 0 == ref.strides[0]


def _compare_rows(name: str, logged: np.ndarray, ref: np.ndarray, rows: np.ndarray | None, rtol: float) -> Item:
    """:func:`_compare` of the steps ``rows`` (a mask; None: every step). Two arrays constant
    along the steps are compared on one step when the difference there is finite: every step is
    that step."""
    n = len(logged) if rows is None else int(rows.sum())
    if n and _constant(logged, ref):
        one = _compare(name, logged[:1], ref[:1], rtol)
        if math.isfinite(one.max_abs_diff):
            return one
    return _compare(name, logged if rows is None else logged[rows], ref if rows is None else ref[rows], rtol)


def _compare_many(name: str, pairs: list[tuple[np.ndarray, np.ndarray]], rows: np.ndarray | None,
                  rtol: float) -> list[Item]:
    """:func:`_compare_rows` of each ``(logged, ref)`` of runs with the same steps ``rows``: of
    one shape, stacked and compared at once (each run's maxima are its own); a run whose
    difference is not finite somewhere, or of another shape, alone."""
    out: list[Item | None] = [None] * len(pairs)
    shape = pairs[0][0].shape if pairs else ()
    n = 0 if not shape else (shape[0] if rows is None else int(rows.sum()))
    if len(pairs) > 1 and n and all(lg.shape == shape == rf.shape for lg, rf in pairs) and np.prod(shape[1:]) > 0:
        if all(_constant(lg, rf) for lg, rf in pairs):
            logged, ref = np.stack([lg[:1] for lg, _ in pairs]), np.stack([rf[:1] for _, rf in pairs])
        else:
            logged, ref = np.stack([lg for lg, _ in pairs]), np.stack([rf for _, rf in pairs])
            if rows is not None:
                logged, ref = np.compress(rows, logged, axis=1), np.compress(rows, ref, axis=1)
        d, scale = (x.tolist() for x in _max_diffs(logged, ref))
        for j, (dj, sj) in enumerate(zip(d, scale, strict=True)):
            if math.isfinite(dj):
                out[j] = Item(name, True, dj, sj, dj <= rtol * max(1.0, sj))
    return [item or _compare_rows(name, lg, rf, rows, rtol) for item, (lg, rf) in zip(out, pairs, strict=True)]


def check_agreement(run: RunData, rec: Recomputed, rtol: float = RTOL_AGREE) -> Agreement:
    """Compare the logged ``L``, ``W``, ``e1``, ``v_cmd``, ``v_ker``, ``v_range``, ``z_hat``,
    ``v_sec``, ``W_rank`` and ``s_star`` with their recomputation (see the module docstring)."""
    return check_agreement_many([run], [rec], rtol)[0]


def check_agreement_many(runs: list[RunData], recs: list[Recomputed], rtol: float = RTOL_AGREE) -> list[Agreement]:
    """:func:`check_agreement` of each run; the runs with the same analysable steps compared
    together (one maximum per quantity over their stacked differences)."""
    groups: dict[bytes, list[int]] = {}
    for i, rec in enumerate(recs):
        groups.setdefault(rec.analysable.tobytes(), []).append(i)
    items: list[dict[str, Item]] = [{} for _ in runs]
    for idx in groups.values():
        rows = recs[idx[0]].analysable
        every_row = bool(rows.all())
        for logged_name, rec_name, where in _PAIRS:
            todo = []
            for i in idx:
                if runs[i].imported and logged_name in ("v_cmd", "v_sec"):
                    # the recording's command is the data the analysis starts from: nothing to recompute
                    items[i][logged_name] = Item(logged_name, False, detail="imported recording: the command is data")
                elif recs[i].law_source.mode == "logged" and logged_name in _LAW_FIELDS:
                    items[i][logged_name] = Item(logged_name, False, detail="the law's own, as logged: not recomputed")
                elif logged_name not in runs[i].arrays:
                    items[i][logged_name] = Item(logged_name, False, detail="not in the log")
                else:
                    todo.append(i)
            pairs = [(np.asarray(runs[i].arrays[logged_name]), np.asarray(getattr(recs[i], rec_name))) for i in todo]
            sel = rows if where == "analysable" and not every_row else None
            for i, item in zip(todo, _compare_many(logged_name, pairs, sel, rtol), strict=True):
                items[i][logged_name] = item
        for i in idx:
            a, rec = runs[i].arrays, recs[i]
            if "W_rank" in a:
                diff = np.asarray(a["W_rank"])[rows] != rec.W_rank[rows]
                items[i]["W_rank"] = Item("W_rank", True, float(diff.sum()), 0.0, not diff.any(),
                                          f"{int(diff.sum())} steps differ" if diff.any() else "")
            else:
                items[i]["W_rank"] = Item("W_rank", False, detail="not in the log")
        with_star = [i for i in idx if "s_star" in runs[i].arrays]
        pairs = [(np.asarray(runs[i].arrays["s_star"], dtype=float),
                  np.broadcast_to(runs[i].s_star, (len(runs[i].arrays["s_star"]), runs[i].s_star.size)))
                 for i in with_star]
        for i, item in zip(with_star, _compare_many("s_star", pairs, None, rtol), strict=True):
            if not item.ok and not item.detail:
                item = Item("s_star", True, item.max_abs_diff, item.scale, False,
                            "logged s_star differs from the metadata config")
            items[i]["s_star"] = item
    return [Agreement(items=items[i], steps_compared=int(rec.analysable.sum()), rtol=rtol,
                      controller_recorded=runs[i].controller_recorded)
            for i, rec in enumerate(recs)]
