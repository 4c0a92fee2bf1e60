"""The dataset manager: episodes, their recorder, the on-disk store, loaders and export.

    env ──► EpisodeRecorder ──► Episode ──► DatasetStore.add ──► episodes/<id>.npz + catalog row
                                                   │
              load_arrays (training) ◄─────────────┼─────────► export_robomimic (HDF5)
                                                   │
                              set_fixed_states / verify / counts (the console)

`polybot.data.export` needs h5py and is imported on demand.
"""

from polybot.data.episode import (
    ARRAY_KEYS,
    CAMERAS,
    SOURCES,
    Episode,
    EpisodeMeta,
    EpisodeRecorder,
    Observation,
    episode_checksum,
)
from polybot.data.errors import (
    CorruptEpisodeError,
    DatasetError,
    EpisodeNotFoundError,
    InvalidEpisodeError,
    RecorderStateError,
)
from polybot.data.loader import EpisodeArrays, load_arrays
from polybot.data.store import ANY, DatasetStore, OpenReport, VerifyReport

__all__ = [
    "ANY",
    "ARRAY_KEYS",
    "CAMERAS",
    "SOURCES",
    "CorruptEpisodeError",
    "DatasetError",
    "DatasetStore",
    "Episode",
    "EpisodeArrays",
    "EpisodeMeta",
    "EpisodeNotFoundError",
    "EpisodeRecorder",
    "InvalidEpisodeError",
    "Observation",
    "OpenReport",
    "RecorderStateError",
    "VerifyReport",
    "episode_checksum",
    "load_arrays",
]
