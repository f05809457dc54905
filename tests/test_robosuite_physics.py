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
