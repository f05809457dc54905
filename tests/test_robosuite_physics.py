"""The substep loop of ``JointVelocityPhysics`` against robosuite's own ``env.step``: bit-identical
states, so the shortcut changes the cost of a control period and nothing else."""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.robosuite

pytest.importorskip("vslog_sim.robosuite")  # sets MUJOCO_GL=egl before mujoco is imported

from vslog.scenario import load_scenario  # noqa: E402
from vslog_sim.robosuite.backend import RobosuiteBackend  # noqa: E402


def _trajectory(backend: RobosuiteBackend, qdots: np.ndarray, use_env_step: bool) -> np.ndarray:
    """qpos, qvel and ctrl after each control period, from a reset."""
    backend.reset(0)
    out = []
    for qdot in qdots:
        if use_env_step:
            backend.env.step(qdot)
        else:
            backend._physics.step(qdot)
        d = backend.data
        out.append(np.concatenate([d.qpos, d.qvel, d.ctrl, d.qacc]))
    return np.array(out)


def test_substep_loop_is_bit_identical_to_env_step():
    b = RobosuiteBackend(load_scenario("rough"), render=False)
    try:
        rng = np.random.default_rng(3)
        # random joint velocities, some beyond the limits (clipping) and large enough to
        # saturate the torques (anti-windup path), then a hold
        qdots = np.concatenate([rng.uniform(-1.5, 1.5, (40, 7)) * b.twist.qdot_max, np.zeros((20, 7))])
        fast = _trajectory(b, qdots, use_env_step=False)
        ref = _trajectory(b, qdots, use_env_step=True)
        assert np.isfinite(ref).all() and np.abs(np.diff(ref[:, :7], axis=0)).max() > 1e-3  # it moved
        np.testing.assert_array_equal(fast, ref)
    finally:
        b.close()


def test_substeps_must_be_positive():
    from vslog_sim.robosuite.physics import JointVelocityPhysics

    b = RobosuiteBackend(load_scenario("rough"), render=False)
    try:
        robot = b.env.robots[0]
        with pytest.raises(ValueError, match="substeps"):
            JointVelocityPhysics(b.model, b.data, robot.part_controllers["right"],
                                 np.asarray(robot._ref_actuators_indexes_dict["right"]), 0)
    finally:
        b.close()


@pytest.mark.parametrize("bad", [0, -3, 2.5, True, "20"])
def test_backend_substeps_are_validated(bad):
    with pytest.raises(ValueError, match="substeps must be an integer >= 1"):
        RobosuiteBackend(load_scenario("rough"), render=False, substeps=bad)


def test_default_timestep_is_one_600th_to_the_last_bit():
    """The default model keeps the paper loop's 1/600 s exactly (one ulp changes every trajectory)."""
    b = RobosuiteBackend(load_scenario("rough"), render=False)
    try:
        assert b.model.opt.timestep == 1.0 / 600.0
    finally:
        b.close()


def test_fewer_substeps_use_a_larger_timestep():
    """15 substeps: the model's timestep is 1/450 s, one step advances 1/30 s of simulated time
    in 15 mj_step (MjData.time counts them), and the tracking of a small twist still holds."""
    b = RobosuiteBackend(load_scenario("rough"), render=False, substeps=15)
    try:
        assert b.model.opt.timestep == pytest.approx(1.0 / 450.0, rel=1e-12)
        assert b.describe()["substeps"] == 15
        b.reset(0)
        t0 = b.data.time
        v = np.array([0.01, -0.005, 0.02, 0.0, 0.0, 0.05])
        obs = [b.step(v) for _ in range(30)]
        assert b.data.time - t0 == pytest.approx(1.0, abs=1e-9)  # 30 x 15 x 1/450 s
        np.testing.assert_allclose(obs[-1].v_meas, v, atol=2e-3)
    finally:
        b.close()
