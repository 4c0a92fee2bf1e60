"""load_arrays: shapes, dtypes, indexing, fixed states, queries, cache, speed."""

from __future__ import annotations

import time

import numpy as np
import pytest
from dataset_synthetic import make_episode

from polybot.data import loader
from polybot.data.episode import Episode
from polybot.data.errors import CorruptEpisodeError, EpisodeNotFoundError
from polybot.data.loader import LOWDIM_KEYS, load_arrays
from polybot.data.store import DatasetStore
from polybot.errors import InvalidArgumentError


@pytest.fixture(autouse=True)
def _fresh_cache():
    loader.clear_cache()
    yield
    loader.clear_cache()


@pytest.fixture
def three(store: DatasetStore, rng: np.random.Generator):
    eps = [
        make_episode(rng, length=4, robot="franka", joint_dim=7, fixed_states=(1, 4)),
        make_episode(rng, length=6, robot="widowx", joint_dim=6, fixed_states=(0, 5)),
        make_episode(rng, length=3, robot="sawyer", joint_dim=7, success=False),
    ]
    for ep in eps:
        store.add(ep)
    return eps


def test_shapes_dtypes_and_contents(store: DatasetStore, three) -> None:
    data = load_arrays(store, None, cameras=("wrist", "exterior"), successful_only=False)
    n, s = 13, 8
    assert data.num_steps == n and data.num_episodes == 3
    assert data["wrist"].shape == (n, s, s, 3) and data["wrist"].dtype == np.uint8
    assert data.images["exterior"].shape == (n, s, s, 3)
    for key in LOWDIM_KEYS:
        assert data[key].dtype == np.float32
    assert data["action"].shape == (n, 7) and data["gripper"].shape == (n,)
    assert data["joint_positions"].shape == (n, 7)  # padded to the widest arm
    np.testing.assert_array_equal(data.episode_starts, [0, 4, 10, 13])
    np.testing.assert_array_equal(data.episode_index, [0] * 4 + [1] * 6 + [2] * 3)
    np.testing.assert_array_equal(data.step_index, [0, 1, 2, 3, 0, 1, 2, 3, 4, 5, 0, 1, 2])
    np.testing.assert_array_equal(data.joint_dims, [7, 6, 7])
    for e, ep in enumerate(three):
        rows = data.episode_rows(e)
        np.testing.assert_array_equal(data["wrist"][rows], ep.wrist)
        np.testing.assert_array_equal(data["exterior"][rows], ep.exterior)
        np.testing.assert_array_equal(data["action"][rows], ep.action.astype(np.float32))
        np.testing.assert_array_equal(data["achieved_pose"][rows], ep.achieved_pose.astype(np.float32))
        n_j = ep.meta.joint_dim
        np.testing.assert_array_equal(data["joint_velocities"][rows, :n_j], ep.joint_velocities.astype(np.float32))
        assert not data["joint_velocities"][rows, n_j:].any()
        np.testing.assert_array_equal(data.final["ee_pose"][e], ep.final.ee_pose.astype(np.float32))
        np.testing.assert_array_equal(data.final["wrist"][e], ep.final.wrist)
    # fixed states: ep 0 step 1 (row 1), ep 1 steps 0 and 5 (rows 4, 9); ep 0's 4 is its
    # terminal observation, which has no step row (it is in `final`)
    assert np.flatnonzero(data.fixed_state_mask).tolist() == [1, 4, 9]
    assert [fs.tolist() for fs in data.fixed_states] == [[1, 4], [0, 5], []]


def test_next_fixed_state_pose(store: DatasetStore, three) -> None:
    data = load_arrays(store, None, cameras=())
    pose, valid = data.next_fixed_state_pose()
    ep0, ep1, _ = three  # fixed states (1, 4 = terminal), (0, 5), ()
    f32 = np.float32
    np.testing.assert_array_equal(pose[0], ep0.ee_pose[1].astype(f32))  # t=0 → t_f=1
    np.testing.assert_array_equal(pose[1], ep0.ee_pose[1].astype(f32))  # t=1 → t_f=1 (at or after)
    np.testing.assert_array_equal(pose[2], ep0.final.ee_pose.astype(f32))  # t=2 → t_f=4, terminal
    np.testing.assert_array_equal(pose[4], ep1.ee_pose[0].astype(f32))
    np.testing.assert_array_equal(pose[5:10], np.repeat(ep1.ee_pose[5:6].astype(f32), 5, axis=0))
    assert valid[:10].all() and not valid[10:].any()  # ep 2 has no fixed states
    assert np.isnan(pose[10:]).all()
    with pytest.raises(InvalidArgumentError):
        load_arrays(store, None, cameras=(), lowdim=("action",)).next_fixed_state_pose()


def test_query_forms(store: DatasetStore, three) -> None:
    by_filter = load_arrays(store, {"robot": ["franka", "sawyer"]}, cameras=(), successful_only=False)
    assert [m.robot for m in by_filter.metas] == ["franka", "sawyer"]
    assert by_filter.images == {}
    by_ids = load_arrays(store, [three[2].id, three[0].id], cameras=(), lowdim=("action",))
    assert [m.id for m in by_ids.metas] == [three[2].id, three[0].id]  # order kept
    assert set(by_ids.lowdim) == {"action"}
    stale = three[0].meta
    store.set_fixed_states(stale.id, [2])
    fresh = load_arrays(store, [stale], cameras=())  # metas are re-read: fixed states are current
    assert fresh.metas[0].fixed_states == (2,)
    assert np.flatnonzero(fresh.fixed_state_mask).tolist() == [2]
    empty = load_arrays(store, {"robot": "nobody"}, cameras=("wrist",))
    assert empty.num_steps == 0 and empty["wrist"].shape[0] == 0
    with pytest.raises(EpisodeNotFoundError):
        load_arrays(store, ["missing"])
    with pytest.raises(InvalidArgumentError):
        load_arrays(store, None, cameras=("top",))
    with pytest.raises(InvalidArgumentError):
        load_arrays(store, None, lowdim=("torque",))
    with pytest.raises(InvalidArgumentError):
        load_arrays(store, three[0].id)  # a bare string is not a list of ids


def test_mixed_image_sizes_are_refused(store: DatasetStore, rng: np.random.Generator) -> None:
    store.add(make_episode(rng, size=8))
    store.add(make_episode(rng, size=16))
    with pytest.raises(InvalidArgumentError, match="image sizes"):
        load_arrays(store, None)
    assert load_arrays(store, None, cameras=()).num_steps == 10  # low-dim only is fine


def test_cache_and_verify(store: DatasetStore, three) -> None:
    first = load_arrays(store, None, workers=1)
    assert loader.cache_nbytes() > 0
    second = load_arrays(store, None, workers=1)
    np.testing.assert_array_equal(first["wrist"], second["wrist"])
    second["wrist"][:] = 0  # outputs are the caller's own copies, never the cache's arrays
    np.testing.assert_array_equal(load_arrays(store, None)["wrist"], first["wrist"])
    path = store.episode_path(three[1].id)
    data = bytearray(path.read_bytes())
    data[len(data) // 3] ^= 0xFF
    path.write_bytes(bytes(data))
    loader.clear_cache()
    with pytest.raises(CorruptEpisodeError):
        load_arrays(store, None, verify=True)


def test_load_speed_sanity(store: DatasetStore, rng: np.random.Generator) -> None:
    # 40 episodes × 50 steps of two 64×64 cameras (≈ 49 MB of pixels) load well under a second.
    base = make_episode(rng, length=50, size=64)
    # Rendered frames are smooth; random noise would make the setup's compression the slow part.
    yy, xx = np.mgrid[0:64, 0:64]
    frames = ((xx[None, :, :, None] + 3 * yy[None, :, :, None] + np.arange(50)[:, None, None, None] * np.array([1, 2, 3])) % 256).astype(np.uint8)
    arrays = {k: getattr(base, k) for k in ("ee_pose", "joint_positions", "joint_velocities", "gripper", "action", "commanded_pose", "achieved_pose")}
    for i in range(40):
        store.add(Episode.build(robot="franka", seed=i, source="expert", success=True, final=base.final, wrist=frames, exterior=frames[::-1].copy(), **arrays))
    t0 = time.perf_counter()
    data = load_arrays(store, None, cameras=("wrist", "exterior"), use_cache=False)
    elapsed = time.perf_counter() - t0
    assert data["wrist"].shape == (2000, 64, 64, 3)
    np.testing.assert_array_equal(data["wrist"][50:100], frames)
    assert elapsed < 1.0, f"loading 2000 steps took {elapsed:.2f} s"
