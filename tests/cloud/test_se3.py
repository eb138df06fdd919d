"""Tests of indoormap.cloud.se3: exponential/logarithm, inverse, angles, TUM rows and files."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm
from scipy.spatial.transform import Rotation

from indoormap.cloud import se3
from indoormap.errors import FormatError


def _twists(seed: int, n: int = 50) -> np.ndarray:
    """Random twists with angles from 1e-9 rad to just below pi, translations up to 3 m."""
    rng = np.random.default_rng(seed)
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([[1e-9, 1e-6, 1e-4, 2e-4, math.pi - 1e-6, math.pi - 1e-3],
                             rng.uniform(0, math.pi - 1e-3, n - 6)])
    return np.column_stack([axes * angles[:, None], rng.uniform(-3, 3, (n, 3))])


def _twist_matrix(xi):
    M = np.zeros((4, 4))
    M[:3, :3] = se3.hat(xi[:3])
    M[:3, 3] = xi[3:]
    return M


def test_hat_is_the_cross_product_and_vee_inverts_it():
    rng = np.random.default_rng(0)
    w, v = rng.normal(size=3), rng.normal(size=3)
    assert np.allclose(se3.hat(w) @ v, np.cross(w, v), atol=1e-15)
    assert np.array_equal(se3.vee(se3.hat(w)), w)


def test_exp_is_the_matrix_exponential_rotation_first():
    for xi in _twists(1, 20):
        assert np.allclose(se3.exp(xi), expm(_twist_matrix(xi)), atol=1e-10), xi
    # rotation first: a pure (w, 0) twist rotates, a pure (0, t) twist translates by t
    assert np.allclose(se3.exp([0, 0, 0, 1, 2, 3])[:3, 3], [1, 2, 3])
    assert np.allclose(se3.exp([0, 0, math.pi / 2, 0, 0, 0])[:3, :3] @ [1, 0, 0], [0, 1, 0])


def test_exp_log_round_trip_from_tiny_to_near_pi():
    xis = _twists(2)
    back = se3.log(se3.exp(xis))
    assert np.max(np.abs(back - xis)) < 1e-9
    T = se3.exp(xis)
    assert np.max(np.abs(se3.exp(se3.log(T)) - T)) < 1e-12


def test_invert_and_compose():
    T = se3.exp(_twists(3, 10))
    eye = se3.compose(T, se3.invert(T))
    assert np.max(np.abs(eye - np.eye(4))) < 1e-12
    assert np.allclose(se3.invert(T[0]), np.linalg.inv(T[0]), atol=1e-12)
    assert np.allclose(se3.compose(T[0], T[1], T[2]), T[0] @ T[1] @ T[2])


@pytest.mark.parametrize("angle", [0.0, 1e-12, 1e-9, 1e-5, 0.3, 2.0, math.pi - 1e-4, math.pi - 1e-7,
                                   math.pi])
def test_rotation_angle_near_0_and_pi(angle):
    axis = np.array([0.3, -0.5, 0.81])
    axis /= np.linalg.norm(axis)
    R = Rotation.from_rotvec(axis * angle).as_matrix()
    got = se3.rotation_angle(R)
    assert abs(got - angle) <= 1e-9 * max(angle, 1e-3) or abs(got - angle) < 1e-15
    assert isinstance(got, float)


def test_pose_error_of_a_known_offset():
    T_a = se3.exp([0.1, -0.2, 0.3, 1.0, 2.0, 3.0])
    offset = se3.exp([0.0, 0.0, 0.05, 0.0, 0.0, 0.0])
    offset[:3, 3] = [0.03, -0.04, 0.0]  # 5 cm, 0.05 rad, seen from T_a
    d, a = se3.pose_error(T_a, T_a @ offset)
    assert d == pytest.approx(0.05, abs=1e-12) and a == pytest.approx(0.05, abs=1e-12)


def test_tum_row_round_trip_with_positive_qw():
    T = se3.exp(_twists(4, 30))
    rows = se3.to_tum_row(T)
    assert rows.shape == (30, 7) and np.all(rows[:, 6] >= 0)
    assert np.allclose(np.linalg.norm(rows[:, 3:], axis=1), 1.0)
    assert np.max(np.abs(se3.from_tum_row(rows) - T)) < 1e-12
    # body-to-world, scalar last: a 90 degree turn about z is (0, 0, sin 45, cos 45)
    Rz = np.eye(4)
    Rz[:3, :3] = Rotation.from_euler("z", 90, degrees=True).as_matrix()
    assert np.allclose(se3.to_tum_row(Rz), [0, 0, 0, 0, 0, math.sqrt(0.5), math.sqrt(0.5)])


def test_batched_equals_loop():
    xis = _twists(5, 12)
    T = se3.exp(xis)
    assert np.allclose(T, np.stack([se3.exp(x) for x in xis]), atol=0)
    assert np.allclose(se3.log(T), np.stack([se3.log(t) for t in T]), atol=1e-15)
    assert np.allclose(se3.invert(T), np.stack([se3.invert(t) for t in T]), atol=0)
    assert np.allclose(se3.rotation_angle(T), [se3.rotation_angle(t) for t in T], atol=0)
    assert np.allclose(se3.to_tum_row(T), np.stack([se3.to_tum_row(t) for t in T]), atol=0)
    d, a = se3.pose_error(T[:-1], T[1:])
    loop = [se3.pose_error(T[k], T[k + 1]) for k in range(len(T) - 1)]
    assert np.allclose(d, [x[0] for x in loop]) and np.allclose(a, [x[1] for x in loop])


def test_tum_file_round_trip(tmp_path):
    T = se3.exp(_twists(6, 8))
    stamps = np.arange(8) / 30.0 + 1305031102.175304
    path = se3.write_tum(tmp_path / "trajectory.tum", stamps, T, comment="test")
    text = path.read_text()
    assert text.startswith("# t tx ty tz qx qy qz qw")
    t2, T2 = se3.read_tum(path)
    assert np.max(np.abs(t2 - stamps)) < 1e-6
    assert np.max(np.abs(T2[:, :3, 3] - T[:, :3, 3])) < 1e-6  # 6 decimals
    assert np.max(np.abs(T2[:, :3, :3] - T[:, :3, :3])) < 1e-8  # 9 decimals


def test_read_tum_rejects_a_short_line(tmp_path):
    path = tmp_path / "bad.tum"
    path.write_text("# comment\n0 0 0 0 0 0 0 1\n1 0 0 0 0 0 1\n")
    with pytest.raises(FormatError, match=r"bad.tum, line 3"):
        se3.read_tum(path)
