"""Rules over the numbers of a report JSON: load them from TOML, evaluate them on one report.

A rules file is a list of ``[[rule]]`` tables::

    [[rule]]
    key = "phases.positioning.roll_rate_rad_s_last_100"   # dotted path into the report JSON
    op = "<"                                              # <  <=  ==  >=  >
    value = 0.005                                         # number, or a boolean (op "==" only)
    law = "real_stereo"                                   # optional: only runs of this law
    calibration = "rough"                                 # optional: only runs of this calibration (or a list)
    points = [3, 4]                                       # optional: only runs on this many points (or a list)
    reduce = "max_abs"                                    # optional, for list values: abs max_abs max min norm
    tol = 1e-9                                            # optional, "==" only: |x - value| <= tol
    name = "real stereo cancels the roll"                 # optional: the test-case name
    why = "..."                                           # optional: the claim the rule encodes

A key segment may end in ``[i]`` to take one element of a list (``final_error_px[1]``;
negative indices count from the end). A list value needs an index or a ``reduce``: a rule
never compares a list silently element by element.

Top level, optional: ``title``, ``description`` and ``allow_partial = true`` (accept a truncated or
stopped-early run: without it such a run fails the check, see :mod:`vslog.checks.completeness`).

The engine knows nothing of where the report comes from: :func:`evaluate` takes a plain dict.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from vslog.errors import BadInput
from vslog.json_numbers import finite_or_none
from vslog.keys import lookup, split_key
from vslog.tomlfile import parse_toml, read_text

OPS: dict[str, Callable[[Any, Any], bool]] = {
    "<": operator.lt, "<=": operator.le, "==": operator.eq, ">=": operator.ge, ">": operator.gt,
}

REDUCTIONS: dict[str, Callable[[list[float]], float]] = {
    "abs": lambda xs: abs(xs[0]),
    "max_abs": lambda xs: max(abs(x) for x in xs),
    "max": max,
    "min": min,
    "norm": lambda xs: math.sqrt(sum(x * x for x in xs)),
}

_RULE_KEYS = {"key", "op", "value", "law", "calibration", "points", "experiment", "reduce", "tol", "name", "why"}
_FILE_KEYS = {"rule", "title", "description", "allow_partial"}

#: The rules that ship with vslog: the paper's claims (docs/ci.md, docs/theory.md section 5).
PAPER_RULES = "paper"
#: The shipped k-point claims (``--rules points``): runs on several markers.
POINTS_RULES = "points"
#: The field's reference runs (``--rules references``): ViSP's and MVTB's IBVS examples.
REFERENCES_RULES = "references"
SHIPPED_RULES = (PAPER_RULES, POINTS_RULES, REFERENCES_RULES)


class RuleError(BadInput):
    """A rules file, or a rule, that cannot be used as written."""


class RuleSet(list):
    """The rules of one file, in order (a list of :class:`Rule`), and the file's options."""

    def __init__(self, rules=(), *, allow_partial: bool = False, title: str = "") -> None:
        """The rules and options of a file.

        Args:
            rules: the :class:`Rule` objects, in order.
            allow_partial: a truncated or stopped-early run may pass (False: it fails).
            title: the file's ``title``.
        """
        super().__init__(rules)
        self.allow_partial = allow_partial
        self.title = title


@dataclass(frozen=True)
class Rule:
    """One ``[[rule]]`` table (docs/ci.md describes its keys).

    Attributes:
        index: its position in the file, from 1 (for messages).
        key: the dotted path into the report JSON (a segment may end in ``[i]``).
        op: ``<``, ``<=``, ``==``, ``>=`` or ``>``.
        value: the bound, a number or a boolean (a string only for the built-in completeness rule).
        law: the law the rule is for (None: every law).
        calibration: the scenario names the rule is for (None: every one).
        reduce: ``max_abs``, ``max``, ``min``, ``norm`` or ``abs`` of the report's value (None: as it is).
        tol: with ``==`` and a number: pass when ``abs(x - value) <= tol`` (None: exact).
        name: the test-case name (None: key and bound).
        why: the claim behind the rule.
        points: the numbers of points of the runs the rule is for (the report key ``points.k``;
            1 without it; None: every run).
        experiment: the experiment files of the runs the rule is for (the report key
            ``experiment``; None: every run).
    """

    index: int
    key: str
    op: str
    value: float | bool | str  # str: only the built-in completeness rule (files give numbers or booleans)
    law: str | None = None
    calibration: tuple[str, ...] | None = None
    reduce: str | None = None
    tol: float | None = None
    name: str | None = None
    why: str = ""
    points: tuple[int, ...] | None = None  # only runs on this many points (report key points.k; 1 without it)
    experiment: tuple[str, ...] | None = None  # only runs of these experiment files (report key experiment)

    @property
    def label(self) -> str:
        """How messages name the rule: its index and key."""
        return f"rule {self.index} ({self.key})"

    @property
    def bound(self) -> str:
        """The bound as the table shows it: ``< 0.005``, ``== 3``, ``max_abs > 1``."""
        value = ("true" if self.value is True else "false" if self.value is False
                 else self.value if isinstance(self.value, str) else f"{self.value:g}")
        tol = f" ± {self.tol:g}" if self.tol else ""
        return f"{self.reduce + ' ' if self.reduce else ''}{self.op} {value}{tol}"

    @property
    def title(self) -> str:
        """The test-case name: ``name`` if given, else ``key bound``."""
        return self.name or f"{self.key} {self.bound}"

    def applies_to(self, law: str | None, calibration: str | None, points: int = 1,
                   experiment: str | None = None) -> bool:
        return ((self.law is None or self.law == law) and (self.calibration is None or calibration in self.calibration)
                and (self.points is None or points in self.points)
                and (self.experiment is None or experiment in self.experiment))

    @property
    def scope(self) -> str:
        """Which runs the rule is for: ``all``, ``real_stereo``, ``stacked_mono, rough``, ``rough|mine``."""
        k = f"k={'|'.join(map(str, self.points))}" if self.points else ""
        return ", ".join(x for x in (self.law, "|".join(self.calibration or ()), k, "|".join(self.experiment or ()))
                         if x) or "all"


@dataclass(frozen=True)
class RuleResult:
    """The verdict of one rule on one report.

    Attributes:
        rule: the rule.
        status: "pass", "fail", "skip" (the rule is for another law or calibration) or "n/a" (the
            log cannot give the value).
        value: the number compared (after indexing and ``reduce``), None when skipped.
        message: why it failed, skipped or is not available.
    """

    rule: Rule
    status: str
    value: float | bool | str | None = None
    message: str = ""

    @property
    def passed(self) -> bool:
        return self.status != "fail"

    def to_dict(self) -> dict:
        r = self.rule
        return {"index": r.index, "name": r.title, "key": r.key, "op": r.op, "value": r.value, "reduce": r.reduce,
                "tol": r.tol, "law": r.law, "calibration": list(r.calibration) if r.calibration else None,
                **({"experiment": list(r.experiment)} if r.experiment else {}),
                "why": r.why, "status": self.status,
                "actual": _actual(self.value), "message": self.message,
                **({"points": list(r.points)} if r.points else {})}


def _actual(x: Any) -> Any:
    """The compared value for JSON: booleans, integers and strings (rule 0's completeness) as they
    are, NaN and infinities as null (the message says what they were)."""
    return x if x is None or isinstance(x, (bool, int, str)) else finite_or_none(x)


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def parse_rules(text: str, origin: str = "<string>") -> RuleSet:
    """The rules of a TOML text; every problem is a :class:`RuleError` naming the rule."""
    doc = parse_toml(text, origin, RuleError)
    unknown = set(doc) - _FILE_KEYS
    if unknown:
        raise RuleError(f"{origin}: unknown top-level key(s) {sorted(unknown)} (rules go in [[rule]] tables)")
    tables = doc.get("rule")
    if not isinstance(tables, list) or not tables or not all(isinstance(t, dict) for t in tables):
        raise RuleError(f"{origin}: no [[rule]] tables")
    allow_partial = doc.get("allow_partial", False)
    if not isinstance(allow_partial, bool):
        raise RuleError(f"{origin}: 'allow_partial' must be true or false, got {allow_partial!r}")
    title = doc.get("title", "")
    return RuleSet((_parse_rule(i, t, origin) for i, t in enumerate(tables, start=1)),
                   allow_partial=allow_partial, title=title if isinstance(title, str) else "")


def _parse_rule(index: int, t: dict, origin: str) -> Rule:
    """One ``[[rule]]`` table, checked field by field in the order the module docstring lists them."""
    key = t.get("key")
    where = f"{origin}: rule {index}" + (f" ({key})" if isinstance(key, str) else "")
    unknown = set(t) - _RULE_KEYS
    if unknown:
        raise RuleError(f"{where}: unknown field(s) {sorted(unknown)}; a rule has {', '.join(sorted(_RULE_KEYS))}")
    key = _key(key, where)
    op, value = _bound(t, where)
    names = {field: _names(t.get(field), field, what, where)
             for field, what in (("calibration", "a scenario name"), ("experiment", "an experiment name"))}
    points = _points(t.get("points"), where)
    strings = _strings(t, where, value)
    tol = _tol(t.get("tol"), op, value, where)
    return Rule(index=index, key=key, op=op, value=value, law=strings["law"], calibration=names["calibration"],
                reduce=strings["reduce"], tol=tol, name=strings["name"], why=strings["why"] or "", points=points,
                experiment=names["experiment"])


def _key(key: Any, where: str) -> str:
    """``key``, a dotted path (:func:`vslog.keys.split_key`)."""
    if not isinstance(key, str) or not key:
        raise RuleError(f"{where}: 'key' must be a dotted path into the report JSON, e.g. \"rank.L_st.max\"")
    try:
        split_key(key)
    except ValueError as exc:
        raise RuleError(f"{where}: {exc}") from None
    return key


def _bound(t: dict, where: str) -> tuple[str, float | bool]:
    """``op`` and ``value``: a number (not NaN) with any op, a boolean with ``==``."""
    op = t.get("op")
    if not isinstance(op, str) or op not in OPS:
        raise RuleError(f"{where}: 'op' must be one of {' '.join(OPS)}, got {op!r}")
    if "value" not in t:
        raise RuleError(f"{where}: no 'value' (the bound)")
    value = t["value"]
    if isinstance(value, bool):
        if op != "==":
            raise RuleError(f"{where}: a boolean value needs op \"==\", got {op!r}")
    elif _is_number(value):
        if isinstance(value, float) and math.isnan(value):
            raise RuleError(f"{where}: 'value' must not be nan")
    else:
        raise RuleError(f"{where}: 'value' must be a number or a boolean, got {type(value).__name__} {value!r}")
    return op, value


def _names(v: Any, field: str, what: str, where: str) -> tuple[str, ...] | None:
    """``calibration`` or ``experiment``: one name or a non-empty list of them (None: absent)."""
    if v is None:
        return None
    if isinstance(v, str):
        return (v,)
    if not isinstance(v, list) or not v or not all(isinstance(c, str) for c in v):
        raise RuleError(f"{where}: {field!r} must be {what} or a list of names, got {v!r}")
    return tuple(v)


def _points(points: Any, where: str) -> tuple[int, ...] | None:
    """``points``: a number of points >= 1 or a non-empty list of them (None: absent)."""
    if points is None:
        return None
    pts = [points] if isinstance(points, int) and not isinstance(points, bool) else points
    if not (isinstance(pts, list) and pts and all(isinstance(k, int) and not isinstance(k, bool) and k >= 1
                                                  for k in pts)):
        raise RuleError(f"{where}: 'points' must be a number of points >= 1 or a list of them, got {points!r}")
    return tuple(pts)


def _strings(t: dict, where: str, value: float | bool) -> dict[str, str | None]:
    """``law``, ``reduce``, ``name``, ``why``: strings (None: absent); a law names one, a
    reduction is one of :data:`REDUCTIONS` and works on a numeric bound."""
    strings: dict[str, str | None] = {}
    for field in ("law", "reduce", "name", "why"):
        v = t.get(field)
        if v is not None and not isinstance(v, str):
            raise RuleError(f"{where}: {field!r} must be a string, got {type(v).__name__} {v!r}")
        strings[field] = v
    law, reduce = strings["law"], strings["reduce"]
    if law is not None and not law.strip():
        raise RuleError(f"{where}: 'law' must name a law (any law's name: a rule applies to its runs), got ''")
    if reduce is not None:
        if reduce not in REDUCTIONS:
            raise RuleError(f"{where}: 'reduce' must be one of {', '.join(REDUCTIONS)}, got {reduce!r}")
        if isinstance(value, bool):
            raise RuleError(f"{where}: 'reduce' works on numbers, the value is a boolean")
    return strings


def _tol(tol: Any, op: str, value: float | bool, where: str) -> float | None:
    """``tol``: a number >= 0, with op ``==`` and a numeric bound (None: absent)."""
    if tol is None:
        return None
    if op != "==":
        raise RuleError(f"{where}: 'tol' only goes with op \"==\", got {op!r}")
    if not _is_number(tol) or not tol >= 0 or isinstance(value, bool):
        raise RuleError(f"{where}: 'tol' must be a number >= 0 with a numeric value, got {tol!r}")
    return float(tol)


def load_rules(source: str | Path | None = None) -> RuleSet:
    """Rules from a TOML file, or shipped ones.

    Args:
        source: a rules file's path, or a shipped set: None or "paper" (the paper rules),
            "points" (the k-point rules), "references" (ViSP's and MVTB's reference runs).
    """
    if source is None or str(source) in SHIPPED_RULES:
        name = f"{source or PAPER_RULES}.toml"
        text = resources.files("vslog.data.rules").joinpath(name).read_text(encoding="utf-8")
        return parse_rules(text, name)
    path = Path(source)
    return parse_rules(read_text(path, "rules file", RuleError), str(path))


def _empty_table(report: dict, key: str) -> str | None:
    """The first table on the key's path that says ``steps = 0`` (a phase the run did not
    have, e.g. no secondary task): its numbers are absent, not misspelt."""
    node: Any = report
    done: list[str] = []
    for part in split_key(key):
        if not isinstance(part, str) or not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
        done.append(part)
        if isinstance(node, dict) and node.get("steps") == 0:
            return ".".join(done)
    return None


def _compared_value(rule: Rule, raw: Any) -> float | bool:
    """The value the rule compares: the raw one, or its reduction. BadInput on a type clash."""
    if rule.reduce is not None:
        xs = raw if isinstance(raw, list) else [raw]
        if not xs or not all(_is_number(x) or x is None for x in xs):
            raise RuleError(f"{rule.label}: reduce {rule.reduce!r} needs numbers, the report has {raw!r}")
        if rule.reduce == "abs" and isinstance(raw, list):
            raise RuleError(f"{rule.label}: reduce 'abs' is for one number, the report has a list of {len(raw)}: "
                            "use max_abs, or index the key like key[1]")
        xs = [math.nan if x is None else float(x) for x in xs]
        return math.nan if any(math.isnan(x) for x in xs) else REDUCTIONS[rule.reduce](xs)
    if isinstance(raw, list):
        raise RuleError(f"{rule.label}: the report value is a list of {len(raw)}; add reduce = \"max_abs\" "
                        f"(or max, min, norm) or index one element like {rule.key}[0]")
    if isinstance(rule.value, bool):
        if not isinstance(raw, bool):
            raise RuleError(f"{rule.label}: the bound is a boolean but the report value is {raw!r}")
        return raw
    if raw is None:  # a number the analysis could not compute (e.g. no decay to fit)
        return math.nan
    if not _is_number(raw):
        raise RuleError(f"{rule.label}: the bound is a number but the report value is {type(raw).__name__} {raw!r}")
    return raw


#: The status of a rule whose value the log cannot give (the report's ``not_available`` says why):
#: neither passed nor failed, reported as such.
NOT_AVAILABLE = "n/a"


def _not_available(report: dict, key: str) -> str | None:
    """Why the report has no value at a key (or at a table on its path), None if it has one.

    Args:
        report: the report JSON.
        key: the rule's dotted key.
    """
    na = report.get("not_available")
    if not isinstance(na, dict) or not na:
        return None
    try:
        parts = split_key(key)
    except ValueError:
        return None
    path = ""
    for part in parts:
        if not isinstance(part, str):
            break
        path = f"{path}.{part}" if path else part
        if path in na:
            return str(na[path])
    return None


def evaluate_rule(rule: Rule, report: dict, law: str | None = None) -> RuleResult:
    """One rule on one report (see :func:`evaluate`)."""
    law = law if law is not None else report.get("law")
    calibration = report.get("calibration")
    pts, rig = report.get("points"), report.get("rig")
    k = int(pts.get("k", 1)) if isinstance(pts, dict) else int(rig.get("points", 1)) if isinstance(rig, dict) else 1
    experiment = report.get("experiment")
    if not rule.applies_to(law, calibration, k, experiment):
        what = (f"law {rule.law}" if rule.law is not None and rule.law != law
                else f"calibration {' or '.join(rule.calibration or ())}"
                if rule.calibration is not None and calibration not in rule.calibration
                else f"experiment {' or '.join(rule.experiment or ())}"
                if rule.experiment is not None and experiment not in rule.experiment
                else f"runs on {' or '.join(map(str, rule.points or ()))} points")
        return RuleResult(rule, "skip", message=f"only for {what}")
    reason = _not_available(report, rule.key)
    if reason is not None:  # the log cannot give this value (e.g. ground truth of a recording)
        return RuleResult(rule, NOT_AVAILABLE, message=f"not available: {reason}")
    try:
        raw = lookup(report, rule.key)
    except KeyError as exc:
        empty = _empty_table(report, rule.key)
        if empty is not None:
            return RuleResult(rule, "skip", message=f"the run has no steps in {empty}")
        raise RuleError(f"{rule.label}: unknown key: {exc.args[0]}") from None
    x = _compared_value(rule, raw)
    if isinstance(x, float) and math.isnan(x):
        return RuleResult(rule, "fail", x, "the report has no finite value (null or NaN)")
    if rule.op == "==" and rule.tol:
        assert not isinstance(rule.value, str)  # parse_rule gives numbers (tol needs one)
        ok = abs(x - rule.value) <= rule.tol
    else:
        ok = OPS[rule.op](x, rule.value)
    if ok:
        return RuleResult(rule, "pass", x)
    shown = x if isinstance(x, bool) else f"{x:.6g}"
    return RuleResult(rule, "fail", x, f"{rule.key}{' (' + rule.reduce + ')' if rule.reduce else ''} = {shown}, "
                                       f"expected {rule.bound}")


def evaluate(rules: list[Rule], report: dict, law: str | None = None) -> list[RuleResult]:
    """Every rule on one report, in order.

    Rules for another law or calibration come back as "skip", and so do rules on a table that
    says ``steps = 0`` (a phase the run did not have) and lacks the key.

    Args:
        rules: the rules.
        report: the report JSON.
        law: the run's law (None: ``report["law"]``).

    Raises:
        RuleError: an unknown key or a value of the wrong type (bad input, exit 2), not a
            failure: the rule cannot be judged.
    """
    return [evaluate_rule(r, report, law) for r in rules]
