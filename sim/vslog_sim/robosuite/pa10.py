"""A PA-10-7C-style 7-DOF arm as a robosuite robot named ``"PA10"``.

Registration happens on import (``import vslog_sim.robosuite``): robosuite's ``RobotModelMeta``
adds every ``ManipulatorModel`` subclass to ``REGISTERED_ROBOTS`` under its class name, and
``register_robot_class("FixedBaseRobot")`` tells the env factory which ``Robot`` class drives
it. No file in site-packages is touched.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from robosuite.models.robots.manipulators.manipulator_model import ManipulatorModel
from robosuite.robots import register_robot_class

ASSETS = Path(__file__).resolve().parent / "assets"
PA10_XML = ASSETS / "pa10.xml"

#: Joint names in chain order (PA-10 naming: shoulder S1-S3, elbow E1-E2, wrist W1-W2).
JOINT_NAMES = ("S1", "S2", "S3", "E1", "E2", "W1", "W2")
#: Joint axes in their link frames (z/x/z/x/z/x/z).
JOINT_AXES = ("z", "x", "z", "x", "z", "x", "z")
#: Joint limits (deg), PA-10-7C.
JOINT_LIMITS_DEG = np.array([177.0, 94.0, 174.0, 137.0, 255.0, 165.0, 255.0])
#: Joint limits (rad), (7, 2) lower/upper.
JOINT_LIMITS = np.stack([-np.deg2rad(JOINT_LIMITS_DEG), np.deg2rad(JOINT_LIMITS_DEG)], -1)
#: Maximum joint speeds (rad/s), PA-10-7C.
MAX_JOINT_SPEED = np.array([1.0, 1.0, 2.0, 2.0, 6.28, 6.28, 6.28])
#: Link masses (kg), links 1..7.
LINK_MASSES = np.array([9.78, 8.41, 3.52, 4.31, 3.45, 1.46, 0.24])
#: Link offsets along the chain (m): base -> S2, S2 -> E1, E1 -> W1, W1 -> flange.
SHOULDER, UPPER_ARM, FOREARM, FLANGE = 0.315, 0.45, 0.50, 0.08

#: Home: elbow up, the flange axis horizontal along world +x (S2 + E1 + W1 = 90 deg), F_e 0.75 m
#: in front of the base and 0.50 m above it. E1 is the joint nearest a limit (94 of 137 deg);
#: servoing toward the object straightens the elbow, away from it. The yaw joints at zero do
#: not make a singularity here (the pitch chain is bent): see docs/simulation.md.
HOME_QPOS = np.deg2rad(np.array([0.0, 23.0, 0.0, 94.0, 0.0, -27.0, 0.0]))


@register_robot_class("FixedBaseRobot")
class PA10(ManipulatorModel):
    """PA-10-7C-style arm: our MJCF (``assets/pa10.xml``), one torque motor per joint.
    ``robots="PA10"`` works in stock single-arm tasks (default: Panda gripper on a Rethink mount,
    robosuite's BASIC/OSC_POSE controller); vslog's own task uses no gripper and no mount."""

    arms = ["right"]

    def __init__(self, idn: int | str = 0) -> None:
        super().__init__(str(PA10_XML), idn=idn)

    @property
    def default_base(self) -> str:
        return "RethinkMount"

    @property
    def default_gripper(self) -> dict[str, str]:
        return {"right": "PandaGripper"}

    @property
    def default_controller_config(self) -> dict[str, str]:
        # robosuite looks this name up in its own folder; not found, it falls back to its
        # BASIC composite (OSC_POSE), which is what stock tasks expect.
        return {"right": "default_pa10"}

    @property
    def init_qpos(self) -> np.ndarray:
        return HOME_QPOS.copy()

    @property
    def base_xpos_offset(self) -> dict:
        return {
            "bins": (-0.5, -0.1, 0),
            "empty": (-0.6, 0, 0),
            "table": lambda table_length: (-0.16 - table_length / 2, 0, 0),
        }

    @property
    def top_offset(self) -> np.ndarray:
        return np.array((0, 0, 1.0))

    @property
    def _horizontal_radius(self) -> float:
        return 0.5

    @property
    def arm_type(self) -> str:
        return "single"
