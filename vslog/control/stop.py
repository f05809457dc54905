"""When positioning has converged: the stop rules of the field's reference implementations.

* ``sumsq``: the sum of squares of the feature error in normalised image coordinates
  (``(u - u*) / Fu``, ``(v - v*) / Fv`` per camera, nominal focal lengths) is below the threshold:
  ViSP's ``task.getError().sumSquare() < X``;
* ``px``: the Euclidean norm of the pixel error ``|s - s*|`` is below the threshold: MVTB's
  ``eterm``.

Both are tested at a step's measured features, before its command is applied (as both
projects do): the step where a rule first holds is the last of positioning, and its index
(from 0) is the number of commands applied before it.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ..errors import InvalidValue
from ..model import PinholeCamera, Rig

#: The rules by name, with what each measures.
KINDS = {"sumsq": "sum of squares of the error in normalised image coordinates",
         "px": "norm of the pixel error |s - s*|"}


@dataclass(frozen=True)
class StopRule:
    """A stop rule of positioning; an unknown ``kind`` or a bad ``threshold`` is :class:`InvalidValue`.

    Attributes:
        kind: one of :data:`KINDS`.
        threshold: the bound, > 0 (a finite number; else the error names ``stop_<kind>``), in
            the unit of what the rule measures.
    """

    kind: str
    threshold: float

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise InvalidValue("stop", f"must be one of {', '.join(KINDS)}, got {self.kind!r}")
        x = self.threshold
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not (math.isfinite(x) and x > 0):
            raise InvalidValue(f"stop_{self.kind}", f"must be a finite number > 0, got {x!r}")
        object.__setattr__(self, "threshold", float(x))

    def error(self, rig: Rig, s: np.ndarray, s_star: np.ndarray) -> float:
        """The measured error this rule compares with its threshold."""
        e = np.asarray(s, dtype=float) - s_star
        if self.kind == "px":
            return float(math.sqrt(float(e @ e)))
        scale = _scale(rig.cameras)  # 1/Fu, 1/Fv per camera, repeated per point
        en = e.reshape(-1, scale.size) * scale
        return float(np.add.reduce(en * en, axis=None))  # np.sum's reduction, called without its dispatch

    def reached(self, rig: Rig, s: np.ndarray, s_star: np.ndarray) -> bool:
        return self.error(rig, s, s_star) < self.threshold

    def to_dict(self) -> dict:
        return {"kind": self.kind, "threshold": self.threshold, "measures": KINDS[self.kind]}


def normalising_scale(rig: Rig) -> np.ndarray:
    """``(1/Fu_0, 1/Fv_0, ..., 1/Fu_{N-1}, 1/Fv_{N-1})``: pixels from the principal point to
    normalised image coordinates, per camera of the (nominal) rig."""
    return _scale(rig.cameras).copy()


@functools.lru_cache(maxsize=256)
def _scale(cameras: tuple[PinholeCamera, ...]) -> np.ndarray:
    """:func:`normalising_scale` of these cameras, made once (a camera is immutable); read-only."""
    scale = np.array([1.0 / f for cam in cameras for f in (cam.fu, cam.fv)])
    scale.setflags(write=False)
    return scale
