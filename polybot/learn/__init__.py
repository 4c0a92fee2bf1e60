"""Learning: the paper's encoder/decoder, augmentations, fixed-state differences, triplet
sampling, losses, checkpoints, and the contrastive and behaviour-cloning training loops.

    EpisodeArrays ──► fixed_states.differences_from_arrays ──► sampler.TripletSampler
         │                                                          │
         │            augment.augment_batch ◄── rows ───────────────┘
         │                    │
         │      train.pretrain_contrastive (triplet loss) ──► encoder f̃
         └──► train.train_bc (multi-head, normalised actions) ──► Policy ──► inference.PolicyRunner

Everything here is plain torch/numpy (scipy's cKDTree for the sampler); no module here imports
the simulator (the `polybot` package's own __init__ still imports MuJoCo today).
"""

from polybot.learn.augment import AugmentConfig, augment_batch
from polybot.learn.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from polybot.learn.errors import CheckpointError, CheckpointMismatchError, CorruptCheckpointError, DatasetUnusableError
from polybot.learn.fixed_states import FixedStateDifferences, closest_fixed_state_differences, differences_from_arrays
from polybot.learn.inference import PolicyRunner, load_encoder, load_policy
from polybot.learn.losses import ActionNormalizer, bc_loss, triplet_loss
from polybot.learn.models import Decoder, Encoder, Policy, count_parameters, preprocess_images
from polybot.learn.sampler import TripletSampler, Triplets
from polybot.learn.train import (
    BCConfig,
    BlockingScale,
    ContrastiveConfig,
    TrainResult,
    blocking_relabel,
    measure_update_rates,
    pretrain_contrastive,
    task_key,
    train_bc,
)

__all__ = [
    "ActionNormalizer",
    "AugmentConfig",
    "BCConfig",
    "BlockingScale",
    "Checkpoint",
    "CheckpointError",
    "CheckpointMismatchError",
    "ContrastiveConfig",
    "CorruptCheckpointError",
    "DatasetUnusableError",
    "Decoder",
    "Encoder",
    "FixedStateDifferences",
    "Policy",
    "PolicyRunner",
    "TrainResult",
    "TripletSampler",
    "Triplets",
    "augment_batch",
    "bc_loss",
    "blocking_relabel",
    "closest_fixed_state_differences",
    "count_parameters",
    "differences_from_arrays",
    "load_checkpoint",
    "load_encoder",
    "load_policy",
    "measure_update_rates",
    "preprocess_images",
    "pretrain_contrastive",
    "save_checkpoint",
    "task_key",
    "train_bc",
    "triplet_loss",
]
