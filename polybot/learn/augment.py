"""The paper's image augmentations: random crop (padding 4) and colour jitter, on whole batches.

Both are vectorised over the batch and draw every random number from a `torch.Generator` the
caller owns, so a training run is reproducible from its seed and resumable from the generator's
saved state.

- `random_crop` works on the uint8 NHWC batch, before the float conversion (4× less memory
  traffic). Padding is *replicate* padding, done by clamping the gather indices instead of
  materialising a padded copy: a crop offset of (dy, dx) ∈ [−4, 4]² reads pixel
  (clamp(y + dy), clamp(x + dx)). This is the DrQ-style "pad 4, crop back to 64" augmentation.
- `color_jitter` works on float NCHW in [0, 1]: a per-image brightness factor b, contrast
  factor c and saturation factor s, each uniform in [1 − strength, 1 + strength], with
  torchvision's definitions applied in that order (brightness: b·x; contrast: blend with the
  image's mean grey; saturation: blend with each pixel's grey). All three are linear in the
  colour, so their composition is one per-image 3×3 colour matrix plus an offset, applied in a
  single batched matmul and clamped to [0, 1] once at the end; it equals torchvision's
  sequence exactly wherever no intermediate value leaves [0, 1] (torchvision clamps after each
  step). One pass instead of a dozen: ~0.6 ms instead of ~6.5 ms for a 64-image batch here.
  No hue jitter (the paper does not name its jitter's parts or strengths).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from polybot.errors import InvalidArgumentError
from polybot.learn.models import preprocess_images

CROP_PADDING = 4
"""The paper's random-crop padding (pixels)."""
# Jitter strengths: the paper names colour jitter without strengths; these are common defaults.
BRIGHTNESS = 0.3
CONTRAST = 0.3
SATURATION = 0.3
LUMA_WEIGHTS = (0.299, 0.587, 0.114)
"""ITU-R 601 grey, as torchvision's rgb_to_grayscale."""


@dataclass(frozen=True)
class AugmentConfig:
    """Which augmentations run, and how strong.

    Attributes:
        crop_padding: replicate padding of the random crop in pixels (0 disables the crop).
        brightness / contrast / saturation: jitter strength, factor ~ U[1 − s, 1 + s]
            (0 disables that part).
    """

    crop_padding: int = CROP_PADDING
    brightness: float = BRIGHTNESS
    contrast: float = CONTRAST
    saturation: float = SATURATION

    def __post_init__(self) -> None:
        if self.crop_padding < 0:
            raise InvalidArgumentError(f"crop_padding must be >= 0 pixels; got {self.crop_padding}")
        for name in ("brightness", "contrast", "saturation"):
            value = getattr(self, name)
            if not 0.0 <= value < 1.0:
                raise InvalidArgumentError(f"{name} jitter strength must be in [0, 1); got {value}")

    @property
    def jitters(self) -> bool:
        return bool(self.brightness or self.contrast or self.saturation)


def random_crop(images: torch.Tensor, padding: int, generator: torch.Generator) -> torch.Tensor:
    """Random crop of a replicate-padded batch back to its own size.

    Args:
        images: (B, H, W, C) tensor of any dtype (uint8 from the dataset).
        padding: pixels of replicate padding on each side (offsets in [−padding, padding]).
        generator: source of the crop offsets (one pair per image).

    Returns:
        (B, H, W, C) contiguous tensor, same dtype.
    """
    if images.ndim != 4:
        raise InvalidArgumentError(f"random_crop expects (B, H, W, C); got {tuple(images.shape)}")
    if padding == 0:
        return images
    b, h, w, c = images.shape
    offsets = torch.randint(-padding, padding + 1, (b, 2), generator=generator)
    rows = (torch.arange(h).view(1, h) + offsets[:, :1]).clamp_(0, h - 1)  # (B, H)
    cols = (torch.arange(w).view(1, w) + offsets[:, 1:]).clamp_(0, w - 1)  # (B, W)
    # One flat gather over pixels (twice as fast as 3-D advanced indexing here).
    pixel = (rows.view(b, h, 1) * w + cols.view(b, 1, w)).view(b, h * w, 1).expand(b, h * w, c)
    return torch.gather(images.contiguous().view(b, h * w, c), 1, pixel).view(b, h, w, c)


def jitter_factors(batch: int, config: AugmentConfig, generator: torch.Generator) -> torch.Tensor:
    """(B, 3) brightness, contrast, saturation factors; all three drawn even when disabled, so
    turning one part off does not shift the others' random streams."""
    u = torch.rand(batch, 3, generator=generator)
    strength = torch.tensor([config.brightness, config.contrast, config.saturation])
    return 1.0 - strength + 2.0 * strength * u


def jitter_matrices(pixels: torch.Tensor, factors: torch.Tensor, scale: float = 1.0) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-image colour matrix A (B, 3, 3) and grey offset (B, 1, 1) with x' = scale·x Aᵀ + offset.

    With grey weights w and the image's mean grey m (before jitter):
    brightness b·x; contrast c·(b·x) + (1 − c)·b·m; saturation s·y + (1 − s)·(w·y)·1.
    Saturation leaves a uniform grey unchanged (w sums to 1), so the offset passes through it
    and is the same for all three channels.

    Args:
        pixels: (B, P, 3) float colours (values in [0, 1/scale]).
        factors: (B, 3) brightness, contrast, saturation factors.
        scale: multiplies the pixels first (1/255 for raw uint8 values), folded into A.
    """
    b, c, s = factors[:, 0], factors[:, 1], factors[:, 2]
    w = torch.tensor(LUMA_WEIGHTS, dtype=pixels.dtype)
    mean_grey = (pixels.mean(dim=1) @ w) * scale  # (B,)
    sat = s.view(-1, 1, 1) * torch.eye(3) + (1.0 - s).view(-1, 1, 1) * w.view(1, 1, 3)  # rows: output channel
    matrix = (c * b * scale).view(-1, 1, 1) * sat
    offset = ((1.0 - c) * b * mean_grey).view(-1, 1, 1)
    return matrix, offset


def _jitter_pixels(pixels: torch.Tensor, factors: torch.Tensor, scale: float) -> torch.Tensor:
    """(B, P, 3) colours → jittered (B, P, 3) in [0, 1]."""
    matrix, offset = jitter_matrices(pixels, factors, scale)
    # bmm then add: baddbmm with a broadcast offset measured 6× slower here; a (B, 1, 1) offset
    # adds 7× faster than a (B, 1, 3) one.
    return torch.bmm(pixels, matrix.transpose(1, 2)).add_(offset).clamp_(0.0, 1.0)


def color_jitter(images: torch.Tensor, config: AugmentConfig, generator: torch.Generator) -> torch.Tensor:
    """Brightness, contrast and saturation jitter of float (B, 3, H, W) in [0, 1] (module docstring).

    Returns the same shape, channels_last in memory.
    """
    if images.ndim != 4 or images.shape[1] != 3:
        raise InvalidArgumentError(f"color_jitter expects float (B, 3, H, W); got {tuple(images.shape)}")
    bsz, _, h, w = images.shape
    factors = jitter_factors(bsz, config, generator)
    # channels_last NCHW is NHWC in memory: this permute + reshape is a view, not a copy.
    pixels = images.permute(0, 2, 3, 1).reshape(bsz, h * w, 3)
    return _jitter_pixels(pixels, factors, 1.0).view(bsz, h, w, 3).permute(0, 3, 1, 2)


def augment_batch(
    images: torch.Tensor,
    config: AugmentConfig | None,
    generator: torch.Generator,
    channels_last: bool = True,
) -> torch.Tensor:
    """uint8 (B, H, W, 3) → augmented float (B, 3, H, W) in [0, 1], ready for the encoder.

    Args:
        images: uint8 batch as stored in the dataset.
        config: augmentations to apply; None converts without augmenting.
        generator: source of all random numbers.
        channels_last: memory format of the result (see `preprocess_images`).
    """
    if config is not None:
        images = random_crop(images, config.crop_padding, generator)
    if config is not None and config.jitters:
        if images.dtype != torch.uint8 or images.ndim != 4 or images.shape[-1] != 3:
            raise InvalidArgumentError(f"images must be uint8 (B, H, W, 3); got {tuple(images.shape)} {images.dtype}")
        bsz, h, w, _ = images.shape
        factors = jitter_factors(bsz, config, generator)
        # Straight from uint8: the /255 is folded into the colour matrix (one pass fewer).
        pixels = images.contiguous().view(bsz, h * w, 3).to(torch.float32)
        x = _jitter_pixels(pixels, factors, 1.0 / 255.0).view(bsz, h, w, 3).permute(0, 3, 1, 2)
    else:
        x = preprocess_images(images, channels_last=True)
    fmt = torch.channels_last if channels_last else torch.contiguous_format
    return x.contiguous(memory_format=fmt)
