"""Joint-limit avoidance as a secondary task (Marey & Chaumette 2010; ViSP's
``vpServo::secondaryTaskJointLimitAvoidance``).

In joint space, with ``J1 = W J_e`` the law's task Jacobian (``J_e`` the arm's: ``v = J_e q_dot``)
and ``P`` the secondary task's projection operator there (classic ``I - J1+ J1``, or the large
one), each joint ``i`` outside its safe range gets a correction along ``P g_i`` (``g_i`` the unit
vector of joint ``i``, signed away from its nearer limit):

* the safe range is ``[q_min + rho D, q_max - rho D]`` (``D = q_max - q_min``); beyond it, up to
  ``rho rho1 D`` further (zone C2), the correction grows smoothly with ViSP's logistic
  ``lambda_l = 1 / (1 + exp(-12 (q - q_l0) / (q_l1 - q_l0) + 6))`` and its size ``b =
  |dq_i| / |(P g_i)_i|`` is clamped to 1; past that (zone C1) ``b`` is not clamped;
* ``q2_i = -lambda_l (1 + lambda_tune) b P g_i``, and ``q2 = sum_i q2_i``.

``dq`` is the joint velocity of the primary task, ``J_e+ v``. The loop adds the twist ``J_e q2``
to the law's command: with the classic ``P`` it lies in ``ker W`` (the task does not see it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import defaults
from ..errors import InvalidValue

#: ViSP's example values: act in the outer 10 % of each joint's range.
RHO, RHO1, LAMBDA_TUNE = defaults.JOINT_LIMIT_AVOIDANCE


@dataclass(frozen=True)
class JointLimitAvoidance:
    """ViSP's joint-limit avoidance (module docstring); a value out of its interval is :class:`InvalidValue`.

    Attributes:
        rho: the share of each joint's range at either end where the avoidance acts,
            ``0 < rho < 0.5``.
        rho1: the share of that zone where the correction grows smoothly (zone C2),
            ``0 < rho1 <= 1``.
        lambda_tune: the extra gain ``lambda_tune >= 0`` (at most 1e6).
    """

    rho: float = RHO
    rho1: float = RHO1
    lambda_tune: float = LAMBDA_TUNE

    def __post_init__(self) -> None:
        for name, low, high in (("rho", 0.0, 0.5), ("rho1", 0.0, 1.0), ("lambda_tune", 0.0, 1e6)):
            v = getattr(self, name)
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            if not ok or not (low < v <= high if name == "rho1" else low < v < high if name == "rho"
                              else low <= v <= high):
                interval = {"rho": "(0, 0.5)", "rho1": "(0, 1]", "lambda_tune": "[0, 1e6]"}[name]
                raise InvalidValue(name, f"must be a number in {interval}, got {v!r}")

    def joint_velocity(self, q: np.ndarray, dq: np.ndarray, q_limits: np.ndarray, P: np.ndarray) -> np.ndarray:
        """``q2`` (n,): the secondary joint velocity (ViSP's loop, joint by joint).

        Args:
            q: the joints, rad, (n,).
            dq: the primary task's joint velocity ``J_e+ v``, rad/s, (n,).
            q_limits: the limits ``(q_min, q_max)`` of each joint, rad, (n, 2).
            P: the projection operator in joint space, (n, n).
        """
        q, dq, P = np.asarray(q, dtype=float), np.asarray(dq, dtype=float), np.asarray(P, dtype=float)
        lo, hi = np.asarray(q_limits, dtype=float).T
        span = hi - lo
        l0_min, l0_max = lo + self.rho * span, hi - self.rho * span
        l1_min, l1_max = l0_min - self.rho * self.rho1 * span, l0_max + self.rho * self.rho1 * span
        q2 = np.zeros(q.size)
        for i in range(q.size):
            if l0_min[i] < q[i] < l0_max[i]:
                continue
            g = -1.0 if q[i] < l0_min[i] else 1.0 if q[i] > l0_max[i] else 0.0
            Pg = P[:, i] * g
            Pg_abs = abs(Pg[i])
            b = abs(dq[i]) / Pg_abs if Pg_abs >= 10 * np.finfo(float).eps else 1.0
            if q[i] < l1_min[i] or q[i] > l1_max[i]:  # zone C1: as much as it takes
                q2 += -(1 + self.lambda_tune) * b * Pg
                continue
            lam_l = 0.0  # zone C2: a smooth onset, b clamped to 1
            if l0_max[i] <= q[i] <= l1_max[i]:
                lam_l = 1 / (1 + math.exp(-12 * ((q[i] - l0_max[i]) / (l1_max[i] - l0_max[i])) + 6))
            elif l1_min[i] <= q[i] <= l0_min[i]:
                lam_l = 1 / (1 + math.exp(-12 * ((q[i] - l0_min[i]) / (l1_min[i] - l0_min[i])) + 6))
            q2 += -lam_l * (1 + self.lambda_tune) * min(b, 1.0) * Pg
        return q2

    def to_dict(self) -> dict:
        return {"rho": float(self.rho), "rho1": float(self.rho1), "lambda_tune": float(self.lambda_tune)}
