"""Running trained models: a policy wrapper for rollouts, and loaders from checkpoints.

`PolicyRunner.act(image, task, robot)` takes one camera frame as the env returns it (uint8
64×64×3), runs the policy without autograd, and returns an env action in [-1, 1] (the policy's
normalised output mapped back through the checkpoint's `ActionNormalizer`).
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np
import torch

from polybot.errors import InvalidArgumentError, UnknownNameError
from polybot.learn.checkpoint import load_checkpoint
from polybot.learn.errors import CheckpointError
from polybot.learn.losses import ActionNormalizer
from polybot.learn.models import SHARED_HEAD, Encoder, Policy, preprocess_images


class PolicyRunner:
    """A trained policy, its action normalisation and task vocabulary, ready to act.

    Args:
        policy: the trained `Policy` (put in eval mode here).
        normalizer: the statistics it was trained with.
        tasks: its task vocabulary (index i of the one-hot is tasks[i]).
        camera: the image stream it was trained on ("wrist" or "exterior").
    """

    def __init__(self, policy: Policy, normalizer: ActionNormalizer, tasks: Sequence[str], camera: str = "wrist") -> None:
        self.policy = policy.eval()
        self.normalizer = normalizer
        self.tasks = tuple(tasks)
        self.camera = camera
        if len(self.tasks) != policy.decoder.num_tasks:
            raise InvalidArgumentError(f"{len(self.tasks)} task names for a policy with {policy.decoder.num_tasks} task slots")

    @property
    def robots(self) -> tuple[str, ...]:
        return self.policy.robots

    def task_index(self, task: str | int) -> int:
        if isinstance(task, (int, np.integer)) and not isinstance(task, bool):
            if not 0 <= int(task) < len(self.tasks):
                raise InvalidArgumentError(f"task index must be in [0, {len(self.tasks)}); got {task}")
            return int(task)
        if task not in self.tasks:
            raise UnknownNameError("task", task, self.tasks)
        return self.tasks.index(task)  # type: ignore[arg-type]

    def act_batch(self, images: np.ndarray, task: str | int, robot: str) -> np.ndarray:
        """(B, S, S, 3) uint8 frames → (B, 7) env actions in [-1, 1]."""
        if robot not in self.robots:
            raise UnknownNameError("robot", robot, self.robots)
        t = self.task_index(task)
        x = preprocess_images(np.ascontiguousarray(images), self.policy.encoder.channels_last)
        with torch.inference_mode():
            out = self.policy(x, torch.full((x.shape[0],), t, dtype=torch.long), robot).numpy()
        head = SHARED_HEAD if self.policy.decoder.shared_head else robot
        return self.normalizer.denormalize(out, head).astype(np.float64)

    def act(self, image: np.ndarray, task: str | int, robot: str) -> np.ndarray:
        """One (S, S, 3) uint8 frame → a 7-D env action in [-1, 1]."""
        image = np.asarray(image)
        if image.ndim != 3:
            raise InvalidArgumentError(f"act takes one (S, S, 3) image; got shape {image.shape} (use act_batch)")
        return self.act_batch(image[None], task, robot)[0]


def load_encoder(path: str | os.PathLike[str]) -> Encoder:
    """The encoder of a contrastive checkpoint, or the encoder inside a BC checkpoint."""
    ckpt = load_checkpoint(path)
    if ckpt.kind == "contrastive":
        encoder = Encoder(**ckpt.model_spec)
        encoder.load_state_dict(ckpt.model_state)
        return encoder.eval()
    if ckpt.kind == "bc":
        return load_policy(path).policy.encoder
    raise CheckpointError(f"{path}: unknown checkpoint kind {ckpt.kind!r}")


def load_policy(path: str | os.PathLike[str]) -> PolicyRunner:
    """A `PolicyRunner` from a BC checkpoint (weights, normalisation, task vocabulary, camera)."""
    ckpt = load_checkpoint(path)
    if ckpt.kind != "bc" or ckpt.normalizer is None:
        raise CheckpointError(f"{path} is a {ckpt.kind!r} checkpoint; a policy comes from a BC checkpoint")
    policy = Policy.from_spec(ckpt.model_spec)
    policy.load_state_dict(ckpt.model_state)
    return PolicyRunner(policy, ActionNormalizer.from_dict(ckpt.normalizer), ckpt.extra["tasks"], ckpt.extra.get("camera", "wrist"))
