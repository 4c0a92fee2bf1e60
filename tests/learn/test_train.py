"""Training loops: losses fall, resume equals uninterrupted (bit-exact), methods' switches, relabel."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from polybot.control.rotations import axis_angle_to_quat
from polybot.data.episode import EpisodeMeta
from polybot.data.loader import EpisodeArrays
from polybot.learn.checkpoint import load_checkpoint
from polybot.learn.errors import CheckpointMismatchError, DatasetUnusableError
from polybot.learn.inference import load_encoder, load_policy
from polybot.learn.models import Encoder
from polybot.learn.train import (
    ENV_DEFAULT_HZ,
    ENV_MAX_LIN_VEL_M_S,
    ENV_MAX_ROT_VEL_RAD_S,
    BCConfig,
    BlockingScale,
    ContrastiveConfig,
    blocking_relabel,
    measure_update_rates,
    pretrain_contrastive,
    task_key,
    train_bc,
)

REPO = Path(__file__).resolve().parents[2]


def _same_weights(a: torch.nn.Module, b: torch.nn.Module) -> bool:
    sa, sb = a.state_dict(), b.state_dict()
    return sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


# -- learning -----------------------------------------------------------------------------------
def test_bc_loss_falls(tiny_arrays) -> None:
    result = train_bc(tiny_arrays, BCConfig(updates_per_epoch=80, batch_size=32, seed=1))
    losses = np.array(result.losses)
    assert len(losses) == 80 and result.steps == 80
    assert losses[-10:].mean() < 0.85 * losses[:10].mean()  # measured 0.58–0.72 over seeds 0–2
    assert result.tasks == ("pick_place",) and set(result.normalizer.heads) == {"widowx", "franka", "sawyer"}


def test_contrastive_loss_falls_and_pairs_cross_robot(tiny_arrays) -> None:
    result = pretrain_contrastive(tiny_arrays, ContrastiveConfig(updates_per_epoch=60, batch_size=32, seed=1))
    losses = np.array(result.losses)
    assert losses[-10:].mean() < 0.8 * losses[:10].mean()
    assert isinstance(result.model, Encoder)
    assert result.stats["triplets"] == 60 * 32 and result.stats["positives_cross_robot"] > 0


def test_training_is_deterministic_given_the_seed(tiny_arrays) -> None:
    cfg = BCConfig(updates_per_epoch=5, batch_size=8, seed=3)
    a, b = train_bc(tiny_arrays, cfg), train_bc(tiny_arrays, cfg)
    assert _same_weights(a.model, b.model) and a.losses == b.losses
    c = train_bc(tiny_arrays, replace(cfg, seed=4))
    assert not _same_weights(a.model, c.model)


# -- resume -------------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["bc", "contrastive"])
def test_killed_run_resumed_equals_uninterrupted(tiny_arrays, tmp_path: Path, kind: str) -> None:
    train = train_bc if kind == "bc" else pretrain_contrastive
    cfg = (BCConfig if kind == "bc" else ContrastiveConfig)(updates_per_epoch=30, batch_size=8, checkpoint_every=10, seed=5)
    whole = train(tiny_arrays, cfg, checkpoint_path=tmp_path / "whole.pt")
    # "Kill" at update 25: the state after the checkpoint at 20 is lost with the process.
    lost = train(tiny_arrays, cfg, checkpoint_path=tmp_path / "cut.pt", stop_after=25)
    assert lost.steps == 25 and load_checkpoint(tmp_path / "cut.pt").step == 20
    resumed = train(tiny_arrays, cfg, checkpoint_path=tmp_path / "cut.pt")
    assert resumed.resumed_from == 20 and resumed.steps == 30
    assert _same_weights(whole.model, resumed.model)
    assert whole.losses == resumed.losses
    a, b = load_checkpoint(tmp_path / "whole.pt"), load_checkpoint(tmp_path / "cut.pt")
    assert a.step == b.step == 30
    for k, v in a.optimizer_state["state"].items():
        assert all(torch.equal(v[s], b.optimizer_state["state"][k][s]) for s in v)
    # resuming a finished run does no more updates
    again = train(tiny_arrays, cfg, checkpoint_path=tmp_path / "cut.pt")
    assert again.steps == 30 and _same_weights(again.model, whole.model)


@pytest.mark.slow
def test_hard_killed_process_resumes_to_the_same_weights(tiny_arrays, tmp_path: Path) -> None:
    """A real process death (os._exit mid-run, no cleanup) between checkpoints."""
    script = textwrap.dedent(
        f"""
        import os, sys, numpy as np, torch
        torch.set_num_threads(2)
        from polybot.learn.synthetic import SyntheticSpec, synthetic_arrays
        from polybot.learn.train import BCConfig, train_bc
        arrays = synthetic_arrays(np.random.default_rng(7), SyntheticSpec(episodes_per_robot=3, length=16))
        cfg = BCConfig(updates_per_epoch=30, batch_size=8, checkpoint_every=10, seed=5)
        def die(step, total, loss):
            if step == 25:
                os._exit(9)
        train_bc(arrays, cfg, checkpoint_path={str(tmp_path / "k.pt")!r}, progress=die)
        """
    )
    proc = subprocess.run([sys.executable, "-c", script], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 9, proc.stderr
    cfg = BCConfig(updates_per_epoch=30, batch_size=8, checkpoint_every=10, seed=5)
    resumed = train_bc(tiny_arrays, cfg, checkpoint_path=tmp_path / "k.pt")
    whole = train_bc(tiny_arrays, cfg)
    assert resumed.resumed_from == 20 and _same_weights(resumed.model, whole.model)


def test_resume_with_another_config_is_refused(tiny_arrays, tmp_path: Path) -> None:
    cfg = BCConfig(updates_per_epoch=4, batch_size=4, checkpoint_every=2)
    train_bc(tiny_arrays, cfg, checkpoint_path=tmp_path / "c.pt")
    with pytest.raises(CheckpointMismatchError, match="lr"):
        train_bc(tiny_arrays, replace(cfg, lr=1e-3), checkpoint_path=tmp_path / "c.pt")
    with pytest.raises(CheckpointMismatchError, match="'bc' checkpoint"):
        pretrain_contrastive(tiny_arrays, ContrastiveConfig(updates_per_epoch=4, batch_size=4), checkpoint_path=tmp_path / "c.pt")
    # more epochs is a legitimate change: the run extends
    longer = train_bc(tiny_arrays, replace(cfg, epochs=2), checkpoint_path=tmp_path / "c.pt")
    assert longer.resumed_from == 4 and longer.steps == 8


# -- the methods' switches ----------------------------------------------------------------------
def test_pretrained_encoder_frozen_or_fine_tuned(tiny_arrays) -> None:
    pre = pretrain_contrastive(tiny_arrays, ContrastiveConfig(updates_per_epoch=3, batch_size=4)).model
    before = {k: v.clone() for k, v in pre.state_dict().items()}
    frozen = train_bc(tiny_arrays, BCConfig(updates_per_epoch=5, batch_size=8, freeze_encoder=True), encoder=pre)
    assert _same_weights(frozen.model.encoder, pre)
    tuned = train_bc(tiny_arrays, BCConfig(updates_per_epoch=5, batch_size=8), encoder=pre)
    assert not _same_weights(tuned.model.encoder, pre)
    assert all(torch.equal(before[k], v) for k, v in pre.state_dict().items())  # caller's encoder untouched
    with pytest.raises(Exception, match="freeze_encoder needs"):
        train_bc(tiny_arrays, BCConfig(updates_per_epoch=1, freeze_encoder=True))


def test_exterior_camera_shared_head_and_explicit_vocabulary(tiny_arrays) -> None:
    cfg = BCConfig(updates_per_epoch=3, batch_size=8, camera="exterior", shared_head=True, tasks=("pick_place", "shelf/S4"))
    result = train_bc(tiny_arrays, cfg)
    assert list(result.model.decoder.heads) == ["shared"] and result.tasks == ("pick_place", "shelf/S4")
    assert result.normalizer.heads == ("shared",)
    no_ext = replace(tiny_arrays, images={"wrist": tiny_arrays.images["wrist"]})
    with pytest.raises(DatasetUnusableError, match="exterior"):
        train_bc(no_ext, cfg)


def test_checkpoint_loads_into_a_policy_runner(tiny_arrays, tmp_path: Path) -> None:
    result = train_bc(tiny_arrays, BCConfig(updates_per_epoch=4, batch_size=8), checkpoint_path=tmp_path / "p.pt")
    runner = load_policy(tmp_path / "p.pt")
    image = tiny_arrays.images["wrist"][3]
    action = runner.act(image, "pick_place", "franka")
    assert action.shape == (7,) and np.abs(action).max() <= 1.0
    with torch.inference_mode():
        raw = result.model(torch.from_numpy(image[None]), torch.tensor([0]), "franka").numpy()
    np.testing.assert_allclose(action, result.normalizer.denormalize(raw, "franka")[0], atol=1e-5)
    assert _same_weights(load_encoder(tmp_path / "p.pt"), result.model.encoder)
    pretrain_contrastive(tiny_arrays, ContrastiveConfig(updates_per_epoch=2, batch_size=4), checkpoint_path=tmp_path / "e.pt")
    assert isinstance(load_encoder(tmp_path / "e.pt"), Encoder)


def test_task_key() -> None:
    meta = EpisodeMeta(
        id="x", robot="franka", task="shelf", variant="S4", background=0, seed=0, source="expert", success=True,
        fixed_states=(), length=1, created="2024-01-01T00:00:00+00:00", checksum="0" * 64, image_size=64, joint_dim=7,
    )
    assert task_key(meta) == "shelf/S4" and task_key(replace(meta, variant=None)) == "shelf"


# -- contrastive + blocking relabel -------------------------------------------------------------
def _one_episode(poses: np.ndarray, actions: np.ndarray, fixed: tuple[int, ...]) -> EpisodeArrays:
    """EpisodeArrays of one episode; `poses` has T + 1 rows (the last is the terminal one)."""
    t = len(actions)
    meta = EpisodeMeta(
        id="known", robot="franka", task="pick_place", variant=None, background=0, seed=0, source="expert", success=True,
        fixed_states=fixed, length=t, created="2024-01-01T00:00:00+00:00", checksum="0" * 64, image_size=8, joint_dim=7, hz=10.0,
    )
    images = np.arange(t, dtype=np.uint8)[:, None, None, None] * np.ones((1, 8, 8, 3), dtype=np.uint8)
    return EpisodeArrays(
        metas=(meta,),
        images={"wrist": images},
        lowdim={"ee_pose": poses[:-1].astype(np.float32), "action": actions.astype(np.float32), "achieved_pose": poses[1:].astype(np.float32)},
        episode_index=np.zeros(t, dtype=np.int32),
        step_index=np.arange(t, dtype=np.int32),
        episode_starts=np.array([0, t]),
        fixed_state_mask=np.isin(np.arange(t), fixed),
        fixed_states=(np.array(fixed),),
        final={"ee_pose": poses[-1:].astype(np.float32), "wrist": images[-1:]},
        joint_dims=np.array([7], dtype=np.int32),
    )


def test_blocking_relabel_on_a_known_trajectory() -> None:
    # 5 steps: +1 cm in x and +0.05 rad about z per step; blocks of n = 2 steps.
    steps = np.arange(6)
    poses = np.stack([np.concatenate([[0.01 * k, 0.0, 0.3], axis_angle_to_quat(np.array([0, 0, 0.05 * k]))]) for k in steps])
    actions = np.zeros((5, 7))
    actions[:, 6] = [-1, 0.2, -1, 0.6, 1.0]
    relabelled = blocking_relabel(_one_episode(poses, actions, (2, 5)), 2)
    scale = BlockingScale.for_block(2)
    assert scale.lin_m == pytest.approx(0.05) and scale.rot_rad == pytest.approx(0.2)
    # rows 0, 2, 4; targets observations 2, 4, 5 (the last block is short: it ends at the terminal one)
    a = relabelled.lowdim["action"]
    np.testing.assert_allclose(a[:, 0], [0.02 / 0.05, 0.02 / 0.05, 0.01 / 0.05], atol=1e-5)
    np.testing.assert_allclose(a[:, 1:3], 0, atol=1e-6)
    np.testing.assert_allclose(a[:, 5], [0.1 / 0.2, 0.1 / 0.2, 0.05 / 0.2], atol=1e-5)
    np.testing.assert_allclose(a[:, 3:5], 0, atol=1e-6)
    np.testing.assert_allclose(a[:, 6], [0.2, 0.6, 1.0])  # the block's last commanded gripper
    np.testing.assert_array_equal(relabelled.images["wrist"][:, 0, 0, 0], [0, 2, 4])
    np.testing.assert_allclose(relabelled.lowdim["achieved_pose"], poses[[2, 4, 5]], atol=1e-6)
    assert relabelled.metas[0].length == 3 and relabelled.metas[0].fixed_states == (1, 3)
    assert relabelled.fixed_states[0].tolist() == [1, 3] and relabelled.fixed_state_mask.tolist() == [False, True, False]
    assert relabelled.episode_starts.tolist() == [0, 3] and relabelled.step_index.tolist() == [0, 1, 2]
    # n = 1 is every step's achieved change
    one = blocking_relabel(_one_episode(poses, actions, (2, 5)), 1)
    np.testing.assert_allclose(one.lowdim["action"][:, 0], 0.01 / 0.025, atol=1e-5)


def test_blocking_relabel_clips_and_trains_with_a_shared_head(tiny_arrays) -> None:
    relabelled = blocking_relabel(tiny_arrays, 3)
    assert relabelled.num_steps == sum(math.ceil(m.length / 3) for m in tiny_arrays.metas)
    assert np.abs(relabelled.lowdim["action"]).max() <= 1.0
    result = train_bc(relabelled, BCConfig(updates_per_epoch=3, batch_size=8, shared_head=True))
    assert result.steps == 3
    with pytest.raises(Exception, match="integer >= 1"):
        blocking_relabel(tiny_arrays, 0)


def test_env_constants_match_the_shared_environment() -> None:
    from polybot.control import env

    assert (ENV_MAX_LIN_VEL_M_S, ENV_MAX_ROT_VEL_RAD_S, ENV_DEFAULT_HZ) == (env.MAX_LIN_VEL_M_S, env.MAX_ROT_VEL_RAD_S, env.DEFAULT_HZ)


# -- speed --------------------------------------------------------------------------------------
def test_measure_update_rates_smoke(tiny_arrays) -> None:
    threads = torch.get_num_threads()
    out = measure_update_rates(tiny_arrays, batch_size=8, updates=2, warmup=1, windows=1, inference_steps=5, memory_formats=(True,))
    assert out["bc_updates_per_s"]["channels_last"]["median"] > 0
    assert out["contrastive_updates_per_s"]["channels_last"]["best"] > 0
    assert out["inference_ms"]["p99"] >= out["inference_ms"]["p50"] > 0
    assert torch.get_num_threads() == threads  # restored
