"""The paper's closest-fixed-state differences d(p_i), as pure, vectorised functions.

For row i of a trajectory with end-effector pose p_i = (xyz, quat) in the robot's base frame and
t_f the first fixed state at or after i (section 3.3)::

    d_xyz  = p_i^xyz − p_tf^xyz                 (metres, base frame)
    d_quat = p_tf^quat ⊗ (p_i^quat)^−1          (w x y z; the base-frame rotation from p_i to p_tf)

Two trajectories that differ by a constant translation (the same motion in two workcells placed
at different offsets from their bases) have the same d: the signal contrastive pretraining uses
to pair states across robots.

Rows after an episode's last fixed state have no t_f. We *exclude* them (`valid` False) rather
than pairing them with the last fixed state before them: "at or after" is the paper's
definition, and the last fixed state usually lands on the terminal observation, so few rows are
lost. Episodes without any fixed state contribute no valid rows.

Quaternions are `w x y z` and returned with w ≥ 0 (q and −q are the same rotation; the
geodesic distance below does not care either way).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from polybot.data.loader import EpisodeArrays
from polybot.errors import InvalidArgumentError

POSE_DIM = 7


def quat_mul_batch(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a ⊗ b of (..., 4) `w x y z` quaternion arrays (apply b, then a)."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def quat_conj_batch(q: np.ndarray) -> np.ndarray:
    """Inverse of (..., 4) unit quaternions."""
    out = np.array(q, dtype=np.float64, copy=True)
    out[..., 1:] *= -1.0
    return out


def quat_canonical_batch(q: np.ndarray) -> np.ndarray:
    """Unit-normalised (..., 4) quaternions with w ≥ 0."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0.0, -q, q)


def quat_geodesic_distance(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Rotation angle (rad, [0, π]) between unit quaternions: arccos(2⟨p, q⟩² − 1).

    The paper prints arccos(⟨p, q⟩² − 1); the factor 2 is what makes it the geodesic distance
    (the angle of p q⁻¹). Broadcasts over leading axes of (..., 4) arrays.
    """
    dot = np.sum(np.asarray(p, dtype=np.float64) * np.asarray(q, dtype=np.float64), axis=-1)
    return np.arccos(np.clip(2.0 * dot * dot - 1.0, -1.0, 1.0))


def quat_to_rotvec_batch(q: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) (axis × angle, rad, angle in [0, π]) of (..., 4) quaternions."""
    q = quat_canonical_batch(q)
    s = np.linalg.norm(q[..., 1:], axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., :1])
    # angle / s → 2 as s → 0 (small-angle limit of 2·atan2(s, w)/s with w → 1)
    scale = np.where(s > 1e-12, angle / np.maximum(s, 1e-300), 2.0)
    return q[..., 1:] * scale


@dataclass(frozen=True, eq=False)
class FixedStateDifferences:
    """d(p_i) for every row of a set of episodes.

    Attributes:
        d_xyz: (N, 3) float64, p_i^xyz − p_tf^xyz in metres (NaN where not valid).
        d_quat: (N, 4) float64, p_tf^quat ⊗ (p_i^quat)^−1, `w x y z`, w ≥ 0 (NaN where not valid).
        valid: (N,) bool, rows that have a fixed state at or after them.
    """

    d_xyz: np.ndarray
    d_quat: np.ndarray
    valid: np.ndarray

    @property
    def valid_rows(self) -> np.ndarray:
        """Indices of the valid rows."""
        return np.flatnonzero(self.valid)


def next_fixed_state_pose(
    ee_pose: np.ndarray,
    episode_starts: np.ndarray,
    fixed_states: Sequence[Sequence[int] | np.ndarray],
    final_ee_pose: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Pose p_tf of the first fixed state at or after each row.

    Args:
        ee_pose: (N, 7) `x y z qw qx qy qz` poses of every row (episodes concatenated).
        episode_starts: (E + 1,) row boundaries; episode e is rows starts[e]:starts[e + 1].
        fixed_states: per episode, fixed-state observation indices in [0, T_e] (T_e = its
            number of rows: the terminal observation, which has no row).
        final_ee_pose: (E, 7) terminal-observation poses; needed only when a fixed state is T_e.

    Returns:
        (pose, valid): (N, 7) float64 (NaN on invalid rows) and (N,) bool.

    Raises:
        InvalidArgumentError: shapes disagree, a fixed state is out of range, or a terminal
            fixed state has no `final_ee_pose`.
    """
    ee_pose = np.asarray(ee_pose, dtype=np.float64)
    starts = np.asarray(episode_starts, dtype=np.int64)
    if ee_pose.ndim != 2 or ee_pose.shape[1] != POSE_DIM:
        raise InvalidArgumentError(f"ee_pose must be (N, 7) x y z qw qx qy qz; got {ee_pose.shape}")
    if starts.ndim != 1 or starts.size < 1 or starts[0] != 0 or starts[-1] != len(ee_pose) or np.any(np.diff(starts) < 0):
        raise InvalidArgumentError(f"episode_starts must rise from 0 to N={len(ee_pose)}; got {starts.tolist()[:8]}...")
    n_eps = starts.size - 1
    if len(fixed_states) != n_eps:
        raise InvalidArgumentError(f"need fixed states for each of {n_eps} episodes; got {len(fixed_states)}")
    if final_ee_pose is not None:
        final_ee_pose = np.asarray(final_ee_pose, dtype=np.float64)
        if final_ee_pose.shape != (n_eps, POSE_DIM):
            raise InvalidArgumentError(f"final_ee_pose must be ({n_eps}, 7); got {final_ee_pose.shape}")
    pose = np.full_like(ee_pose, np.nan)
    valid = np.zeros(len(ee_pose), dtype=bool)
    # One vectorised pass per episode (E is hundreds; rows are what is many).
    for e in range(n_eps):
        lo, hi = int(starts[e]), int(starts[e + 1])
        length = hi - lo
        fs = np.unique(np.asarray(fixed_states[e], dtype=np.int64))
        if fs.size == 0:
            continue
        if fs[0] < 0 or fs[-1] > length:
            raise InvalidArgumentError(f"episode {e}: fixed states must lie in [0, {length}]; got {fs.tolist()}")
        if fs[-1] == length and final_ee_pose is None:
            raise InvalidArgumentError(f"episode {e} has a fixed state at its terminal observation {length}; pass final_ee_pose")
        t = np.arange(length)
        k = np.searchsorted(fs, t, side="left")  # first fixed state >= t
        has = k < fs.size
        tf = fs[np.minimum(k, fs.size - 1)][has]
        obs_pose = ee_pose[lo:hi] if final_ee_pose is None else np.concatenate([ee_pose[lo:hi], final_ee_pose[e][None]])
        pose[lo + t[has]] = obs_pose[tf]
        valid[lo:hi] = has
    return pose, valid


def pose_differences(ee_pose: np.ndarray, target_pose: np.ndarray, valid: np.ndarray | None = None) -> FixedStateDifferences:
    """d(p_i, p_tf) row by row: xyz difference and p_tf ⊗ p_i⁻¹.

    Args:
        ee_pose: (N, 7) poses p_i.
        target_pose: (N, 7) poses p_tf (NaN rows allowed where `valid` is False).
        valid: (N,) bool; default: rows where target_pose is finite.
    """
    ee_pose = np.asarray(ee_pose, dtype=np.float64)
    target_pose = np.asarray(target_pose, dtype=np.float64)
    if ee_pose.shape != target_pose.shape or ee_pose.ndim != 2 or ee_pose.shape[1] != POSE_DIM:
        raise InvalidArgumentError(f"poses must both be (N, 7); got {ee_pose.shape} and {target_pose.shape}")
    if valid is None:
        valid = np.all(np.isfinite(target_pose), axis=1)
    valid = np.asarray(valid, dtype=bool)
    d_xyz = np.full((len(ee_pose), 3), np.nan)
    d_quat = np.full((len(ee_pose), 4), np.nan)
    d_xyz[valid] = ee_pose[valid, :3] - target_pose[valid, :3]
    d_quat[valid] = quat_canonical_batch(quat_mul_batch(target_pose[valid, 3:], quat_conj_batch(ee_pose[valid, 3:])))
    return FixedStateDifferences(d_xyz=d_xyz, d_quat=d_quat, valid=valid)


def closest_fixed_state_differences(
    ee_pose: np.ndarray,
    episode_starts: np.ndarray,
    fixed_states: Sequence[Sequence[int] | np.ndarray],
    final_ee_pose: np.ndarray | None = None,
) -> FixedStateDifferences:
    """The paper's d(p_i) := d(p_i, p_tf) for every row (plain-array form; see module docstring)."""
    target, valid = next_fixed_state_pose(ee_pose, episode_starts, fixed_states, final_ee_pose)
    return pose_differences(ee_pose, target, valid)


def differences_from_arrays(arrays: EpisodeArrays) -> FixedStateDifferences:
    """d(p_i) for every row of loaded `EpisodeArrays` (needs `ee_pose` loaded)."""
    if "ee_pose" not in arrays.lowdim:
        raise InvalidArgumentError("fixed-state differences need ee_pose; load it with lowdim=(..., 'ee_pose')")
    final = arrays.final.get("ee_pose")
    return closest_fixed_state_differences(arrays.lowdim["ee_pose"], arrays.episode_starts, arrays.fixed_states, final)
