"""The secondary task's projection operators (Marey & Chaumette 2010, as ViSP's ``vpServo``).

For a task ``e`` with Jacobian ``J`` (``e_dot = J v``):

* the **classic** operator ``P = I - J+ J`` projects on ``ker J``: the secondary motion leaves
  every component of ``e`` unchanged, and has nothing to act on once ``J`` has full column rank;
* the **large** operator ``P_|e| = I - J^T e e^T J / (e^T J J^T e)`` only keeps the norm ``|e|``
  unchanged (``d|e|^2/dt = 2 e^T J P_|e| v = 0``): rank ``n - 1`` whatever the rank of ``J``, so
  the secondary task keeps ``n - 1`` degrees of freedom far from the goal. Near the goal it is
  ill-defined (``e -> 0``), so the two are blended with ViSP's switch
  ``sigma(|e|) = 1 / (1 + exp(-12 (|e| - e0) / (e1 - e0) + 6))`` between ``e0`` and ``e1``
  (1 above, 0 below): ``P = sigma P_|e| + (1 - sigma) P_classic``.

Everything broadcasts over leading batch dimensions (a run's steps at once).
"""

from __future__ import annotations

import numpy as np

#: ViSP's switch thresholds (vpServo::computeProjectionOperators), in the units of ``e``.
E0, E1 = 0.1, 0.7


def projection_switch(norm_e: np.ndarray, e0: float = E0, e1: float = E1) -> np.ndarray:
    """ViSP's ``sigma(|e|)``: 1 above ``e1``, 0 below ``e0``, the logistic between (module docstring).

    Args:
        norm_e: ``|e|``, (...).
        e0: the lower threshold, in the units of ``e``.
        e1: the upper threshold, in the units of ``e``.
    """
    n = np.asarray(norm_e, dtype=float)
    with np.errstate(over="ignore"):
        mid = 1.0 / (1.0 + np.exp(-12.0 * (n - e0) / (e1 - e0) + 6.0))
    return np.where(n > e1, 1.0, np.where(n >= e0, mid, 0.0))


def large_projection_operator(J: np.ndarray, e: np.ndarray, P_classic: np.ndarray, e0: float = E0,
                              e1: float = E1) -> np.ndarray:
    """``sigma P_|e| + (1 - sigma) P_classic`` (module docstring).

    Where ``J^T e = 0`` (at the goal, or an error the task cannot move) ``P_|e|`` is undefined
    and the classic operator is used.

    Args:
        J: the task's Jacobian, (..., m, n).
        e: the task, (..., m).
        P_classic: the classic operator ``I - J+ J``, (..., n, n).
        e0: the switch's lower threshold (:func:`projection_switch`).
        e1: the switch's upper threshold.

    Returns:
        The operator, (..., n, n).
    """
    J, e, P_classic = (np.asarray(x, dtype=float) for x in (J, e, P_classic))
    u = np.einsum("...mn,...m->...n", J, e)  # J^T e
    uu = np.einsum("...n,...n->...", u, u)  # e^T J J^T e
    sigma = projection_switch(np.sqrt(np.einsum("...m,...m->...", e, e)), e0, e1)
    ok = uu > 0
    safe = np.where(ok, uu, 1.0)
    P_norm = np.eye(J.shape[-1]) - u[..., :, None] * u[..., None, :] / safe[..., None, None]
    s = np.where(ok, sigma, 0.0)[..., None, None]
    return s * P_norm + (1.0 - s) * P_classic
