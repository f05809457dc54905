"""Step-aligned comparison of two runs: per-field differences with tolerances, the first step
where each field diverges, and what changed in the run metadata.

Works on the arrays of :func:`vslog.step.steps_to_arrays` (what ``read_run(path).arrays``
holds), so it runs on logs and on in-memory runs alike.

A value ``c`` of the candidate is within tolerance of the baseline's ``b`` when
``|c - b| <= abs + rel * |b|`` (numpy's ``isclose`` rule); NaN matches NaN at the same place
(a lost feature in both runs), and nothing else. Integer and boolean fields (``iteration``,
``phase``, ``valid``, ``W_rank``, ``blob_valid``) are compared exactly by default, and text
fields (``blob_reason``) always.
"""

from __future__ import annotations

import fnmatch
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vslog.errors import BadInput, InvalidValue
from vslog.json_numbers import finite_or_none
from vslog.tomlfile import parse_toml, read_text


@dataclass(frozen=True)
class Tolerance:
    """Absolute (in the field's unit) and relative tolerance of one field."""

    abs: float = 0.0
    rel: float = 0.0

    def __post_init__(self) -> None:
        if not (self.abs >= 0 and self.rel >= 0 and math.isfinite(self.abs) and math.isfinite(self.rel)):
            raise ValueError(f"tolerances must be finite and >= 0, got abs={self.abs!r} rel={self.rel!r}")

    def __str__(self) -> str:
        return "exact" if self.abs == 0 and self.rel == 0 else f"{self.abs:g} + {self.rel:g}|b|"


#: Default tolerances per field. They are tight, a little above floating-point noise of one
#: machine against another (a BLAS or CPU change flips last bits, and a closed loop carries
#: them along): a change to a law or to the simulator that moves a number shows; units are
#: those of the field (px, m, m/s, rad/s, rad).
DEFAULT_TOLERANCES: dict[str, Tolerance] = {
    "iteration": Tolerance(), "phase": Tolerance(), "valid": Tolerance(), "W_rank": Tolerance(),
    "blob_valid": Tolerance(),
    "sim_time": Tolerance(1e-9, 0.0),
    "s": Tolerance(1e-6, 1e-9), "s_star": Tolerance(1e-9, 0.0),
    "e1": Tolerance(1e-6, 1e-9),  # px for stacked mono, m for real stereo: 1e-6 is below both's noise
    "z_hat": Tolerance(1e-9, 1e-9), "z_true": Tolerance(1e-9, 1e-9), "p_e_true": Tolerance(1e-9, 1e-9),
    "v_cmd": Tolerance(1e-9, 1e-9), "v_meas": Tolerance(1e-9, 1e-9), "v_sec": Tolerance(1e-9, 1e-9),
    "v_ker": Tolerance(1e-9, 1e-9), "v_range": Tolerance(1e-9, 1e-9),
    "L": Tolerance(1e-6, 1e-9), "W": Tolerance(1e-6, 1e-9), "W_singular_values": Tolerance(1e-6, 1e-9),
    "W_kernel_projector": Tolerance(1e-9, 0.0),
    "q": Tolerance(1e-9, 1e-9), "qdot": Tolerance(1e-9, 1e-9),
    "blob_u": Tolerance(1e-6, 1e-9), "blob_v": Tolerance(1e-6, 1e-9), "blob_area": Tolerance(1e-6, 1e-9),
    "blob_aspect_ratio": Tolerance(1e-9, 1e-9), "blob_orientation": Tolerance(1e-9, 1e-9),
    "blob_reason": Tolerance(),
}
#: A field not in the table above (e.g. one a newer log format adds).
FALLBACK_TOLERANCE = Tolerance(1e-9, 1e-9)

#: Fields that are not compared as logged: an orthonormal kernel basis is defined up to a
#: rotation (and sign) within the kernel, so two correct runs can log different bases. Its
#: projector ``K K^T`` is unique; ``W_kernel_projector`` is compared instead.
DERIVED = {"W_kernel": "W_kernel_projector"}

#: Metadata keys (dotted, fnmatch patterns) that are expected to differ between two runs of
#: the same experiment, and are left out of the metadata summary.
IGNORED_METADATA = ("command_line", "*created*", "*time_utc*", "*timestamp*", "*wall_s*", "*real_time_factor*",
                    "*stages_ms*", "*hostname*", "*host*", "*duration_wall*")


@dataclass
class FieldDiff:
    """How one field differs.

    Attributes:
        field: the field's name.
        shape: its shape in the baseline (steps first).
        tolerance: the tolerance it was compared with.
        max_abs: the largest absolute difference between numbers.
        max_rel: the largest relative difference between numbers.
        first_diff_step: the first step (row) with any difference (None: none).
        first_violation_step: the first step beyond tolerance (None: none).
        n_violations: how many steps are beyond tolerance.
        nan_mismatches: how many values are NaN in one run and a number in the other (always
            beyond tolerance; not a size of difference, so not in ``max_abs``).
    """

    field: str
    shape: tuple[int, ...]
    tolerance: Tolerance
    max_abs: float
    max_rel: float
    first_diff_step: int | None
    first_violation_step: int | None
    n_violations: int
    nan_mismatches: int = 0

    @property
    def passed(self) -> bool:
        return self.n_violations == 0

    @property
    def identical(self) -> bool:
        return self.first_diff_step is None

    def to_dict(self) -> dict:
        return {"field": self.field, "shape": list(self.shape), "abs_tol": self.tolerance.abs,
                "rel_tol": self.tolerance.rel, "max_abs_diff": finite_or_none(self.max_abs),
                "max_rel_diff": finite_or_none(self.max_rel), "first_diff_step": self.first_diff_step,
                "first_violation_step": self.first_violation_step, "violations": self.n_violations,
                "nan_mismatches": self.nan_mismatches, "passed": self.passed}


@dataclass(frozen=True)
class MetaChange:
    """A metadata key whose value differs.

    Attributes:
        key: the dotted key.
        baseline: its value in the baseline (None: absent there).
        candidate: its value in the candidate (None: absent there).
    """

    key: str
    baseline: Any
    candidate: Any


@dataclass
class Comparison:
    """The comparison of two runs over their common steps.

    Runs of different lengths differ: the steps only the longer one has have nothing to be
    compared with, so the comparison fails from the first of them (``first_violation_step``).

    Attributes:
        law: the runs' law (``"A vs B"`` for runs of two laws).
        n_steps: the common steps: the shorter run's.
        fields: the shared fields' differences.
        metadata: the metadata keys whose values differ.
        only_in_baseline: the fields only the baseline has (or left out, :func:`compare_arrays`).
        only_in_candidate: the fields only the candidate has (or left out).
        notes: what the reader should know (two laws, two lengths).
        steps_baseline: the baseline's steps (None: ``n_steps``).
        steps_candidate: the candidate's steps (None: ``n_steps``).
    """

    law: str
    n_steps: int
    fields: list[FieldDiff]
    metadata: list[MetaChange] = field(default_factory=list)
    only_in_baseline: list[str] = field(default_factory=list)
    only_in_candidate: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    steps_baseline: int | None = None  # None: as n_steps
    steps_candidate: int | None = None

    @property
    def lengths_differ(self) -> bool:
        nb = self.n_steps if self.steps_baseline is None else self.steps_baseline
        nc = self.n_steps if self.steps_candidate is None else self.steps_candidate
        return nb != nc

    @property
    def passed(self) -> bool:
        return not self.lengths_differ and all(f.passed for f in self.fields)

    @property
    def identical(self) -> bool:
        return not self.lengths_differ and all(f.identical for f in self.fields)

    @property
    def first_violation_step(self) -> int | None:
        steps = [f.first_violation_step for f in self.fields if f.first_violation_step is not None]
        if self.lengths_differ:
            steps.append(self.n_steps)  # the first step only one run has
        return min(steps) if steps else None

    def to_dict(self) -> dict:
        return {"passed": self.passed, "identical": self.identical, "law": self.law, "steps": self.n_steps,
                "steps_baseline": self.n_steps if self.steps_baseline is None else self.steps_baseline,
                "steps_candidate": self.n_steps if self.steps_candidate is None else self.steps_candidate,
                "lengths_differ": self.lengths_differ,
                "first_violation_step": self.first_violation_step,
                "fields": [f.to_dict() for f in self.fields],
                "only_in_baseline": self.only_in_baseline, "only_in_candidate": self.only_in_candidate,
                "metadata_changes": [{"key": m.key, "baseline": _jsonable(m.baseline),
                                      "candidate": _jsonable(m.candidate)} for m in self.metadata],
                "notes": self.notes}


def _jsonable(x: Any) -> Any:
    try:
        json.dumps(x, allow_nan=False)
        return x
    except (TypeError, ValueError):
        return repr(x)


def with_derived(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The arrays as compared: :data:`DERIVED` fields replaced by their unique form."""
    out = {k: v for k, v in arrays.items() if k not in DERIVED}
    if "W_kernel" in arrays:
        k = np.asarray(arrays["W_kernel"], dtype=float)
        out["W_kernel_projector"] = k @ np.swapaxes(k, -1, -2)
    return out


def diff_field(name: str, b: np.ndarray, c: np.ndarray, tol: Tolerance) -> FieldDiff:
    """One field of two runs, step-aligned along axis 0.

    Args:
        name: the field's name.
        b: the baseline's values, steps first.
        c: the candidate's values, of ``b``'s shape.
        tol: the field's tolerance.
    """
    b = np.asarray(b)
    c = np.asarray(c)
    n = b.shape[0]
    if b.dtype.kind not in "biuf" or c.dtype.kind not in "biuf":
        return _diff_labels(name, b, c, tol)
    bf, cf = b.astype(float).reshape(n, -1), c.astype(float).reshape(n, -1)
    nan_b, nan_c = np.isnan(bf), np.isnan(cf)
    one_nan = nan_b ^ nan_c  # NaN against a number: a difference of kind, with no size
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        diff = np.abs(bf - cf)
        # NaN against NaN (a lost feature in both), and equal infinities (inf - inf is NaN), are equal
        diff = np.where((nan_b & nan_c) | (bf == cf) | one_nan, 0.0, diff)
        diff = np.where(np.isnan(diff), np.inf, diff)  # opposite infinities
        rel = np.where(diff == 0, 0.0, diff / np.abs(bf))
        rel = np.where(np.isnan(rel), np.inf, rel)
        bad = (diff > tol.abs + tol.rel * np.where(np.isfinite(bf), np.abs(bf), 0.0)) | one_nan
    differ = (diff != 0) | one_nan
    differ_step = differ.any(axis=1) if differ.size else np.zeros(n, dtype=bool)
    bad_step = bad.any(axis=1) if bad.size else np.zeros(n, dtype=bool)
    first = int(np.argmax(differ_step)) if differ_step.any() else None
    first_bad = int(np.argmax(bad_step)) if bad_step.any() else None
    return FieldDiff(field=name, shape=tuple(b.shape), tolerance=tol,
                     max_abs=float(diff.max()) if diff.size else 0.0, max_rel=float(rel.max()) if rel.size else 0.0,
                     first_diff_step=first, first_violation_step=first_bad, n_violations=int(bad_step.sum()),
                     nan_mismatches=int(one_nan.sum()))


def _diff_labels(name: str, b: np.ndarray, c: np.ndarray, tol: Tolerance) -> FieldDiff:
    """A field of strings (e.g. ``blob_reason``): equal or not, whatever the tolerance;
    a differing element counts as a difference of 1."""
    n = b.shape[0]
    differ = (b.astype(str) != c.astype(str)).reshape(n, -1)
    step = differ.any(axis=1) if differ.size else np.zeros(n, dtype=bool)
    first = int(np.argmax(step)) if step.any() else None
    return FieldDiff(field=name, shape=tuple(b.shape), tolerance=Tolerance(), max_abs=float(differ.any()),
                     max_rel=float(differ.any()), first_diff_step=first, first_violation_step=first,
                     n_violations=int(step.sum()))


#: Fields of a law's own making (its matrices, its task error): of other shapes for another law.
LAW_FIELDS = ("e1", "L", "W", "W_singular_values", "W_kernel_projector")


def compare_arrays(baseline: dict[str, np.ndarray], candidate: dict[str, np.ndarray],
                   tolerances: dict[str, Tolerance] | None = None, *,
                   laws_differ: bool = False) -> tuple[list[FieldDiff], list[str], list[str]]:
    """Every field the two runs share, step-aligned over their common steps.

    The common steps are the first ``min(len(baseline), len(candidate))``; :func:`compare_runs`
    counts a length difference as a difference.

    Args:
        baseline: the baseline's arrays by field, steps first.
        candidate: the candidate's arrays by field, steps first.
        tolerances: per field, overriding :data:`DEFAULT_TOLERANCES`.
        laws_differ: runs of two laws: a law's own field (:data:`LAW_FIELDS`) of other shapes is
            left out, listed on both sides.

    Returns:
        ``(diffs, only_in_baseline, only_in_candidate)``.

    Raises:
        BadInput: a field whose shape per step differs (otherwise): the two runs cannot be
            compared at all.
    """
    tols = {**DEFAULT_TOLERANCES, **(tolerances or {})}
    b, c = with_derived(baseline), with_derived(candidate)
    n = min(_n_steps(b), _n_steps(c))
    b, c = {k: v[:n] for k, v in b.items()}, {k: v[:n] for k, v in c.items()}
    diffs = []
    apart: list[str] = []
    for name in sorted(set(b) & set(c), key=_field_order):
        if np.shape(b[name]) != np.shape(c[name]):
            if laws_differ and name in LAW_FIELDS:
                apart.append(name)
                continue
            raise BadInput(f"field {name}: shape {np.shape(b[name])} in the baseline, {np.shape(c[name])} in the "
                           "candidate (different numbers of points or a different law?)")
        diffs.append(diff_field(name, b[name], c[name], tols.get(name, FALLBACK_TOLERANCE)))
    return diffs, sorted({*(set(b) - set(c)), *apart}), sorted({*(set(c) - set(b)), *apart})


def _n_steps(arrays: dict[str, np.ndarray]) -> int:
    lengths = {len(v) for v in arrays.values()}
    if len(lengths) != 1:
        raise BadInput(f"a run's fields have different lengths {sorted(lengths)}")
    return lengths.pop()


_ORDER = list(DEFAULT_TOLERANCES)


def _field_order(name: str) -> tuple[int, str]:
    return (_ORDER.index(name) if name in _ORDER else len(_ORDER), name)


def flatten(d: Any, prefix: str = "") -> dict[str, Any]:
    """Nested dicts as ``{"a.b.c": value}`` (lists are values)."""
    if not isinstance(d, dict):
        return {prefix: d}
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, dict) and v:
            out.update(flatten(v, key))
        else:
            out[key] = v
    return out


def diff_metadata(baseline: dict, candidate: dict, ignore: tuple[str, ...] = IGNORED_METADATA) -> list[MetaChange]:
    """The dotted metadata keys whose values differ.

    Args:
        baseline: the baseline's run metadata.
        candidate: the candidate's run metadata.
        ignore: fnmatch patterns of the keys (dotted, or their last part) left out.
    """
    fb, fc = flatten(baseline), flatten(candidate)
    out = []
    for key in sorted(set(fb) | set(fc)):
        if any(fnmatch.fnmatchcase(key, pat) or fnmatch.fnmatchcase(key.rsplit(".", 1)[-1], pat) for pat in ignore):
            continue
        vb, vc = fb.get(key), fc.get(key)
        if key not in fb or key not in fc or not _same(vb, vc):
            out.append(MetaChange(key, vb, vc))
    return out


def _same(a: Any, b: Any) -> bool:
    """Equal, with NaN equal to NaN (metadata floats)."""
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


def compare_runs(law_b: str, arrays_b: dict[str, np.ndarray], meta_b: dict,
                 law_c: str, arrays_c: dict[str, np.ndarray], meta_c: dict,
                 tolerances: dict[str, Tolerance] | None = None,
                 ignore_metadata: tuple[str, ...] = IGNORED_METADATA) -> Comparison:
    """Compare two runs over their common steps; a length difference is a difference (the comparison fails).

    Runs of two laws (a run and its replay with another law, two laws on one experiment)
    compare what they share: the commands, the features, the state; a law's own matrices of
    other shapes are left out (:func:`compare_arrays`), and a note says so.

    Args:
        law_b: the baseline's law.
        arrays_b: the baseline's arrays by field, steps first.
        meta_b: the baseline's run metadata.
        law_c: the candidate's law.
        arrays_c: the candidate's arrays by field, steps first.
        meta_c: the candidate's run metadata.
        tolerances: per field, overriding :data:`DEFAULT_TOLERANCES`.
        ignore_metadata: fnmatch patterns of metadata keys left out (:func:`diff_metadata`).
    """
    differ = law_b != law_c
    diffs, only_b, only_c = compare_arrays(arrays_b, arrays_c, tolerances, laws_differ=differ)
    nb, nc = _n_steps(with_derived(arrays_b)), _n_steps(with_derived(arrays_c))
    notes = []
    if differ:
        notes.append(f"runs of two laws: baseline {law_b}, candidate {law_c}; the differences are what the "
                     "laws do differently (v_cmd: the commands)")
    if nb != nc:
        notes.append(f"runs of different lengths: baseline {nb} steps, candidate {nc}; compared the first "
                     f"{min(nb, nc)}, the {abs(nb - nc)} step(s) only the {'baseline' if nb > nc else 'candidate'} "
                     "has count as a difference")
    return Comparison(law=law_b if not differ else f"{law_b} vs {law_c}", n_steps=min(nb, nc), fields=diffs,
                      metadata=diff_metadata(meta_b, meta_c, ignore_metadata),
                      only_in_baseline=only_b, only_in_candidate=only_c, notes=notes,
                      steps_baseline=nb, steps_candidate=nc)


def parse_tolerance(text: str) -> tuple[str, Tolerance]:
    """``FIELD=ABS[,REL]`` -> (field, Tolerance); REL defaults to 0.

    Args:
        text: ``FIELD=ABS`` or ``FIELD=ABS,REL``.

    Raises:
        InvalidValue: naming ``tolerance``, for a malformed ``text``.
    """
    name, sep, rest = text.partition("=")
    name = name.strip()
    if not sep or not name or not rest:
        raise InvalidValue("tolerance", f"{text!r}: write FIELD=ABS or FIELD=ABS,REL, e.g. v_cmd=1e-6,1e-4")
    parts = rest.split(",")
    if len(parts) > 2:
        raise InvalidValue("tolerance", f"{text!r}: at most two numbers (ABS,REL)")
    try:
        nums = [float(p) for p in parts]
        return name, Tolerance(nums[0], nums[1] if len(nums) > 1 else 0.0)
    except ValueError:
        raise InvalidValue("tolerance", f"{text!r}: ABS and REL must be finite numbers >= 0") from None


def load_tolerances(path: Path) -> dict[str, Tolerance]:
    """A tolerance file: ``[tolerance.FIELD]`` tables with ``abs`` and/or ``rel``."""
    doc = parse_toml(read_text(path, "tolerance file"), f"tolerance file {path}")
    if set(doc) - {"tolerance"} or not isinstance(doc.get("tolerance"), dict):
        raise BadInput(f"tolerance file {path}: expected only [tolerance.FIELD] tables")
    out = {}
    for name, t in doc["tolerance"].items():
        if not isinstance(t, dict) or set(t) - {"abs", "rel"} or not t:
            raise BadInput(f"tolerance file {path}: [tolerance.{name}] takes abs and/or rel")
        try:
            vals = {k: t.get(k, 0.0) for k in ("abs", "rel")}
            if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals.values()):
                raise ValueError
            out[name] = Tolerance(float(vals["abs"]), float(vals["rel"]))
        except ValueError:
            raise BadInput(f"tolerance file {path}: [tolerance.{name}] abs and rel must be numbers >= 0") from None
    return out


def check_tolerance_fields(tolerances: dict[str, Tolerance], fields: set[str]) -> None:
    """BadInput naming a tolerance given for a field neither run has (a typo would do nothing)."""
    for name in tolerances:
        if name not in fields:
            known = ", ".join(sorted(fields, key=_field_order))
            raise BadInput(f"tolerance for unknown field {name!r}; the runs have {known}")
