"""Errors of the learning package (all `PolybotError`s, so callers catch one family)."""

from __future__ import annotations

from polybot.errors import InvalidArgumentError, PolybotError


class CheckpointError(PolybotError):
    """A checkpoint cannot be used: missing, corrupt, or written by another configuration."""


class CorruptCheckpointError(CheckpointError):
    """A checkpoint file is truncated, altered or not a checkpoint at all; nothing was loaded."""


class CheckpointMismatchError(CheckpointError, InvalidArgumentError):
    """A checkpoint was written by a run with a different configuration than the one resuming."""


class DatasetUnusableError(PolybotError, ValueError):
    """The training arrays cannot feed this training (no fixed states, missing camera, ...)."""
