"""Triplet and BC losses against hand-computed values; the action normaliser."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from polybot.errors import InvalidArgumentError, UnknownNameError
from polybot.learn.losses import STD_FLOOR, ActionNormalizer, bc_loss, triplet_loss


def test_triplet_loss_hand_computed() -> None:
    anchor = torch.tensor([[0.0, 0.0], [1.0, 1.0], [0.0, 0.0]])
    positive = torch.tensor([[0.3, 0.4], [1.0, 1.0], [1.0, 0.0]])  # ‖a−p‖² = 0.25, 0, 1
    negative = torch.tensor([[0.6, 0.0], [4.0, 5.0], [0.5, 0.0]])  # ‖a−n‖² = 0.36, 25, 0.25
    # per triplet: max(0, 0.5 + 0.25 − 0.36) = 0.39; max(0, 0.5 + 0 − 25) = 0; max(0, 0.5 + 1 − 0.25) = 1.25
    loss = triplet_loss(anchor, positive, negative, margin=0.5)
    assert loss.item() == pytest.approx((0.39 + 0.0 + 1.25) / 3, abs=1e-6)
    assert triplet_loss(anchor, positive, negative).item() == pytest.approx(loss.item())  # default m = 0.5


def test_triplet_loss_gradient_pulls_positive_and_pushes_negative() -> None:
    a = torch.zeros(1, 2, requires_grad=True)
    p = torch.tensor([[1.0, 0.0]], requires_grad=True)
    n = torch.tensor([[0.0, 1.0]], requires_grad=True)
    triplet_loss(a, p, n).backward()
    assert p.grad[0, 0] > 0 and n.grad[0, 1] < 0  # descent moves p towards a, n away from it


def test_bc_loss_is_mse() -> None:
    pred = torch.tensor([[1.0, 2.0], [0.0, 0.0]])
    target = torch.tensor([[0.0, 2.0], [2.0, 0.0]])
    assert bc_loss(pred, target).item() == pytest.approx((1 + 0 + 4 + 0) / 4)
    with pytest.raises(InvalidArgumentError):
        bc_loss(pred, target[:1])


def test_normalizer_per_head_round_trip_and_floor() -> None:
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (100, 7))
    actions[:, 3:6] = 0.0  # no rotation anywhere: std floored, not zero
    heads = np.array(["franka"] * 60 + ["widowx"] * 40)
    norm = ActionNormalizer.fit(actions, heads, heads=("franka", "widowx", "sawyer"))
    np.testing.assert_allclose(norm.mean["franka"], actions[:60].mean(0))
    assert (norm.std["widowx"][3:6] == STD_FLOOR).all()
    assert (norm.mean["sawyer"] == 0).all() and (norm.std["sawyer"] == 1).all()  # no rows: identity
    z = norm.normalize(actions, heads)
    np.testing.assert_allclose(z[:60, :3].mean(0), 0, atol=1e-12)
    np.testing.assert_allclose(norm.denormalize(z, heads), actions, atol=1e-12)
    assert ActionNormalizer.from_dict(norm.to_dict()) == norm
    assert np.abs(norm.denormalize(np.full((1, 7), 100.0), "franka")).max() <= 1.0  # clipped to env range
    with pytest.raises(UnknownNameError):
        norm.normalize(actions[:1], "ur5")
