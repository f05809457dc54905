"""Quaternion <-> rotation matrix (vslog.model.se3): the (x, y, z, w) convention, round trips,
and agreement with the SO(3) exponential."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from vslog.model import matrix_to_quat, quat_to_matrix, so3_exp
from vslog.model.se3 import matrix_to_quat_one

from .strategies import finite

quats = st.lists(st.floats(-1.0, 1.0, **finite), min_size=4, max_size=4).map(np.array).filter(
    lambda q: np.linalg.norm(q) > 1e-3)
axes = st.lists(st.floats(-1.0, 1.0, **finite), min_size=3, max_size=3).map(np.array).filter(
    lambda a: np.linalg.norm(a) > 1e-3)


@given(quats)
def test_quaternion_round_trip(q: np.ndarray) -> None:
    R = quat_to_matrix(q)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) > 0
    q_back = matrix_to_quat(R)
    u = q / np.linalg.norm(q)
    assert min(np.abs(q_back - u).max(), np.abs(q_back + u).max()) < 1e-9  # q and -q: one rotation
    np.testing.assert_allclose(quat_to_matrix(q_back), R, atol=1e-12)


@given(axes, st.floats(0.0, np.pi, **finite))
def test_convention_is_xyzw_about_the_axis(axis: np.ndarray, angle: float) -> None:
    """(x, y, z, w) = (sin(a/2) n, cos(a/2)): the rotation by ``a`` about the unit axis ``n``."""
    n = axis / np.linalg.norm(axis)
    q = np.concatenate([np.sin(angle / 2) * n, [np.cos(angle / 2)]])
    R = so3_exp(angle * n)
    np.testing.assert_allclose(quat_to_matrix(q), R, atol=1e-12)
    q_R = matrix_to_quat(R)
    assert min(np.abs(q_R - q).max(), np.abs(q_R + q).max()) < 1e-7


def test_batched_and_half_turns() -> None:
    """The four branches of Shepperd's method (w, x, y or z largest), batched."""
    R = np.stack([np.eye(3), so3_exp(np.array([np.pi, 0, 0])), so3_exp(np.array([0, np.pi, 0])),
                  so3_exp(np.array([0, 0, np.pi]))])
    q = matrix_to_quat(R)
    assert q.shape == (4, 4)
    np.testing.assert_allclose(np.abs(q), np.eye(4)[[3, 0, 1, 2]], atol=1e-12)
    np.testing.assert_allclose(quat_to_matrix(q), R, atol=1e-12)
    np.testing.assert_array_equal(quat_to_matrix(np.zeros(4)), np.eye(3))  # zero: identity, as readers do


# rotations through every branch of Shepperd's method (trace > 0, then the largest diagonal
# entry x, y or z), general 3x3 matrices (the case ordering and norm alike), and signed zeros
rotations = st.builds(lambda w, s: so3_exp(np.array(w) * s),
                      st.lists(st.floats(-1.0, 1.0, **finite), min_size=3, max_size=3), st.floats(0.0, 3.2, **finite))
matrices = st.lists(st.floats(-1e3, 1e3, **finite), min_size=9, max_size=9).map(lambda x: np.array(x).reshape(3, 3))


@given(st.one_of(rotations, matrices))
def test_the_scalar_conversion_gives_the_same_bits(R: np.ndarray) -> None:
    q = matrix_to_quat_one(R.tolist())
    expected = matrix_to_quat(R).tolist()
    assert np.array(q).tobytes() == np.array(expected).tobytes(), (q, expected)


def test_the_scalar_conversion_covers_each_case_and_reads_a_4x4() -> None:
    for R in (np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0]),
              np.zeros((3, 3)), so3_exp(np.array([0.0, 0.0, np.pi]))):
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = [7.0, 8.0, 9.0]
        q = matrix_to_quat_one(T.tolist())
        assert np.array(q).tobytes() == matrix_to_quat(R).tobytes(), R
