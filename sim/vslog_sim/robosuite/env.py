"""The robosuite task of vslog: the PA10 with the stereo rig (or a rig of 1-4 cameras) on its
flange, in front of the object.

``StereoServoEnv`` is a ``ManipulationEnv`` like the stock tasks: robosuite builds the robot
(``PA10``, no gripper, no mount), merges our arena (``assets/scene.xml``) and compiles. We add
the rig to the flange body of the robot model before the merge, and set the physics timestep
to 1/600 s in the model and in robosuite's macros (both are read: the macro fixes the number of
substeps per ``env.step``, the model option the integration step).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from typing import Any

import numpy as np
import robosuite.macros as macros
from robosuite.controllers import load_composite_controller_config
from robosuite.environments.manipulation.manipulation_env import ManipulationEnv
from robosuite.models.arenas import Arena
from robosuite.models.tasks import ManipulationTask

from vslog.model import Rig, StereoRig
from vslog.model.se3 import matrix_to_quat

from .pa10 import ASSETS

#: Control rate (Hz) of the paper's loop, and its physics: 20 substeps of 1/600 s per control step.
CONTROL_FREQ = 30
SUBSTEPS = 20


def timestep(substeps: int) -> float:
    """The physics step for ``substeps`` per control period: ``1 / (30 N)``, not ``(1/30) / N``,
    so that 20 substeps give 1/600 s to the last bit (``(1/30) / 20`` is one ulp less)."""
    return 1.0 / (CONTROL_FREQ * substeps)


#: F_e sits this far in front of the flange, along the flange axis (m).
RIG_OFFSET = 0.05
#: Names of what we add to the model (not prefixed by robosuite: we add them after naming).
E_SITE, RIG_BODY, CAM_L, CAM_R = "vslog_e", "vslog_rig", "vslog_cam_l", "vslog_cam_r"
OBJECT_BODY, OBJECT_SITE = "vslog_object", "vslog_object_centroid"
STAND_BODY, MARKER_BODY = "vslog_stand", "vslog_marker"
#: Pixel pitch of the simulated sensors (m): only sets the MuJoCo ``sensorsize``; with
#: ``focalpixel`` the intrinsics are in pixels and the pitch cancels.
PIXEL_PITCH = 1e-5
#: Our camera frame (x right, y down, z forward) in MuJoCo's (X right, Y up, looking along -Z).
MJCAM_R_CAM = np.diag([1.0, -1.0, -1.0])

CONTROLLER_JSON = ASSETS / "pa10_joint_velocity.json"
SCENE_XML = ASSETS / "scene.xml"


def _fmt(a) -> str:
    return " ".join(repr(float(x)) for x in np.ravel(a))


def camera_name(rig: Rig, frame: str) -> str:
    """The MuJoCo name of a rig camera: the stereo pair's ``vslog_cam_l``, ``vslog_cam_r``,
    ``vslog_cam_c0``, ... for a rig of N cameras."""
    return {"l": CAM_L, "r": CAM_R}[frame] if isinstance(rig, StereoRig) else f"vslog_cam_{frame}"


def rig_body(rig: Rig, offset: float = RIG_OFFSET) -> ET.Element:
    """The rig as an MJCF body for the flange.

    Frame ``F_e`` is turned 180 deg about the flange z axis (so that, with the arm at home, x is
    right and y down); the body holds the ``F_e`` site, a bar with a camera housing behind each
    optical centre, and the true cameras. A camera of ours with pose ``e_T_c`` becomes a MuJoCo
    camera at ``e_t_c`` with orientation ``e_R_c diag(1, -1, -1)`` (MuJoCo cameras look along
    their -Z with Y up).

    Args:
        rig: the true rig.
        offset: where ``F_e`` sits along the flange z axis, m.
    """
    body = ET.Element("body", name=RIG_BODY, pos=_fmt([0, 0, offset]), quat="0 0 0 1")
    ET.SubElement(body, "inertial", pos="0 0 -0.025", mass="0.35", diaginertia="0.0009 0.0002 0.0009")
    ET.SubElement(body, "site", name=E_SITE, pos="0 0 0", size="0.004", rgba="0 1 0 1", group="5")
    dark, grey = "0.12 0.12 0.14 1", "0.30 0.32 0.36 1"
    common: dict[str, Any] = {"contype": "0", "conaffinity": "0", "group": "1"}
    ET.SubElement(body, "geom", name="vslog_rig_post", type="cylinder", size=_fmt([0.02, 0.006]),
                  pos=_fmt([0, 0, 0.006 - offset]), rgba=grey, **common)
    ET.SubElement(body, "geom", name="vslog_rig_bar", type="box", size=_fmt([0.085, 0.016, 0.010]),
                  pos=_fmt([0, 0, 0.022 - offset]), rgba=grey, **common)
    for side, cam in zip(rig.frame_ids, rig.cameras, strict=True):
        name = camera_name(rig, side)
        t = cam.e_T_c[:3, 3]
        # housings end 4 mm behind the optical centre: nothing of the rig is in the field of view
        ET.SubElement(body, "geom", name=f"vslog_rig_housing_{side}", type="box", size=_fmt([0.016, 0.016, 0.012]),
                      pos=_fmt(t + cam.e_T_c[:3, :3] @ [0, 0, -0.016]), rgba=dark, **common)
        ET.SubElement(body, "camera", name=name, mode="fixed", pos=_fmt(t),
                      quat=_fmt(matrix_to_quat(cam.e_T_c[:3, :3] @ MJCAM_R_CAM)[[3, 0, 1, 2]]),  # MJCF: (w, x, y, z)
                      resolution=f"{cam.width} {cam.height}",
                      sensorsize=_fmt([cam.width * PIXEL_PITCH, cam.height * PIXEL_PITCH]),
                      focalpixel=_fmt([cam.fu, cam.fv]), principalpixel="0 0")
    return body


#: k-point targets: the body carrying the markers (world-aligned: the object frame) and its sites.
TARGET_BODY = "vslog_target"
TARGET_SITE = "vslog_target_marker{}"
#: Marker discs: radius and half-thickness (m), facing the rig (axis along world x).
MARKER_DISC = (0.015, 0.001)


def target_body(target, facing=(1.0, 0.0, 0.0)) -> ET.Element:
    """The markers of a :class:`vslog.target.Target` as one static body (the object frame).

    The body is world-aligned unless an experiment poses it, and placed at reset. Per marker it
    holds a site at its position and a disc of its colour (a flat patch: its silhouette centroid
    is its centre, seen head-on).

    Args:
        target: the target.
        facing: the direction the discs face the rig along, in the object frame.
    """
    body = ET.Element("body", name=TARGET_BODY, pos="0 0 -5")
    for i, m in enumerate(target.markers):
        ET.SubElement(body, "site", name=TARGET_SITE.format(i), pos=_fmt(m.position_o), size="0.002", group="5")
        ET.SubElement(body, "geom", name=f"vslog_target_disc{i}", type="cylinder", pos=_fmt(m.position_o),
                      size=_fmt(MARKER_DISC), zaxis=_fmt(facing), rgba=_fmt([*m.colour.rgb, 1.0]), contype="0",
                      conaffinity="0", group="1")
    return body


class ServoArena(Arena):
    """``assets/scene.xml``: grey floor and walls, the object on its stand, the test marker;
    with a k-point ``target``, its markers too (:func:`target_body`)."""

    def __init__(self, target=None, facing=(1.0, 0.0, 0.0)) -> None:
        """The arena, with a target's markers.

        Args:
            target: a k-point target (None: the orange object alone).
            facing: the direction its discs face, in the object frame (:func:`target_body`).
        """
        super().__init__(str(SCENE_XML))
        if target is not None:
            self.worldbody.append(target_body(target, facing))


class StereoServoEnv(ManipulationEnv):
    """PA10 + stereo rig + object, 30 Hz control, joint-velocity actions.

    The action is the 7 joint velocities (rad/s) for the next control period; robosuite's
    (patched) ``JOINT_VELOCITY`` controller tracks them at the physics rate.
    """

    def __init__(self, rig: Rig, *, rig_offset: float = RIG_OFFSET, target=None,
                 substeps: int = SUBSTEPS, facing=(1.0, 0.0, 0.0)) -> None:
        """The environment of a rig.

        Args:
            rig: the true rig, built into the model.
            rig_offset: where ``F_e`` sits along the flange z axis, m (:func:`rig_body`).
            target: the k-point markers (None: the orange object alone).
            substeps: physics steps per control period (20: 1/600 s).
            facing: the direction the markers' discs face, in the object frame.
        """
        self.rig = rig
        self.rig_offset = float(rig_offset)
        self.target = target  # k-point markers (None: the orange object alone)
        self.facing = tuple(float(x) for x in facing)  # the markers' discs, in the object frame
        self.timestep = timestep(substeps)  # read by _load_model, during the base class' construction
        saved = macros.SIMULATION_TIMESTEP
        macros.SIMULATION_TIMESTEP = self.timestep  # read once, in initialize_time() at construction
        try:
            super().__init__(
                robots="PA10",
                controller_configs=load_composite_controller_config(controller=str(CONTROLLER_JSON)),
                base_types="NullMount",
                gripper_types=None,
                initialization_noise=None,
                use_camera_obs=False,
                has_renderer=False,
                has_offscreen_renderer=False,  # we render with our own mujoco.Renderer
                control_freq=CONTROL_FREQ,
                lite_physics=True,
                horizon=2**31 - 1,
                ignore_done=True,
                hard_reset=False,  # hard resets corrupt later frames (docs/simulation.md, section 7)
                renderer="mujoco",
            )
        finally:
            macros.SIMULATION_TIMESTEP = saved

    def _load_model(self) -> None:
        super()._load_model()  # loads the robot models
        robot_model = self.robots[0].robot_model
        robot_model.set_base_xpos([0.0, 0.0, 0.0])
        hand = robot_model.worldbody.find(f".//body[@name='{robot_model.eef_name['right']}']")
        hand.append(rig_body(self.rig, self.rig_offset))
        self.model = ManipulationTask(mujoco_arena=ServoArena(self.target, self.facing), mujoco_robots=[robot_model])
        root = self.model.root
        option = root.find("option")
        if option is None:
            option = ET.SubElement(root, "option")
        option.set("timestep", repr(self.timestep))
        visual = root.find("visual")
        if visual is None:
            visual = ET.SubElement(root, "visual")
        quality = visual.find("quality")
        if quality is None:
            quality = ET.SubElement(visual, "quality")
        # read only when a render context is created: must be in the model (docs/simulation.md, section 7)
        quality.set("offsamples", "0")
        quality.set("shadowsize", "0")
        # coarser tessellation of spheres/capsules/cylinders: llvmpipe pays per vertex, and the
        # arm (out of view) is all cylinders (docs/simulation.md, section 7)
        quality.set("numslices", "12")
        quality.set("numstacks", "6")

    def _initialize_sim(self, xml_string=None) -> None:
        super()._initialize_sim(xml_string)
        if abs(self.sim.model.opt.timestep - self.timestep) > 1e-12:
            raise RuntimeError(f"model timestep {self.sim.model.opt.timestep} != {self.timestep}")

    def reward(self, action=None) -> float:
        return 0.0

    def _check_success(self) -> bool:
        return False
