"""Triplet sampling: thresholds hold, positives cross robots, fallbacks, negatives are the complement."""

from __future__ import annotations

import numpy as np
import pytest

from polybot.learn.errors import DatasetUnusableError
from polybot.learn.fixed_states import FixedStateDifferences, differences_from_arrays, quat_geodesic_distance
from polybot.learn.sampler import POSITIVE_OTHER_EPISODE, POSITIVE_SAME_EPISODE, POSITIVE_SELF, TripletSampler

EPS_XYZ = 0.02**2
EPS_QUAT = 0.2


def _within(d: FixedStateDifferences, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    sq = np.sum((d.d_xyz[a] - d.d_xyz[b]) ** 2, axis=1)
    return (sq < EPS_XYZ) & (quat_geodesic_distance(d.d_quat[a], d.d_quat[b]) < EPS_QUAT)


def test_positives_and_negatives_satisfy_the_thresholds(tiny_arrays) -> None:
    d = differences_from_arrays(tiny_arrays)
    sampler = TripletSampler(d, tiny_arrays.episode_index, EPS_XYZ, EPS_QUAT)
    trip = sampler.sample(4000, np.random.default_rng(0))
    assert d.valid[trip.anchor].all() and d.valid[trip.positive].all() and d.valid[trip.negative].all()
    real = trip.positive_kind != POSITIVE_SELF
    assert real.mean() > 0.5  # random trajectories: rows far from a fixed state can be alone
    assert _within(d, trip.anchor[real], trip.positive[real]).all()
    assert not _within(d, trip.anchor, trip.negative).any()
    assert not trip.negative_fallback.any()
    other = trip.positive_kind == POSITIVE_OTHER_EPISODE
    assert (tiny_arrays.episode_index[trip.positive[other]] != tiny_arrays.episode_index[trip.anchor[other]]).all()
    np.testing.assert_array_equal(sampler.is_positive(trip.anchor[real], trip.positive[real]), True)


def test_cross_robot_positives_exist_when_trajectories_differ_by_a_translation(tiny_arrays) -> None:
    # The synthetic robots' task frames are offset by 0.3 m+: absolute poses never match.
    d = differences_from_arrays(tiny_arrays)
    robot = np.array([m.robot for m in tiny_arrays.metas])[tiny_arrays.episode_index]
    trip = TripletSampler(d, tiny_arrays.episode_index, EPS_XYZ, EPS_QUAT).sample(2000, np.random.default_rng(1))
    cross = robot[trip.anchor] != robot[trip.positive]
    assert cross.mean() > 0.3
    ee = tiny_arrays.lowdim["ee_pose"]
    gap = np.linalg.norm(ee[trip.anchor[cross], :3] - ee[trip.positive[cross], :3], axis=1)
    assert gap.min() > 0.1  # far apart in absolute terms, close relative to their fixed states


def _line_dataset() -> tuple[FixedStateDifferences, np.ndarray]:
    """Rows with d_xyz on a line (identity rotations): two clustered episodes and a loner."""
    xs = np.array([0.0, 0.01, 0.5, 0.005, 0.012, 0.9])
    episode = np.array([0, 0, 0, 1, 1, 2])
    d_xyz = np.stack([xs, np.zeros(6), np.zeros(6)], axis=1)
    d_quat = np.tile([1.0, 0, 0, 0], (6, 1))
    return FixedStateDifferences(d_xyz, d_quat, np.ones(6, dtype=bool)), episode


def test_positive_preference_and_fallbacks() -> None:
    d, episode = _line_dataset()
    sampler = TripletSampler(d, episode, eps_xyz_m2=0.02**2, eps_quat_rad=0.2)
    rng = np.random.default_rng(0)
    anchors = np.repeat([0, 2, 5], 300)
    trip = sampler.sample_for(anchors, rng)
    # row 0's positives are rows 1 (same episode) and 3, 4 (episode 1): only other-episode ones are used
    from0 = trip.positive[:300]
    assert set(from0.tolist()) == {3, 4} and (trip.positive_kind[:300] == POSITIVE_OTHER_EPISODE).all()
    # rows 2 and 5 have nobody within 2 cm: they are their own positive
    assert (trip.positive[300:] == anchors[300:]).all() and (trip.positive_kind[300:] == POSITIVE_SELF).all()
    # negatives are uniform over the complement of P(a): for row 0 that is rows 2 and 5
    assert set(trip.negative[:300].tolist()) == {2, 5}
    counts = np.bincount(trip.negative[:300], minlength=6)
    assert abs(counts[2] - counts[5]) < 60  # 150 ± 3σ (σ ≈ 8.7)
    # same-episode fallback: a two-row dataset where the only neighbour is in the anchor's episode
    sampler2 = TripletSampler(d, np.array([0, 0, 0, 1, 1, 2]) * 0, 0.02**2, 0.2)
    trip2 = sampler2.sample_for(np.array([0]), rng)
    assert trip2.positive_kind[0] == POSITIVE_SAME_EPISODE and trip2.positive[0] in {1, 3, 4}


def test_any_episode_mode_and_quaternion_threshold() -> None:
    d, episode = _line_dataset()
    d.d_quat[3] = [np.cos(0.25), np.sin(0.25), 0, 0]  # row 3 rotated by 0.5 rad: too far in rotation
    sampler = TripletSampler(d, episode, 0.02**2, 0.2, prefer_other_episodes=False)
    trip = sampler.sample_for(np.repeat(0, 400), np.random.default_rng(2))
    assert set(trip.positive.tolist()) == {1, 4}
    assert 3 in set(trip.negative.tolist())


def test_no_negatives_falls_back_and_is_flagged() -> None:
    d, episode = _line_dataset()
    trip = TripletSampler(d, episode, eps_xyz_m2=10.0, eps_quat_rad=3.0).sample_for(np.array([0, 1]), np.random.default_rng(0))
    assert trip.negative_fallback.all() and (trip.negative != trip.anchor).all()


def test_no_fixed_states_is_a_clear_error() -> None:
    d = FixedStateDifferences(np.full((3, 3), np.nan), np.full((3, 4), np.nan), np.zeros(3, dtype=bool))
    with pytest.raises(DatasetUnusableError, match="fixed states"):
        TripletSampler(d, np.zeros(3, dtype=int))


def test_sampling_is_seeded(tiny_arrays) -> None:
    d = differences_from_arrays(tiny_arrays)
    s = TripletSampler(d, tiny_arrays.episode_index)
    a, b = s.sample(64, np.random.default_rng(5)), s.sample(64, np.random.default_rng(5))
    assert all(np.array_equal(getattr(a, k), getattr(b, k)) for k in ("anchor", "positive", "negative"))
