"""Checkpoints: round trip, atomic writes, corrupt files refused with a clear error."""

from __future__ import annotations

import os
import random
from pathlib import Path

import numpy as np
import pytest
import torch

from polybot.errors import PolybotError
from polybot.learn.checkpoint import MAGIC, Checkpoint, capture_rng_state, load_checkpoint, restore_rng_state, save_checkpoint
from polybot.learn.errors import CheckpointError, CorruptCheckpointError


def _checkpoint(step: int = 3) -> Checkpoint:
    model = torch.nn.Linear(4, 2)
    opt = torch.optim.Adam(model.parameters())
    model(torch.randn(3, 4)).sum().backward()
    opt.step()
    return Checkpoint(
        kind="bc",
        step=step,
        model_state=model.state_dict(),
        model_spec={"in": 4},
        optimizer_state=opt.state_dict(),
        rng=capture_rng_state(np.random.default_rng(1), torch.Generator().manual_seed(2)),
        config={"lr": 3e-4, "robots": ("franka",)},
        losses=[0.5, 0.25],
        normalizer={"mean": {"franka": [0.0] * 7}, "std": {"franka": [1.0] * 7}},
    )


def test_round_trip(tmp_path: Path) -> None:
    ckpt = _checkpoint()
    path = save_checkpoint(tmp_path / "run" / "ckpt.pt", ckpt)
    back = load_checkpoint(path)
    assert back.step == 3 and back.losses == [0.5, 0.25] and back.config == ckpt.config
    for k, v in ckpt.model_state.items():
        assert torch.equal(back.model_state[k], v)
    assert back.optimizer_state["state"][0]["step"] == ckpt.optimizer_state["state"][0]["step"]
    assert [p.name for p in tmp_path.joinpath("run").iterdir()] == ["ckpt.pt"]  # no temp files left


def test_random_states_restore_exactly() -> None:
    np_rng, gen = np.random.default_rng(10), torch.Generator().manual_seed(11)
    random.seed(12)
    state = capture_rng_state(np_rng, gen)
    want = (np_rng.random(3), torch.rand(3, generator=gen), torch.rand(3), random.random())
    np_rng2, gen2 = np.random.default_rng(0), torch.Generator()
    restore_rng_state(state, np_rng2, gen2)
    got = (np_rng2.random(3), torch.rand(3, generator=gen2), torch.rand(3), random.random())
    np.testing.assert_array_equal(want[0], got[0])
    assert torch.equal(want[1], got[1]) and torch.equal(want[2], got[2]) and want[3] == got[3]


@pytest.mark.parametrize("damage", ["truncate", "flip", "header", "empty"])
def test_corrupt_files_do_not_load(tmp_path: Path, damage: str) -> None:
    path = save_checkpoint(tmp_path / "c.pt", _checkpoint())
    raw = bytearray(path.read_bytes())
    if damage == "truncate":
        raw = raw[: len(raw) // 2]
    elif damage == "flip":
        raw[-100] ^= 0xFF
    elif damage == "header":
        raw[:4] = b"XXXX"
    else:
        raw = bytearray()
    path.write_bytes(bytes(raw))
    with pytest.raises(CorruptCheckpointError, match=str(path)) as info:
        load_checkpoint(path)
    assert isinstance(info.value, PolybotError)


def test_checksummed_garbage_payload_is_refused(tmp_path: Path) -> None:
    import hashlib

    payload = b"not a torch file"
    path = tmp_path / "c.pt"
    path.write_bytes(MAGIC + hashlib.sha256(payload).hexdigest().encode() + b"\n" + payload)
    with pytest.raises(CorruptCheckpointError, match="does not load"):
        load_checkpoint(path)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match="no checkpoint"):
        load_checkpoint(tmp_path / "nope.pt")


def test_failed_write_keeps_the_old_checkpoint(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = save_checkpoint(tmp_path / "c.pt", _checkpoint(step=1))

    def boom(src: str, dst: str) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        save_checkpoint(path, _checkpoint(step=2))
    monkeypatch.undo()
    assert load_checkpoint(path).step == 1
    assert [p.name for p in tmp_path.iterdir()] == ["c.pt"]  # the temp file was removed
