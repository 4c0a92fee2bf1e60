"""robomimic HDF5 export: the published layout, and a bit-exact round trip."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from dataset_synthetic import assert_episodes_identical, make_episode

from polybot.data.errors import CorruptEpisodeError
from polybot.data.export import ENV_NAME, ENV_TYPE, export_robomimic, import_robomimic, read_robomimic
from polybot.data.store import DatasetStore
from polybot.errors import InvalidArgumentError

h5py = pytest.importorskip("h5py")


@pytest.fixture
def episodes(rng: np.random.Generator):
    return [
        make_episode(rng, length=4, robot="franka", fixed_states=(2, 4)),
        make_episode(rng, length=6, robot="widowx", joint_dim=6, task="shelf", variant="S4", success=False),
        make_episode(rng, length=3, robot="sawyer", task=None, source="teleop"),
    ]


def test_layout_follows_robomimic(tmp_path: Path, episodes) -> None:
    path = export_robomimic(episodes, tmp_path / "out" / "demo.hdf5", filter_keys={"valid": [episodes[1].id]})
    with h5py.File(path, "r") as f:
        assert set(f.keys()) == {"data", "mask"}
        data = f["data"]
        assert int(data.attrs["total"]) == 13
        env_args = json.loads(data.attrs["env_args"])
        assert env_args["env_name"] == ENV_NAME and env_args["type"] == ENV_TYPE
        assert isinstance(env_args["env_kwargs"], dict)
        assert sorted(data.keys()) == ["demo_0", "demo_1", "demo_2"]
        for i, ep in enumerate(episodes):
            demo = data[f"demo_{i}"]
            t = ep.length
            assert int(demo.attrs["num_samples"]) == t
            assert demo["actions"].shape == (t, 7)
            np.testing.assert_array_equal(demo["actions"][()], ep.action)
            assert demo["rewards"].shape == (t,) and demo["dones"].shape == (t,)
            assert demo["dones"][()].tolist() == [0] * (t - 1) + [1]
            assert demo["rewards"][()].tolist() == [0.0] * (t - 1) + [1.0 if ep.meta.success else 0.0]
            assert demo["states"].shape[0] == t  # no MuJoCo state vector: (T, 0), as allowed
            n = ep.meta.joint_dim
            shapes = {
                "wrist_image": (t, 8, 8, 3), "exterior_image": (t, 8, 8, 3), "ee_pose": (t, 7),
                "joint_positions": (t, n), "joint_velocities": (t, n), "gripper": (t, 1),
            }
            for group in ("obs", "next_obs"):
                assert {k: demo[group][k].shape for k in demo[group]} == shapes
            assert demo["obs/wrist_image"].dtype == np.uint8  # uint8, channel-last
            # next_obs[t] = obs[t + 1]; its last row is the terminal observation
            np.testing.assert_array_equal(demo["next_obs/ee_pose"][:-1], demo["obs/ee_pose"][1:])
            np.testing.assert_array_equal(demo["next_obs/exterior_image"][-1], ep.final.exterior)
        mask = f["mask"]
        assert mask["valid"][()].tolist() == [b"demo_1"]
        assert mask["robot_franka"][()].tolist() == [b"demo_0"]
        assert mask["successful"][()].tolist() == [b"demo_0", b"demo_2"]
        assert mask["task_none"][()].tolist() == [b"demo_2"]
        assert mask["valid"].dtype.kind == "S"  # byte strings, as robomimic's split script writes
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["demo.hdf5"]  # no temp debris


def test_round_trip_is_bit_exact(tmp_path: Path, episodes) -> None:
    path = export_robomimic(episodes, tmp_path / "demo.hdf5", filter_keys={"valid": [episodes[0].id]})
    back = read_robomimic(path)
    assert back.total == 13 and back.demo_names == ("demo_0", "demo_1", "demo_2")
    assert back.filter_keys["valid"] == ("demo_0",)
    for a, b in zip(episodes, back.episodes):
        assert_episodes_identical(a, b)  # arrays, fixed states, checksum, every metadata field


def test_export_from_store_and_import(tmp_path: Path, episodes) -> None:
    with DatasetStore(tmp_path / "src") as src:
        for ep in episodes:
            src.add(ep)
        src.set_fixed_states(episodes[2].id, [0, 3])  # the catalog's fixed states are exported
        path = export_robomimic(src.list(robot=["franka", "sawyer"]), tmp_path / "x.hdf5", store=src, compression=None)
    with DatasetStore(tmp_path / "dst") as dst:
        assert import_robomimic(path, dst) == [episodes[0].id, episodes[2].id]
        assert import_robomimic(path, dst) == []  # already there
        assert dst.meta(episodes[2].id).fixed_states == (0, 3)
        assert_episodes_identical(dst.get(episodes[0].id), episodes[0])
        assert dst.verify().ok


def test_export_refusals(tmp_path: Path, episodes) -> None:
    with pytest.raises(InvalidArgumentError, match="empty"):
        export_robomimic([], tmp_path / "a.hdf5")
    with pytest.raises(InvalidArgumentError, match="store="):
        export_robomimic([episodes[0].id], tmp_path / "a.hdf5")
    with pytest.raises(InvalidArgumentError, match="not in the export"):
        export_robomimic(episodes[:1], tmp_path / "a.hdf5", filter_keys={"valid": ["other"]})
    with pytest.raises(InvalidArgumentError, match="twice"):
        export_robomimic([episodes[0], episodes[0]], tmp_path / "a.hdf5")
    only_wrist = export_robomimic(episodes[:1], tmp_path / "w.hdf5", cameras=("wrist",))
    with pytest.raises(CorruptEpisodeError, match="without cameras"):
        read_robomimic(only_wrist)
    (tmp_path / "junk.hdf5").write_bytes(b"not hdf5")
    with pytest.raises(CorruptEpisodeError):
        read_robomimic(tmp_path / "junk.hdf5")
