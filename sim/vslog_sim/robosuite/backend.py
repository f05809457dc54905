"""``RobosuiteBackend``: the :class:`vslog_sim.backend.Backend` of vslog on robosuite 1.5 / MuJoCo 3.3.

One step (``dt = 1/30`` s): the commanded twist ``v_e`` of ``F_e`` becomes joint velocities
(:class:`~vslog_sim.robosuite.twist.TwistController`, from the MuJoCo site Jacobian of ``F_e``),
20 physics substeps of 1/600 s track them with robosuite's (patched) ``JOINT_VELOCITY``
controller (:mod:`~vslog_sim.robosuite.physics`: ``env.step``'s arithmetic without its
bookkeeping), the two true cameras render 640x480 images and the blob vision measures the
features, both cameras at once (:mod:`~vslog_sim.robosuite.cameras`).

One backend per process: robosuite's hard resets corrupt later frames (docs/simulation.md, section 7).
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from array import array
from pathlib import Path

import mujoco
import numpy as np
import robosuite

from vslog.model import invert, make_transform, matrix_to_quat, se3_log, transform_points
from vslog.scenario import Scenario
from vslog.step import BlobStats, Observation
from vslog.vision import BlobDetector, MarkerDetector

from . import env as _env
from .cameras import CameraFrame, StereoCameras
from .pa10 import HOME_QPOS, JOINT_LIMITS, JOINT_NAMES, MAX_JOINT_SPEED
from .physics import JointVelocityPhysics
from .twist import TwistController, site_jacobian_e

#: Stages timed per step, in milliseconds (see ``RobosuiteBackend.last_stage_ms``). Named apart
#: from the experiment loop's own stages ("backend", "control", "logging").
STAGES = ("twist", "physics", "cameras", "render_l", "render_r", "vision_l", "vision_r")


def _blob(frame: CameraFrame) -> BlobStats:
    assert frame.blob is not None  # captured with the detector
    return frame.blob


def _pose(xpos: np.ndarray, xmat: np.ndarray) -> np.ndarray:
    return make_transform(np.asarray(xmat, dtype=float).reshape(3, 3), np.asarray(xpos, dtype=float))


class RobosuiteBackend:
    """The PA10 with the scenario's *true* rig (the stereo pair, or 1-4 cameras), servoing on the
    orange object or a target's markers.

    After each ``reset``/``step``: ``last_stage_ms`` holds that call's timings (ms) for ``twist``
    (Jacobian + q_dot), ``physics`` (the substeps + kinematics), ``cameras`` (wall time of
    both cameras, rendered and measured concurrently) and, within it, per camera ``render_l``,
    ``render_r``, ``vision_l``, ``vision_r`` (all 0 without rendering); ``timings`` the per-step
    values since the last reset, plus ``total`` (the whole ``step`` call); ``stage_medians()``
    their medians.
    """

    name = "robosuite"
    dt = 1.0 / _env.CONTROL_FREQ

    def __init__(self, scenario: Scenario, *, render: bool = True, image_size: tuple[int, int] = (640, 480),
                 detector: BlobDetector | None = None, twist_controller: TwistController | None = None,
                 target=None, feature: str = "centroid", substeps: int = _env.SUBSTEPS,
                 e_T_object: np.ndarray | None = None) -> None:
        """The simulator of a scenario.

        Args:
            scenario: the scenario: its ``true`` rig is built into the model, its ``object_in_e``
                fixes where the object stands.
            render: render the cameras (False: no images, features from projecting the true
                object point through the true cameras).
            image_size: (W, H), px: must equal the true cameras' size (the intrinsics are in
                pixels of that image).
            detector: the blob vision of the orange object (None: a :class:`vslog.vision.BlobDetector`
                with ``feature``).
            twist_controller: the twist controller (None: defaults from the PA-10 limits and
                home posture).
            target: the markers (None or one marker: the orange object; k > 1: coloured discs at
                the markers, found by colour, see :class:`vslog.vision.MarkerDetector`).
            feature: the blob's point feature, when no ``detector`` is given: ``centroid`` or
                ``bbox_center``.
            substeps: physics steps per control period: 20, a 1/600 s timestep; below 15 the
                joint-velocity PID no longer tracks (docs/simulation.md section 5).
            e_T_object: the object's start pose in ``F_e`` at the home posture, 4x4, an
                experiment's (None: ``object_in_e`` with world-aligned axes).

        Raises:
            ValueError: ``substeps`` not an integer >= 1, or ``image_size`` not the cameras'.
        """
        if isinstance(substeps, bool) or not isinstance(substeps, int | np.integer) or substeps < 1:
            raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
        self.substeps = int(substeps)
        self.scenario = scenario
        self.target = target
        self._e_T_object = None if e_T_object is None else np.asarray(e_T_object, dtype=float)
        #: k > 1 (or a posed object): the markers are coloured discs on their own body, the orange
        #: object is parked away
        self._k_target = target if target is not None and (target.k > 1 or self._e_T_object is not None) else None
        self.rig = scenario.true
        self.render = bool(render)
        self.width, self.height = (int(image_size[0]), int(image_size[1]))
        for cam in self.rig.cameras:
            if (cam.width, cam.height) != (self.width, self.height):
                raise ValueError(f"image_size {image_size} differs from the true camera size "
                                 f"{(cam.width, cam.height)}: the intrinsics would not match")
        self.detector = detector or BlobDetector(feature=feature)
        self.twist = twist_controller or TwistController(q_limits=JOINT_LIMITS, qdot_max=MAX_JOINT_SPEED,
                                                         q_home=HOME_QPOS)
        # the discs face the rig at the start: along the object frame's direction to F_e's origin
        facing = (1.0, 0.0, 0.0) if self._e_T_object is None else tuple(invert(self._e_T_object)[:3, 3])
        self.env = _env.StereoServoEnv(self.rig, target=self._k_target, substeps=self.substeps, facing=facing)
        self.model: mujoco.MjModel = self.env.sim.model._model
        self.data: mujoco.MjData = self.env.sim.data._data
        if abs(self.model.opt.timestep * self.substeps - self.dt) > 1e-12:
            raise RuntimeError(f"physics timestep is not dt/{self.substeps}")
        robot = self.env.robots[0]
        self._qpos_idx = np.asarray(robot._ref_joint_pos_indexes)
        self._qvel_idx = np.asarray(robot._ref_joint_vel_indexes)
        names = lambda kind, n: mujoco.mj_name2id(self.model, kind, n)  # noqa: E731
        self._e_site = names(mujoco.mjtObj.mjOBJ_SITE, _env.E_SITE)
        self._obj_site = names(mujoco.mjtObj.mjOBJ_SITE, _env.OBJECT_SITE)
        self._obj_body = names(mujoco.mjtObj.mjOBJ_BODY, _env.OBJECT_BODY)
        self._stand_body = names(mujoco.mjtObj.mjOBJ_BODY, _env.STAND_BODY)
        self._marker_body = names(mujoco.mjtObj.mjOBJ_BODY, _env.MARKER_BODY)
        self._base_body = names(mujoco.mjtObj.mjOBJ_BODY, robot.robot_model.root_body)
        self._flange_body = names(mujoco.mjtObj.mjOBJ_BODY, robot.robot_model.eef_name["right"])
        self._cams = {f: names(mujoco.mjtObj.mjOBJ_CAMERA, _env.camera_name(self.rig, f)) for f in self.rig.frame_ids}
        if self._k_target is not None:
            self._target_body = names(mujoco.mjtObj.mjOBJ_BODY, _env.TARGET_BODY)
            self._target_sites = [names(mujoco.mjtObj.mjOBJ_SITE, _env.TARGET_SITE.format(i))
                                  for i in range(self._k_target.k)]
            self.marker_detector = MarkerDetector.for_target(self._k_target, feature=feature)
        self._cameras: StereoCameras | None = None
        if self.render:
            self._cameras = StereoCameras(self.model, self.data, self._cams, self.width, self.height)
        self._place_object()
        self._physics = self._new_physics()
        self.seed: int | None = None
        self.last_stage_ms: dict[str, float] = dict.fromkeys(STAGES, 0.0)
        self.timings: dict[str, array] = {k: array("d") for k in (*STAGES, "total")}
        self._world_T_e_prev = np.eye(4)
        self._sim_time = 0.0

    # -- set-up ------------------------------------------------------------------------------
    def _new_physics(self) -> JointVelocityPhysics:
        """The substep loop around the controller robosuite's last ``env.reset`` built."""
        robot = self.env.robots[0]
        return JointVelocityPhysics(self.model, self.data, robot.part_controllers["right"],
                                    np.asarray(robot._ref_actuators_indexes_dict["right"]), self.substeps)

    def _forward_kinematics(self) -> None:
        """Positions, COM frames and cameras for the current ``qpos`` (robosuite's ``lite_physics``
        leaves ``xpos`` one substep behind after ``env.step``)."""
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        mujoco.mj_camlight(self.model, self.data)

    def _place_object(self) -> None:
        """Put the object's centroid at ``scenario.object_in_e`` in ``F_e`` of the home pose, and
        its stand under it (the object and stand are static bodies: moving them is a model edit)."""
        self.env.reset()
        self.data.qpos[self._qpos_idx] = HOME_QPOS
        self._forward_kinematics()
        world_T_e = self._site_pose(self._e_site)
        world_p = transform_points(world_T_e, self.scenario.object_in_e if self._e_T_object is None
                                   else self._e_T_object[:3, 3])
        # the centroid site is at the object body's origin
        self.model.body_pos[self._obj_body] = world_p
        self.model.body_pos[self._stand_body] = [world_p[0], world_p[1], 0.0]
        body = self._obj_body
        if self._k_target is not None:  # the markers' body in the object's place; the object under the floor
            self.model.body_pos[self._target_body] = world_p
            if self._e_T_object is not None:  # the experiment's start pose: the object frame turned too
                self.model.body_quat[self._target_body] = matrix_to_quat(
                    world_T_e[:3, :3] @ self._e_T_object[:3, :3])[[3, 0, 1, 2]]
            self.model.body_pos[self._obj_body] = [world_p[0], world_p[1], -5.0]
            body = self._target_body
        self._forward_kinematics()
        obj_geoms = np.flatnonzero(self.model.geom_bodyid == body)
        bottom = float(np.min(self.data.geom_xpos[obj_geoms, 2] - self.model.geom_rbound[obj_geoms]))
        top_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "vslog_stand_top")
        pole_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "vslog_stand_pole")
        top_half = self.model.geom_size[top_id, 1]
        top_z = bottom - top_half
        self.model.geom_pos[top_id] = [0.0, 0.0, top_z]
        pole_half = 0.5 * (top_z - 0.02)
        self.model.geom_size[pole_id, 1] = pole_half
        self.model.geom_pos[pole_id] = [0.0, 0.0, 0.02 + pole_half]

    def set_marker(self, world_p: np.ndarray | None) -> None:
        """Place the 4 mm test marker.

        Args:
            world_p: its position in the world frame, m, (3,) (None parks it out of view).
        """
        self.model.body_pos[self._marker_body] = [0.0, 0.0, -5.0] if world_p is None else np.asarray(world_p, float)
        self._forward_kinematics()

    # -- state -------------------------------------------------------------------------------
    def _site_pose(self, site: int) -> np.ndarray:
        return _pose(self.data.site_xpos[site], self.data.site_xmat[site])

    def _camera_pose(self, side: str) -> np.ndarray:
        """``world_T_c`` of a camera in OUR convention (x right, y down, z forward)."""
        cam = self._cams[side]
        world_T_mj = _pose(self.data.cam_xpos[cam], self.data.cam_xmat[cam])
        return world_T_mj @ make_transform(_env.MJCAM_R_CAM)

    def world_poses(self) -> dict[str, np.ndarray]:
        """4x4 world poses of "base", "flange", "e", each camera ("l", "r" or "c0", ...), "object"."""
        d = self.data
        out = {"base": _pose(d.xpos[self._base_body], d.xmat[self._base_body]),
               "flange": _pose(d.xpos[self._flange_body], d.xmat[self._flange_body]),
               "e": self._site_pose(self._e_site)}
        for f in self._cams:
            out[f] = self._camera_pose(f)
        out["object"] = (self._site_pose(self._obj_site) if self._k_target is None else
                         _pose(self.data.xpos[self._target_body], self.data.xmat[self._target_body]))
        return out

    def render_images(self) -> dict[str, np.ndarray]:
        """RGB uint8 (H, W, 3), top row first, of both true cameras at the current state."""
        if self._cameras is None:
            raise RuntimeError("this backend was made with render=False")
        return {side: f.image for side, f in self._cameras.capture().items()}

    def _projected_blob(self, side: str, p_e: np.ndarray) -> BlobStats:
        cam = self.rig.cameras[self.rig.frame_ids.index(side)]
        if cam.to_camera(p_e)[2] <= 0:
            return BlobStats.lost("behind camera")
        uv, _ = cam.project(p_e)
        if not cam.in_image(uv):
            return BlobStats.lost("outside image")
        return BlobStats(valid=True, u=float(uv[0]), v=float(uv[1]), reason="projected (render=False)")

    def _observe(self, v_meas: np.ndarray) -> Observation:
        if self._k_target is not None:
            return self._observe_markers(v_meas)
        world_T = self.world_poses()
        p_e_true = transform_points(invert(world_T["e"]), world_T["object"][:3, 3])
        images = None
        if self._cameras is not None:
            t0 = time.perf_counter()
            frames = self._cameras.capture(self.detector)  # both cameras at once, each with its vision
            self.last_stage_ms["cameras"] = (time.perf_counter() - t0) * 1e3
            images = {side: f.image for side, f in frames.items()}
            blobs = tuple(_blob(frames[side]) for side in self._cams)
            for side, f in frames.items():
                self.last_stage_ms[f"render_{side}"] = f.render_ms
                self.last_stage_ms[f"vision_{side}"] = f.vision_ms
        else:
            blobs = tuple(self._projected_blob(side, p_e_true) for side in self._cams)
        s = np.array([x for b in blobs for x in (b.u, b.v)], dtype=float)
        self._world_T_e_prev = world_T["e"]
        return Observation(sim_time=self._sim_time, s=s, blobs=blobs, p_e_true=p_e_true, v_meas=v_meas,
                           q=self.data.qpos[self._qpos_idx].copy(), qdot=self.data.qvel[self._qvel_idx].copy(),
                           world_T=world_T, images=images, q_limits=JOINT_LIMITS.copy())

    def _observe_markers(self, v_meas: np.ndarray) -> Observation:
        """:meth:`_observe` for a k-point target: every marker's blobs (one vision pass per image,
        both cameras at once)."""
        world_T = self.world_poses()
        p_e = transform_points(invert(world_T["e"]), self.data.site_xpos[self._target_sites])  # (k, 3)
        images = None
        per_side: tuple[tuple[BlobStats, ...], ...]
        if self._cameras is not None:
            t0 = time.perf_counter()
            frames = self._cameras.capture(self.marker_detector)  # type: ignore[arg-type]  # k blobs per frame
            self.last_stage_ms["cameras"] = (time.perf_counter() - t0) * 1e3
            images = {side: f.image for side, f in frames.items()}
            per_side = tuple(frames[side].blob for side in self._cams)  # type: ignore[misc]
            for side, f in frames.items():
                self.last_stage_ms[f"render_{side}"] = f.render_ms
                self.last_stage_ms[f"vision_{side}"] = f.vision_ms
        else:
            per_side = tuple(tuple(self._projected_blob(side, p) for p in p_e) for side in self._cams)
        pairs = tuple(zip(*per_side, strict=True))  # per marker, one blob per camera
        s = np.array([x for marker in pairs for b in marker for x in (b.u, b.v)], dtype=float)
        self._world_T_e_prev = world_T["e"]
        return Observation(sim_time=self._sim_time, s=s, blobs=pairs[0], p_e_true=p_e.reshape(-1), v_meas=v_meas,
                           q=self.data.qpos[self._qpos_idx].copy(), qdot=self.data.qvel[self._qvel_idx].copy(),
                           world_T=world_T, images=images, q_limits=JOINT_LIMITS.copy(), extra_blobs=pairs[1:])

    # -- the Backend protocol ----------------------------------------------------------------
    def reset(self, seed: int) -> Observation:
        """Home posture, zero velocity, controller state cleared, t = 0. Nothing is random: the
        seed is recorded, and every run from a reset repeats exactly."""
        self.seed = int(seed)
        self.env.reset()  # hard_reset=False: mj_resetData + robot to init_qpos (= HOME_QPOS), fresh controller
        self._physics = self._new_physics()
        self.data.qpos[self._qpos_idx] = HOME_QPOS
        self.data.qvel[self._qvel_idx] = 0.0
        self._forward_kinematics()
        self._sim_time = 0.0
        self.timings = {k: array("d") for k in (*STAGES, "total")}
        self.last_stage_ms = dict.fromkeys(STAGES, 0.0)
        return self._observe(np.zeros(6))

    def joint_jacobian(self) -> np.ndarray:
        """``J_e`` (6, 7) at the current state: ``v_e = J_e q_dot`` (twist of ``F_e`` in ``F_e``);
        what the loop's joint-limit avoidance needs (:mod:`vslog.control.joint_limits`)."""
        return site_jacobian_e(self.model, self.data, self._e_site, self._qvel_idx)

    def joint_velocity(self, v_e: np.ndarray, qdot_null: np.ndarray | None = None) -> np.ndarray:
        """``q_dot`` (7,) the twist controller commands for a twist.

        Args:
            v_e: the twist of ``F_e``, in ``F_e``, (6,).
            qdot_null: joint velocities added in the null space of ``J_e``, rad/s, (7,) (None: none).
        """
        q = self.data.qpos[self._qpos_idx]
        J_e = site_jacobian_e(self.model, self.data, self._e_site, self._qvel_idx)
        return self.twist.joint_velocity(J_e, v_e, q, qdot_null)

    def step(self, v_e: np.ndarray, qdot_null: np.ndarray | None = None) -> Observation:
        """Apply a twist for one period; observe.

        Args:
            v_e: the twist of ``F_e``, in ``F_e``, (6,).
            qdot_null: joint velocities whose part in the null space of ``J_e`` is added, rad/s,
                (7,) (the self-motion a joint-space secondary task asks for; the twist then still
                is ``v_e``; None: none).
        """
        v_e = np.asarray(v_e, dtype=float).reshape(6)
        if not np.all(np.isfinite(v_e)):
            raise ValueError(f"v_e must be finite, got {v_e}")
        t_start = time.perf_counter()
        qdot = self.joint_velocity(v_e, qdot_null)
        t_ctrl = time.perf_counter()
        self._physics.step(qdot)
        self._forward_kinematics()
        self._sim_time += self.dt
        t_phys = time.perf_counter()
        world_T_e = self._site_pose(self._e_site)
        v_meas = se3_log(invert(self._world_T_e_prev) @ world_T_e) / self.dt
        obs = self._observe(v_meas)
        self.last_stage_ms["twist"] = (t_ctrl - t_start) * 1e3
        self.last_stage_ms["physics"] = (t_phys - t_ctrl) * 1e3
        for k in STAGES:
            self.timings[k].append(self.last_stage_ms[k])
        self.timings["total"].append((time.perf_counter() - t_start) * 1e3)
        return obs

    def stage_medians(self) -> dict[str, float]:
        """Median ms per stage over the steps since the last reset."""
        return {k: float(np.median(v)) if len(v) else float("nan") for k, v in self.timings.items()}

    def measure_overlap(self, repeats: int = 100) -> dict[str, list[float]]:
        """ms of capturing both cameras (render + vision) at the current state, ``concurrent``
        and ``serial`` (the same threads and contexts, one camera after the other), in
        alternating blocks of 10 so that both see the same machine load."""
        if self._cameras is None:
            raise RuntimeError("this backend was made with render=False")
        out: dict[str, list[float]] = {"concurrent": [], "serial": []}
        try:
            for k in range(2 * max(1, repeats // 10)):
                mode = "concurrent" if k % 2 == 0 else "serial"
                self._cameras.concurrent = mode == "concurrent"
                for _ in range(10):
                    t0 = time.perf_counter()
                    self._cameras.capture(self.detector)
                    out[mode].append((time.perf_counter() - t0) * 1e3)
        finally:
            self._cameras.concurrent = True
        return out

    def measure_floor(self, repeats: int = 100) -> dict[str, list[float]]:
        """The floor (:mod:`~vslog_sim.robosuite.floor`) on this model at the current state, in a
        fresh process with bare MuJoCo and the user's GL environment: ms per repetition of
        ``physics`` (one control period at the model's timestep) and ``render`` (both cameras)."""
        from . import USER_LP_NUM_THREADS, floor

        env = dict(os.environ)
        env.pop("LP_NUM_THREADS", None)
        if USER_LP_NUM_THREADS is not None:
            env["LP_NUM_THREADS"] = USER_LP_NUM_THREADS
        with tempfile.TemporaryDirectory(prefix="vslog-floor-") as tmp:
            model_path, qpos_path = Path(tmp) / "model.mjb", Path(tmp) / "qpos.npy"
            mujoco.mj_saveModel(self.model, str(model_path), None)
            np.save(qpos_path, self.data.qpos)
            cmd = [sys.executable, floor.__file__, str(model_path), str(qpos_path), str(self._cams["l"]),
                   str(self._cams["r"]), str(self.width), str(self.height), str(int(repeats))]
            proc = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            raise RuntimeError(f"the floor measurement failed: {proc.stderr.strip()[-400:]}")
        return json.loads(proc.stdout)

    def describe(self) -> dict:
        m = self.model
        return {
            "name": self.name,
            "robosuite": robosuite.__version__,
            "mujoco": mujoco.__version__,
            "python": platform.python_version(),
            "gl": os.environ.get("MUJOCO_GL", ""),
            "dt_s": self.dt,
            "timestep_s": float(m.opt.timestep),
            "substeps": self.substeps,
            "robot": "PA10 (PA-10-7C-style, vslog MJCF)",
            "joints": list(JOINT_NAMES),
            "joint_limits_rad": JOINT_LIMITS.tolist(),
            "max_joint_speed_rad_s": MAX_JOINT_SPEED.tolist(),
            "home_qpos_rad": HOME_QPOS.tolist(),
            "controller": "robosuite JOINT_VELOCITY (patched) fed by damped-pinv resolved rate + null-space",
            "render": self.render,
            "image_size": [self.width, self.height],
            "rig_offset_m": _env.RIG_OFFSET,
            "object_in_e_m": np.asarray(self.scenario.object_in_e).tolist(),
            **({"e_T_object_start": self._e_T_object.tolist()} if self._e_T_object is not None else {}),
            "true_rig": self.rig.to_dict(),
            "seed": self.seed,
            **({"feature": self.detector.feature} if self.detector.feature != "centroid" else {}),
        }

    def close(self) -> None:
        if self._cameras is not None:
            self._cameras.close()
            self._cameras = None
        if self.env is not None:
            self.env.close()
            self.env = None  # type: ignore[assignment]  # closed: no use after close()
