"""Training checkpoints: atomic, checksummed, and complete enough to resume bit-exactly.

File layout::

    b"POLYBOT-CHECKPOINT-v1\\n"
    + SHA-256 of the payload, 64 lowercase hex digits + b"\\n"
    + payload: `torch.save` of a dict of tensors and plain Python values

Saving writes the whole file to a temporary file in the same folder, fsyncs it, `os.replace`s it
over the target and fsyncs the folder, so a crash leaves either the old checkpoint or the new
one, never half of one. Loading checks the header and the checksum before unpickling, and
unpickles with `weights_only=True` (tensors and plain values only, no code), so a truncated,
altered or foreign file raises `CorruptCheckpointError` instead of loading silently.

What a checkpoint holds (`Checkpoint`): the model's state dict and the spec to rebuild it, the
optimizer state, every random state the loop uses (torch's global generator, the loop's
augmentation `torch.Generator`, the numpy `Generator`'s bit-generator state and Python's
`random`), the update count, the loss history, the run's config as a dict, and the action
normalisation (BC runs).
"""

from __future__ import annotations

import hashlib
import io
import os
import random
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from polybot.atomic import atomic_write

from polybot.learn.errors import CheckpointError, CorruptCheckpointError

MAGIC = b"POLYBOT-CHECKPOINT-v1\n"
FORMAT_VERSION = 1
_DIGEST_HEX = 64


@dataclass
class Checkpoint:
    """Everything a training run needs to continue where it stopped.

    Attributes:
        kind: "contrastive" or "bc".
        step: gradient updates done.
        model_state: the trained module's `state_dict()` (encoder for contrastive, policy for BC).
        model_spec: constructor arguments to rebuild the module (`Encoder.spec()` / `Policy.spec()`).
        optimizer_state: the optimizer's `state_dict()`.
        rng: random states, see `capture_rng_state`.
        config: the run's config as a plain dict.
        losses: loss of every update so far.
        normalizer: `ActionNormalizer.to_dict()` for BC runs, else None.
        extra: free-form plain values (e.g. task vocabulary).
    """

    kind: str
    step: int
    model_state: dict[str, torch.Tensor]
    model_spec: dict[str, Any]
    optimizer_state: dict[str, Any]
    rng: dict[str, Any]
    config: dict[str, Any]
    losses: list[float] = field(default_factory=list)
    normalizer: dict[str, Any] | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def to_payload(self) -> dict[str, Any]:
        return {
            "format": FORMAT_VERSION,
            "kind": self.kind,
            "step": int(self.step),
            "model_state": self.model_state,
            "model_spec": self.model_spec,
            "optimizer_state": self.optimizer_state,
            "rng": self.rng,
            "config": self.config,
            "losses": [float(x) for x in self.losses],
            "normalizer": self.normalizer,
            "extra": self.extra,
        }

    @classmethod
    def from_payload(cls, payload: Mapping[str, Any], where: str = "checkpoint") -> Checkpoint:
        if not isinstance(payload, Mapping) or payload.get("format") != FORMAT_VERSION:
            got = payload.get("format") if isinstance(payload, Mapping) else type(payload).__name__
            raise CorruptCheckpointError(f"{where}: not a format-{FORMAT_VERSION} polybot checkpoint (format {got!r})")
        try:
            return cls(
                kind=str(payload["kind"]),
                step=int(payload["step"]),
                model_state=dict(payload["model_state"]),
                model_spec=dict(payload["model_spec"]),
                optimizer_state=dict(payload["optimizer_state"]),
                rng=dict(payload["rng"]),
                config=dict(payload["config"]),
                losses=list(payload["losses"]),
                normalizer=payload["normalizer"],
                extra=dict(payload["extra"]),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise CorruptCheckpointError(f"{where}: checkpoint payload incomplete: {exc!r}") from None


def capture_rng_state(np_rng: np.random.Generator, torch_generator: torch.Generator) -> dict[str, Any]:
    """Every random state a training loop uses, as checkpoint-safe values."""
    py_version, py_internal, py_gauss = random.getstate()
    return {
        "torch_global": torch.get_rng_state(),
        "torch_generator": torch_generator.get_state(),
        "numpy": np_rng.bit_generator.state,  # dict of str / int: weights_only-safe
        "python": [py_version, list(py_internal), py_gauss],
    }


def restore_rng_state(state: Mapping[str, Any], np_rng: np.random.Generator, torch_generator: torch.Generator) -> None:
    """Put back the states `capture_rng_state` took (the Generators are updated in place)."""
    try:
        torch.set_rng_state(state["torch_global"])
        torch_generator.set_state(state["torch_generator"])
        np_rng.bit_generator.state = state["numpy"]
        version, internal, gauss = state["python"]
        random.setstate((version, tuple(internal), gauss))
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise CorruptCheckpointError(f"checkpoint random states unusable: {exc!r}") from None


def save_checkpoint(path: str | os.PathLike[str], checkpoint: Checkpoint) -> Path:
    """Write a checkpoint atomically (see module docstring); returns the path written."""
    path = Path(path)
    buffer = io.BytesIO()
    torch.save(checkpoint.to_payload(), buffer)
    payload = buffer.getvalue()
    digest = hashlib.sha256(payload).hexdigest().encode("ascii")
    with atomic_write(path) as f:
        f.write(MAGIC)
        f.write(digest + b"\n")
        f.write(payload)
    return path


def load_checkpoint(path: str | os.PathLike[str]) -> Checkpoint:
    """Read and verify a checkpoint.

    Raises:
        CheckpointError: the file does not exist or cannot be read.
        CorruptCheckpointError: wrong header, checksum mismatch (truncated or altered), or a
            payload that does not unpickle into a checkpoint.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise CheckpointError(f"no checkpoint at {path}") from None
    except OSError as exc:
        raise CheckpointError(f"cannot read checkpoint {path}: {exc}") from None
    header_len = len(MAGIC) + _DIGEST_HEX + 1
    if not raw.startswith(MAGIC):
        raise CorruptCheckpointError(f"{path} is not a polybot checkpoint (bad header); it may be truncated or another file")
    if len(raw) < header_len or raw[header_len - 1 : header_len] != b"\n":
        raise CorruptCheckpointError(f"{path}: checkpoint header truncated")
    want = raw[len(MAGIC) : len(MAGIC) + _DIGEST_HEX].decode("ascii", errors="replace")
    payload = raw[header_len:]
    got = hashlib.sha256(payload).hexdigest()
    if got != want:
        raise CorruptCheckpointError(
            f"{path}: checksum mismatch (file says {want[:12]}…, payload hashes to {got[:12]}…, "
            f"{len(payload)} payload bytes); the file is truncated or altered — delete it or resume from another"
        )
    try:
        obj = torch.load(io.BytesIO(payload), map_location="cpu", weights_only=True)
    except Exception as exc:  # unpickling errors come in many types; all mean "unusable"
        raise CorruptCheckpointError(f"{path}: checkpoint payload does not load: {exc}") from None
    return Checkpoint.from_payload(obj, where=str(path))
