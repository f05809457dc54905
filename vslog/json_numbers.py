"""Numbers as JSON holds them: JSON has no NaN or infinity, so they are written as null (every
JSON vslog writes is strict, ``allow_nan=False``)."""

from __future__ import annotations

import math
from typing import Any


def finite_or_none(x: Any) -> float | None:
    """``float(x)`` when it is a finite number; None for NaN, infinities and non-numbers."""
    try:
        x = float(x)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None
