"""Training: contrastive pretraining of the encoder and multi-head behaviour cloning, one loop.

Both trainings are the same loop (`_Run`) around a different per-update loss:

    sample rows (numpy Generator) ──► gather uint8 images ──► augment (torch.Generator)
        ──► model ──► loss ──► Adam step ──► every K updates: atomic checkpoint

- `pretrain_contrastive`: anchors/positives/negatives from `TripletSampler`, one encoder pass
  over all 3·B images, triplet loss (margin 0.5), Adam 1e-4, batch 64.
- `train_bc`: uniform rows, `Policy(images, task one-hot, robot head)`, MSE on normalised
  actions, Adam 3e-4, batch 64; camera "wrist" or "exterior"; encoder fresh, pretrained and
  fine-tuned, or pretrained and frozen; one head per robot or one shared head.

Determinism and resume: everything random comes from `config.seed` (model init under a forked
torch RNG, a numpy Generator for sampling, a torch Generator for augmentations). A checkpoint
holds the model, the optimizer, all random states, the update count and the loss history, so a
run killed after its last checkpoint and resumed ends with the same weights, bit for bit, as an
uninterrupted run with the same thread count (`tests/learn/test_train.py`).

`blocking_relabel` builds the contrastive + blocking baseline's dataset (actions relabelled as
achieved pose changes every n steps). `measure_update_rates` times the real update path for the
training benchmark.
"""

from __future__ import annotations

import copy
import math
import os
import statistics
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from polybot.action_space import DEFAULT_HZ, MAX_LIN_VEL_M_S, MAX_ROT_VEL_RAD_S
from polybot.data.episode import EpisodeMeta
from polybot.data.loader import EpisodeArrays
from polybot.errors import InvalidArgumentError
from polybot.learn.augment import AugmentConfig, augment_batch
from polybot.learn.checkpoint import Checkpoint, capture_rng_state, load_checkpoint, restore_rng_state, save_checkpoint
from polybot.learn.errors import CheckpointMismatchError, DatasetUnusableError
from polybot.learn.fixed_states import differences_from_arrays, quat_conj_batch, quat_mul_batch, quat_to_rotvec_batch
from polybot.learn.losses import TRIPLET_MARGIN, ActionNormalizer, bc_loss, triplet_loss
from polybot.learn.models import (
    DECODER_HIDDEN_DIM,
    ENCODER_HIDDEN_DIM,
    SHARED_HEAD,
    Z_DIM,
    Decoder,
    Encoder,
    Policy,
    set_torch_threads,
)
from polybot.learn.sampler import DEFAULT_EPS_QUAT_RAD, DEFAULT_EPS_XYZ_M2, POSITIVE_OTHER_EPISODE, TripletSampler

CAMERAS = ("wrist", "exterior")
# The shared environment's full-scale speeds and default rate, under the names the blocking
# relabel and the grid use.
ENV_MAX_LIN_VEL_M_S = MAX_LIN_VEL_M_S
ENV_MAX_ROT_VEL_RAD_S = MAX_ROT_VEL_RAD_S
ENV_DEFAULT_HZ = DEFAULT_HZ
# Config fields that may change between a run and its resumption without changing its result
# (more epochs extends the run; checkpoint spacing and threads do not alter the updates).
_RESUMABLE_CHANGES = frozenset({"epochs", "checkpoint_every", "num_threads"})

ProgressFn = Callable[[int, int, float], None]
"""progress(updates_done, updates_total, last_loss)."""


# -- configs ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LoopConfig:
    """What both trainings share (the paper's defaults: batch 64, 1000 updates per epoch).

    Attributes:
        batch_size: samples per update (anchors per update for contrastive).
        lr: Adam learning rate.
        updates_per_epoch: gradient updates per epoch.
        epochs: epochs to run (total updates = epochs × updates_per_epoch).
        seed: seed of every random stream of the run.
        camera: image stream, "wrist" or "exterior".
        augment: augmentations (random crop pad 4 + colour jitter), None for none.
        checkpoint_every: updates between checkpoints (also written at the end).
        channels_last: channels_last memory format for the convolutions (~2× faster on CPU).
        num_threads: torch intra-op threads to set at the start (None: leave as is).
    """

    batch_size: int = 64
    lr: float = 3e-4
    updates_per_epoch: int = 1000
    epochs: int = 1
    seed: int = 0
    camera: str = "wrist"
    augment: AugmentConfig | None = AugmentConfig()
    checkpoint_every: int = 1000
    channels_last: bool = True
    num_threads: int | None = None

    def __post_init__(self) -> None:
        for name in ("batch_size", "updates_per_epoch", "checkpoint_every"):
            if getattr(self, name) < 1:
                raise InvalidArgumentError(f"{name} must be >= 1; got {getattr(self, name)}")
        if self.epochs < 0:
            raise InvalidArgumentError(f"epochs must be >= 0; got {self.epochs}")
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise InvalidArgumentError(f"lr must be a positive number; got {self.lr}")
        if self.camera not in CAMERAS:
            raise InvalidArgumentError(f"camera must be one of {list(CAMERAS)}; got {self.camera!r}")
        if self.num_threads is not None and self.num_threads < 1:
            raise InvalidArgumentError(f"num_threads must be >= 1 or None; got {self.num_threads}")

    @property
    def total_updates(self) -> int:
        return self.epochs * self.updates_per_epoch

    def to_dict(self) -> dict[str, Any]:
        """Plain values (tuples stay tuples; nested AugmentConfig becomes a dict or None)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> LoopConfig:
        """Inverse of `to_dict` (unknown keys refused)."""
        names = {f.name for f in fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise InvalidArgumentError(f"unknown {cls.__name__} keys {sorted(unknown)}; valid: {sorted(names)}")
        kwargs = dict(d)
        if isinstance(kwargs.get("augment"), Mapping):
            kwargs["augment"] = AugmentConfig(**kwargs["augment"])
        for key in ("tasks", "robots"):
            if isinstance(kwargs.get(key), list):
                kwargs[key] = tuple(kwargs[key])
        return cls(**kwargs)


@dataclass(frozen=True)
class ContrastiveConfig(LoopConfig):
    """Contrastive pretraining (appendix: batch 64, 1000 updates/epoch, Adam 1e-4, margin 0.5).

    Attributes:
        margin: triplet margin m.
        eps_xyz_m2 / eps_quat_rad: positive thresholds (not in the paper; see `sampler`).
        prefer_other_episodes: positives from other episodes first (see `sampler`).
        encoder_hidden_dim / z_dim: encoder MLP sizes (not in the paper).
    """

    lr: float = 1e-4
    margin: float = TRIPLET_MARGIN
    eps_xyz_m2: float = DEFAULT_EPS_XYZ_M2
    eps_quat_rad: float = DEFAULT_EPS_QUAT_RAD
    prefer_other_episodes: bool = True
    encoder_hidden_dim: int = ENCODER_HIDDEN_DIM
    z_dim: int = Z_DIM

    def __post_init__(self) -> None:
        super().__post_init__()
        if not (math.isfinite(self.margin) and self.margin >= 0):
            raise InvalidArgumentError(f"margin must be >= 0; got {self.margin}")


@dataclass(frozen=True)
class BCConfig(LoopConfig):
    """Multi-head behaviour cloning (appendix: batch 64, 1000 updates/epoch, Adam 3e-4).

    Attributes:
        freeze_encoder: keep a given (pretrained) encoder fixed; False fine-tunes it.
        shared_head: one head for all robots (contrastive + blocking baseline).
        tasks: task vocabulary of the one-hot (see `task_key`); None: the tasks in the data,
            sorted. Name it explicitly when a target task must have an index of its own.
        robots: robots with a head, in index order; None: the robots in the data, sorted.
        encoder_hidden_dim / z_dim / decoder_hidden_dim: MLP sizes (not in the paper).
    """

    lr: float = 3e-4
    freeze_encoder: bool = False
    shared_head: bool = False
    tasks: tuple[str, ...] | None = None
    robots: tuple[str, ...] | None = None
    encoder_hidden_dim: int = ENCODER_HIDDEN_DIM
    z_dim: int = Z_DIM
    decoder_hidden_dim: int = DECODER_HIDDEN_DIM


def task_key(meta: EpisodeMeta) -> str:
    """Name of an episode's task in the one-hot vocabulary: "pick_place", "shelf/S4", ..."""
    base = meta.task or "none"
    return f"{base}/{meta.variant}" if meta.variant else base


# -- results ------------------------------------------------------------------------------------
@dataclass
class TrainResult:
    """What a training returns.

    Attributes:
        model: the trained module (`Encoder` for contrastive, `Policy` for BC), in eval mode.
        losses: loss of every update, in order (including updates before a resume).
        steps: updates done in total.
        resumed_from: update count of the checkpoint this call resumed from (None: fresh).
        checkpoint_path: where checkpoints went (None: nowhere).
        normalizer: action normalisation (BC only).
        tasks: task vocabulary (BC only).
        stats: counters (contrastive: where positives came from; cross-robot share).
    """

    model: torch.nn.Module
    losses: list[float]
    steps: int
    resumed_from: int | None = None
    checkpoint_path: Path | None = None
    normalizer: ActionNormalizer | None = None
    tasks: tuple[str, ...] = ()
    stats: dict[str, int] = field(default_factory=dict)


# -- the one loop -------------------------------------------------------------------------------
def _seeded_module(seed: int, build: Callable[[], torch.nn.Module]) -> torch.nn.Module:
    """Build a module with weights drawn from `seed`, leaving torch's global RNG untouched."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return build()


class _Run:
    """Optimizer, random streams, counters and checkpointing around a per-update loss."""

    def __init__(self, kind: str, module: torch.nn.Module, params: Sequence[torch.nn.Parameter], config: LoopConfig, model_spec: dict[str, Any]) -> None:
        self.kind = kind
        self.module = module
        self.config = config
        self.model_spec = model_spec
        # fused: one kernel for all parameters (0.5 ms a step instead of 3.3 ms here); same Adam.
        self.optimizer = torch.optim.Adam(params, lr=config.lr, fused=True)
        # Separate streams per purpose, all from the one seed.
        self.np_rng = np.random.default_rng([config.seed, 1])
        self.torch_gen = torch.Generator().manual_seed(config.seed * 1_000_003 + 2)
        self.step = 0
        self.losses: list[float] = []
        self.stats: dict[str, int] = {}
        self.normalizer: ActionNormalizer | None = None
        self.extra: dict[str, Any] = {}
        self.resumed_from: int | None = None

    def checkpoint(self) -> Checkpoint:
        return Checkpoint(
            kind=self.kind,
            step=self.step,
            model_state=self.module.state_dict(),
            model_spec=self.model_spec,
            optimizer_state=self.optimizer.state_dict(),
            rng=capture_rng_state(self.np_rng, self.torch_gen),
            config=self.config.to_dict(),
            losses=list(self.losses),
            normalizer=self.normalizer.to_dict() if self.normalizer is not None else None,
            extra={**self.extra, "stats": dict(self.stats)},
        )

    def resume(self, path: Path) -> None:
        """Continue from a checkpoint written by this kind of run with the same config."""
        ckpt = load_checkpoint(path)
        if ckpt.kind != self.kind:
            raise CheckpointMismatchError(f"{path} is a {ckpt.kind!r} checkpoint; this is a {self.kind!r} run")
        mine = {k: v for k, v in self.config.to_dict().items() if k not in _RESUMABLE_CHANGES}
        theirs = {k: v for k, v in ckpt.config.items() if k not in _RESUMABLE_CHANGES}
        if mine != theirs:
            diff = sorted(k for k in set(mine) | set(theirs) if mine.get(k, "<absent>") != theirs.get(k, "<absent>"))
            raise CheckpointMismatchError(
                f"{path} was written with a different config (fields {diff}); resume with the same config or start a new run"
            )
        if ckpt.model_spec != self.model_spec:
            raise CheckpointMismatchError(f"{path} holds a model of shape {ckpt.model_spec}; this run builds {self.model_spec}")
        if self.normalizer is not None and ckpt.normalizer != self.normalizer.to_dict():
            raise CheckpointMismatchError(f"{path} was trained on different data (action statistics differ)")
        if ckpt.extra.get("tasks", None) != self.extra.get("tasks", None):
            raise CheckpointMismatchError(f"{path} has task vocabulary {ckpt.extra.get('tasks')}; this run has {self.extra.get('tasks')}")
        self.module.load_state_dict(ckpt.model_state)
        self.optimizer.load_state_dict(ckpt.optimizer_state)
        restore_rng_state(ckpt.rng, self.np_rng, self.torch_gen)
        self.step = ckpt.step
        self.losses = [float(x) for x in ckpt.losses]
        self.stats = {k: int(v) for k, v in ckpt.extra.get("stats", {}).items()}
        self.resumed_from = ckpt.step

    def update(self, loss_fn: Callable[[_Run], torch.Tensor]) -> float:
        """One gradient update; returns its loss."""
        loss = loss_fn(self)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        self.step += 1
        value = float(loss.detach())
        self.losses.append(value)
        return value

    def run(
        self,
        loss_fn: Callable[[_Run], torch.Tensor],
        checkpoint_path: Path | None,
        resume: bool,
        stop_after: int | None,
        progress: ProgressFn | None,
    ) -> None:
        total = self.config.total_updates
        if checkpoint_path is not None and resume and checkpoint_path.exists():
            self.resume(checkpoint_path)
        set_torch_threads(self.config.num_threads)
        self.module.train()
        end = total if stop_after is None else min(total, int(stop_after))
        wrote_at = self.step if self.resumed_from is not None else None
        while self.step < end:
            loss = self.update(loss_fn)
            if checkpoint_path is not None and (self.step % self.config.checkpoint_every == 0 or self.step == total):
                save_checkpoint(checkpoint_path, self.checkpoint())
                wrote_at = self.step
            if progress is not None:
                progress(self.step, total, loss)
        if checkpoint_path is not None and self.step == total and wrote_at != self.step:
            save_checkpoint(checkpoint_path, self.checkpoint())  # e.g. total 0, or resumed at the end
        self.module.eval()


def _images(arrays: EpisodeArrays, camera: str) -> np.ndarray:
    if camera not in arrays.images:
        raise DatasetUnusableError(f"camera {camera!r} was not loaded; loaded: {sorted(arrays.images)} (load_arrays(cameras=...))")
    return arrays.images[camera]


def _batch_images(images: np.ndarray, rows: np.ndarray, run: _Run) -> torch.Tensor:
    batch = torch.from_numpy(images[rows])  # fancy index: a fresh, writable uint8 copy
    return augment_batch(batch, run.config.augment, run.torch_gen, run.config.channels_last)


# -- contrastive --------------------------------------------------------------------------------
def _contrastive_run(arrays: EpisodeArrays, config: ContrastiveConfig, encoder: Encoder | None) -> tuple[_Run, Callable[[_Run], torch.Tensor]]:
    images = _images(arrays, config.camera)
    differences = differences_from_arrays(arrays)
    sampler = TripletSampler(differences, arrays.episode_index, config.eps_xyz_m2, config.eps_quat_rad, config.prefer_other_episodes)
    robot_of_row = np.array([m.robot for m in arrays.metas])[arrays.episode_index] if arrays.metas else np.array([])
    if encoder is None:
        size = images.shape[1]
        encoder = _seeded_module(config.seed, lambda: Encoder(size, config.encoder_hidden_dim, config.z_dim, config.channels_last))  # type: ignore[assignment]
    else:
        encoder = copy.deepcopy(encoder).set_channels_last(config.channels_last)
    assert isinstance(encoder, Encoder)
    run = _Run("contrastive", encoder, list(encoder.parameters()), config, encoder.spec())
    b = config.batch_size

    def loss_fn(r: _Run) -> torch.Tensor:
        trip = sampler.sample(b, r.np_rng)
        rows = np.concatenate([trip.anchor, trip.positive, trip.negative])
        z = r.module(_batch_images(images, rows, r))  # one pass over all 3·B images
        za, zp, zn = z.split(b)
        s = r.stats
        s["triplets"] = s.get("triplets", 0) + b
        s["positives_other_episode"] = s.get("positives_other_episode", 0) + int(np.sum(trip.positive_kind == POSITIVE_OTHER_EPISODE))
        s["positives_cross_robot"] = s.get("positives_cross_robot", 0) + int(np.sum(robot_of_row[trip.anchor] != robot_of_row[trip.positive]))
        s["negative_fallbacks"] = s.get("negative_fallbacks", 0) + int(np.sum(trip.negative_fallback))
        return triplet_loss(za, zp, zn, config.margin)

    return run, loss_fn


def pretrain_contrastive(
    arrays: EpisodeArrays,
    config: ContrastiveConfig = ContrastiveConfig(),
    *,
    encoder: Encoder | None = None,
    checkpoint_path: str | os.PathLike[str] | None = None,
    resume: bool = True,
    stop_after: int | None = None,
    progress: ProgressFn | None = None,
) -> TrainResult:
    """Pretrain the shared encoder with the triplet loss over fixed-state differences.

    Args:
        arrays: training rows of every robot (`ee_pose` and the config's camera loaded; fixed
            states marked).
        config: hyperparameters (paper defaults).
        encoder: start from these weights (copied; the argument is not modified); None: fresh.
        checkpoint_path: write checkpoints here every `checkpoint_every` updates and at the end.
        resume: continue from `checkpoint_path` if it exists (False: start over and overwrite).
        stop_after: stop once this many updates are done in total. Nothing extra is written
            at the stop (like a kill, the next call resumes from the last checkpoint), so stop
            on a multiple of `checkpoint_every` to lose nothing.
        progress: called after every update (after that update's checkpoint, if any); raising
            from it cancels the run with the last checkpoint intact.

    Raises:
        DatasetUnusableError: no fixed states, or the camera was not loaded.
        CheckpointError: the checkpoint is corrupt or from another config.
    """
    run, loss_fn = _contrastive_run(arrays, config, encoder)
    path = Path(checkpoint_path) if checkpoint_path is not None else None
    run.run(loss_fn, path, resume, stop_after, progress)
    return TrainResult(model=run.module, losses=run.losses, steps=run.step, resumed_from=run.resumed_from, checkpoint_path=path, stats=dict(run.stats))


# -- behaviour cloning --------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class _BCData:
    images: np.ndarray
    actions: torch.Tensor  # (N, 7) normalised, float32
    task_index: torch.Tensor  # (N,) long
    robot_index: torch.Tensor  # (N,) long
    tasks: tuple[str, ...]
    robots: tuple[str, ...]
    normalizer: ActionNormalizer


def _bc_data(arrays: EpisodeArrays, config: BCConfig) -> _BCData:
    images = _images(arrays, config.camera)
    if "action" not in arrays.lowdim:
        raise DatasetUnusableError("BC needs actions; load them with lowdim=(..., 'action')")
    if arrays.num_steps == 0:
        raise DatasetUnusableError("no training rows: the dataset query selected no steps")
    row_robot = np.array([m.robot for m in arrays.metas])[arrays.episode_index]
    row_task = np.array([task_key(m) for m in arrays.metas])[arrays.episode_index]
    robots = config.robots if config.robots is not None else tuple(sorted(set(row_robot.tolist())))
    tasks = config.tasks if config.tasks is not None else tuple(sorted(set(row_task.tolist())))
    missing_r = sorted(set(row_robot.tolist()) - set(robots))
    missing_t = sorted(set(row_task.tolist()) - set(tasks))
    if missing_r or missing_t:
        raise InvalidArgumentError(f"data has robots {missing_r} / tasks {missing_t} outside the config's robots {list(robots)} / tasks {list(tasks)}")
    heads = (SHARED_HEAD,) if config.shared_head else robots
    head_of_row = np.full(len(row_robot), SHARED_HEAD) if config.shared_head else row_robot
    actions = arrays.lowdim["action"]
    normalizer = ActionNormalizer.fit(actions, head_of_row, heads)
    robot_lookup = {r: i for i, r in enumerate(robots)}
    task_lookup = {t: i for i, t in enumerate(tasks)}
    return _BCData(
        images=images,
        actions=torch.from_numpy(normalizer.normalize(actions, head_of_row).astype(np.float32)),
        task_index=torch.tensor([task_lookup[t] for t in row_task.tolist()], dtype=torch.long),
        robot_index=torch.tensor([robot_lookup[r] for r in row_robot.tolist()], dtype=torch.long),
        tasks=tuple(tasks),
        robots=tuple(robots),
        normalizer=normalizer,
    )


def _bc_run(arrays: EpisodeArrays, config: BCConfig, encoder: Encoder | None) -> tuple[_Run, Callable[[_Run], torch.Tensor], _BCData]:
    data = _bc_data(arrays, config)
    if config.freeze_encoder and encoder is None:
        raise InvalidArgumentError("freeze_encoder needs a (pretrained) encoder to freeze")
    size = data.images.shape[1]

    def build() -> Policy:
        enc = Encoder(size, config.encoder_hidden_dim, config.z_dim, config.channels_last) if encoder is None else copy.deepcopy(encoder).set_channels_last(config.channels_last)
        dec = Decoder(data.robots, len(data.tasks), enc.z_dim, config.decoder_hidden_dim, config.shared_head)
        return Policy(enc, dec)

    policy = _seeded_module(config.seed, build)
    assert isinstance(policy, Policy)
    if config.freeze_encoder:
        policy.encoder.requires_grad_(False)
    params = [p for p in policy.parameters() if p.requires_grad]
    run = _Run("bc", policy, params, config, policy.spec())
    run.normalizer = data.normalizer
    run.extra = {"tasks": list(data.tasks), "camera": config.camera}
    n, b = arrays.num_steps, config.batch_size

    def loss_fn(r: _Run) -> torch.Tensor:
        rows = r.np_rng.integers(0, n, size=b)
        if config.freeze_encoder:
            r.module.encoder.eval()  # no batch statistics today, but a frozen encoder stays in eval
        idx = torch.from_numpy(rows)
        predicted = r.module(_batch_images(data.images, rows, r), data.task_index[idx], data.robot_index[idx])
        return bc_loss(predicted, data.actions[idx])

    return run, loss_fn, data


def train_bc(
    arrays: EpisodeArrays,
    config: BCConfig = BCConfig(),
    encoder: Encoder | None = None,
    *,
    checkpoint_path: str | os.PathLike[str] | None = None,
    resume: bool = True,
    stop_after: int | None = None,
    progress: ProgressFn | None = None,
) -> TrainResult:
    """Task-conditioned, multi-headed behaviour cloning on normalised actions.

    Args:
        arrays: training rows (the config's camera and `action` loaded); rows are sampled
            uniformly across every robot and task in them.
        config: hyperparameters (paper defaults) and the method's switches.
        encoder: a pretrained encoder to start from (copied), or None for a fresh one.
        checkpoint_path / resume / stop_after / progress: as in `pretrain_contrastive`.

    Returns:
        `TrainResult` with the `Policy`, its `ActionNormalizer` and task vocabulary.
    """
    run, loss_fn, data = _bc_run(arrays, config, encoder)
    path = Path(checkpoint_path) if checkpoint_path is not None else None
    run.run(loss_fn, path, resume, stop_after, progress)
    return TrainResult(
        model=run.module,
        losses=run.losses,
        steps=run.step,
        resumed_from=run.resumed_from,
        checkpoint_path=path,
        normalizer=data.normalizer,
        tasks=data.tasks,
    )


# -- contrastive + blocking baseline ------------------------------------------------------------
@dataclass(frozen=True)
class BlockingScale:
    """Metres and radians of a full-scale (±1) relabelled blocking action.

    A blocking action covers n control steps, so its full scale is n steps of the shared env's
    full-scale speed: `lin_m = n · max_lin_vel / hz`, `rot_rad = n · max_rot_vel / hz`. To
    execute relabelled actions, run the blocking controller in a `PolybotEnv` whose
    `max_lin_vel` and `max_rot_vel` are n times the defaults (same hz).
    """

    lin_m: float
    rot_rad: float

    @classmethod
    def for_block(cls, n: int, hz: float = ENV_DEFAULT_HZ, max_lin_vel: float = ENV_MAX_LIN_VEL_M_S, max_rot_vel: float = ENV_MAX_ROT_VEL_RAD_S) -> BlockingScale:
        return cls(lin_m=n * max_lin_vel / hz, rot_rad=n * max_rot_vel / hz)


def blocking_relabel(
    arrays: EpisodeArrays,
    n: int,
    *,
    max_lin_vel: float = ENV_MAX_LIN_VEL_M_S,
    max_rot_vel: float = ENV_MAX_ROT_VEL_RAD_S,
) -> EpisodeArrays:
    """The contrastive + blocking baseline's dataset: one row every n steps, achieved-pose actions.

    For episode observations p_0 … p_T (p_T the terminal one), rows kn for k = 0 … ⌈T/n⌉ − 1
    are kept, and their action becomes the achieved pose change Δp_kn = p_(k+1)n − p_kn
    (section 3.2), with (k+1)n capped at T so the last, shorter block ends at the terminal
    observation:

    - translation: Δxyz / `BlockingScale.lin_m`;
    - rotation: the rotation vector of q_(k+1)n ⊗ q_kn⁻¹ (base frame, as the env composes
      rotations) / `BlockingScale.rot_rad` — to first order the env's delta Euler angles;
    - gripper: the commanded gripper value of the block's last step (the intent; the measured
      close fraction stops short when fingers meet an object);

    each clipped to [−1, 1]. `achieved_pose` and `commanded_pose` of a kept row become
    p_(k+1)n; other arrays are subsampled; fixed state t maps to block ⌈t/n⌉ (the first kept
    observation at or after it). `hz` is each episode's own (10 Hz when unrecorded).

    Args:
        arrays: loaded rows with `ee_pose` and `action` (and `final["ee_pose"]`).
        n: block length in steps (n = 1 relabels every step with its achieved change).
        max_lin_vel / max_rot_vel: the env's full-scale speeds the data was recorded with.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise InvalidArgumentError(f"block length n must be an integer >= 1; got {n!r}")
    n = int(n)
    for key in ("ee_pose", "action"):
        if key not in arrays.lowdim:
            raise DatasetUnusableError(f"blocking relabel needs {key}; load it with lowdim=(..., {key!r})")
    if "ee_pose" not in arrays.final:
        raise DatasetUnusableError("blocking relabel needs the terminal ee_pose (final['ee_pose'])")
    ee = arrays.lowdim["ee_pose"].astype(np.float64)
    old_action = arrays.lowdim["action"]
    keep_rows: list[np.ndarray] = []
    target_pose: list[np.ndarray] = []
    new_action: list[np.ndarray] = []
    metas: list[EpisodeMeta] = []
    fixed: list[np.ndarray] = []
    lengths: list[int] = []
    for e, meta in enumerate(arrays.metas):
        rows = arrays.episode_rows(e)
        t_len = rows.stop - rows.start
        obs = np.concatenate([ee[rows], arrays.final["ee_pose"][e][None].astype(np.float64)])  # (T + 1, 7)
        starts = np.arange(0, t_len, n)
        ends = np.minimum(starts + n, t_len)
        scale = BlockingScale.for_block(n, meta.hz or ENV_DEFAULT_HZ, max_lin_vel, max_rot_vel)
        d_xyz = (obs[ends, :3] - obs[starts, :3]) / scale.lin_m
        d_rot = quat_to_rotvec_batch(quat_mul_batch(obs[ends, 3:], quat_conj_batch(obs[starts, 3:]))) / scale.rot_rad
        gripper = old_action[rows][ends - 1, 6:7].astype(np.float64)
        new_action.append(np.clip(np.concatenate([d_xyz, d_rot, gripper], axis=1), -1.0, 1.0).astype(np.float32))
        target_pose.append(obs[ends].astype(np.float32))
        keep_rows.append(rows.start + starts)
        new_len = int(starts.size)
        fs = np.unique(np.minimum(-(-np.asarray(arrays.fixed_states[e], dtype=np.int64) // n), new_len))
        fixed.append(fs)
        lengths.append(new_len)
        extra = {**dict(meta.extra), "blocking_relabel_n": n}
        metas.append(replace(meta, length=new_len, fixed_states=tuple(int(f) for f in fs), extra=extra))
    kept = np.concatenate(keep_rows) if keep_rows else np.zeros(0, dtype=np.int64)
    lowdim = {k: v[kept] for k, v in arrays.lowdim.items()}
    lowdim["action"] = np.concatenate(new_action) if new_action else np.zeros((0, 7), np.float32)
    for key in ("achieved_pose", "commanded_pose"):
        if key in lowdim:
            lowdim[key] = np.concatenate(target_pose) if target_pose else np.zeros((0, 7), np.float32)
    counts = np.asarray(lengths, dtype=np.int64)
    starts_out = np.zeros(len(metas) + 1, dtype=np.int64)
    np.cumsum(counts, out=starts_out[1:])
    mask = np.zeros(int(starts_out[-1]), dtype=bool)
    for e, fs in enumerate(fixed):
        mask[starts_out[e] + fs[fs < counts[e]]] = True
    return EpisodeArrays(
        metas=tuple(metas),
        images={k: v[kept] for k, v in arrays.images.items()},
        lowdim=lowdim,
        episode_index=np.repeat(np.arange(len(metas), dtype=np.int32), counts),
        step_index=np.concatenate([np.arange(c, dtype=np.int32) for c in counts]) if len(counts) else np.zeros(0, np.int32),
        episode_starts=starts_out,
        fixed_state_mask=mask,
        fixed_states=tuple(fixed),
        final=dict(arrays.final),
        joint_dims=arrays.joint_dims,
    )


# -- speed --------------------------------------------------------------------------------------
def _time_updates(run: _Run, loss_fn: Callable[[_Run], torch.Tensor], updates: int, warmup: int, windows: int) -> dict[str, float]:
    """Updates/s of the real update path: median and best over `windows` timed windows.

    Several windows because this machine's speed drifts (shared host): the median is the
    typical rate, the best what the code does when the CPU is not taken from it.
    """
    run.module.train()
    for _ in range(warmup):  # oneDNN builds its kernels on the first calls
        run.update(loss_fn)
    per_window = max(1, updates // windows)
    rates = []
    for _ in range(windows):
        t0 = time.perf_counter()
        for _ in range(per_window):
            run.update(loss_fn)
        rates.append(per_window / (time.perf_counter() - t0))
    return {"median": statistics.median(rates), "best": max(rates)}


def measure_update_rates(
    arrays: EpisodeArrays | None = None,
    *,
    batch_size: int = 64,
    updates: int = 60,
    warmup: int = 10,
    windows: int = 3,
    inference_steps: int = 300,
    num_threads: int | None = None,
    inference_threads: int | None = 1,
    memory_formats: Sequence[bool] = (True, False),
    seed: int = 0,
) -> dict[str, Any]:
    """Time the real update paths: BC and contrastive updates/s, and policy inference latency.

    Args:
        arrays: data to sample from (wrist images, poses, actions, fixed states); None builds a
            small synthetic dataset (the timing does not depend on the data's content).
        batch_size: the paper's 64.
        updates / warmup: timed and untimed BC updates per memory format (contrastive: half).
        windows: timed windows the updates are split into (median and best reported).
        inference_steps: single-observation `PolicyRunner.act` calls timed one by one.
        num_threads: torch threads for training (None: all CPU cores).
        inference_threads: torch threads for inference (one observation is too small to split;
            None: same as training).
        memory_formats: which `channels_last` settings to time (True, False: both).
        seed: seed of the throwaway models.

    Returns:
        {"bc_updates_per_s": {"channels_last": {"median", "best"}, "contiguous": {…}},
         "contrastive_updates_per_s": {…}, "inference_ms": {"p50", "p99", "mean", "max"},
         "batch_size", "num_threads", "inference_threads", "updates"}.
    """
    from polybot.learn.inference import PolicyRunner  # here: inference imports this module
    from polybot.learn.synthetic import SyntheticSpec, synthetic_arrays

    if arrays is None:
        arrays = synthetic_arrays(np.random.default_rng(seed), SyntheticSpec(episodes_per_robot=4, length=40))
    threads = num_threads if num_threads is not None else (os.cpu_count() or 1)
    previous = torch.get_num_threads()
    out: dict[str, Any] = {"batch_size": batch_size, "num_threads": threads, "updates": updates}
    bc_rates: dict[str, dict[str, float]] = {}
    contrastive_rates: dict[str, dict[str, float]] = {}
    try:
        set_torch_threads(threads)
        policy: Policy | None = None
        normalizer: ActionNormalizer | None = None
        tasks: tuple[str, ...] = ()
        for channels_last in memory_formats:
            name = "channels_last" if channels_last else "contiguous"
            bc_cfg = BCConfig(batch_size=batch_size, seed=seed, channels_last=channels_last)
            run, loss_fn, data = _bc_run(arrays, bc_cfg, None)
            bc_rates[name] = _time_updates(run, loss_fn, updates, warmup, windows)
            if channels_last or policy is None:
                policy, normalizer, tasks = run.module, data.normalizer, data.tasks  # type: ignore[assignment]
            c_cfg = ContrastiveConfig(batch_size=batch_size, seed=seed, channels_last=channels_last)
            run_c, loss_c = _contrastive_run(arrays, c_cfg, None)
            contrastive_rates[name] = _time_updates(run_c, loss_c, max(1, updates // 2), max(1, warmup // 2), windows)
        out["bc_updates_per_s"] = bc_rates
        out["contrastive_updates_per_s"] = contrastive_rates
        if policy is not None and normalizer is not None and inference_steps > 0:
            infer_threads = inference_threads if inference_threads is not None else threads
            set_torch_threads(infer_threads)
            runner = PolicyRunner(policy, normalizer, tasks)
            image = arrays.images["wrist"][0]
            robot = policy.robots[0]
            for _ in range(20):
                runner.act(image, tasks[0], robot)
            times_ms = []
            for _ in range(inference_steps):
                t0 = time.perf_counter()
                runner.act(image, tasks[0], robot)
                times_ms.append((time.perf_counter() - t0) * 1e3)
            times_ms.sort()
            out["inference_threads"] = infer_threads
            out["inference_ms"] = {
                "p50": statistics.median(times_ms),
                "p99": times_ms[min(len(times_ms) - 1, int(math.ceil(0.99 * len(times_ms))) - 1)],
                "mean": statistics.fmean(times_ms),
                "max": times_ms[-1],
            }
    finally:
        torch.set_num_threads(previous)
    return out
