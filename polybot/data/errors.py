"""Errors of the dataset manager, all in the project's `PolybotError` family.

Callers (the CLI, the web layer) catch `PolybotError`; code that wants to treat a missing
episode like a missing mapping key can catch `KeyError`, because `EpisodeNotFoundError` is one.
"""

from __future__ import annotations

from polybot.errors import PolybotError


class DatasetError(PolybotError):
    """Base class of every error raised by `polybot.data`."""


class EpisodeNotFoundError(DatasetError, KeyError):
    """An episode id that the catalog does not hold."""

    def __init__(self, episode_id: object, root: object = None) -> None:
        self.episode_id = episode_id
        where = f" in the dataset at {root}" if root is not None else ""
        super().__init__(
            f"no episode with id {episode_id!r}{where}; list the valid ids with DatasetStore.list()"
        )

    def __str__(self) -> str:  # KeyError would otherwise repr() the message
        return str(self.args[0])


class InvalidEpisodeError(DatasetError, ValueError):
    """Episode arrays or metadata that break the documented shapes, dtypes or ranges."""


class CorruptEpisodeError(DatasetError):
    """An episode file that cannot be read, or whose arrays do not match their checksum."""


class RecorderStateError(DatasetError, RuntimeError):
    """An `EpisodeRecorder` method called out of order (e.g. `add` before `start`)."""
