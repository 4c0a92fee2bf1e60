"""Fixtures for the learning tests: small synthetic datasets with known poses (no simulator)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from polybot.data.loader import EpisodeArrays
from polybot.learn.synthetic import SyntheticSpec, synthetic_arrays


@pytest.fixture(autouse=True)
def _two_threads() -> None:
    # Tests compare bit-exact weights between runs: keep the thread count fixed.
    torch.set_num_threads(2)


@pytest.fixture(scope="session")
def tiny_arrays() -> EpisodeArrays:
    """3 robots × 3 episodes × 16 steps of 64×64 images (144 rows)."""
    return synthetic_arrays(np.random.default_rng(7), SyntheticSpec(episodes_per_robot=3, length=16))
