"""Episodes: one demonstration in memory, its metadata, and the recorder that builds it.

Time indexing (the one convention every consumer relies on)::

    recorder.start(o_0)
    recorder.add(a_0, o_1, info_0)          # info_t = env.step(a_t)[1]
    ...
    recorder.add(a_{T-1}, o_T, info_{T-1})
    episode = recorder.finish(success)

* **Step t** (0 ≤ t < T, T = `length`) holds the observation o_t, the action a_t the robot
  took from it, `commanded_pose[t]` = p_t + Δp^c(a_t) (the target `PolybotEnv.step` sent to the
  controller) and `achieved_pose[t]` = p_{t+1} (the measured pose once 1/hz had passed).
  All per-step arrays therefore have T rows.
* The **terminal observation** o_T (what the robot saw after its last action) is kept in
  `Episode.final`, because the last subtask completion — a fixed state — usually lands on it,
  and exports such as robomimic's `next_obs` need it.
* **Fixed states** are *observation* indices in [0, T]; index T means the terminal observation.
  `Episode.observation_array(key)` returns the T + 1 observations stacked, so
  `episode.observation_array("ee_pose")[fixed_state]` is valid for every fixed state.

Poses are `x y z qw qx qy qz` (quaternion scalar first) in the robot's base frame, metres; joint
angles in rad, joint velocities in rad/s; `gripper` is the measured close fraction (0 open …
1 closed); actions are the paper's normalised 7-D actions in [-1, 1].

Checksum (`episode_checksum`): SHA-256, hex, over the byte string::

    b"polybot-episode-v1\\0"
    + for each key in ARRAY_KEYS, in that order:
        key (ASCII) + b"\\0" + dtype.str (e.g. "|u1", "<f8") + b"\\0"
        + shape as decimal integers joined by "," ("" for a scalar) + b"\\0"
        + the array's bytes in C order

Arrays are normalised before hashing (images `uint8`, everything else little-endian `float64`),
so the checksum of an episode is the same in memory, on disk and after an export round trip.
Metadata is not hashed: fixed states can be edited after recording, the arrays never are.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import uuid
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, fields, replace
from datetime import UTC, datetime
from types import MappingProxyType
from typing import Any

import numpy as np

from polybot.action_space import ACTION_DIM
from polybot.data.errors import InvalidEpisodeError, RecorderStateError

POSE_DIM = 7
SOURCES = ("expert", "teleop")
CAMERAS = ("wrist", "exterior")
OBSERVATION_KEYS = ("wrist", "exterior", "ee_pose", "joint_positions", "joint_velocities", "gripper")
STEP_KEYS = OBSERVATION_KEYS + ("action", "commanded_pose", "achieved_pose")
FINAL_KEYS = tuple(f"final_{k}" for k in OBSERVATION_KEYS)
ARRAY_KEYS = STEP_KEYS + FINAL_KEYS
"""Every array of an episode, in checksum (and file) order."""

CHECKSUM_TAG = b"polybot-episode-v1\0"
DEFAULT_IMAGE_SIZE = 64
_QUAT_NORM_TOL = 1e-3  # measured/commanded quaternions are normalised to ~1e-12; 1e-3 catches garbage
_ID_PATTERN = re.compile(r"^[A-Za-z0-9_-]{1,64}$")  # ids become file names: keep them path-safe
_F8 = np.dtype("<f8")


# -- validation helpers -------------------------------------------------------------------------
def _as_image(name: str, value: Any, leading: tuple[int, ...]) -> np.ndarray:
    """A C-contiguous uint8 RGB array of shape leading + (S, S, 3), or `InvalidEpisodeError`."""
    if not isinstance(value, np.ndarray):
        raise InvalidEpisodeError(f"{name} must be a numpy uint8 array; got {type(value).__name__}")
    if value.dtype != np.uint8:
        # Converting float images silently would hide a 0-1 vs 0-255 mix-up; refuse instead.
        raise InvalidEpisodeError(f"{name} must have dtype uint8 (RGB 0-255); got {value.dtype}")
    want_ndim = len(leading) + 3
    if value.ndim != want_ndim or value.shape[: len(leading)] != leading or value.shape[-1] != 3:
        lead = ", ".join(str(n) for n in leading)
        raise InvalidEpisodeError(
            f"{name} must have shape ({lead + ', ' if lead else ''}S, S, 3); got {value.shape}"
        )
    h, w = value.shape[-3], value.shape[-2]
    if h != w or h < 1:
        raise InvalidEpisodeError(f"{name} must be square images; got {h}x{w}")
    return np.array(value, order="C")  # a copy: the episode owns (and freezes) its arrays


def _as_float(name: str, value: Any, shape: tuple[int | None, ...]) -> np.ndarray:
    """A little-endian float64 copy of `value` with the given shape (None = any size), all finite."""
    try:
        arr = np.array(value, dtype=_F8)  # copies: later edits by the caller cannot reach us
    except (TypeError, ValueError):
        raise InvalidEpisodeError(f"{name} must be numeric; got {type(value).__name__}") from None
    if arr.ndim != len(shape) or any(w is not None and w != n for w, n in zip(shape, arr.shape)):
        shown = ", ".join("n" if w is None else str(w) for w in shape)
        raise InvalidEpisodeError(f"{name} must have shape ({shown}); got {arr.shape}")
    bad = np.argwhere(~np.isfinite(arr))
    if bad.size:
        where = [tuple(int(i) for i in b) for b in bad[:5]]
        raise InvalidEpisodeError(f"{name} has non-finite values (NaN/inf) at indices {where}")
    return arr


def _check_unit_quat(name: str, poses: np.ndarray) -> None:
    """Refuse poses whose quaternion (last four values, w x y z) is not of unit length."""
    norms = np.linalg.norm(poses[..., 3:7], axis=-1)
    bad = np.flatnonzero(np.abs(np.atleast_1d(norms) - 1.0) > _QUAT_NORM_TOL)
    if bad.size:
        raise InvalidEpisodeError(
            f"{name} must be x y z qw qx qy qz with a unit quaternion; quaternion norms at rows "
            f"{bad[:5].tolist()} are {np.atleast_1d(norms)[bad[:5]].tolist()}"
        )


def _check_range(name: str, arr: np.ndarray, low: float, high: float) -> None:
    bad = np.argwhere((arr < low) | (arr > high))
    if bad.size:
        where = [tuple(int(i) for i in b) for b in bad[:5]]
        raise InvalidEpisodeError(f"{name} values must lie in [{low:g}, {high:g}]; out of range at {where}")


def _readonly(arr: np.ndarray) -> np.ndarray:
    # Episodes are shared (loader cache, store); read-only arrays make accidental edits loud.
    arr.setflags(write=False)
    return arr


def validate_action(action: Any) -> np.ndarray:
    """A float64 copy of a 7-D action in [-1, 1], or `InvalidEpisodeError` saying what is wrong."""
    a = _as_float("action", action, (ACTION_DIM,))
    _check_range("action", a, -1.0, 1.0)
    return a


def validate_pose(name: str, pose: Any) -> np.ndarray:
    """A float64 copy of a 7-vector pose `x y z qw qx qy qz` with a unit quaternion."""
    p = _as_float(name, pose, (POSE_DIM,))
    _check_unit_quat(name, p)
    return p


def normalize_fixed_states(indices: Iterable[Any], num_observations: int) -> tuple[int, ...]:
    """Sorted, de-duplicated fixed-state indices, each checked to lie in [0, num_observations).

    Args:
        indices: observation indices (ints; numpy integers accepted, bools refused).
        num_observations: T + 1 for an episode of T steps (the terminal observation counts).
    """
    if isinstance(indices, (str, bytes)) or not isinstance(indices, Iterable):
        raise InvalidEpisodeError(f"fixed states must be a sequence of integers; got {indices!r}")
    out: set[int] = set()
    for i in indices:
        if isinstance(i, (bool, np.bool_)) or not isinstance(i, (int, np.integer)):
            raise InvalidEpisodeError(f"fixed states must be integers; got {i!r}")
        if not 0 <= int(i) < num_observations:
            raise InvalidEpisodeError(
                f"fixed state {int(i)} is out of range; valid observation indices are "
                f"0..{num_observations - 1} ({num_observations - 1} = the terminal observation)"
            )
        out.add(int(i))
    return tuple(sorted(out))


def new_episode_id() -> str:
    """A fresh random episode id (32 hex digits), unique across processes and machines."""
    return uuid.uuid4().hex


def utc_now_iso() -> str:
    """The current UTC time as ISO 8601 with milliseconds, e.g. `2024-05-01T12:00:00.123+00:00`."""
    return datetime.now(UTC).isoformat(timespec="milliseconds")


# -- metadata -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class EpisodeMeta:
    """What the catalog knows about an episode (everything but the arrays).

    Attributes:
        id: unique, path-safe episode id (letters, digits, `_`, `-`; 1-64 characters).
        robot: robot name ("widowx", "franka", "sawyer").
        task: task name, or None for the bare workcell.
        variant: task variant (e.g. "S3"), or None for the task's base layout.
        background: workcell background index.
        seed: the `reset` seed the episode started from.
        source: "expert" (scripted) or "teleop" (a person).
        success: whether the task's success predicate held at the end.
        fixed_states: sorted observation indices in [0, length] (length = terminal observation).
        length: number of steps T (actions); the episode has T + 1 observations.
        created: ISO 8601 UTC time the episode was finished.
        checksum: SHA-256 hex of the arrays (see module docstring).
        image_size: side S of the square camera images, in pixels.
        joint_dim: number of arm joints n in `joint_positions` / `joint_velocities`.
        hz: control rate the episode was recorded at (steps per second), if known.
        controller: "nonblocking" / "blocking", if known.
        extra: free-form JSON-serialisable notes (expert name, operator, ...).
    """

    id: str
    robot: str
    task: str | None
    variant: str | None
    background: int
    seed: int
    source: str
    success: bool
    fixed_states: tuple[int, ...]
    length: int
    created: str
    checksum: str
    image_size: int
    joint_dim: int
    hz: float | None = None
    controller: str | None = None
    extra: Mapping[str, Any] = field(default_factory=dict, hash=False)

    def __post_init__(self) -> None:
        if not isinstance(self.id, str) or not _ID_PATTERN.match(self.id):
            raise InvalidEpisodeError(f"episode id must be 1-64 of [A-Za-z0-9_-]; got {self.id!r}")
        if not isinstance(self.robot, str) or not self.robot:
            raise InvalidEpisodeError(f"robot must be a non-empty name; got {self.robot!r}")
        for name in ("task", "variant", "controller"):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, str) or not value):
                raise InvalidEpisodeError(f"{name} must be a non-empty string or None; got {value!r}")
        for name in ("background", "seed", "length", "image_size", "joint_dim"):
            value = getattr(self, name)
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
                raise InvalidEpisodeError(f"{name} must be an integer; got {value!r}")
            object.__setattr__(self, name, int(value))
        if self.background < 0:
            raise InvalidEpisodeError(f"background must be >= 0; got {self.background}")
        if self.length < 1:
            raise InvalidEpisodeError(f"an episode needs at least one step; got length {self.length}")
        if self.image_size < 1 or self.joint_dim < 1:
            raise InvalidEpisodeError(
                f"image_size and joint_dim must be >= 1; got {self.image_size}, {self.joint_dim}"
            )
        if self.source not in SOURCES:
            raise InvalidEpisodeError(f"source must be one of {list(SOURCES)}; got {self.source!r}")
        if not isinstance(self.success, (bool, np.bool_)):
            raise InvalidEpisodeError(f"success must be a bool; got {self.success!r}")
        object.__setattr__(self, "success", bool(self.success))
        object.__setattr__(self, "fixed_states", normalize_fixed_states(self.fixed_states, self.length + 1))
        try:
            parsed = datetime.fromisoformat(self.created)
        except (TypeError, ValueError):
            raise InvalidEpisodeError(f"created must be an ISO 8601 time; got {self.created!r}") from None
        if parsed.tzinfo is None:
            raise InvalidEpisodeError(f"created must carry a time zone (UTC); got {self.created!r}")
        if not isinstance(self.checksum, str) or not re.fullmatch(r"[0-9a-f]{64}", self.checksum):
            raise InvalidEpisodeError(f"checksum must be 64 lowercase hex digits; got {self.checksum!r}")
        if self.hz is not None:
            if not (isinstance(self.hz, (int, float)) and math.isfinite(self.hz) and self.hz > 0):
                raise InvalidEpisodeError(f"hz must be a positive number or None; got {self.hz!r}")
            object.__setattr__(self, "hz", float(self.hz))
        try:
            # Round-trip through JSON: proves it is storable and detaches it from the caller's dict.
            extra = json.loads(json.dumps(dict(self.extra), allow_nan=False))
        except (TypeError, ValueError) as exc:
            raise InvalidEpisodeError(f"extra must be a JSON-serialisable mapping: {exc}") from None
        object.__setattr__(self, "extra", MappingProxyType(extra))

    @property
    def num_observations(self) -> int:
        """T + 1: the T step observations and the terminal one."""
        return self.length + 1

    def to_dict(self) -> dict[str, Any]:
        """A JSON-serialisable dict (`from_dict` inverts it)."""
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["fixed_states"] = list(self.fixed_states)
        d["extra"] = dict(self.extra)
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> EpisodeMeta:
        """Inverse of `to_dict`; unknown keys are refused so typos do not vanish."""
        names = {f for f in cls.__dataclass_fields__}
        unknown = set(d) - names
        if unknown:
            raise InvalidEpisodeError(f"unknown episode metadata keys {sorted(unknown)}; valid: {sorted(names)}")
        kwargs = dict(d)
        kwargs["fixed_states"] = tuple(kwargs.get("fixed_states", ()))
        try:
            return cls(**kwargs)
        except TypeError as exc:  # missing required keys
            raise InvalidEpisodeError(f"incomplete episode metadata: {exc}") from None


# -- observations and episodes ------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Observation:
    """One observation o_t, as `PolybotEnv` returns it (validated, read-only copies).

    Attributes:
        wrist: (S, S, 3) uint8 wrist-camera image.
        exterior: (S, S, 3) uint8 exterior-camera image.
        ee_pose: (7,) `x y z qw qx qy qz` in the base frame.
        joint_positions: (n,) rad.
        joint_velocities: (n,) rad/s.
        gripper: close fraction in [0, 1].
    """

    wrist: np.ndarray
    exterior: np.ndarray
    ee_pose: np.ndarray
    joint_positions: np.ndarray
    joint_velocities: np.ndarray
    gripper: float

    def __post_init__(self) -> None:
        wrist = _as_image("wrist", self.wrist, ())
        exterior = _as_image("exterior", self.exterior, ())
        if wrist.shape != exterior.shape:
            raise InvalidEpisodeError(f"wrist and exterior images must share a size; got {wrist.shape} and {exterior.shape}")
        joints = _as_float("joint_positions", self.joint_positions, (None,))
        if joints.size < 1:
            raise InvalidEpisodeError("joint_positions must hold at least one joint")
        gripper = _as_float("gripper", self.gripper, ())
        _check_range("gripper", gripper, 0.0, 1.0)
        object.__setattr__(self, "wrist", _readonly(wrist))
        object.__setattr__(self, "exterior", _readonly(exterior))
        object.__setattr__(self, "ee_pose", _readonly(validate_pose("ee_pose", self.ee_pose)))
        object.__setattr__(self, "joint_positions", _readonly(joints))
        object.__setattr__(self, "joint_velocities", _readonly(_as_float("joint_velocities", self.joint_velocities, (joints.size,))))
        object.__setattr__(self, "gripper", float(gripper))

    @property
    def image_size(self) -> int:
        return int(self.wrist.shape[0])

    @property
    def joint_dim(self) -> int:
        return int(self.joint_positions.shape[0])

    @classmethod
    def from_env(cls, obs: Mapping[str, Any]) -> Observation:
        """Validate an observation dict from `PolybotEnv.reset` / `step` (extra keys are ignored)."""
        if not isinstance(obs, Mapping):
            raise InvalidEpisodeError(f"an observation must be a dict; got {type(obs).__name__}")
        missing = [k for k in OBSERVATION_KEYS if k not in obs]
        if missing:
            raise InvalidEpisodeError(f"observation lacks keys {missing}; needs {list(OBSERVATION_KEYS)}")
        return cls(**{k: obs[k] for k in OBSERVATION_KEYS})


@dataclass(frozen=True, eq=False)
class Episode:
    """One recorded demonstration (see the module docstring for time indexing).

    Per-step arrays have T = `meta.length` rows; `final` is the terminal observation o_T.
    Construction validates every array (shapes, dtypes, finiteness, ranges, unit quaternions)
    and that `meta` agrees with them, checksum included; the arrays are then read-only.
    Use `Episode.build` to make one from arrays without writing the metadata by hand.

    Attributes:
        meta: the episode's metadata.
        wrist: (T, S, S, 3) uint8.
        exterior: (T, S, S, 3) uint8.
        ee_pose: (T, 7) float64, `x y z qw qx qy qz`, base frame.
        joint_positions: (T, n) float64, rad.
        joint_velocities: (T, n) float64, rad/s.
        gripper: (T,) float64 close fraction in [0, 1].
        action: (T, 7) float64 in [-1, 1].
        commanded_pose: (T, 7) float64, p_t + Δp^c(a_t).
        achieved_pose: (T, 7) float64, p_{t+1}.
        final: the terminal observation o_T.
    """

    meta: EpisodeMeta
    wrist: np.ndarray
    exterior: np.ndarray
    ee_pose: np.ndarray
    joint_positions: np.ndarray
    joint_velocities: np.ndarray
    gripper: np.ndarray
    action: np.ndarray
    commanded_pose: np.ndarray
    achieved_pose: np.ndarray
    final: Observation

    def __post_init__(self) -> None:
        if not isinstance(self.meta, EpisodeMeta):
            raise InvalidEpisodeError(f"meta must be an EpisodeMeta; got {type(self.meta).__name__}")
        if not isinstance(self.final, Observation):
            raise InvalidEpisodeError(f"final must be an Observation; got {type(self.final).__name__}")
        arrays = _validate_step_arrays({k: getattr(self, k) for k in STEP_KEYS})
        for key, arr in arrays.items():
            object.__setattr__(self, key, _readonly(arr))
        t, size, n = self.wrist.shape[0], self.wrist.shape[1], self.joint_positions.shape[1]
        if self.final.image_size != size or self.final.joint_dim != n:
            raise InvalidEpisodeError(
                f"terminal observation has image size {self.final.image_size} and {self.final.joint_dim} joints; "
                f"the steps have {size} and {n}"
            )
        m = self.meta
        if (m.length, m.image_size, m.joint_dim) != (t, size, n):
            raise InvalidEpisodeError(
                f"metadata says length {m.length}, image_size {m.image_size}, joint_dim {m.joint_dim}; "
                f"the arrays have {t}, {size}, {n}"
            )
        actual = episode_checksum(self.arrays())
        if actual != m.checksum:
            raise InvalidEpisodeError(f"checksum mismatch: metadata says {m.checksum}, arrays hash to {actual}")

    # -- construction --------------------------------------------------------------------------
    @classmethod
    def build(
        cls,
        *,
        robot: str,
        seed: int,
        source: str,
        success: bool,
        wrist: np.ndarray,
        exterior: np.ndarray,
        ee_pose: Any,
        joint_positions: Any,
        joint_velocities: Any,
        gripper: Any,
        action: Any,
        commanded_pose: Any,
        achieved_pose: Any,
        final: Observation,
        task: str | None = None,
        variant: str | None = None,
        background: int = 0,
        fixed_states: Iterable[int] = (),
        hz: float | None = None,
        controller: str | None = None,
        extra: Mapping[str, Any] | None = None,
        episode_id: str | None = None,
        created: str | None = None,
    ) -> Episode:
        """An episode from its arrays; length, sizes and checksum are computed, id/created default fresh."""
        arrays = _validate_step_arrays(
            dict(
                wrist=wrist, exterior=exterior, ee_pose=ee_pose, joint_positions=joint_positions,
                joint_velocities=joint_velocities, gripper=gripper, action=action,
                commanded_pose=commanded_pose, achieved_pose=achieved_pose,
            )
        )
        if not isinstance(final, Observation):
            raise InvalidEpisodeError(f"final must be an Observation; got {type(final).__name__}")
        all_arrays = {**arrays, **_final_arrays(final)}
        meta = EpisodeMeta(
            id=episode_id if episode_id is not None else new_episode_id(),
            robot=robot,
            task=task,
            variant=variant,
            background=background,
            seed=seed,
            source=source,
            success=success,
            fixed_states=tuple(fixed_states),
            length=arrays["wrist"].shape[0],
            created=created if created is not None else utc_now_iso(),
            checksum=episode_checksum(all_arrays),
            image_size=arrays["wrist"].shape[1],
            joint_dim=arrays["joint_positions"].shape[1],
            hz=hz,
            controller=controller,
            extra=dict(extra or {}),
        )
        return cls(meta=meta, final=final, **arrays)

    @classmethod
    def from_arrays(cls, meta: EpisodeMeta, arrays: Mapping[str, np.ndarray]) -> Episode:
        """Inverse of `arrays()`: an episode from metadata and the ARRAY_KEYS arrays."""
        missing = [k for k in ARRAY_KEYS if k not in arrays]
        if missing:
            raise InvalidEpisodeError(f"episode arrays lack keys {missing}")
        final = Observation(**{k: arrays[f"final_{k}"] for k in OBSERVATION_KEYS})  # type: ignore[arg-type]
        return cls(meta=meta, final=final, **{k: arrays[k] for k in STEP_KEYS})

    def with_fixed_states(self, indices: Iterable[int]) -> Episode:
        """A copy whose metadata carries these fixed states (arrays are shared, not copied)."""
        meta = replace(self.meta, fixed_states=tuple(indices))
        return replace(self, meta=meta)

    # -- views ----------------------------------------------------------------------------------
    @property
    def id(self) -> str:
        return self.meta.id

    @property
    def length(self) -> int:
        return self.meta.length

    def arrays(self) -> dict[str, np.ndarray]:
        """Every array in ARRAY_KEYS order (terminal observation as `final_*`)."""
        out = {k: getattr(self, k) for k in STEP_KEYS}
        out.update(_final_arrays(self.final))
        return out

    def observation_array(self, key: str) -> np.ndarray:
        """The T + 1 observations of one key stacked (steps, then the terminal observation).

        Fixed states index this array.
        """
        if key not in OBSERVATION_KEYS:
            raise InvalidEpisodeError(f"unknown observation key {key!r}; valid: {list(OBSERVATION_KEYS)}")
        return np.concatenate([getattr(self, key), np.asarray(getattr(self.final, key))[None]], axis=0)

    def nbytes(self) -> int:
        """Bytes held by the arrays (what a cache entry costs)."""
        return int(sum(a.nbytes for a in self.arrays().values()))


def _final_arrays(final: Observation) -> dict[str, np.ndarray]:
    return {
        "final_wrist": final.wrist,
        "final_exterior": final.exterior,
        "final_ee_pose": final.ee_pose,
        "final_joint_positions": final.joint_positions,
        "final_joint_velocities": final.joint_velocities,
        "final_gripper": _readonly(np.array(final.gripper, dtype=_F8)),
    }


def _validate_step_arrays(raw: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """Validated, normalised per-step arrays (see `Episode`), all with the same T ≥ 1."""
    wrist = raw["wrist"]
    if not isinstance(wrist, np.ndarray) or wrist.ndim != 4:
        raise InvalidEpisodeError(f"wrist must be a (T, S, S, 3) uint8 array; got {getattr(wrist, 'shape', type(wrist).__name__)}")
    t = wrist.shape[0]
    if t < 1:
        raise InvalidEpisodeError("an episode needs at least one step; got T = 0")
    out: dict[str, np.ndarray] = {}
    out["wrist"] = _as_image("wrist", wrist, (t,))
    out["exterior"] = _as_image("exterior", raw["exterior"], (t,))
    if out["wrist"].shape != out["exterior"].shape:
        raise InvalidEpisodeError(
            f"wrist and exterior images must share a size; got {out['wrist'].shape} and {out['exterior'].shape}"
        )
    joints = _as_float("joint_positions", raw["joint_positions"], (t, None))
    if joints.shape[1] < 1:
        raise InvalidEpisodeError("joint_positions must hold at least one joint")
    out["ee_pose"] = _as_float("ee_pose", raw["ee_pose"], (t, POSE_DIM))
    out["joint_positions"] = joints
    out["joint_velocities"] = _as_float("joint_velocities", raw["joint_velocities"], (t, joints.shape[1]))
    out["gripper"] = _as_float("gripper", raw["gripper"], (t,))
    _check_range("gripper", out["gripper"], 0.0, 1.0)
    out["action"] = _as_float("action", raw["action"], (t, ACTION_DIM))
    _check_range("action", out["action"], -1.0, 1.0)
    for key in ("ee_pose", "commanded_pose", "achieved_pose"):
        if key != "ee_pose":
            out[key] = _as_float(key, raw[key], (t, POSE_DIM))
        _check_unit_quat(key, out[key])
    return {k: out[k] for k in STEP_KEYS}


def episode_checksum(arrays: Mapping[str, np.ndarray]) -> str:
    """SHA-256 hex digest of an episode's arrays, as defined in the module docstring.

    Args:
        arrays: every key of ARRAY_KEYS; images uint8, the rest float64 (as `Episode` stores them).
    """
    h = hashlib.sha256(CHECKSUM_TAG)
    for key in ARRAY_KEYS:
        arr = np.asarray(arrays[key])
        if arr.dtype != np.uint8:
            arr = arr.astype(_F8, copy=False)  # the documented normal form; a no-op for stored episodes
        if not arr.flags.c_contiguous:
            arr = arr.copy(order="C")  # (not np.ascontiguousarray: it turns 0-d arrays into 1-d)
        header = f"{key}\0{arr.dtype.str}\0{','.join(str(n) for n in arr.shape)}\0"
        h.update(header.encode("ascii"))
        h.update(arr.data)  # the raw C-order bytes, without a copy
    return h.hexdigest()


# -- recorder -----------------------------------------------------------------------------------
class EpisodeRecorder:
    """Builds an `Episode` from the stream of an environment's observations and step infos.

    Usage::

        rec = EpisodeRecorder("franka", task="pick_place", variant=None, source="expert")
        obs = env.reset(seed)
        rec.start(obs, seed=seed)
        while not done:
            obs, info = env.step(action)
            rec.add(action, obs, info)
            if subtask_completed:
                rec.mark_fixed_state()      # marks the observation just received
        episode = rec.finish(success=True)  # or rec.discard()

    Every call validates its input before changing any state, so a refused `add` leaves the
    recording as it was. After `finish` or `discard` the recorder can `start` a new episode.

    Args:
        robot, task, variant, background, source, hz, controller: copied into each episode's
            metadata (see `EpisodeMeta`).
        seed: default seed, used when `start` is not given one.
        max_steps: refuse `add` beyond this many steps (guards memory in a runaway loop).
    """

    def __init__(
        self,
        robot: str,
        *,
        task: str | None = None,
        variant: str | None = None,
        background: int = 0,
        seed: int | None = None,
        source: str = "expert",
        hz: float | None = None,
        controller: str | None = None,
        max_steps: int | None = None,
    ) -> None:
        if source not in SOURCES:
            raise InvalidEpisodeError(f"source must be one of {list(SOURCES)}; got {source!r}")
        if max_steps is not None and (not isinstance(max_steps, int) or max_steps < 1):
            raise InvalidEpisodeError(f"max_steps must be a positive integer or None; got {max_steps!r}")
        self.robot = robot
        self.task = task
        self.variant = variant
        self.background = background
        self.default_seed = seed
        self.source = source
        self.hz = hz
        self.controller = controller
        self.max_steps = max_steps
        self._reset_state()

    def _reset_state(self) -> None:
        self._observations: list[Observation] = []
        self._actions: list[np.ndarray] = []
        self._commanded: list[np.ndarray] = []
        self._achieved: list[np.ndarray] = []
        self._fixed: set[int] = set()
        self._seed: int | None = None
        self._recording = False

    # -- state ----------------------------------------------------------------------------------
    @property
    def recording(self) -> bool:
        """True between `start` and `finish`/`discard`."""
        return self._recording

    @property
    def num_steps(self) -> int:
        """Actions recorded so far (T of the episode `finish` would return)."""
        return len(self._actions)

    @property
    def current_step(self) -> int:
        """Index of the latest observation (= `num_steps`); what `mark_fixed_state()` marks."""
        self._require_recording("current_step")
        return len(self._observations) - 1

    @property
    def fixed_states(self) -> tuple[int, ...]:
        return tuple(sorted(self._fixed))

    def _require_recording(self, what: str) -> None:
        if not self._recording:
            raise RecorderStateError(f"{what} needs a recording in progress; call start(obs) first")

    # -- recording ------------------------------------------------------------------------------
    def start(self, obs: Mapping[str, Any], *, seed: int | None = None) -> None:
        """Begin an episode at observation o_0 (from `env.reset`).

        Args:
            obs: the observation dict.
            seed: the reset seed; falls back to the recorder's default seed.
        """
        if self._recording:
            raise RecorderStateError("an episode is already being recorded; call finish() or discard() first")
        seed = self.default_seed if seed is None else seed
        if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
            raise InvalidEpisodeError(f"seed must be an integer (the reset seed); got {seed!r}")
        first = Observation.from_env(obs)
        self._reset_state()
        self._observations.append(first)
        self._seed = int(seed)
        self._recording = True

    def add(self, action: Any, obs_next: Mapping[str, Any], info: Mapping[str, Any]) -> int:
        """Record one env step: action a_t, the observation o_{t+1} it led to, and its info.

        Args:
            action: the 7-D action in [-1, 1] passed to `env.step`.
            obs_next: the observation `env.step` returned.
            info: the info dict `env.step` returned; needs `commanded_pose` and `achieved_pose`.

        Returns:
            t, the step index this action was stored at.
        """
        self._require_recording("add")
        if self.max_steps is not None and self.num_steps >= self.max_steps:
            raise InvalidEpisodeError(f"episode already has max_steps = {self.max_steps} steps")
        a = validate_action(action)
        if not isinstance(info, Mapping):
            raise InvalidEpisodeError(f"info must be the dict env.step returned; got {type(info).__name__}")
        missing = [k for k in ("commanded_pose", "achieved_pose") if k not in info]
        if missing:
            raise InvalidEpisodeError(f"info lacks keys {missing}; env.step's info has them")
        commanded = validate_pose("info['commanded_pose']", info["commanded_pose"])
        achieved = validate_pose("info['achieved_pose']", info["achieved_pose"])
        nxt = Observation.from_env(obs_next)
        first = self._observations[0]
        if (nxt.image_size, nxt.joint_dim) != (first.image_size, first.joint_dim):
            raise InvalidEpisodeError(
                f"observation has image size {nxt.image_size} and {nxt.joint_dim} joints; "
                f"the episode started with {first.image_size} and {first.joint_dim}"
            )
        # All checks passed: only now change state, so a refused step leaves nothing behind.
        self._actions.append(a)
        self._commanded.append(commanded)
        self._achieved.append(achieved)
        self._observations.append(nxt)
        return len(self._actions) - 1

    def mark_fixed_state(self, step: int | None = None) -> int:
        """Mark an observation as a fixed state (idempotent).

        Args:
            step: observation index in [0, current_step]; None marks the latest observation.

        Returns:
            The marked index.
        """
        self._require_recording("mark_fixed_state")
        index = self.current_step if step is None else step
        (index,) = normalize_fixed_states([index], self.current_step + 1)
        self._fixed.add(index)
        return index

    def unmark_fixed_state(self, step: int) -> None:
        """Remove a fixed-state mark (no error if it was not marked)."""
        self._require_recording("unmark_fixed_state")
        self._fixed.discard(int(step))

    def finish(self, success: bool, *, extra: Mapping[str, Any] | None = None, episode_id: str | None = None) -> Episode:
        """Close the recording and return the episode (not yet stored: pass it to `DatasetStore.add`).

        Args:
            success: whether the task's success predicate held at the end.
            extra: free-form JSON-serialisable notes for the metadata.
            episode_id: id to use; a fresh random one by default.
        """
        self._require_recording("finish")
        if not self._actions:
            raise RecorderStateError("an episode needs at least one step; call add() before finish(), or discard()")
        obs = self._observations
        steps = obs[:-1]
        assert self._seed is not None  # set by start(); internal invariant, not user input
        episode = Episode.build(
            robot=self.robot,
            task=self.task,
            variant=self.variant,
            background=self.background,
            seed=self._seed,
            source=self.source,
            success=success,
            wrist=np.stack([o.wrist for o in steps]),
            exterior=np.stack([o.exterior for o in steps]),
            ee_pose=np.stack([o.ee_pose for o in steps]),
            joint_positions=np.stack([o.joint_positions for o in steps]),
            joint_velocities=np.stack([o.joint_velocities for o in steps]),
            gripper=np.array([o.gripper for o in steps]),
            action=np.stack(self._actions),
            commanded_pose=np.stack(self._commanded),
            achieved_pose=np.stack(self._achieved),
            final=obs[-1],
            fixed_states=self.fixed_states,
            hz=self.hz,
            controller=self.controller,
            extra=extra,
            episode_id=episode_id,
        )
        self._reset_state()
        return episode

    def discard(self) -> None:
        """Drop the recording in progress, if any (safe to call at any time, e.g. in `finally`)."""
        self._reset_state()

