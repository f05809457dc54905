"""The secondary task's projection operator, a law option (ViSP's ``vpServo::secondaryTask``).

``classic``: ``P = I - W+ W``, the paper's (eq. 10): the secondary motion lies in ``ker W``.
``large``: Marey & Chaumette 2010, ViSP's "large projection operator": far from the goal the
secondary motion only has to keep the norm of the task error ``e1`` (``P_|e|``, rank 5 whatever
the rank of ``W``), with ViSP's switch to the classic operator between ``|e1| = e0`` and ``e1``
(:mod:`vslog.model.projection`; the thresholds are in the units of the law's ``e1``: metres for
real stereo, pixels for stacked mono).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InvalidValue
from ..model import large_projection_operator
from ..model.projection import E0, E1

KINDS = ("classic", "large")


@dataclass(frozen=True)
class Projector:
    """The projection operator of a law's secondary task.

    Attributes:
        kind: "classic" or "large".
        e0: where the large operator's switch starts, in the units of ``e1`` (ViSP's 0.1).
        e1: where it ends, ``e0 < e1`` (ViSP's 0.7).
    """

    kind: str = "classic"
    e0: float = E0
    e1: float = E1

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise InvalidValue("projector", f"must be one of {', '.join(KINDS)}, got {self.kind!r}")
        ok = all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                 for x in (self.e0, self.e1))
        if not ok or not 0 <= self.e0 < self.e1:
            raise InvalidValue("projector_switch", f"must be two numbers 0 <= e0 < e1, got {self.e0!r}, {self.e1!r}")

    @classmethod
    def of(cls, value: Projector | str) -> Projector:
        return value if isinstance(value, Projector) else cls(str(value))

    @property
    def classic(self) -> bool:
        return self.kind == "classic"

    def matrix(self, W: np.ndarray, e1: np.ndarray, P: np.ndarray) -> np.ndarray:
        """The operator applied to ``v_sec`` (batched).

        Args:
            W: the task's Jacobian, (..., m, 6).
            e1: the task, (..., m).
            P: the classic operator ``I - W+ W``, (..., 6, 6).
        """
        return P if self.classic else large_projection_operator(W, e1, P, self.e0, self.e1)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "e0": float(self.e0), "e1": float(self.e1)}
