from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from fpca_robot.motion.rotations import (
    axis_rotation,
    euler_to_matrix,
    exp_map,
    log_map,
    matrix_to_euler,
    matrix_to_quat,
    quat_continuity,
    quat_to_matrix,
)

ORDERS = ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"]
angle = st.floats(-179.0, 179.0)
middle = st.floats(-89.0, 89.0)


def _random_rotations(n: int, seed: int = 0) -> np.ndarray:
    return Rotation.random(n, random_state=seed).as_matrix()


def test_axis_rotation_is_right_handed() -> None:
    rz = axis_rotation(np.pi / 2, 2)
    np.testing.assert_allclose(rz @ [1.0, 0, 0], [0, 1.0, 0], atol=1e-15)
    rx = axis_rotation(np.pi / 2, 0)
    np.testing.assert_allclose(rx @ [0, 1.0, 0], [0, 0, 1.0], atol=1e-15)
    ry = axis_rotation(np.pi / 2, 1)
    np.testing.assert_allclose(ry @ [0, 0, 1.0], [1.0, 0, 0], atol=1e-15)


@pytest.mark.parametrize("order", ORDERS)
def test_euler_is_intrinsic_product(order: str) -> None:
    a = np.array([30.0, -50.0, 120.0])
    expected = np.eye(3)
    for letter, value in zip(order, a, strict=True):
        expected = expected @ axis_rotation(np.radians(value), "XYZ".index(letter))
    np.testing.assert_allclose(euler_to_matrix(a, order), expected, atol=1e-14)
    ref = Rotation.from_euler(order.upper(), a, degrees=True).as_matrix()
    np.testing.assert_allclose(euler_to_matrix(a, order), ref, atol=1e-14)


@settings(max_examples=200, deadline=None)
@given(order=st.sampled_from(ORDERS), a=angle, b=middle, c=angle)
def test_euler_round_trip_away_from_gimbal_lock(order: str, a: float, b: float,
                                                c: float) -> None:
    angles = np.array([a, b, c])
    back = matrix_to_euler(euler_to_matrix(angles, order), order)
    np.testing.assert_allclose(back, angles, atol=1e-9)


@pytest.mark.parametrize("order", ORDERS)
def test_matrix_round_trip_everywhere_including_gimbal_lock(order: str) -> None:
    mats = _random_rotations(500)
    lock = euler_to_matrix(np.array([[25.0, 90.0, -40.0], [-70.0, -90.0, 10.0]]), order)
    mats = np.concatenate([mats, lock])
    back = euler_to_matrix(matrix_to_euler(mats, order), order)
    np.testing.assert_allclose(back, mats, atol=1e-9)


def test_batch_shapes_are_kept() -> None:
    a = np.zeros((4, 5, 3))
    assert euler_to_matrix(a, "ZXY").shape == (4, 5, 3, 3)
    R = _random_rotations(6).reshape(2, 3, 3, 3)
    assert matrix_to_euler(R, "ZXY").shape == (2, 3, 3)
    assert matrix_to_quat(R).shape == (2, 3, 4)
    assert log_map(R).shape == (2, 3, 3)
    assert exp_map(np.zeros((2, 3, 3))).shape == (2, 3, 3, 3)


def test_quaternion_round_trip_and_convention() -> None:
    R = _random_rotations(200, seed=1)
    q = matrix_to_quat(R)
    assert np.all(q[:, 0] >= 0)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(quat_to_matrix(q), R, atol=1e-12)
    np.testing.assert_allclose(quat_to_matrix(-q), R, atol=1e-12)
    # wxyz: a rotation of 90 deg about Z.
    qz = matrix_to_quat(axis_rotation(np.pi / 2, 2))
    np.testing.assert_allclose(qz, [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-12)


def test_log_exp_round_trip() -> None:
    R = _random_rotations(200, seed=2)
    v = log_map(R)
    assert np.all(np.linalg.norm(v, axis=1) <= np.pi + 1e-12)
    np.testing.assert_allclose(exp_map(v), R, atol=1e-12)
    v2 = np.array([0.0, 0.0, 0.3])
    np.testing.assert_allclose(exp_map(v2), axis_rotation(0.3, 2), atol=1e-15)
    np.testing.assert_allclose(log_map(np.eye(3)), 0.0, atol=1e-15)


def test_quat_continuity_removes_sign_flips() -> None:
    t = np.linspace(0, 3 * np.pi, 200)
    q = np.stack([np.cos(t / 2), np.zeros_like(t), np.sin(t / 2), np.zeros_like(t)], axis=1)
    flipped = q * np.where(np.arange(200) % 3 == 0, -1.0, 1.0)[:, None]
    fixed = quat_continuity(flipped)
    assert np.all(np.sum(fixed[1:] * fixed[:-1], axis=1) > 0)
    np.testing.assert_allclose(quat_to_matrix(fixed), quat_to_matrix(q), atol=1e-12)
    np.testing.assert_allclose(fixed[0], flipped[0])
    # several curves at once: (T, J, 4)
    both = np.stack([flipped, -flipped], axis=1)
    out = quat_continuity(both)
    assert np.all(np.sum(out[1:] * out[:-1], axis=-1) > 0)


@pytest.mark.parametrize("call", [
    lambda: euler_to_matrix(np.zeros(3), "XXY"),
    lambda: euler_to_matrix(np.zeros(2), "XYZ"),
    lambda: matrix_to_euler(np.eye(3), "XY"),
    lambda: matrix_to_euler(np.zeros((3, 4)), "XYZ"),
    lambda: quat_to_matrix(np.zeros(4)),
    lambda: quat_to_matrix(np.zeros(3)),
    lambda: exp_map(np.zeros(4)),
    lambda: quat_continuity(np.zeros(4)),
])
def test_bad_input_raises_value_error(call) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError):
        call()
