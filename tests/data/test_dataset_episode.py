"""Episode structure, checksum definition and the recorder."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
from dataset_synthetic import env_info, env_obs, make_episode

from polybot.data.episode import (
    ARRAY_KEYS,
    CHECKSUM_TAG,
    Episode,
    EpisodeMeta,
    EpisodeRecorder,
    episode_checksum,
)
from polybot.data.errors import InvalidEpisodeError, RecorderStateError
from polybot.errors import PolybotError


def test_build_fills_metadata_and_freezes_arrays(rng: np.random.Generator) -> None:
    ep = make_episode(rng, length=6, size=8, joint_dim=6, fixed_states=(6, 2, 2))
    m = ep.meta
    assert (m.length, m.image_size, m.joint_dim, m.num_observations) == (6, 8, 6, 7)
    assert m.fixed_states == (2, 6)  # sorted, de-duplicated; 6 = the terminal observation
    assert len(m.id) == 32 and m.created.endswith("+00:00")
    assert ep.wrist.dtype == np.uint8 and ep.action.dtype == np.float64
    with pytest.raises(ValueError):
        ep.action[0, 0] = 0.0  # read-only
    assert ep.observation_array("ee_pose").shape == (7, 7)
    np.testing.assert_array_equal(ep.observation_array("wrist")[-1], ep.final.wrist)


def test_checksum_matches_documented_definition(rng: np.random.Generator) -> None:
    ep = make_episode(rng)
    h = hashlib.sha256(CHECKSUM_TAG)
    for key in ARRAY_KEYS:
        arr = ep.arrays()[key]
        h.update(f"{key}\0{arr.dtype.str}\0{','.join(map(str, arr.shape))}\0".encode())
        h.update(arr.tobytes())
    assert ep.meta.checksum == h.hexdigest() == episode_checksum(ep.arrays())


def test_checksum_sees_one_pixel_and_one_float(rng: np.random.Generator) -> None:
    ep = make_episode(rng)
    arrays = {k: v.copy() for k, v in ep.arrays().items()}
    arrays["exterior"][2, 3, 4, 1] ^= 1
    assert episode_checksum(arrays) != ep.meta.checksum
    arrays = {k: v.copy() for k, v in ep.arrays().items()}
    arrays["final_gripper"] = np.nextafter(arrays["final_gripper"], 2.0)
    assert episode_checksum(arrays) != ep.meta.checksum


def test_float32_inputs_normalise_to_the_same_checksum(rng: np.random.Generator) -> None:
    ep = make_episode(rng)
    a32 = ep.action.astype(np.float32)
    args = {k: getattr(ep, k) for k in ("wrist", "exterior", "ee_pose", "joint_positions", "joint_velocities", "gripper", "commanded_pose", "achieved_pose")}
    e1 = Episode.build(robot="franka", seed=0, source="expert", success=True, action=a32, final=ep.final, **args)
    e2 = Episode.build(robot="franka", seed=0, source="expert", success=True, action=a32.astype(np.float64), final=ep.final, **args)
    assert e1.action.dtype == np.float64
    assert e1.meta.checksum == e2.meta.checksum


@pytest.mark.parametrize(
    "key, bad, match",
    [
        ("ee_pose", "nan", "non-finite"),
        ("action", "range", r"\[-1, 1\]"),
        ("commanded_pose", "quat", "unit quaternion"),
        ("wrist", "float", "uint8"),
        ("exterior", "nonsquare", "square|shape"),
        ("joint_velocities", "short", "shape"),
        ("gripper", "range", r"\[0, 1\]"),
    ],
)
def test_invalid_arrays_are_refused(rng: np.random.Generator, key: str, bad: str, match: str) -> None:
    ep = make_episode(rng)
    arrays = {k: getattr(ep, k).copy() for k in ("wrist", "exterior", "ee_pose", "joint_positions", "joint_velocities", "gripper", "action", "commanded_pose", "achieved_pose")}
    a = arrays[key]
    if bad == "nan":
        a[1, 2] = np.nan
    elif bad == "range":
        a.flat[3] = 1.5
    elif bad == "quat":
        a[0, 3:] *= 2.0
    elif bad == "float":
        a = a.astype(np.float32)
    elif bad == "nonsquare":
        a = a[:, :, :-1]
    elif bad == "short":
        a = a[:-1]
    arrays[key] = a
    with pytest.raises(InvalidEpisodeError, match=match) as info:
        Episode.build(robot="franka", seed=0, source="expert", success=True, final=ep.final, **arrays)
    assert isinstance(info.value, PolybotError)


def test_meta_validation_and_dict_round_trip(rng: np.random.Generator) -> None:
    m = make_episode(rng, fixed_states=(1, 5), extra={"expert": "scripted-v1"}).meta
    assert EpisodeMeta.from_dict(m.to_dict()) == m
    hash(m)  # usable as a dict key
    with pytest.raises(InvalidEpisodeError, match="unknown episode metadata keys"):
        EpisodeMeta.from_dict({**m.to_dict(), "robto": "x"})
    d = m.to_dict()
    for key, value, match in [
        ("source", "human", "source"),
        ("fixed_states", [9], "out of range"),
        ("fixed_states", [1.5], "integers"),
        ("id", "../evil", "episode id"),
        ("created", "2024-01-01T00:00:00", "time zone"),
        ("background", -1, "background"),
        ("extra", {"x": object()}, "JSON"),
    ]:
        with pytest.raises(InvalidEpisodeError, match=match):
            EpisodeMeta.from_dict({**d, key: value})


def test_meta_must_agree_with_arrays(rng: np.random.Generator) -> None:
    ep = make_episode(rng)
    other = make_episode(rng)
    with pytest.raises(InvalidEpisodeError, match="checksum mismatch"):
        Episode.from_arrays(other.meta, ep.arrays())


# -- recorder -----------------------------------------------------------------------------------
def _record(rng: np.random.Generator, steps: int = 4) -> tuple[EpisodeRecorder, list, list, list]:
    rec = EpisodeRecorder("widowx", task="shelf", variant="S4", background=1, source="teleop", hz=10.0)
    obs = [env_obs(rng, joint_dim=6)]
    rec.start(obs[0], seed=7)
    actions, infos = [], []
    for _ in range(steps):
        actions.append(rng.uniform(-1, 1, size=7))
        infos.append(env_info(rng))
        obs.append(env_obs(rng, joint_dim=6))
        rec.add(actions[-1], obs[-1], infos[-1])
    return rec, obs, actions, infos


def test_recorder_time_indexing(rng: np.random.Generator) -> None:
    rec, obs, actions, infos = _record(rng, steps=4)
    assert rec.mark_fixed_state() == 4  # the latest observation: here the terminal one
    assert rec.mark_fixed_state(1) == 1
    ep = rec.finish(success=True, extra={"operator": "ada"})
    m = ep.meta
    assert (m.robot, m.task, m.variant, m.background, m.seed, m.source, m.success) == ("widowx", "shelf", "S4", 1, 7, "teleop", True)
    assert m.length == 4 and m.fixed_states == (1, 4) and m.extra["operator"] == "ada"
    for t in range(4):  # step t: o_t, a_t, and the poses of a_t
        np.testing.assert_array_equal(ep.wrist[t], obs[t]["wrist"])
        np.testing.assert_array_equal(ep.ee_pose[t], obs[t]["ee_pose"])
        np.testing.assert_array_equal(ep.action[t], actions[t])
        np.testing.assert_array_equal(ep.commanded_pose[t], infos[t]["commanded_pose"])
        np.testing.assert_array_equal(ep.achieved_pose[t], infos[t]["achieved_pose"])
    np.testing.assert_array_equal(ep.final.exterior, obs[4]["exterior"])
    assert not rec.recording


def test_recorder_copies_caller_buffers(rng: np.random.Generator) -> None:
    rec = EpisodeRecorder("franka", seed=1)
    o = env_obs(rng)
    rec.start(o)
    before = o["wrist"].copy()
    o["wrist"][:] = 0  # a renderer reusing its buffer must not rewrite history
    rec.add(np.zeros(7), env_obs(rng), env_info(rng))
    np.testing.assert_array_equal(rec.finish(False).wrist[0], before)


def test_recorder_refusals_leave_state_unchanged(rng: np.random.Generator) -> None:
    rec, *_ = _record(rng, steps=2)
    nan_obs = env_obs(rng, joint_dim=6)
    nan_obs["joint_positions"][0] = np.nan
    bad_calls = [
        (np.full(7, 2.0), env_obs(rng, joint_dim=6), env_info(rng), r"\[-1, 1\]"),
        (np.zeros(6), env_obs(rng, joint_dim=6), env_info(rng), "shape"),
        (np.zeros(7), nan_obs, env_info(rng), "non-finite"),
        (np.zeros(7), env_obs(rng, joint_dim=7), env_info(rng), "joints"),
        (np.zeros(7), env_obs(rng, size=16, joint_dim=6), env_info(rng), "image size"),
        (np.zeros(7), env_obs(rng, joint_dim=6), {"commanded_pose": np.zeros(7)}, "achieved_pose"),
        (np.zeros(7), {"wrist": None}, env_info(rng), "lacks keys"),
    ]
    for action, o, info, match in bad_calls:
        with pytest.raises(InvalidEpisodeError, match=match):
            rec.add(action, o, info)
        assert rec.num_steps == 2
    with pytest.raises(InvalidEpisodeError, match="out of range"):
        rec.mark_fixed_state(3)
    with pytest.raises(InvalidEpisodeError, match="out of range"):
        rec.mark_fixed_state(-1)
    assert rec.finish(True).length == 2


def test_recorder_state_machine(rng: np.random.Generator) -> None:
    rec = EpisodeRecorder("sawyer", seed=3)
    with pytest.raises(RecorderStateError):
        rec.add(np.zeros(7), env_obs(rng), env_info(rng))
    with pytest.raises(RecorderStateError):
        rec.mark_fixed_state()
    rec.start(env_obs(rng))
    with pytest.raises(RecorderStateError):
        rec.start(env_obs(rng))
    with pytest.raises(RecorderStateError, match="at least one step"):
        rec.finish(True)
    rec.discard()
    rec.discard()  # idempotent
    rec.start(env_obs(rng), seed=4)
    rec.add(np.zeros(7), env_obs(rng), env_info(rng))
    assert rec.finish(True).meta.seed == 4
    with pytest.raises(InvalidEpisodeError, match="seed"):
        EpisodeRecorder("sawyer").start(env_obs(rng))  # no seed anywhere
    with pytest.raises(InvalidEpisodeError, match="max_steps"):
        capped = EpisodeRecorder("sawyer", seed=0, max_steps=1)
        capped.start(env_obs(rng))
        capped.add(np.zeros(7), env_obs(rng), env_info(rng))
        capped.add(np.zeros(7), env_obs(rng), env_info(rng))
