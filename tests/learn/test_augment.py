"""Random crop (replicate padding 4) and colour jitter: correctness against references, seeding."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from polybot.errors import InvalidArgumentError
from polybot.learn.augment import (
    LUMA_WEIGHTS,
    AugmentConfig,
    augment_batch,
    color_jitter,
    jitter_factors,
    random_crop,
)
from polybot.learn.models import preprocess_images


def _images(b: int = 8, size: int = 64, seed: int = 0) -> torch.Tensor:
    return torch.from_numpy(np.random.default_rng(seed).integers(0, 256, (b, size, size, 3), dtype=np.uint8))


def test_crop_is_a_replicate_padded_crop() -> None:
    images = _images()
    gen = torch.Generator().manual_seed(3)
    out = random_crop(images, 4, gen)
    offsets = torch.randint(-4, 5, (8, 2), generator=torch.Generator().manual_seed(3))  # same draw
    padded = np.pad(images.numpy(), ((0, 0), (4, 4), (4, 4), (0, 0)), mode="edge")
    for i, (dy, dx) in enumerate(offsets.tolist()):
        want = padded[i, 4 + dy : 4 + dy + 64, 4 + dx : 4 + dx + 64]
        np.testing.assert_array_equal(out[i].numpy(), want)
    assert out.dtype == torch.uint8 and out.shape == images.shape


def test_crop_padding_zero_is_identity_and_seeding_reproduces() -> None:
    images = _images()
    assert torch.equal(random_crop(images, 0, torch.Generator()), images)
    a = augment_batch(images, AugmentConfig(), torch.Generator().manual_seed(11))
    b = augment_batch(images, AugmentConfig(), torch.Generator().manual_seed(11))
    c = augment_batch(images, AugmentConfig(), torch.Generator().manual_seed(12))
    assert torch.equal(a, b) and not torch.equal(a, c)


def _sequential_jitter(x: torch.Tensor, f: torch.Tensor) -> torch.Tensor:
    """torchvision's brightness → contrast → saturation definitions, without clamping."""
    w = torch.tensor(LUMA_WEIGHTS).view(1, 3, 1, 1)
    b, c, s = (f[:, k].view(-1, 1, 1, 1) for k in range(3))
    y = x * b
    mean = (y * w).sum(1, keepdim=True).mean(dim=(1, 2, 3), keepdim=True)
    y = c * y + (1 - c) * mean
    grey = (y * w).sum(1, keepdim=True)
    return s * y + (1 - s) * grey


def test_jitter_equals_torchvision_sequence_when_nothing_clamps() -> None:
    # Mid-grey images and mild factors: no intermediate value leaves [0, 1].
    rng = np.random.default_rng(1)
    x = torch.from_numpy(rng.uniform(0.35, 0.65, (6, 3, 16, 16)).astype(np.float32)).contiguous(memory_format=torch.channels_last)
    cfg = AugmentConfig(crop_padding=0, brightness=0.2, contrast=0.2, saturation=0.2)
    out = color_jitter(x, cfg, torch.Generator().manual_seed(5))
    factors = jitter_factors(6, cfg, torch.Generator().manual_seed(5))
    ref = _sequential_jitter(x, factors)
    assert float(ref.min()) > 0 and float(ref.max()) < 1
    torch.testing.assert_close(out, ref, rtol=1e-5, atol=1e-5)


def test_jitter_stays_in_range_and_zero_strength_is_identity() -> None:
    x = preprocess_images(_images(4))
    out = color_jitter(x, AugmentConfig(), torch.Generator().manual_seed(0))
    assert float(out.min()) >= 0.0 and float(out.max()) <= 1.0 and out.shape == x.shape
    off = AugmentConfig(crop_padding=0, brightness=0, contrast=0, saturation=0)
    torch.testing.assert_close(color_jitter(x, off, torch.Generator()), x)


def test_augment_batch_from_uint8_matches_float_path() -> None:
    images = _images(4)
    cfg = AugmentConfig(crop_padding=0)
    direct = augment_batch(images, cfg, torch.Generator().manual_seed(9))
    via_float = color_jitter(preprocess_images(images), cfg, torch.Generator().manual_seed(9))
    torch.testing.assert_close(direct, via_float, rtol=1e-5, atol=1e-6)
    assert direct.is_contiguous(memory_format=torch.channels_last)
    plain = augment_batch(images, None, torch.Generator(), channels_last=False)
    assert plain.is_contiguous() and torch.equal(plain, preprocess_images(images, channels_last=False))


def test_bad_configs_are_refused() -> None:
    with pytest.raises(InvalidArgumentError):
        AugmentConfig(crop_padding=-1)
    with pytest.raises(InvalidArgumentError):
        AugmentConfig(brightness=1.5)
