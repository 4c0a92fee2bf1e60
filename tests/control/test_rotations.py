"""Rotation helpers against scipy's independent implementation, at the convention boundary."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from polybot.control import rotations as rot


def random_quats(rng, n):
    return [rot.quat_normalize(q) for q in rng.normal(size=(n, 4))]


def test_quat_matrix_round_trip_matches_scipy(rng):
    for q in random_quats(rng, 50):
        scipy_m = Rotation.from_quat(rot.quat_to_xyzw(q)).as_matrix()  # scipy is x y z w
        np.testing.assert_allclose(rot.quat_to_mat(q), scipy_m, atol=1e-12)
        np.testing.assert_allclose(rot.mat_to_quat(scipy_m), q, atol=1e-9)


def test_quaternions_are_wxyz_not_xyzw():
    # A 90° turn about z: w = cos45°, z = sin45°. Mixing the orders up turns it into another rotation.
    q = rot.euler_to_quat([0.0, 0.0, np.pi / 2])
    np.testing.assert_allclose(q, [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)], atol=1e-12)
    np.testing.assert_allclose(rot.quat_from_xyzw([0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)]), q, atol=1e-12)
    np.testing.assert_allclose(rot.quat_to_mat(q) @ [1, 0, 0], [0, 1, 0], atol=1e-12)


def test_euler_is_extrinsic_xyz_like_scipy(rng):
    for e in rng.uniform(-1.5, 1.5, size=(50, 3)):
        expected = Rotation.from_euler("xyz", e).as_quat()  # lower-case = extrinsic
        np.testing.assert_allclose(rot.quat_to_xyzw(rot.euler_to_quat(e)) * np.sign(expected[3]), expected, atol=1e-12)
        np.testing.assert_allclose(rot.quat_to_euler(rot.euler_to_quat(e)), e, atol=1e-9)


def test_add_angles_applies_delta_in_base_frame(rng):
    for _ in range(30):
        delta, source = rng.uniform(-0.4, 0.4, 3), rng.uniform(-1.2, 1.2, 3)
        expected = (Rotation.from_euler("xyz", delta) * Rotation.from_euler("xyz", source)).as_matrix()
        got = rot.quat_to_mat(rot.euler_to_quat(rot.add_angles(delta, source)))
        np.testing.assert_allclose(got, expected, atol=1e-9)


def test_geodesic_distance_is_rotation_angle(rng):
    for p, q in zip(random_quats(rng, 30), random_quats(rng, 30)):
        angle = (Rotation.from_quat(rot.quat_to_xyzw(p)) * Rotation.from_quat(rot.quat_to_xyzw(q)).inv()).magnitude()
        assert rot.quat_geodesic_distance(p, q) == pytest.approx(angle, abs=1e-6)
        assert rot.quat_geodesic_distance(p, -p) == pytest.approx(0.0, abs=1e-6)  # double cover


def test_axis_angle_round_trip(rng):
    for v in rng.uniform(-2, 2, size=(30, 3)):
        if np.linalg.norm(v) < np.pi:
            np.testing.assert_allclose(rot.quat_to_axis_angle(rot.axis_angle_to_quat(v)), v, atol=1e-9)
    np.testing.assert_allclose(rot.axis_angle_to_quat([0, 0, 0]), [1, 0, 0, 0])
