"""The floor of the loop's cost: bare MuJoCo, no vslog or robosuite code.

Run as a script (``python floor.py MODEL.mjb QPOS.npy CAM_L CAM_R WIDTH HEIGHT REPEATS``) it
loads the compiled model, and per repetition times one control period of physics (20
``mj_step`` of 1/600 s: 1/30 s, whatever the loop's own timestep) and one ``mujoco.Renderer``
render of each of the two cameras, one after the other, in one GL context; it prints
``{"physics_ms": [...], "render_ms": [...]}``. ``vslog bench`` runs it in a fresh process with
the user's GL environment.

The render settings live here (imported by :mod:`vslog_sim.robosuite.cameras`), so the floor
renders exactly what the loop renders: no reflections, skybox or shadows, visual geoms only.
This file imports only MuJoCo and NumPy.
"""

from __future__ import annotations

import json
import sys
import time

import mujoco
import numpy as np


def make_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    """A ``mujoco.Renderer`` with the fast settings: no reflections, skybox or shadows (MSAA and
    the shadow map size are off in the model itself, read when the context is created)."""
    renderer = mujoco.Renderer(model, height=height, width=width)
    flags = renderer.scene.flags
    flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
    flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0
    flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
    return renderer


def visual_geoms_only() -> mujoco.MjvOption:
    """Geom group 1 only: no collision duplicates (group 0), no robosuite markers (2), no sites."""
    option = mujoco.MjvOption()
    option.geomgroup[:] = 0
    option.geomgroup[1] = 1
    option.sitegroup[:] = 0
    return option


#: The floor's physics step, whatever the loop's: the paper loop's 1/600 s.
FLOOR_TIMESTEP = 1.0 / 600.0


def measure(model: mujoco.MjModel, qpos: np.ndarray, cameras: tuple[int, int], width: int, height: int,
            repeats: int, period_s: float = 1.0 / 30.0) -> dict[str, list[float]]:
    """Per repetition: ms of one control period's physics (at :data:`FLOOR_TIMESTEP`) and of rendering both cameras.

    Args:
        model: the MuJoCo model.
        qpos: the state measured at.
        cameras: the two MuJoCo camera ids.
        width: the images' width, px.
        height: the images' height, px.
        repeats: the repetitions measured (after 5 to warm up).
        period_s: the control period, s.

    Returns:
        ``physics_ms`` and ``render_ms`` per repetition, and ``substeps`` (one number).
    """
    model.opt.timestep = FLOOR_TIMESTEP
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    substeps = int(round(period_s / model.opt.timestep))
    renderer = make_renderer(model, width, height)
    option = visual_geoms_only()
    physics, render = [], []
    try:
        for k in range(repeats + 5):  # 5 to warm up
            t0 = time.perf_counter()
            for _ in range(substeps):
                mujoco.mj_step(model, data)
            t1 = time.perf_counter()
            for cam in cameras:
                renderer.update_scene(data, camera=cam, scene_option=option)
                renderer.render()
            t2 = time.perf_counter()
            if k >= 5:
                physics.append((t1 - t0) * 1e3)
                render.append((t2 - t1) * 1e3)
    finally:
        renderer.close()
    return {"physics_ms": physics, "render_ms": render, "substeps": [substeps]}


def main(argv: list[str]) -> int:
    model_path, qpos_path, cam_l, cam_r, width, height, repeats = argv
    model = mujoco.MjModel.from_binary_path(model_path)
    out = measure(model, np.load(qpos_path), (int(cam_l), int(cam_r)), int(width), int(height), int(repeats))
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
