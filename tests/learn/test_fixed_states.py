"""Closest-fixed-state differences d(p_i): definition, translation invariance, edge rows."""

from __future__ import annotations

import math

import numpy as np
import pytest

from polybot.control.rotations import axis_angle_to_quat, quat_conj, quat_mul, quat_normalize
from polybot.errors import InvalidArgumentError
from polybot.learn.fixed_states import (
    closest_fixed_state_differences,
    differences_from_arrays,
    quat_geodesic_distance,
    quat_mul_batch,
    quat_to_rotvec_batch,
)


def _pose(xyz: tuple[float, float, float], rotvec: tuple[float, float, float]) -> np.ndarray:
    return np.concatenate([xyz, axis_angle_to_quat(np.array(rotvec))])


def test_hand_example() -> None:
    # One episode of 4 rows, fixed states at observation 1 and 4 (4 = terminal observation).
    poses = np.stack([_pose((0, 0, 0), (0, 0, 0)), _pose((1, 0, 0), (0, 0, 0.5)), _pose((1, 2, 0), (0, 0, 0.7)), _pose((1, 2, 3), (0, 0, 1.0))])
    final = _pose((2, 2, 3), (0, 0, 1.2))[None]
    d = closest_fixed_state_differences(poses, np.array([0, 4]), [[1, 4]], final)
    assert d.valid.all()
    np.testing.assert_allclose(d.d_xyz, [[-1, 0, 0], [0, 0, 0], [-1, 0, -3], [-1, 0, 0]], atol=1e-12)
    # rotations about z compose by adding angles: p_tf ⊗ p_i⁻¹ is a z-rotation by θ_tf − θ_i
    want_angle = [0.5, 0.0, 1.2 - 0.7, 1.2 - 1.0]
    np.testing.assert_allclose(quat_to_rotvec_batch(d.d_quat)[:, 2], want_angle, atol=1e-12)
    for i in range(4):
        tf_pose = poses[1] if i <= 1 else final[0]
        want = quat_normalize(quat_mul(tf_pose[3:], quat_conj(poses[i, 3:])))
        np.testing.assert_allclose(d.d_quat[i], want, atol=1e-12)


def test_rows_after_the_last_fixed_state_are_excluded() -> None:
    poses = np.tile(_pose((0, 0, 0), (0, 0, 0)), (5, 1))
    d = closest_fixed_state_differences(poses, np.array([0, 5]), [[2]])
    assert d.valid.tolist() == [True, True, True, False, False]
    assert np.isnan(d.d_xyz[3:]).all()
    none = closest_fixed_state_differences(poses, np.array([0, 5]), [[]])
    assert not none.valid.any()


def test_translation_invariance(tiny_arrays) -> None:
    ee = tiny_arrays.lowdim["ee_pose"].astype(np.float64)
    final = tiny_arrays.final["ee_pose"].astype(np.float64)
    base = closest_fixed_state_differences(ee, tiny_arrays.episode_starts, tiny_arrays.fixed_states, final)
    # shift every trajectory by its own constant (as if each sat in another workcell)
    rng = np.random.default_rng(0)
    shifts = rng.uniform(-1, 1, (tiny_arrays.num_episodes, 3))
    shifted, shifted_final = ee.copy(), final.copy()
    shifted[:, :3] += shifts[tiny_arrays.episode_index]
    shifted_final[:, :3] += shifts
    moved = closest_fixed_state_differences(shifted, tiny_arrays.episode_starts, tiny_arrays.fixed_states, shifted_final)
    np.testing.assert_array_equal(base.valid, moved.valid)
    np.testing.assert_allclose(moved.d_xyz[base.valid], base.d_xyz[base.valid], atol=1e-9)
    np.testing.assert_allclose(moved.d_quat[base.valid], base.d_quat[base.valid], atol=1e-12)


def test_agrees_with_the_loaders_next_fixed_state_pose(tiny_arrays) -> None:
    pose, valid = tiny_arrays.next_fixed_state_pose()
    d = differences_from_arrays(tiny_arrays)
    np.testing.assert_array_equal(d.valid, valid)
    ee = tiny_arrays.lowdim["ee_pose"].astype(np.float64)
    np.testing.assert_allclose(d.d_xyz[valid], ee[valid, :3] - pose[valid, :3], atol=1e-6)


def test_geodesic_distance_is_the_rotation_angle_and_sign_blind() -> None:
    p = axis_angle_to_quat(np.array([0.1, -0.2, 0.3]))
    for angle in (0.0, 0.3, 1.0, 2.5, math.pi):
        q = quat_mul(axis_angle_to_quat(np.array([0.0, angle, 0.0])), p)
        assert quat_geodesic_distance(p, q) == pytest.approx(angle, abs=1e-6)
        assert quat_geodesic_distance(p, -q) == pytest.approx(angle, abs=1e-6)
    # broadcasting over rows
    qs = np.stack([quat_mul_batch(axis_angle_to_quat(np.array([0, 0, a])), p) for a in (0.2, 0.4)])
    np.testing.assert_allclose(quat_geodesic_distance(p[None], qs), [0.2, 0.4], atol=1e-6)


def test_bad_inputs() -> None:
    poses = np.tile(_pose((0, 0, 0), (0, 0, 0)), (3, 1))
    with pytest.raises(InvalidArgumentError, match="terminal"):
        closest_fixed_state_differences(poses, np.array([0, 3]), [[3]])
    with pytest.raises(InvalidArgumentError, match="lie in"):
        closest_fixed_state_differences(poses, np.array([0, 3]), [[7]])
    with pytest.raises(InvalidArgumentError, match="episode_starts"):
        closest_fixed_state_differences(poses, np.array([0, 2]), [[1]])
