"""Export episodes to robomimic's HDF5 layout, and read such a file back.

The layout follows robomimic's "Dataset Structure" (docs/datasets/overview.md)::

    data/                          group
        .attrs["total"]            number of state-action samples (Σ T)
        .attrs["env_args"]         JSON {"env_name", "type", "env_kwargs"} (see ENV_TYPE below)
        demo_<i>/                  one group per episode, i = 0, 1, ... in export order
            .attrs["num_samples"]  T
            actions                (T, 7) float64, the normalised actions in [-1, 1]
            rewards                (T,) float64, sparse: 1 on the last step of a successful episode
            dones                  (T,) int64, 1 on the last step
            states                 (T, 0) float64 — robomimic stores flattened MuJoCo states here;
                                   "empty or dummy values for non-robosuite datasets"
            obs/<key>              o_t, t = 0..T-1
            next_obs/<key>         o_{t+1} (the last row is the terminal observation)
    mask/<filter_key>              1-D byte strings of demo names ("demo_0", ...)

Observation keys: `wrist_image`, `exterior_image` (T, S, S, 3) uint8 channel-last, as robomimic
requires; `ee_pose` (T, 7) `x y z qw qx qy qz` — scalar-first, unlike robosuite's `xyzw`
`robot0_eef_quat`, hence a different key; `joint_positions`, `joint_velocities` (T, n);
`gripper` (T, 1) (robomimic low-dim observations are 2-D).

Polybot extras that robomimic ignores: `demo_<i>/commanded_pose` and `achieved_pose` (T, 7),
`demo_<i>.attrs["polybot_meta"]` (the episode's metadata as JSON, fixed states and checksum
included) and `data.attrs["polybot_format"]`. `read_robomimic` uses them to rebuild the exact
episodes; the checksum proves the arrays came back bit for bit.

`env_args["type"]` is `ENV_TYPE` (100), deliberately none of robomimic's `EnvType` values
(1 robosuite, 2 gym, 3 iGibson): robomimic can train from the file, but rollouts go through
Polybot's own evaluation, not a robomimic env wrapper. The datasets inherit h5py's gzip
compression (`compression=None` to turn it off).
"""

from __future__ import annotations

import json
import os
import secrets
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from polybot.data.episode import Episode, EpisodeMeta, Observation
from polybot.data.errors import CorruptEpisodeError, DatasetError, InvalidEpisodeError
from polybot.data.store import DatasetStore
from polybot.errors import InvalidArgumentError

ENV_NAME = "PolybotEnv"
ENV_TYPE = 100
POLYBOT_FORMAT = "polybot-robomimic-v1"
IMAGE_OBS_KEYS = {"wrist": "wrist_image", "exterior": "exterior_image"}
LOWDIM_OBS_KEYS = ("ee_pose", "joint_positions", "joint_velocities", "gripper")


def _h5py() -> Any:
    try:
        import h5py
    except ImportError:  # pragma: no cover - h5py is a dependency, but say what to do if absent
        raise DatasetError("robomimic export needs h5py: pip install h5py") from None
    return h5py


@dataclass(frozen=True)
class RobomimicFile:
    """What `read_robomimic` found.

    Attributes:
        episodes: the episodes, in demo order (demo_0, demo_1, ...).
        demo_names: their group names.
        filter_keys: mask name → demo names.
        env_args: the decoded `data.attrs["env_args"]`.
        total: `data.attrs["total"]`.
    """

    episodes: tuple[Episode, ...]
    demo_names: tuple[str, ...]
    filter_keys: dict[str, tuple[str, ...]]
    env_args: dict[str, Any]
    total: int


def default_filter_keys(metas: Sequence[EpisodeMeta]) -> dict[str, list[int]]:
    """Masks every export gets: `robot_<name>`, `task_<name>`, `source_<src>`, `successful`.

    Values are positions in the export order. Episodes without a task go to `task_none`.
    """
    keys: dict[str, list[int]] = {}
    for i, m in enumerate(metas):
        for name in (f"robot_{m.robot}", f"task_{m.task or 'none'}", f"source_{m.source}"):
            keys.setdefault(name, []).append(i)
        if m.success:
            keys.setdefault("successful", []).append(i)
    return keys


def export_robomimic(
    episodes: Iterable[Episode | EpisodeMeta | str],
    path: Path | str,
    *,
    store: DatasetStore | None = None,
    cameras: Iterable[str] = ("wrist", "exterior"),
    filter_keys: Mapping[str, Iterable[str]] | None = None,
    add_default_filter_keys: bool = True,
    compression: str | None = "gzip",
    env_kwargs: Mapping[str, Any] | None = None,
) -> Path:
    """Write episodes to one robomimic HDF5 file (atomically: temp file, fsync, rename).

    Args:
        episodes: `Episode` objects, or ids / metas to read from `store`.
        path: the .hdf5 file to create (replaced if it exists).
        store: where to read episodes given by id or meta.
        cameras: which images to export, from ("wrist", "exterior").
        filter_keys: extra masks, name → episode ids (each id must be exported).
        add_default_filter_keys: also write `default_filter_keys`.
        compression: h5py compression for the datasets (None for none).
        env_kwargs: extra entries for `env_args["env_kwargs"]`.

    Returns:
        The path written.
    """
    h5py = _h5py()
    cameras = tuple(cameras)
    bad = [c for c in cameras if c not in IMAGE_OBS_KEYS]
    if bad:
        raise InvalidArgumentError(f"unknown cameras {bad}; valid: {list(IMAGE_OBS_KEYS)}")
    loaded: list[Episode] = []
    for item in episodes:
        if isinstance(item, Episode):
            loaded.append(item)
            continue
        if store is None:
            raise InvalidArgumentError("export_robomimic needs store= to read episodes given by id or meta")
        loaded.append(store.get(item.id if isinstance(item, EpisodeMeta) else item))
    if not loaded:
        raise InvalidArgumentError("nothing to export: the episode list is empty")
    ids = [e.id for e in loaded]
    if len(set(ids)) != len(ids):
        raise InvalidArgumentError("an episode appears twice in the export list")
    position = {episode_id: i for i, episode_id in enumerate(ids)}
    masks: dict[str, list[int]] = default_filter_keys([e.meta for e in loaded]) if add_default_filter_keys else {}
    for name, member_ids in (filter_keys or {}).items():
        if not name or "/" in name:
            raise InvalidArgumentError(f"filter key names must be non-empty and contain no '/'; got {name!r}")
        member_ids = list(member_ids)
        unknown = [m for m in member_ids if m not in position]
        if unknown:
            raise InvalidArgumentError(f"filter key {name!r} names episodes not in the export: {unknown[:5]}")
        masks[name] = sorted(position[m] for m in member_ids)

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    kwargs = {"compression": compression} if compression else {}
    env_args = {
        "env_name": ENV_NAME,
        "type": ENV_TYPE,
        "env_kwargs": {
            "robots": sorted({e.meta.robot for e in loaded}),
            "image_size": loaded[0].meta.image_size,
            "cameras": list(cameras),
            "hz": sorted({e.meta.hz for e in loaded if e.meta.hz is not None}),
            **dict(env_kwargs or {}),
        },
    }
    try:
        with h5py.File(tmp, "w") as f:
            data = f.create_group("data")
            total = 0
            for i, ep in enumerate(loaded):
                _write_demo(data.create_group(f"demo_{i}"), ep, cameras, kwargs)
                total += ep.length
            data.attrs["total"] = total
            data.attrs["env_args"] = json.dumps(env_args)
            data.attrs["polybot_format"] = POLYBOT_FORMAT
            if masks:
                mask = f.create_group("mask")
                for name, members in sorted(masks.items()):
                    mask.create_dataset(name, data=np.array([f"demo_{i}" for i in members], dtype="S"))
            f.flush()
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def _write_demo(group: Any, ep: Episode, cameras: tuple[str, ...], kwargs: dict[str, Any]) -> None:
    t = ep.length
    group.attrs["num_samples"] = t
    group.attrs["polybot_meta"] = json.dumps(ep.meta.to_dict(), sort_keys=True)
    group.attrs["polybot_cameras"] = json.dumps(list(cameras))
    group.create_dataset("actions", data=ep.action, **kwargs)
    rewards = np.zeros(t, dtype=np.float64)
    rewards[-1] = 1.0 if ep.meta.success else 0.0
    dones = np.zeros(t, dtype=np.int64)
    dones[-1] = 1
    group.create_dataset("rewards", data=rewards, **kwargs)
    group.create_dataset("dones", data=dones, **kwargs)
    group.create_dataset("states", data=np.zeros((t, 0), dtype=np.float64))  # empty: compression needs data
    group.create_dataset("commanded_pose", data=ep.commanded_pose, **kwargs)
    group.create_dataset("achieved_pose", data=ep.achieved_pose, **kwargs)
    obs, next_obs = group.create_group("obs"), group.create_group("next_obs")
    keys = [(c, IMAGE_OBS_KEYS[c]) for c in cameras] + [(k, k) for k in LOWDIM_OBS_KEYS]
    for key, name in keys:
        seq = ep.observation_array(key)  # T + 1 observations
        if key == "gripper":
            seq = seq[:, None]
        img_kwargs = dict(kwargs, chunks=(1, *seq.shape[1:])) if key in IMAGE_OBS_KEYS and kwargs else kwargs
        obs.create_dataset(name, data=seq[:-1], **img_kwargs)
        next_obs.create_dataset(name, data=seq[1:], **img_kwargs)


def read_robomimic(path: Path | str) -> RobomimicFile:
    """Read a file written by `export_robomimic` back into episodes (checksum-verified).

    Episodes exported without a camera cannot be rebuilt (their arrays are incomplete), so this
    needs both cameras in the file.

    Raises:
        CorruptEpisodeError: the file is not a Polybot robomimic export, or a demo fails validation.
    """
    h5py = _h5py()
    path = Path(path)
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise CorruptEpisodeError(f"{path} is not a readable HDF5 file: {exc}") from None
    with f:
        if "data" not in f or f["data"].attrs.get("polybot_format") != POLYBOT_FORMAT:
            raise CorruptEpisodeError(f"{path} is not a Polybot robomimic export ({POLYBOT_FORMAT})")
        data = f["data"]
        names = sorted((k for k in data if k.startswith("demo_")), key=lambda k: int(k[5:]))
        episodes = tuple(_read_demo(data[n], f"{path}:{n}") for n in names)
        masks = {k: tuple(v.decode("utf-8") for v in f["mask"][k][()]) for k in f["mask"]} if "mask" in f else {}
        return RobomimicFile(
            episodes=episodes,
            demo_names=tuple(names),
            filter_keys=masks,
            env_args=json.loads(data.attrs["env_args"]),
            total=int(data.attrs["total"]),
        )


def _read_demo(group: Any, where: str) -> Episode:
    try:
        meta = EpisodeMeta.from_dict(json.loads(group.attrs["polybot_meta"]))
        cameras = json.loads(group.attrs["polybot_cameras"])
        missing = [c for c in IMAGE_OBS_KEYS if c not in cameras]
        if missing:
            raise CorruptEpisodeError(f"{where} was exported without cameras {missing}; it cannot be rebuilt")
        obs, next_obs = group["obs"], group["next_obs"]
        step: dict[str, np.ndarray] = {}
        final: dict[str, Any] = {}
        for key in IMAGE_OBS_KEYS:
            step[key] = obs[IMAGE_OBS_KEYS[key]][()]
            final[key] = next_obs[IMAGE_OBS_KEYS[key]][-1]
        for key in LOWDIM_OBS_KEYS:
            step[key] = obs[key][()]
            final[key] = next_obs[key][-1]
        step["gripper"] = step["gripper"][:, 0]
        final["gripper"] = final["gripper"][0]
        return Episode(
            meta=meta,
            action=group["actions"][()],
            commanded_pose=group["commanded_pose"][()],
            achieved_pose=group["achieved_pose"][()],
            final=Observation(**final),
            **step,
        )
    except (KeyError, ValueError, InvalidEpisodeError) as exc:
        raise CorruptEpisodeError(f"{where} cannot be read back as a Polybot episode: {exc}") from None


def import_robomimic(path: Path | str, store: DatasetStore, *, skip_existing: bool = True) -> list[str]:
    """Add the episodes of a Polybot robomimic export to a store; returns the ids added.

    Args:
        skip_existing: leave episodes whose id the store already holds (else raise).
    """
    added: list[str] = []
    for ep in read_robomimic(path).episodes:
        if ep.id in store:
            if skip_existing:
                continue
            raise DatasetError(f"episode {ep.id} is already in the dataset at {store.root}")
        added.append(store.add(ep))
    return added
