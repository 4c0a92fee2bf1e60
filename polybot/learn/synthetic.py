"""Small synthetic `EpisodeArrays` with known poses, for tests and update-rate benchmarks.

No simulator: each episode moves its end effector in straight segments towards two fixed
states (mid-episode and at the terminal observation), in a task frame that sits at a
per-robot offset from the robot's base, so the same motion on two robots differs by a constant
translation — exactly the situation contrastive pretraining is built for. The image of a row is
drawn from its closest-fixed-state difference (a bright blob whose position encodes d_x, d_y and
whose size encodes d_z, over a per-robot tint), and its action points towards the next fixed
state, so both losses have something learnable.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from polybot.data.episode import EpisodeMeta
from polybot.data.loader import EpisodeArrays
from polybot.learn.fixed_states import closest_fixed_state_differences

SYNTHETIC_ROBOTS = ("widowx", "franka", "sawyer")
_STEP_M = 0.025  # one full-scale action at 10 Hz and 0.25 m/s
_CREATED = "2024-01-01T00:00:00+00:00"


@dataclass(frozen=True)
class SyntheticSpec:
    """Shape of a synthetic dataset.

    Attributes:
        robots: robot names (one base offset each).
        episodes_per_robot: episodes per robot and task.
        length: steps T per episode (the terminal observation is a fixed state).
        image_size: side of the square images.
        tasks: task names; an episode's task sets its one-hot index.
        robot_offset_m: distance between consecutive robots' task frames (a pure translation).
        rotate: add a slow rotation about z along each trajectory.
    """

    robots: tuple[str, ...] = SYNTHETIC_ROBOTS
    episodes_per_robot: int = 4
    length: int = 24
    image_size: int = 64
    tasks: tuple[str, ...] = ("pick_place",)
    robot_offset_m: float = 0.3
    rotate: bool = True


def _quat_z(angle: np.ndarray) -> np.ndarray:
    half = 0.5 * np.asarray(angle, dtype=np.float64)
    return np.stack([np.cos(half), np.zeros_like(half), np.zeros_like(half), np.sin(half)], axis=-1)


def _trajectory(rng: np.random.Generator, length: int, offset: np.ndarray, rotate: bool) -> tuple[np.ndarray, tuple[int, int]]:
    """(T + 1, 7) poses through two waypoints (the fixed states), and their indices."""
    mid = length // 2
    start = rng.uniform(-0.15, 0.15, size=3) + np.array([0.0, 0.0, 0.2])
    grasp = rng.uniform(-0.1, 0.1, size=3) * np.array([1.0, 1.0, 0.0])
    place = rng.uniform(-0.1, 0.1, size=3) * np.array([1.0, 1.0, 0.0]) + np.array([0.0, 0.0, 0.05])
    s1 = np.linspace(0.0, 1.0, mid + 1)[:, None]
    s2 = np.linspace(0.0, 1.0, length - mid + 1)[1:, None]
    xyz = np.concatenate([start + s1 * (grasp - start), grasp + s2 * (place - grasp)]) + offset
    yaw0 = rng.uniform(-0.3, 0.3) if rotate else 0.0
    yaw = yaw0 + (np.linspace(0.0, 0.6, length + 1) if rotate else np.zeros(length + 1))
    return np.concatenate([xyz, _quat_z(yaw)], axis=1), (mid, length)


def _render(d_xyz: np.ndarray, tint: np.ndarray, size: int) -> np.ndarray:
    """(N, S, S, 3) uint8: a blob placed by d_xy, sized by d_z, over a tinted background."""
    grid = (np.arange(size) + 0.5) / size  # [0, 1]
    cx = np.clip(0.5 + d_xyz[:, 0] / 0.6, 0.05, 0.95)[:, None, None]
    cy = np.clip(0.5 + d_xyz[:, 1] / 0.6, 0.05, 0.95)[:, None, None]
    sigma = np.clip(0.06 + np.abs(d_xyz[:, 2]) / 2.0, 0.04, 0.3)[:, None, None]
    blob = np.exp(-((grid[None, None, :] - cx) ** 2 + (grid[None, :, None] - cy) ** 2) / (2 * sigma**2))
    img = 0.25 * tint[:, None, None, :] + 0.75 * blob[..., None] * np.array([1.0, 0.9, 0.6])
    return np.clip(img * 255.0, 0, 255).astype(np.uint8)


def synthetic_arrays(rng: np.random.Generator, spec: SyntheticSpec = SyntheticSpec()) -> EpisodeArrays:
    """Build an `EpisodeArrays` of synthetic episodes (module docstring); wrist and exterior images."""
    metas: list[EpisodeMeta] = []
    obs_poses: list[np.ndarray] = []
    fixed: list[tuple[int, int]] = []
    robot_of_ep: list[int] = []
    for r, robot in enumerate(spec.robots):
        offset = np.array([spec.robot_offset_m * r, -0.5 * spec.robot_offset_m * r, 0.1 * r])
        for task in spec.tasks:
            for k in range(spec.episodes_per_robot):
                poses, fs = _trajectory(rng, spec.length, offset, spec.rotate)
                obs_poses.append(poses)
                fixed.append(fs)
                robot_of_ep.append(r)
                metas.append(
                    EpisodeMeta(
                        id=f"syn-{robot}-{task}-{k}",
                        robot=robot,
                        task=task,
                        variant=None,
                        background=0,
                        seed=k,
                        source="expert",
                        success=True,
                        fixed_states=fs,
                        length=spec.length,
                        created=_CREATED,
                        checksum="0" * 64,
                        image_size=spec.image_size,
                        joint_dim=7,
                        hz=10.0,
                        controller="nonblocking",
                    )
                )
    n_eps, t = len(metas), spec.length
    starts = np.arange(n_eps + 1, dtype=np.int64) * t
    ee = np.concatenate([p[:-1] for p in obs_poses]).astype(np.float32)
    final_ee = np.stack([p[-1] for p in obs_poses]).astype(np.float32)
    diffs = closest_fixed_state_differences(ee, starts, fixed, final_ee)
    # Next pose (p_{t+1}) gives the action direction: towards the next waypoint, full scale.
    next_xyz = np.concatenate([p[1:, :3] for p in obs_poses])
    step = (next_xyz - ee[:, :3]) / _STEP_M
    norm = np.maximum(1.0, np.linalg.norm(step, axis=1, keepdims=True))
    action = np.zeros((n_eps * t, 7), dtype=np.float32)
    action[:, :3] = step / norm
    phase = np.tile(np.arange(t) >= t // 2, n_eps)
    action[:, 6] = np.where(phase, 1.0, -1.0)  # gripper closes after the first fixed state
    tints = np.array([[0.9, 0.2, 0.2], [0.9, 0.9, 0.9], [0.2, 0.2, 0.2]])
    tint = tints[np.repeat(np.asarray(robot_of_ep) % 3, t)]
    wrist = _render(np.nan_to_num(diffs.d_xyz), tint, spec.image_size)
    exterior = _render(np.nan_to_num(ee[:, :3].astype(np.float64) - 0.3), tint, spec.image_size)
    achieved = np.concatenate([p[1:] for p in obs_poses]).astype(np.float32)
    final_d = np.zeros((n_eps, 3))  # the terminal observation is itself a fixed state
    final_tint = tints[np.asarray(robot_of_ep) % 3]
    mask = np.zeros(n_eps * t, dtype=bool)
    for e, fs in enumerate(fixed):
        mask[starts[e] + np.array([f for f in fs if f < t], dtype=np.int64)] = True
    return EpisodeArrays(
        metas=tuple(metas),
        images={"wrist": wrist, "exterior": exterior},
        lowdim={"ee_pose": ee, "action": action, "achieved_pose": achieved, "commanded_pose": achieved.copy()},
        episode_index=np.repeat(np.arange(n_eps, dtype=np.int32), t),
        step_index=np.tile(np.arange(t, dtype=np.int32), n_eps),
        episode_starts=starts,
        fixed_state_mask=mask,
        fixed_states=tuple(np.array(fs, dtype=np.int64) for fs in fixed),
        final={
            "ee_pose": final_ee,
            "wrist": _render(final_d, final_tint, spec.image_size),
            "exterior": _render(final_ee[:, :3].astype(np.float64) - 0.3, final_tint, spec.image_size),
        },
        joint_dims=np.full(n_eps, 7, dtype=np.int32),
    )

