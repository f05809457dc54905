"""Numbers as JSON holds them: JSON has no NaN or infinity, so they are written as null (every
JSON vslog writes is strict, ``allow_nan=False``)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def finite_or_none(x: Any) -> float | None:
    """``float(x)`` when it is a finite number; None for NaN, infinities and non-numbers."""
    try:
        x = float(x)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def finite_list(values: Any) -> list[float | None]:
    """:func:`finite_or_none` of every element of ``values`` (an array of any shape, flattened in
    C order, or a sequence of numbers)."""
    return [finite_or_none(x) for x in np.asarray(values, dtype=float).ravel()]
