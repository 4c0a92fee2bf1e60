"""The paper's networks: the shared CNN encoder f̃, the task-conditioned multi-head decoder, a policy.

    uint8 image (B, 64, 64, 3) ──► preprocess_images ──► float (B, 3, 64, 64) in [0, 1]
        ──► [conv 3×3, 16 ch, stride 1, pad 1 → ReLU → max-pool] × 3 (pools 2, 2, 1;
            computed as pool → ReLU, the same function, faster: see `Encoder`)
        ──► flatten (16·16·16 = 4096) ──► Linear → ReLU → Linear ──► z          (Encoder)
    z ⊕ one-hot(task) ──► Linear → ReLU → Linear → ReLU ──► heads[robot] ──► 7-D action  (Decoder)

The paper's appendix (Network Architecture) fixes the convolutional part; it does not state the
MLP widths or the size of z, so `ENCODER_HIDDEN_DIM`, `Z_DIM` and `DECODER_HIDDEN_DIM` are our
choices. Actions out of the decoder are *normalised* (see `polybot.learn.losses.ActionNormalizer`);
`PolicyRunner` in `polybot.learn.inference` turns them back into env actions in [-1, 1].

Memory format: convolutions on CPU run about twice as fast in `channels_last` (measured here, see
DESIGN.md "Speed notes"). A uint8 NHWC batch permuted to NCHW *is* a channels_last tensor, so
`preprocess_images` gets that layout for free. The flatten before the MLP is always in logical
(C, H, W) order, so weights mean the same thing in either memory format and checkpoints move
freely between them.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

from polybot.action_space import ACTION_DIM
from polybot.errors import InvalidArgumentError, UnknownNameError

IMAGE_SIZE = 64
"""Side of the square input images (the paper's 64×64)."""
IMAGE_CHANNELS = 3
CONV_CHANNELS = (16, 16, 16)
CONV_KERNEL = 3
CONV_STRIDE = 1
CONV_PADDING = 1
POOL_SIZES = (2, 2, 1)
POOL_STRIDES = (2, 2, 1)
"""3 translation, 3 rotation (delta angles), 1 gripper."""

# Not stated in the paper: our choices, sized so the first MLP layer (4096 → 256) dominates the
# parameter count without dominating the update time (the convolutions do).
ENCODER_HIDDEN_DIM = 256
Z_DIM = 64
DECODER_HIDDEN_DIM = 256

FORWARD_CHUNK = 64
"""Larger batches go through the convolutions in chunks of this many images: a 64-image
chunk's activations stay in cache, and 3 × 64 chunks of a triplet batch measured ~1.3× faster
(forward + backward) than one 192-image pass on this CPU."""

SHARED_HEAD = "shared"
"""Key of the single head when `shared_head=True` (the contrastive + blocking baseline)."""


def _conv_out_side(side: int) -> int:
    """Spatial side after the conv/pool stack (convs keep the size: 3×3, stride 1, pad 1)."""
    for size, stride in zip(POOL_SIZES, POOL_STRIDES):
        side = (side - size) // stride + 1
    return side


def flat_feature_dim(image_size: int = IMAGE_SIZE) -> int:
    """Length of the flattened conv features: 16 · 16 · 16 = 4096 for 64×64 inputs."""
    return CONV_CHANNELS[-1] * _conv_out_side(image_size) ** 2


def preprocess_images(images: torch.Tensor | np.ndarray, channels_last: bool = True) -> torch.Tensor:
    """uint8 RGB images (B, H, W, 3) → float32 (B, 3, H, W) in [0, 1].

    Args:
        images: uint8 batch, channels last in memory as cameras produce them.
        channels_last: return a `torch.channels_last` tensor (no copy beyond the float cast);
            False gives a contiguous NCHW tensor.

    Raises:
        InvalidArgumentError: not a uint8 (B, H, W, 3) batch.
    """
    if isinstance(images, np.ndarray) and not images.flags.writeable:
        images = images.copy()  # torch warns on read-only arrays (e.g. the loader's cache)
    x = torch.as_tensor(images)
    if x.dtype != torch.uint8 or x.ndim != 4 or x.shape[-1] != IMAGE_CHANNELS:
        raise InvalidArgumentError(f"images must be uint8 (B, H, W, 3); got {tuple(x.shape)} {x.dtype}")
    x = x.permute(0, 3, 1, 2)  # a view: NHWC memory = NCHW channels_last
    fmt = torch.channels_last if channels_last else torch.contiguous_format
    return x.to(dtype=torch.float32, memory_format=fmt).div_(255.0)


class Encoder(nn.Module):
    """The shared CNN encoder f̃ of the paper's appendix (module docstring).

    Args:
        image_size: input side (64 in the paper).
        hidden_dim: width of the first MLP layer (not stated in the paper).
        z_dim: size of the representation z (not stated in the paper).
        channels_last: keep conv weights in channels_last memory format (faster on CPU).

    Input: float (B, 3, S, S) in [0, 1] (e.g. from `preprocess_images` or the augmentations), or
    a uint8 (B, S, S, 3) batch, which is preprocessed here. Output: z, (B, z_dim), no activation.
    """

    def __init__(
        self,
        image_size: int = IMAGE_SIZE,
        hidden_dim: int = ENCODER_HIDDEN_DIM,
        z_dim: int = Z_DIM,
        channels_last: bool = True,
    ) -> None:
        super().__init__()
        if image_size < 4:
            raise InvalidArgumentError(f"image_size must be >= 4 pixels; got {image_size}")
        self.image_size = int(image_size)
        self.hidden_dim = int(hidden_dim)
        self.z_dim = int(z_dim)
        self.channels_last = bool(channels_last)
        layers: list[nn.Module] = []
        in_ch = IMAGE_CHANNELS
        for out_ch, pool, pool_stride in zip(CONV_CHANNELS, POOL_SIZES, POOL_STRIDES):
            layers.append(nn.Conv2d(in_ch, out_ch, CONV_KERNEL, stride=CONV_STRIDE, padding=CONV_PADDING))
            # Max-pool before ReLU: the two commute (ReLU is monotonic), so this is the paper's
            # conv → ReLU → pool function, with ReLU (forward and backward) on 4× fewer values;
            # measured ~1.8× faster per update here. A size-1, stride-1 pool is the identity.
            layers.append(nn.MaxPool2d(pool, pool_stride) if (pool, pool_stride) != (1, 1) else nn.Identity())
            layers.append(nn.ReLU(inplace=True))
            in_ch = out_ch
        self.conv = nn.Sequential(*layers)
        self.mlp = nn.Sequential(
            nn.Linear(flat_feature_dim(self.image_size), self.hidden_dim),
            nn.ReLU(inplace=True),
            nn.Linear(self.hidden_dim, self.z_dim),
        )
        if self.channels_last:
            self.conv.to(memory_format=torch.channels_last)

    def set_channels_last(self, channels_last: bool) -> Encoder:
        """Switch the memory format of the conv weights (and of inputs); returns self."""
        self.channels_last = bool(channels_last)
        self.conv.to(memory_format=torch.channels_last if self.channels_last else torch.contiguous_format)
        return self

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        if images.dtype == torch.uint8:
            images = preprocess_images(images, self.channels_last)
        else:
            images = images.contiguous(memory_format=torch.channels_last if self.channels_last else torch.contiguous_format)
        if images.shape[1:] != (IMAGE_CHANNELS, self.image_size, self.image_size):
            raise InvalidArgumentError(
                f"encoder expects (B, 3, {self.image_size}, {self.image_size}) images; got {tuple(images.shape)}"
            )
        if images.shape[0] > FORWARD_CHUNK:  # e.g. a triplet batch of 3 × 64
            return torch.cat([self._embed(chunk) for chunk in images.split(FORWARD_CHUNK)])
        return self._embed(images)

    def _embed(self, images: torch.Tensor) -> torch.Tensor:
        features = self.conv(images)
        return self.mlp(features.flatten(1))  # logical C·H·W order in either memory format

    def spec(self) -> dict[str, int | bool]:
        """Constructor arguments, to rebuild the module from a checkpoint."""
        return {"image_size": self.image_size, "hidden_dim": self.hidden_dim, "z_dim": self.z_dim, "channels_last": self.channels_last}


class Decoder(nn.Module):
    """z ⊕ one-hot task → two MLP layers → one 7-D head per robot (or one shared head).

    Args:
        robots: robot names, one head each (`heads[robot]`); their order defines robot indices.
        num_tasks: length of the one-hot task vector.
        z_dim: size of the encoder's z.
        hidden_dim: width of the two MLP layers (not stated in the paper).
        shared_head: one head for every robot (`heads["shared"]`), for the contrastive +
            blocking baseline; robot arguments are then still validated but do not pick a head.
    """

    def __init__(
        self,
        robots: Sequence[str],
        num_tasks: int,
        z_dim: int = Z_DIM,
        hidden_dim: int = DECODER_HIDDEN_DIM,
        shared_head: bool = False,
    ) -> None:
        super().__init__()
        robots = tuple(robots)
        if not robots or len(set(robots)) != len(robots) or not all(isinstance(r, str) and r for r in robots):
            raise InvalidArgumentError(f"robots must be distinct non-empty names; got {list(robots)}")
        if num_tasks < 1:
            raise InvalidArgumentError(f"num_tasks must be >= 1; got {num_tasks}")
        self.robots = robots
        self.num_tasks = int(num_tasks)
        self.z_dim = int(z_dim)
        self.hidden_dim = int(hidden_dim)
        self.shared_head = bool(shared_head)
        self.trunk = nn.Sequential(
            nn.Linear(self.z_dim + self.num_tasks, self.hidden_dim),
            nn.ReLU(inplace=True),
            nn.Linear(self.hidden_dim, self.hidden_dim),
            nn.ReLU(inplace=True),
        )
        head_names = (SHARED_HEAD,) if self.shared_head else robots
        self.heads = nn.ModuleDict({name: nn.Linear(self.hidden_dim, ACTION_DIM) for name in head_names})

    def robot_indices(self, robot: str | Sequence[str] | torch.Tensor | np.ndarray, batch: int) -> torch.Tensor:
        """Per-sample robot indices (into `self.robots`) from a name, names, or indices."""
        if isinstance(robot, str):
            if robot not in self.robots:
                raise UnknownNameError("robot", robot, self.robots)
            return torch.full((batch,), self.robots.index(robot), dtype=torch.long)
        if isinstance(robot, (torch.Tensor, np.ndarray)):
            idx = torch.as_tensor(robot, dtype=torch.long).reshape(-1)
        else:
            names = list(robot)
            unknown = [r for r in names if r not in self.robots]
            if unknown:
                raise UnknownNameError("robot", unknown[0], self.robots)
            idx = torch.tensor([self.robots.index(r) for r in names], dtype=torch.long)
        if idx.shape != (batch,):
            raise InvalidArgumentError(f"need one robot per sample ({batch}); got {tuple(idx.shape)}")
        if idx.numel() and (int(idx.min()) < 0 or int(idx.max()) >= len(self.robots)):
            raise InvalidArgumentError(f"robot indices must lie in [0, {len(self.robots)}); got {idx.tolist()[:8]}")
        return idx

    def forward(self, z: torch.Tensor, task_index: torch.Tensor, robot: str | Sequence[str] | torch.Tensor) -> torch.Tensor:
        """Normalised actions (B, 7).

        Args:
            z: encoder output (B, z_dim).
            task_index: (B,) integer task indices in [0, num_tasks).
            robot: one robot name for the whole batch, a name per sample, or (B,) robot indices.
        """
        batch = z.shape[0]
        task_index = torch.as_tensor(task_index, dtype=torch.long).reshape(-1)
        if task_index.shape != (batch,):
            raise InvalidArgumentError(f"need one task index per sample ({batch}); got {tuple(task_index.shape)}")
        if batch and (int(task_index.min()) < 0 or int(task_index.max()) >= self.num_tasks):
            raise InvalidArgumentError(f"task indices must lie in [0, {self.num_tasks}); got {task_index.tolist()[:8]}")
        robot_idx = self.robot_indices(robot, batch)
        one_hot = torch.nn.functional.one_hot(task_index, self.num_tasks).to(z.dtype)
        hidden = self.trunk(torch.cat([z, one_hot], dim=1))
        if self.shared_head:
            return self.heads[SHARED_HEAD](hidden)
        if isinstance(robot, str):  # the rollout case: one head, no gather
            return self.heads[robot](hidden)
        # Mixed-robot training batch: every head on every row (7 outputs each: negligible next
        # to the encoder), then keep each row's own head; gradients reach only that head.
        every_head = torch.stack([self.heads[name](hidden) for name in self.robots], dim=1)  # (B, R, 7)
        return every_head[torch.arange(batch), robot_idx]

    def spec(self) -> dict[str, object]:
        """Constructor arguments, to rebuild the module from a checkpoint."""
        return {
            "robots": list(self.robots),
            "num_tasks": self.num_tasks,
            "z_dim": self.z_dim,
            "hidden_dim": self.hidden_dim,
            "shared_head": self.shared_head,
        }


class Policy(nn.Module):
    """Encoder + decoder: `policy(images, task_index, robot)` → normalised actions (B, 7).

    Args:
        encoder: the shared encoder f̃ (pretrained or fresh).
        decoder: the multi-head decoder; its `z_dim` must match the encoder's.
    """

    def __init__(self, encoder: Encoder, decoder: Decoder) -> None:
        super().__init__()
        if encoder.z_dim != decoder.z_dim:
            raise InvalidArgumentError(f"encoder z_dim {encoder.z_dim} != decoder z_dim {decoder.z_dim}")
        self.encoder = encoder
        self.decoder = decoder

    @property
    def robots(self) -> tuple[str, ...]:
        return self.decoder.robots

    def forward(self, images: torch.Tensor, task_index: torch.Tensor, robot: str | Sequence[str] | torch.Tensor) -> torch.Tensor:
        """Normalised actions for a batch.

        Args:
            images: float (B, 3, 64, 64) in [0, 1], or uint8 (B, 64, 64, 3).
            task_index: (B,) task indices.
            robot: a robot name, a name per sample, or (B,) indices into `robots`.
        """
        return self.decoder(self.encoder(images), task_index, robot)

    def spec(self) -> dict[str, object]:
        return {"encoder": self.encoder.spec(), "decoder": self.decoder.spec()}

    @classmethod
    def from_spec(cls, spec: dict[str, object]) -> Policy:
        """Rebuild an (untrained) policy of the same shape from `spec()`."""
        return cls(Encoder(**spec["encoder"]), Decoder(**spec["decoder"]))  # type: ignore[arg-type]


def count_parameters(module: nn.Module, trainable_only: bool = False) -> int:
    """Number of scalar parameters of a module."""
    return sum(p.numel() for p in module.parameters() if p.requires_grad or not trainable_only)


def set_torch_threads(num_threads: int | None) -> int:
    """Set torch's intra-op thread count (None: leave it); returns the count in effect.

    One thread per worker process when several processes share the machine (DESIGN.md).
    """
    if num_threads is not None:
        if num_threads < 1:
            raise InvalidArgumentError(f"num_threads must be >= 1; got {num_threads}")
        if torch.get_num_threads() != num_threads:
            torch.set_num_threads(int(num_threads))
    return torch.get_num_threads()
