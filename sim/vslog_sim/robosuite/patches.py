"""Runtime fix of robosuite 1.5.2's ``JOINT_VELOCITY`` controller (no site-packages edit).

In 1.5.2 ``JointVelocityController.__init__`` ends with ``self.torque_compensation = ...``, but
``torque_compensation`` is a read-only property of the base ``Controller`` (the gravity and
Coriolis torques ``qfrc_bias``), so construction raises ``AttributeError: property
'torque_compensation' ... has no setter``; ``run_controller`` then tests that array for truth.
Upstream later renamed the flag ``use_torque_compensation``. We do the same: a setter that stores
the flag under the new name, and a ``run_controller`` that tests the flag and adds the torques.
"""

from __future__ import annotations

import numpy as np
from robosuite.controllers.parts.controller import Controller
from robosuite.controllers.parts.generic.joint_vel import JointVelocityController

_APPLIED = False


def _set_use_torque_compensation(self: JointVelocityController, value) -> None:
    self.use_torque_compensation = bool(value)


def pid_torques(pid, err: np.ndarray) -> np.ndarray:
    """One PID update of the 1.5.2 joint-velocity controller: ``kp e + ki sum(e) + kd mean(last de)``.

    The sum is frozen while the last torques saturated.

    Args:
        pid: holds ``kp, ki, kd, last_err, summed_err, derr_buf, saturated`` (updated here).
        err: the velocity error ``e``, rad/s.
    """
    derr = err - pid.last_err
    pid.last_err = err
    pid.derr_buf.push(derr)
    if not pid.saturated:  # anti-windup
        pid.summed_err += err
    return pid.kp * err + pid.ki * pid.summed_err + pid.kd * pid.derr_buf.average


def _run_controller(self: JointVelocityController) -> np.ndarray:
    """PID on the joint-velocity error plus ``qfrc_bias`` (the 1.5.2 maths, with the flag fixed):
    ``tau = kp e + ki sum(e) + kd mean(de) [+ qfrc_bias]``, clipped to the actuator range."""
    if self.goal_vel is None:
        self.set_goal(np.zeros(self.joint_dim))
    self.update()
    if self.interpolator is not None and self.interpolator.order == 1:
        self.current_vel = self.interpolator.get_interpolated_goal()
    else:
        self.current_vel = np.array(self.goal_vel)
    torques = pid_torques(self, self.current_vel - self.joint_vel)
    if getattr(self, "use_torque_compensation", True):
        torques = torques + Controller.torque_compensation.fget(self)
    self.torques = self.clip_torques(torques)
    self.saturated = bool(np.any(self.torques != torques))
    Controller.run_controller(self)
    return self.torques


def apply() -> None:
    """Install the fix once per process (idempotent)."""
    global _APPLIED
    if _APPLIED:
        return
    JointVelocityController.torque_compensation = property(Controller.torque_compensation.fget,
                                                           _set_use_torque_compensation)
    JointVelocityController.run_controller = _run_controller
    _APPLIED = True
