"""Losses (triplet, behaviour cloning) and the action normalisation saved with every BC checkpoint.

Triplet loss (appendix, "Contrastive Learning Details"), mean over the batch::

    L = max(0, m + ‖f(o_a) − f(o_+)‖² − ‖f(o_a) − f(o_−)‖²),   m = 0.5

BC loss: mean squared error between predicted and dataset actions, both *normalised*.

Normalisation is per head: each robot's head learns that robot's actions, so each gets its own
mean and standard deviation over that robot's rows (one "shared" entry when one head serves all
robots). A dimension that barely varies (e.g. rotation in a translation-only task) has its std
floored at `STD_FLOOR`, so normalising does not blow its noise up into large targets.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from polybot.errors import InvalidArgumentError, UnknownNameError

TRIPLET_MARGIN = 0.5
"""The paper's triplet margin m."""
STD_FLOOR = 1e-2
"""Smallest std used to normalise an action dimension (actions live in [-1, 1])."""


def triplet_loss(anchor: torch.Tensor, positive: torch.Tensor, negative: torch.Tensor, margin: float = TRIPLET_MARGIN) -> torch.Tensor:
    """Mean of max(0, m + ‖a − p‖² − ‖a − n‖²) over the batch (squared L2, as the paper writes)."""
    if not (anchor.shape == positive.shape == negative.shape) or anchor.ndim != 2:
        raise InvalidArgumentError(f"triplet embeddings must all be (B, D); got {tuple(anchor.shape)}, {tuple(positive.shape)}, {tuple(negative.shape)}")
    d_pos = (anchor - positive).pow(2).sum(dim=1)
    d_neg = (anchor - negative).pow(2).sum(dim=1)
    return torch.clamp(margin + d_pos - d_neg, min=0.0).mean()


def bc_loss(predicted: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean squared error over batch and action dimensions (both normalised)."""
    if predicted.shape != target.shape:
        raise InvalidArgumentError(f"predicted {tuple(predicted.shape)} and target {tuple(target.shape)} actions differ in shape")
    return torch.mean((predicted - target) ** 2)


@dataclass(frozen=True, eq=False)
class ActionNormalizer:
    """Per-head action mean and std: `normalize(a) = (a − mean) / std`.

    Attributes:
        mean: head name (robot, or "shared") → (7,) float64.
        std: head name → (7,) float64, each ≥ STD_FLOOR.
    """

    mean: Mapping[str, np.ndarray]
    std: Mapping[str, np.ndarray]

    @property
    def heads(self) -> tuple[str, ...]:
        return tuple(self.mean)

    @classmethod
    def fit(cls, actions: np.ndarray, head_of_row: Sequence[str] | np.ndarray, heads: Sequence[str] | None = None) -> ActionNormalizer:
        """Statistics of each head's rows.

        Args:
            actions: (N, 7) actions.
            head_of_row: (N,) head name of every row.
            heads: heads to fit (default: those present). A head without rows gets mean 0 and
                std 1 (identity), so a robot with no data can still be given a head.
        """
        actions = np.asarray(actions, dtype=np.float64)
        names = np.asarray(head_of_row)
        if actions.ndim != 2 or names.shape != (actions.shape[0],):
            raise InvalidArgumentError(f"need (N, D) actions and (N,) head names; got {actions.shape}, {names.shape}")
        heads = tuple(dict.fromkeys(heads if heads is not None else names.tolist()))
        mean: dict[str, np.ndarray] = {}
        std: dict[str, np.ndarray] = {}
        for head in heads:
            rows = actions[names == head]
            if len(rows) == 0:
                mean[head], std[head] = np.zeros(actions.shape[1]), np.ones(actions.shape[1])
            else:
                mean[head] = rows.mean(axis=0)
                std[head] = np.maximum(rows.std(axis=0), STD_FLOOR)
        return cls(mean=mean, std=std)

    def _stats(self, head_of_row: Sequence[str] | np.ndarray | str, n: int) -> tuple[np.ndarray, np.ndarray]:
        names = [head_of_row] * n if isinstance(head_of_row, str) else list(np.asarray(head_of_row).tolist())
        if len(names) != n:
            raise InvalidArgumentError(f"need one head name per row ({n}); got {len(names)}")
        unknown = sorted({h for h in names if h not in self.mean})
        if unknown:
            raise UnknownNameError("normalisation head", unknown[0], self.heads)
        if n == 0:
            dim = len(next(iter(self.mean.values()))) if self.mean else 0
            return np.zeros((0, dim)), np.ones((0, dim))
        return np.stack([self.mean[h] for h in names]), np.stack([self.std[h] for h in names])

    def normalize(self, actions: np.ndarray, head_of_row: Sequence[str] | np.ndarray | str) -> np.ndarray:
        """(N, 7) dataset actions → normalised, by each row's head."""
        actions = np.asarray(actions, dtype=np.float64)
        mean, std = self._stats(head_of_row, len(actions))
        return (actions - mean) / std

    def denormalize(self, normalized: np.ndarray, head_of_row: Sequence[str] | np.ndarray | str, clip: bool = True) -> np.ndarray:
        """Normalised predictions → env actions (clipped to [-1, 1] unless `clip` is False)."""
        normalized = np.asarray(normalized, dtype=np.float64)
        mean, std = self._stats(head_of_row, len(normalized))
        actions = normalized * std + mean
        return np.clip(actions, -1.0, 1.0) if clip else actions

    def to_dict(self) -> dict[str, dict[str, list[float]]]:
        """Plain lists (checkpoint- and JSON-safe); `from_dict` inverts it."""
        return {
            "mean": {k: [float(x) for x in v] for k, v in self.mean.items()},
            "std": {k: [float(x) for x in v] for k, v in self.std.items()},
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Mapping[str, Sequence[float]]]) -> ActionNormalizer:
        try:
            mean = {k: np.asarray(v, dtype=np.float64) for k, v in d["mean"].items()}
            std = {k: np.asarray(v, dtype=np.float64) for k, v in d["std"].items()}
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise InvalidArgumentError(f"not an action normaliser: {exc}") from None
        if set(mean) != set(std) or any(np.any(s <= 0) for s in std.values()):
            raise InvalidArgumentError("action normaliser needs the same heads in mean and std, with std > 0")
        return cls(mean=mean, std=std)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, ActionNormalizer):
            return NotImplemented
        return self.to_dict() == other.to_dict()
