"""One control period of physics: robosuite's ``env.step`` for our task, without its bookkeeping.

robosuite 1.5.2's ``env.step(qdot)`` with ``lite_physics`` runs, per substep, ``mj_step1``, the
(patched) ``JOINT_VELOCITY`` controller, ``mj_step2``, and then updates every observable; before
each controller evaluation ``Controller.update`` computes the end-effector Jacobians and the
joint-space mass matrix, which a joint-velocity PID never reads, and after the last substep it
builds the whole observation dictionary. For our arm that bookkeeping costs most of a control
period's physics, several times the 20 ``mj_step`` of 1/600 s themselves (``vslog bench``'s
``physics`` stage and its bare-physics floor show what is left).

``JointVelocityPhysics.step`` does the same arithmetic in the same order (so the states are
bit-identical to ``env.step``, see ``tests/test_robosuite_physics.py``), per substep:

    err = qdot_goal - qvel,   derr = err - err_prev,   sum_err += err (unless saturated)
    tau = clip(kp err + ki sum_err + kd mean(last 5 derr) + qfrc_bias, actuator range)

with ``qdot_goal`` robosuite's ``scale_action`` of the command clipped to the velocity limits,
then ``tau`` clipped to the actuator ``ctrlrange``.
"""

from __future__ import annotations

import mujoco
import numpy as np
from robosuite.controllers.parts.generic.joint_vel import JointVelocityController
from robosuite.utils.buffers import RingBuffer

from .patches import pid_torques


class JointVelocityPhysics:
    """The PID state of a robosuite ``JointVelocityController`` and the substep loop around it."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, controller: JointVelocityController,
                 actuators: np.ndarray, substeps: int) -> None:
        """The controller's state, fresh.

        Args:
            model: the MuJoCo model.
            data: its data, stepped.
            controller: supplies the gains, limits and joint indexes (read once).
            actuators: the ``data.ctrl`` indexes of the arm's motors.
            substeps: physics steps per :meth:`step`, >= 1.
        """
        if substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        self.model, self.data = model, data
        self.controller = controller
        self.qvel_idx = np.asarray(controller.qvel_index)
        self.actuators = np.asarray(actuators)
        self.kp, self.ki, self.kd = (np.asarray(g, dtype=float) for g in (controller.kp, controller.ki, controller.kd))
        self.tau_min, self.tau_max = np.asarray(controller.actuator_min), np.asarray(controller.actuator_max)
        self.ctrl_lo = model.actuator_ctrlrange[self.actuators, 0].copy()
        self.ctrl_hi = model.actuator_ctrlrange[self.actuators, 1].copy()
        self.velocity_limits = controller.velocity_limits
        self.torque_compensation = bool(getattr(controller, "use_torque_compensation", True))
        self.substeps = int(substeps)
        self.reset()

    def reset(self) -> None:
        """A fresh controller, as robosuite's ``env.reset`` builds one."""
        n = self.qvel_idx.size
        self.goal = np.zeros(n)
        self.last_err = np.zeros(n)
        self.summed_err = np.zeros(n)
        self.derr_buf = RingBuffer(dim=n, length=5)
        self.saturated = False

    def set_goal(self, qdot: np.ndarray) -> None:
        """``JointVelocityController.set_goal``: scaled, then clipped to the velocity limits."""
        goal = self.controller.scale_action(np.asarray(qdot, dtype=float))
        if self.velocity_limits is not None:
            goal = np.clip(goal, self.velocity_limits[0], self.velocity_limits[1])
        self.goal = goal

    def _torques(self) -> np.ndarray:
        torques = pid_torques(self, np.array(self.goal) - np.array(self.data.qvel[self.qvel_idx]))
        if self.torque_compensation:
            torques = torques + self.data.qfrc_bias[self.qvel_idx]
        clipped = np.clip(torques, self.tau_min, self.tau_max)
        self.saturated = bool(np.any(clipped != torques))
        return clipped

    def step(self, qdot: np.ndarray) -> None:
        """Track joint velocities for ``substeps`` physics steps (lite physics).

        Args:
            qdot: the joint velocities, rad/s.
        """
        self.set_goal(qdot)
        m, d = self.model, self.data
        for _ in range(self.substeps):
            mujoco.mj_step1(m, d)
            d.ctrl[self.actuators] = np.clip(self._torques(), self.ctrl_lo, self.ctrl_hi)
            mujoco.mj_step2(m, d)
