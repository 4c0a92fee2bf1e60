"""Synthetic episodes for the dataset tests: small random arrays, no simulator.

Kept importable on its own (no pytest) so crash-test subprocesses can use it too.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from polybot.data.episode import Episode, Observation


def unit_quats(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def poses(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.concatenate([rng.uniform(-0.5, 0.5, size=(n, 3)), unit_quats(rng, n)], axis=1)


def env_obs(rng: np.random.Generator, size: int = 8, joint_dim: int = 7) -> dict[str, Any]:
    """One observation dict shaped like `PolybotEnv._observe`'s."""
    return {
        "wrist": rng.integers(0, 256, size=(size, size, 3), dtype=np.uint8),
        "exterior": rng.integers(0, 256, size=(size, size, 3), dtype=np.uint8),
        "ee_pose": poses(rng, 1)[0],
        "joint_positions": rng.uniform(-2, 2, size=joint_dim),
        "joint_velocities": rng.normal(size=joint_dim),
        "gripper": float(rng.uniform(0, 1)),
    }


def env_info(rng: np.random.Generator) -> dict[str, Any]:
    """A step info dict with the keys the recorder needs (plus one it should ignore)."""
    return {"commanded_pose": poses(rng, 1)[0], "achieved_pose": poses(rng, 1)[0], "ik_success": True}


def make_episode(
    rng: np.random.Generator,
    *,
    length: int = 5,
    size: int = 8,
    joint_dim: int = 7,
    robot: str = "franka",
    task: str | None = "pick_place",
    variant: str | None = None,
    background: int = 0,
    seed: int = 0,
    source: str = "expert",
    success: bool = True,
    fixed_states: tuple[int, ...] = (),
    **kwargs: Any,
) -> Episode:
    """A valid random episode of `length` steps."""
    t = length
    final = Observation(**env_obs(rng, size, joint_dim))
    return Episode.build(
        robot=robot,
        task=task,
        variant=variant,
        background=background,
        seed=seed,
        source=source,
        success=success,
        wrist=rng.integers(0, 256, size=(t, size, size, 3), dtype=np.uint8),
        exterior=rng.integers(0, 256, size=(t, size, size, 3), dtype=np.uint8),
        ee_pose=poses(rng, t),
        joint_positions=rng.uniform(-2, 2, size=(t, joint_dim)),
        joint_velocities=rng.normal(size=(t, joint_dim)),
        gripper=rng.uniform(0, 1, size=t),
        action=rng.uniform(-1, 1, size=(t, 7)),
        commanded_pose=poses(rng, t),
        achieved_pose=poses(rng, t),
        final=final,
        fixed_states=fixed_states,
        hz=10.0,
        controller="nonblocking",
        **kwargs,
    )


def assert_episodes_identical(a: Episode, b: Episode) -> None:
    """Bit-exact equality of every array (dtype and shape included) and of the metadata."""
    assert a.meta == b.meta
    for key, arr in a.arrays().items():
        other = b.arrays()[key]
        assert arr.dtype == other.dtype, key
        assert arr.shape == other.shape, key
        assert arr.tobytes() == other.tobytes(), key
