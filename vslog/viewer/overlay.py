"""Many runs in one recording: a step field overlaid across the runs (``vslog view --overlay FIELD``),
one colour per run, the runs named by what differs between them.

A field is a column of the run's table (``vslog.log.tables``: ``v_cmd.5`` is W_z, ``s.1`` is
v_l, ``z_hat``, ``e1.2``, ...). Each run's values go to ``/<root>/series/overlay/<field>``, a line
named by the run's label in the run's colour; the blueprint's "overlay" tab plots each field for
every run that has it (a run without it, say ``s.5`` of a one-point run, is left out of that plot,
and :func:`overlay_fields` says so).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import InvalidValue
from ..log.tables import columns
from . import layout

#: the field overlaid when none is asked for: W_z, the paper's point
DEFAULT_FIELDS = ("v_cmd.5",)


def entity_name(text: str) -> str:
    """``text`` as one entity path part: letters, digits, ``_`` and ``-`` (others become ``_``)."""
    return re.sub(r"[^A-Za-z0-9_\-]+", "_", text).strip("_") or "run"


def label_roots(labels: Sequence[str]) -> list[str]:
    """Entity roots from run labels (:func:`entity_name`), made unique."""
    roots: list[str] = []
    for lab in labels:
        root = entity_name(lab)
        while root in roots:
            root += "_"
        roots.append(root)
    return roots


def overlay_path(root: str, name: str) -> str:
    return f"/{root}/series/overlay/{entity_name(name)}"


@dataclass
class Overlay:
    """The fields overlaid, each with the roots of the runs that have it, and their y ranges."""

    fields: list[str]
    roots: dict[str, list[str]] = field(default_factory=dict)  # field -> roots holding it
    y_ranges: dict[str, tuple[float, float]] = field(default_factory=dict)
    trajectories: list[str] = field(default_factory=list)  # roots with a rig trajectory


def field_values(arrays: dict[str, np.ndarray], name: str) -> np.ndarray | None:
    """The run's values of a table column, as floats; None when the run has no such number."""
    col = columns(arrays).get(name)
    if col is None or col.dtype == object:
        return None
    return np.asarray(col, dtype=float)


def overlay_fields(runs, roots: Sequence[str], labels: Sequence[str],
                   names: Sequence[str]) -> tuple[Overlay, dict[tuple[str, str], np.ndarray], list[str]]:
    """The fields overlaid across runs.

    Args:
        runs: the runs (``RunLog``).
        roots: their entity roots.
        labels: their labels, naming them in the notes.
        names: the fields, columns of the run's table (``v_cmd.5``, ``z_hat``, ...).

    Returns:
        The :class:`Overlay` (each field with the runs that have it), the values by (root,
        field), and sentences naming the runs left out.

    Raises:
        InvalidValue: ``("overlay", ...)`` for a field no run has.
    """
    ov = Overlay(fields=list(dict.fromkeys(names)))
    values: dict[tuple[str, str], np.ndarray] = {}
    notes: list[str] = []
    for name in ov.fields:
        missing = []
        for run, root, lab in zip(runs, roots, labels, strict=True):
            v = field_values(run.arrays, name)
            if v is None:
                missing.append(lab)
                continue
            values[(root, name)] = v
            ov.roots.setdefault(name, []).append(root)
        if name not in ov.roots:
            known = [k for k, c in columns(runs[0].arrays).items() if c.dtype != object]
            raise InvalidValue("overlay", f"{name!r}: no run has such a number (a column of the run's table, "
                                          f"e.g. {', '.join(known[:3])}, v_cmd.5, z_hat)")
        if missing:
            notes.append(f"overlay {name}: left out {', '.join(missing)} (no such field)")
        y = layout.union_range(layout.value_range(values[(r, name)], 1e-3) for r in ov.roots[name])
        if y is not None:
            ov.y_ranges[name] = y
    return ov, values, notes
