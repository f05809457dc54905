"""Argument validation shared by the model functions: fail loudly, never return a silent NaN."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

#: Largest array checked element by element on Python floats (a law's features, depths and
#: twists, every step: cheaper than numpy's calls on so few); larger ones by numpy.
SMALL = 16


def _all_finite(arr: np.ndarray) -> bool:
    """Whether every element is finite: on Python floats for a few (cheaper than numpy's calls)."""
    if arr.size <= SMALL:
        return all(map(math.isfinite, arr.ravel().tolist()))
    return bool(np.isfinite(arr).all())  # the method: no dispatch through np.all


def _all_positive(arr: np.ndarray) -> bool:
    """Whether every element is > 0: on Python floats for a few, as :func:`_all_finite`."""
    if arr.size <= SMALL:
        return min(arr.ravel().tolist(), default=1.0) > 0
    return bool((arr > 0).all())


def as_float_array(name: str, value: ArrayLike, *, tail: tuple[int, ...] | None = None) -> np.ndarray:
    """``value`` as a finite float array.

    Args:
        name: the argument's name, for the message.
        value: the value checked.
        tail: the trailing shape it must have (None: any).

    Raises:
        ValueError: a wrong trailing shape or a non-finite element.
    """
    arr = np.asarray(value, dtype=float)
    if tail is not None and arr.shape[arr.ndim - len(tail):] != tail or (tail and arr.ndim < len(tail)):
        raise ValueError(f"{name} must have trailing shape {tail}, got shape {arr.shape}")
    if not _all_finite(arr):
        bad = float(arr[~np.isfinite(arr)].ravel()[0])
        raise ValueError(f"{name} must be finite, got {bad!r}")
    return arr


def positive(name: str, value: ArrayLike) -> np.ndarray:
    """A finite, strictly positive float (array); else ``ValueError`` naming the argument."""
    if type(value) is float or type(value) is int:  # a Python number (most calls): no array work
        x = float(value)
        if not math.isfinite(x):
            raise ValueError(f"{name} must be finite, got {x!r}")
        if x <= 0:
            raise ValueError(f"{name} must be > 0, got {x!r}")
        return np.asarray(x)
    arr = as_float_array(name, value)
    if not _all_positive(arr):
        bad = float(arr[arr <= 0].ravel()[0])
        raise ValueError(f"{name} must be > 0, got {bad!r}")
    return arr


def transform(name: str, value: ArrayLike) -> np.ndarray:
    """A (..., 4, 4) homogeneous transform with a proper rotation block."""
    T = as_float_array(name, value, tail=(4, 4))
    R = T[..., :3, :3]
    err = np.abs(R @ np.swapaxes(R, -1, -2) - np.eye(3)).max(initial=0.0)
    if err > 1e-6 or np.any(np.linalg.det(R) < 0):
        raise ValueError(f"{name} must hold a rotation matrix (orthonormal, det +1); R R^T - I = {err:.2e}")
    if np.any(np.abs(T[..., 3, :] - np.array([0.0, 0.0, 0.0, 1.0])) > 1e-12):
        raise ValueError(f"{name} must have last row (0, 0, 0, 1), got {T[..., 3, :].reshape(-1, 4)[0]}")
    return T


def image_side(name: str, value: object, maximum: int) -> int:
    """A whole number of pixels in ``1..maximum`` (an image width or height); else ``ValueError``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a whole number of pixels, got {value!r}")
    if not (np.isfinite(value) and value == int(value) and 1 <= value <= maximum):
        raise ValueError(f"{name} must be a whole number of pixels in 1..{maximum}, got {value!r}")
    return int(value)
