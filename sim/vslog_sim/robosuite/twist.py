"""Resolved-rate control of the rig frame ``F_e``: a twist in, joint velocities out.

The MuJoCo site Jacobian gives the world-frame velocity of the ``F_e`` origin and the world
angular velocity: ``[p_dot; w] = [Jp; Jr] q_dot`` (world axes). The servo twist is expressed in
``F_e`` about its origin (docs/theory.md, section 1), so ``J_e = diag(w_R_e^T, w_R_e^T) [Jp; Jr]`` and
``v_e = J_e q_dot``. The arm has 7 joints for 6 task DOF: the one-dimensional null space of
``J_e`` (elbow self-motion) is used to stay near the home posture and away from joint limits.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np


def site_jacobian_e(model: mujoco.MjModel, data: mujoco.MjData, site_id: int,
                    dof: np.ndarray) -> np.ndarray:
    """``J_e`` (6, n): twist of the site frame, in the site frame, about its origin, per joint velocity.

    Args:
        model: the MuJoCo model.
        data: its data, holding current kinematics (``mj_kinematics`` + ``mj_comPos``).
        site_id: the site.
        dof: the dofs of the n joints.
    """
    jacp = np.zeros((3, model.nv))
    jacr = np.zeros((3, model.nv))
    mujoco.mj_jacSite(model, data, jacp, jacr, site_id)
    w_R_e = data.site_xmat[site_id].reshape(3, 3)
    return np.vstack([w_R_e.T @ jacp[:, dof], w_R_e.T @ jacr[:, dof]])


def damped_pinv(J: np.ndarray, eps: float, lambda_max: float) -> np.ndarray:
    """Damped least-squares inverse ``J^T (J J^T + l^2 I)^-1``, damped only near a singularity.

    ``l^2 = (1 - (s_min/eps)^2) lambda_max^2`` when the smallest singular value ``s_min < eps``,
    else 0 (the exact pseudo-inverse).

    Args:
        J: the Jacobian, (m, n).
        eps: the singular value below which the damping is on.
        lambda_max: the damping at a singularity.
    """
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    s_min = s[-1]
    lam2 = (1.0 - (s_min / eps) ** 2) * lambda_max**2 if s_min < eps else 0.0
    return (Vt.T * (s / (s**2 + lam2))) @ U.T


@dataclass
class TwistController:
    """``q_dot = J_e^+ v_e + (I - J_e^+ J_e) q_dot_0``, then scaled uniformly into the speed limits.

    ``q_dot_0 = -k_null grad H(q)`` with
    ``H = 1/2 sum ((q_i - h_i)/r_i)^2 + beta sum [B_i(q_i) - B_i'(h_i) q_i]``,
    ``B_i = (2 r_i)^2 / (4 (u_i - q_i)(q_i - l_i))``: a pull toward the home posture ``h``
    (``r_i`` the half range) plus the joint-limit barrier of Zghal et al., which grows without
    bound at a limit ``l_i``/``u_i``; its slope at home is subtracted so that home stays the
    minimum of ``H`` (no null-space drift while the twist is zero).
    Scaling all of ``q_dot`` by one factor keeps the direction of the commanded twist.

    Attributes:
        q_limits: the lower and upper limits ``l_i``, ``u_i``, rad, (n, 2).
        qdot_max: the speed limits, rad/s, (n,).
        q_home: the home posture ``h``, rad, (n,).
        k_null: the null-space gain ``k_null``.
        beta: the weight ``beta`` of the joint-limit barrier.
        eps: the singular value below which the pseudo-inverse is damped (:func:`damped_pinv`).
        lambda_max: the damping at a singularity (:func:`damped_pinv`).
        speed_margin: the fraction of the speed limit kept (headroom for the PID).
        last_scale: the factor applied at the last call (<= 1).
    """

    q_limits: np.ndarray
    qdot_max: np.ndarray
    q_home: np.ndarray
    k_null: float = 1.0
    beta: float = 0.05
    eps: float = 0.02
    lambda_max: float = 0.02
    speed_margin: float = 0.95
    last_scale: float = field(default=1.0, init=False)

    def null_velocity(self, q: np.ndarray) -> np.ndarray:
        """``q_dot_0 = -k_null grad H(q)``."""
        r = 0.5 * (self.q_limits[:, 1] - self.q_limits[:, 0])
        grad_home = (q - self.q_home) / r**2
        grad_lim = self._barrier_slope(q) - self._barrier_slope(self.q_home)
        return -self.k_null * (grad_home + self.beta * grad_lim)

    def _barrier_slope(self, q: np.ndarray) -> np.ndarray:
        """``dB/dq = (2r)^2 (2q - u - l) / (4 (u - q)^2 (q - l)^2)``."""
        lo, hi = self.q_limits[:, 0], self.q_limits[:, 1]
        d_hi, d_lo = np.maximum(hi - q, 1e-6), np.maximum(q - lo, 1e-6)
        return (hi - lo) ** 2 * (2 * q - hi - lo) / (4 * d_hi**2 * d_lo**2)

    def joint_velocity(self, J_e: np.ndarray, v_e: np.ndarray, q: np.ndarray,
                       qdot_null: np.ndarray | None = None) -> np.ndarray:
        """Joint velocities (n,) realising a twist of ``F_e``.

        Args:
            J_e: the arm's Jacobian at ``q`` (:func:`site_jacobian_e`), (6, n).
            v_e: the twist of ``F_e``, in ``F_e``, (6,).
            q: the joints, rad, (n,).
            qdot_null: joint velocities whose part in ``ker J_e`` is added too, rad/s, (n,) (a
                secondary task in joint space: the loop's joint-limit avoidance; None: none).
        """
        J_pinv = damped_pinv(J_e, self.eps, self.lambda_max)
        N = np.eye(J_e.shape[1]) - J_pinv @ J_e
        null = self.null_velocity(q) if qdot_null is None else self.null_velocity(q) + qdot_null
        qdot = J_pinv @ np.asarray(v_e, dtype=float) + N @ null
        ratio = np.max(np.abs(qdot) / (self.speed_margin * self.qdot_max))
        self.last_scale = 1.0 if ratio <= 1.0 else 1.0 / ratio
        return qdot * self.last_scale
