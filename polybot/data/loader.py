"""Load many stored episodes into contiguous numpy arrays, for training and analysis.

`load_arrays(store, query)` concatenates the steps of every selected episode along one axis
N = Σ T_e (episodes in catalog order, steps in time order), so a training loop can sample rows
with one fancy index. Images stay uint8 (augment/normalise on the batch, not the dataset);
low-dimensional arrays become float32. Row r belongs to episode `episode_index[r]`, step
`step_index[r]`; the rows of episode e are `episode_starts[e]:episode_starts[e + 1]`.

Fixed states come from the catalog (see `polybot.data.store`). A fixed state at index T_e
(the terminal observation) has no step row; `final` holds each episode's terminal observation
for that case, and `fixed_states[e]` lists every fixed state of episode e including it.

Speed: the output arrays are allocated once and filled in place; files are inflated on a small
thread pool (zlib releases the GIL); only requested members of each npz are read. A per-process
LRU cache (`set_cache_limit`, `clear_cache`) keeps recently read episode arrays, keyed by the
file's checksum, so repeated queries over the same episodes skip the disk and zlib.
"""

from __future__ import annotations

import os
import shutil
import threading
from collections import OrderedDict
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from polybot.data.episode import CAMERAS, POSE_DIM, EpisodeMeta
from polybot.data.errors import CorruptEpisodeError
from polybot.data.store import DatasetStore
from polybot.errors import InvalidArgumentError

LOWDIM_KEYS = ("ee_pose", "joint_positions", "joint_velocities", "gripper", "action", "commanded_pose", "achieved_pose")
"""Low-dimensional per-step arrays `load_arrays` can return."""
DEFAULT_LOWDIM = LOWDIM_KEYS
_JOINT_KEYS = ("joint_positions", "joint_velocities")
_OBS_LOWDIM = ("ee_pose", "joint_positions", "joint_velocities", "gripper")  # ones with a terminal value
DEFAULT_CACHE_BYTES = 256 * 2**20

Query = Sequence[EpisodeMeta] | Sequence[str] | Mapping[str, Any] | None


@dataclass(frozen=True, eq=False)
class EpisodeArrays:
    """The steps of several episodes, concatenated (see the module docstring).

    Attributes:
        metas: the episodes, in row order (catalog metadata, current fixed states).
        images: camera name → (N, S, S, 3) uint8.
        lowdim: key → (N, D) float32 (`gripper` is (N,)). Joint arrays are zero-padded to the
            widest robot's joint count; `joint_dims[e]` says how many columns are real.
        episode_index: (N,) int32, row → index into `metas`.
        step_index: (N,) int32, row → step t within its episode.
        episode_starts: (E + 1,) int64 row boundaries.
        fixed_state_mask: (N,) bool, True on rows that are fixed states.
        fixed_states: per episode, its fixed states (observation indices, may include T_e).
        final: key → (E, ...) terminal observation of each episode, for the requested cameras
            and observation keys (images uint8, the rest float32, joints zero-padded).
        joint_dims: (E,) int32, arm joint count of each episode's robot.
    """

    metas: tuple[EpisodeMeta, ...]
    images: dict[str, np.ndarray]
    lowdim: dict[str, np.ndarray]
    episode_index: np.ndarray
    step_index: np.ndarray
    episode_starts: np.ndarray
    fixed_state_mask: np.ndarray
    fixed_states: tuple[np.ndarray, ...]
    final: dict[str, np.ndarray]
    joint_dims: np.ndarray

    @property
    def num_steps(self) -> int:
        return int(self.episode_starts[-1])

    @property
    def num_episodes(self) -> int:
        return len(self.metas)

    def episode_rows(self, e: int) -> slice:
        """Rows of episode e."""
        return slice(int(self.episode_starts[e]), int(self.episode_starts[e + 1]))

    def next_fixed_state_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Pose p_tf of the first fixed state at or after each row (the paper's t_f).

        For the fixed-state difference d_xyz = p_i^xyz − p_tf^xyz, d_quat = p_tf^quat (p_i^quat)^-1.
        A fixed state at the terminal observation takes its pose from `final["ee_pose"]`.

        Returns:
            (pose, valid): (N, 7) float32 `x y z qw qx qy qz` and (N,) bool; rows after an
            episode's last fixed state have no t_f (valid False, pose NaN).
        """
        if "ee_pose" not in self.lowdim:
            raise InvalidArgumentError("next_fixed_state_pose needs ee_pose; load it with lowdim=(..., 'ee_pose')")
        pose = np.full((self.num_steps, POSE_DIM), np.nan, dtype=np.float32)
        valid = np.zeros(self.num_steps, dtype=bool)
        ee, final = self.lowdim["ee_pose"], self.final["ee_pose"]
        for e, fs in enumerate(self.fixed_states):
            if fs.size == 0:
                continue
            rows = self.episode_rows(e)
            t = np.arange(rows.stop - rows.start)
            k = np.searchsorted(fs, t, side="left")  # first fixed state >= t
            has = k < fs.size
            tf = fs[np.minimum(k, fs.size - 1)]
            # poses of all T + 1 observations of this episode, so tf = T indexes the terminal one
            obs_pose = np.concatenate([ee[rows], final[e][None]], axis=0)
            pose[rows.start + t[has]] = obs_pose[tf[has]]
            valid[rows] = has
        return pose, valid

    def __getitem__(self, key: str) -> np.ndarray:
        """`data["wrist"]` or `data["action"]`: an image or low-dim array by name."""
        if key in self.images:
            return self.images[key]
        if key in self.lowdim:
            return self.lowdim[key]
        raise KeyError(f"{key!r} was not loaded; loaded: {sorted(self.images) + sorted(self.lowdim)}")


# -- per-process cache --------------------------------------------------------------------------
class _EpisodeCache:
    """LRU of raw episode arrays, bounded in bytes, keyed by (file identity, checksum, key)."""

    def __init__(self, limit_bytes: int) -> None:
        self.limit_bytes = limit_bytes
        self._entries: OrderedDict[tuple[str, str, str], np.ndarray] = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()

    def get(self, key: tuple[str, str, str]) -> np.ndarray | None:
        with self._lock:
            arr = self._entries.get(key)
            if arr is not None:
                self._entries.move_to_end(key)
            return arr

    def put(self, key: tuple[str, str, str], arr: np.ndarray) -> None:
        if arr.nbytes > self.limit_bytes:
            return
        arr.setflags(write=False)  # shared between callers: nobody may edit it
        with self._lock:
            if key in self._entries:
                return
            self._entries[key] = arr
            self._bytes += arr.nbytes
            while self._bytes > self.limit_bytes:
                _, old = self._entries.popitem(last=False)
                self._bytes -= old.nbytes

    def clear(self) -> None:
        with self._lock:
            self._entries.clear()
            self._bytes = 0

    @property
    def nbytes(self) -> int:
        return self._bytes


_CACHE = _EpisodeCache(DEFAULT_CACHE_BYTES)


def set_cache_limit(limit_bytes: int) -> None:
    """Bound the per-process episode cache (0 disables it)."""
    if limit_bytes < 0:
        raise InvalidArgumentError(f"cache limit must be >= 0 bytes; got {limit_bytes}")
    _CACHE.limit_bytes = int(limit_bytes)
    if limit_bytes == 0:
        _CACHE.clear()


def clear_cache() -> None:
    """Forget every cached episode array."""
    _CACHE.clear()


def cache_nbytes() -> int:
    """Bytes the per-process cache holds now."""
    return _CACHE.nbytes


# -- loading ------------------------------------------------------------------------------------
def resolve_query(store: DatasetStore, query: Query, successful_only: bool = False) -> list[EpisodeMeta]:
    """Catalog metadata for a query: None (all), filters for `store.list`, ids, or metas.

    Metas passed in are re-read from the catalog, so fixed states are always current. With
    `successful_only`, a None or filter query without its own "success" key keeps only
    successful episodes; explicit ids are taken as given.
    """
    if query is None:
        query = {}
    if isinstance(query, Mapping):
        filters = dict(query)
        if successful_only:
            filters.setdefault("success", True)
        return store.list(**filters)
    if isinstance(query, (str, bytes)):
        raise InvalidArgumentError("pass a list of episode ids, not a single string")
    items = list(query)
    ids = [m.id if isinstance(m, EpisodeMeta) else m for m in items]
    if not all(isinstance(i, str) for i in ids):
        raise InvalidArgumentError("a query is None, a filter mapping, or a list of EpisodeMeta / episode ids")
    return store.metas(ids)  # type: ignore[arg-type]  # all str: checked just above


def load_arrays(
    store: DatasetStore,
    metas_or_query: Query = None,
    cameras: Iterable[str] = ("wrist",),
    lowdim: Iterable[str] = DEFAULT_LOWDIM,
    *,
    workers: int | None = None,
    use_cache: bool = True,
    verify: bool = False,
    successful_only: bool = True,
    disk_cache: bool = True,
) -> EpisodeArrays:
    """Load the steps of many episodes into contiguous arrays.

    Args:
        store: the dataset.
        metas_or_query: which episodes — None (all), a filter mapping for `DatasetStore.list`
            (e.g. `{"robot": "franka", "success": True}`), or a list of metas or ids.
        cameras: image keys to load, from ("wrist", "exterior"); may be empty.
        lowdim: low-dimensional keys to load, from LOWDIM_KEYS.
        workers: threads inflating files; default min(4, CPUs).
        use_cache: read through the per-process cache.
        verify: fully validate each episode (checksum included) before loading it; slower.
        disk_cache: read through the decoded on-disk cache under `<store>/cache` (see
            `_read_disk_cache`); the first load of an episode fills it.
        successful_only: leave failed demonstrations out (the default for training sets: they
            stay in the store, flagged) unless the query names "success" or lists ids.

    Raises:
        CorruptEpisodeError: a file is missing, unreadable or disagrees with its catalog row.
        InvalidArgumentError: unknown keys, or episodes with different image sizes.
    """
    cameras = tuple(cameras)
    lowdim = tuple(lowdim)
    bad = [c for c in cameras if c not in CAMERAS] + [k for k in lowdim if k not in LOWDIM_KEYS]
    if bad or len(set(cameras)) != len(cameras) or len(set(lowdim)) != len(lowdim):
        raise InvalidArgumentError(
            f"unknown or repeated keys {bad or 'repeated'}; cameras from {list(CAMERAS)}, lowdim from {list(LOWDIM_KEYS)}"
        )
    metas = tuple(resolve_query(store, metas_or_query, successful_only))
    lengths = np.array([m.length for m in metas], dtype=np.int64)
    starts = np.zeros(len(metas) + 1, dtype=np.int64)
    np.cumsum(lengths, out=starts[1:])
    n_rows, n_eps = int(starts[-1]), len(metas)
    sizes = {m.image_size for m in metas}
    if cameras and len(sizes) > 1:
        raise InvalidArgumentError(f"episodes have image sizes {sorted(sizes)}; load one size at a time")
    size = sizes.pop() if sizes else 64
    joint_dims = np.array([m.joint_dim for m in metas], dtype=np.int32)
    n_joints = int(joint_dims.max()) if n_eps else 0

    def step_shape(key: str) -> tuple[int, ...]:
        if key in CAMERAS:
            return (size, size, 3)
        if key == "gripper":
            return ()
        return (n_joints,) if key in _JOINT_KEYS else (POSE_DIM,)

    images = {c: np.empty((n_rows, size, size, 3), dtype=np.uint8) for c in cameras}
    low = {k: np.zeros((n_rows, *step_shape(k)), dtype=np.float32) for k in lowdim}
    final_keys = cameras + tuple(k for k in lowdim if k in _OBS_LOWDIM)
    final = {
        k: (np.empty if k in CAMERAS else np.zeros)((n_eps, *step_shape(k)), dtype=np.uint8 if k in CAMERAS else np.float32)
        for k in final_keys
    }
    file_keys = cameras + lowdim + tuple(f"final_{k}" for k in final_keys)

    def fill(e: int) -> None:
        meta = metas[e]
        if verify:
            store.get(meta.id)  # raises CorruptEpisodeError on any mismatch
        raw = _read(store, meta, file_keys, use_cache, disk_cache)
        rows = slice(int(starts[e]), int(starts[e + 1]))
        for key in cameras + lowdim:
            arr = raw[key]
            want = (meta.length, *step_shape(key)[:-1], meta.joint_dim) if key in _JOINT_KEYS else (meta.length, *step_shape(key))
            if arr.shape != want:
                raise CorruptEpisodeError(f"episode {meta.id}: {key} has shape {arr.shape}, its catalog row implies {want}")
            target = images[key] if key in CAMERAS else low[key]
            if key in _JOINT_KEYS:
                target[rows, : meta.joint_dim] = arr
            else:
                target[rows] = arr
        for key in final_keys:
            arr = raw[f"final_{key}"]
            if key in _JOINT_KEYS:
                final[key][e, : meta.joint_dim] = arr
            else:
                final[key][e] = arr

    n_workers = workers if workers is not None else min(4, os.cpu_count() or 1)
    if n_workers > 1 and n_eps > 1:
        with ThreadPoolExecutor(max_workers=n_workers) as pool:
            for _ in pool.map(fill, range(n_eps)):  # consume to surface the first exception
                pass
    else:
        for e in range(n_eps):
            fill(e)

    episode_index = np.repeat(np.arange(n_eps, dtype=np.int32), lengths)
    step_index = (np.arange(n_rows, dtype=np.int64) - np.repeat(starts[:-1], lengths)).astype(np.int32)
    fixed = tuple(np.array(m.fixed_states, dtype=np.int64) for m in metas)
    mask = np.zeros(n_rows, dtype=bool)
    for e, fs in enumerate(fixed):
        inside = fs[fs < metas[e].length]  # index T_e is the terminal observation: no step row
        mask[starts[e] + inside] = True
    return EpisodeArrays(
        metas=metas,
        images=images,
        lowdim=low,
        episode_index=episode_index,
        step_index=step_index,
        episode_starts=starts,
        fixed_state_mask=mask,
        fixed_states=fixed,
        final=final,
        joint_dims=joint_dims,
    )


DISK_CACHE_DIR = "cache"


def disk_cache_dir(store: DatasetStore, meta: EpisodeMeta) -> Path:
    """Where the decoded arrays of one episode are cached (keyed by id and checksum)."""
    return Path(store.root) / DISK_CACHE_DIR / f"{meta.id}.{meta.checksum[:16]}"


def _read_disk_cache(store: DatasetStore, meta: EpisodeMeta, keys: list[str]) -> dict[str, np.ndarray]:
    """Arrays from the decoded on-disk cache, filling it from the episode file on a miss.

    Episode files are compressed (small, checksummed); inflating them is the loader's main
    cost, so the first load of an episode also writes each array as a plain `.npy` (written to
    a temp name, then renamed), and later loads read those at memory speed. The cache is
    derived data: safe to delete at any time (`clear_disk_cache`), and an unreadable entry is
    simply rebuilt.
    """
    folder = disk_cache_dir(store, meta)
    out: dict[str, np.ndarray] = {}
    todo: list[str] = []
    for key in keys:
        try:
            out[key] = np.load(folder / f"{key}.npy", allow_pickle=False)
        except (OSError, ValueError):
            todo.append(key)
    if todo:
        fresh = store.read_arrays(meta.id, todo)
        folder.mkdir(parents=True, exist_ok=True)
        for key, arr in fresh.items():
            tmp = folder / f".{key}.{os.getpid()}.{threading.get_ident()}.tmp"
            with open(tmp, "wb") as f:
                np.save(f, arr, allow_pickle=False)
            os.replace(tmp, folder / f"{key}.npy")
            out[key] = arr
    return out


def clear_disk_cache(store: DatasetStore) -> int:
    """Delete the decoded on-disk cache; returns the bytes freed."""
    root = Path(store.root) / DISK_CACHE_DIR
    freed = sum(p.stat().st_size for p in root.rglob("*") if p.is_file()) if root.exists() else 0
    shutil.rmtree(root, ignore_errors=True)
    return freed


def _read(store: DatasetStore, meta: EpisodeMeta, keys: tuple[str, ...], use_cache: bool, disk_cache: bool = True) -> dict[str, np.ndarray]:
    """The requested raw arrays of one episode, through the memory and disk caches."""
    file_id = str(store.episode_path(meta.id).resolve())
    out: dict[str, np.ndarray] = {}
    missing: list[str] = []
    for key in keys:
        hit = _CACHE.get((file_id, meta.checksum, key)) if use_cache else None
        if hit is None:
            missing.append(key)
        else:
            out[key] = hit
    if missing:
        fresh = _read_disk_cache(store, meta, missing) if disk_cache else store.read_arrays(meta.id, missing)
        for key, arr in fresh.items():
            if use_cache and _CACHE.limit_bytes:
                _CACHE.put((file_id, meta.checksum, key), arr)
            out[key] = arr
    return out
