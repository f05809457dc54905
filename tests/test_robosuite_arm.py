"""The PA10 robot model: registration in robosuite, kinematics of the MJCF, the twist controller."""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.robosuite

sim_robosuite = pytest.importorskip("vslog_sim.robosuite")  # sets MUJOCO_GL before mujoco is imported
import mujoco  # noqa: E402

from vslog_sim.robosuite import pa10  # noqa: E402
from vslog_sim.robosuite.env import RIG_OFFSET  # noqa: E402
from vslog_sim.robosuite.twist import TwistController, damped_pinv  # noqa: E402

from .conftest import SUBPROCESS_TIMEOUT_S  # noqa: E402


def test_pa10_is_registered_and_lift_runs():
    import robosuite as suite
    from robosuite.models.robots.robot_model import REGISTERED_ROBOTS
    from robosuite.robots import ROBOT_CLASS_MAPPING

    assert REGISTERED_ROBOTS["PA10"] is pa10.PA10
    assert ROBOT_CLASS_MAPPING["PA10"].__name__ == "FixedBaseRobot"
    # initialization_noise=None: robosuite's default Gaussian joint noise is unseeded (a flaky test)
    env = suite.make("Lift", robots="PA10", has_renderer=False, has_offscreen_renderer=False,
                     use_camera_obs=False, hard_reset=False, initialization_noise=None)
    try:
        obs = env.reset()
        assert env.robots[0].robot_model.dof == 7
        np.testing.assert_allclose(obs["robot0_joint_pos"], pa10.HOME_QPOS, atol=1e-9)
        for _ in range(5):
            obs, *_ = env.step(np.zeros(env.action_dim))
        assert np.all(np.isfinite(obs["robot0_eef_pos"]))
    finally:
        env.close()


@pytest.fixture(scope="module")
def arm():
    """The arm MJCF alone, with a site where the rig puts F_e."""
    xml = pa10.PA10_XML.read_text().replace(
        '<site name="flange"',
        f'<site name="e" pos="0 0 {RIG_OFFSET}" quat="0 0 0 1" size="0.005"/><site name="flange"')
    m = mujoco.MjModel.from_xml_string(xml)
    return m, mujoco.MjData(m)


def _fk(m, d, q, name, kind=mujoco.mjtObj.mjOBJ_SITE):
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    i = mujoco.mj_name2id(m, kind, name)
    return d.site_xpos[i].copy(), d.site_xmat[i].reshape(3, 3).copy()


def test_kinematics_lengths_axes_limits_masses(arm):
    m, d = arm
    p, R = _fk(m, d, np.zeros(7), "flange")
    np.testing.assert_allclose(p, [0, 0, pa10.SHOULDER + pa10.UPPER_ARM + pa10.FOREARM + pa10.FLANGE], atol=1e-12)
    # S2 at 0.315: turning S2 by 90 deg lays the rest of the arm horizontal at that height
    p, _ = _fk(m, d, [0, np.pi / 2, 0, 0, 0, 0, 0], "flange")
    np.testing.assert_allclose(p, [pa10.UPPER_ARM + pa10.FOREARM + pa10.FLANGE, 0, pa10.SHOULDER], atol=1e-12)
    # E1 at 0.45 above S2, W1 at 0.50 above E1
    p, _ = _fk(m, d, [0, 0, 0, np.pi / 2, 0, 0, 0], "flange")
    np.testing.assert_allclose(p, [pa10.FOREARM + pa10.FLANGE, 0, pa10.SHOULDER + pa10.UPPER_ARM], atol=1e-12)
    p, _ = _fk(m, d, [0, 0, 0, 0, 0, np.pi / 2, 0], "flange")
    np.testing.assert_allclose(p, [pa10.FLANGE, 0, pa10.SHOULDER + pa10.UPPER_ARM + pa10.FOREARM], atol=1e-12)
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) for j in range(m.njnt)]
    assert tuple(names) == pa10.JOINT_NAMES
    axes = {"z": [0, 0, 1], "x": [1, 0, 0]}
    np.testing.assert_array_equal(m.jnt_axis, [axes[a] for a in pa10.JOINT_AXES])
    np.testing.assert_allclose(m.jnt_range, pa10.JOINT_LIMITS, atol=1e-5)
    link_ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"link{i}") for i in range(1, 8)]
    np.testing.assert_allclose(m.body_mass[link_ids], pa10.LINK_MASSES)
    assert m.nu == 7 and list(m.actuator_trnid[:, 0]) == list(range(7))


def test_home_looks_horizontally_forward_and_is_well_conditioned(arm):
    m, d = arm
    p, w_R_e = _fk(m, d, pa10.HOME_QPOS, "e")
    # F_e: z (optical axes) along world +x, x (right) along world -y, y (down) along world -z
    np.testing.assert_allclose(w_R_e, [[0, 0, 1], [-1, 0, 0], [0, -1, 0]], atol=1e-12)
    assert 0.4 < p[2] < 0.6 and 0.6 < p[0] < 0.9
    margin = 1 - np.abs(pa10.HOME_QPOS) / pa10.JOINT_LIMITS[:, 1]
    assert margin.min() > 0.3
    mujoco.mj_comPos(m, d)
    jp, jr = np.zeros((3, 7)), np.zeros((3, 7))
    mujoco.mj_jacSite(m, d, jp, jr, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "e"))
    assert np.linalg.svd(np.vstack([jp, jr]), compute_uv=False)[-1] > 0.1


def test_twist_controller_realises_the_twist_and_keeps_its_direction_when_scaled():
    rng = np.random.default_rng(3)
    J = rng.normal(size=(6, 7))
    ctl = TwistController(q_limits=pa10.JOINT_LIMITS, qdot_max=pa10.MAX_JOINT_SPEED, q_home=pa10.HOME_QPOS)
    v = np.array([0.01, -0.02, 0.03, 0.02, 0.0, -0.01])
    qdot = ctl.joint_velocity(J, v, pa10.HOME_QPOS + 0.1)
    assert ctl.last_scale == 1.0
    np.testing.assert_allclose(J @ qdot, v, atol=1e-12)  # the null-space term does not leak
    big = 1000 * v
    qdot = ctl.joint_velocity(J, big, pa10.HOME_QPOS)
    assert ctl.last_scale < 1.0
    assert np.all(np.abs(qdot) <= pa10.MAX_JOINT_SPEED + 1e-12)
    np.testing.assert_allclose(J @ qdot, ctl.last_scale * big, atol=1e-9)  # same direction, shorter
    # at home and at rest: no self-motion
    np.testing.assert_allclose(ctl.null_velocity(pa10.HOME_QPOS), 0.0, atol=1e-12)
    # near a limit the null-space velocity points away from it
    q = pa10.HOME_QPOS.copy()
    q[3] = pa10.JOINT_LIMITS[3, 1] - 0.02
    assert ctl.null_velocity(q)[3] < 0


def test_damped_pinv_is_exact_away_from_singularities_and_bounded_at_them():
    J = np.diag([1.0, 0.5, 0.2, 1.0, 1.0, 1.0, 0.0])[:6]
    np.testing.assert_allclose(damped_pinv(J, 0.02, 0.02), np.linalg.pinv(J), atol=1e-12)
    Js = J.copy()
    Js[2, 2] = 1e-6
    assert np.abs(damped_pinv(Js, 0.02, 0.02)).max() < 1.0 / 0.02


def test_import_selects_egl_when_unset():
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    out = subprocess.run([sys.executable, "-c", "import vslog_sim.robosuite, os, mujoco; "
                          "print(os.environ['MUJOCO_GL'], os.environ['PYOPENGL_PLATFORM'])"],
                         env=env, capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT_S, check=True)
    assert out.stdout.split()[-2:] == ["egl", "egl"]
