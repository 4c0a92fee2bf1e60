"""The dataset store: an SQLite catalog plus one file per episode.

Layout under `root`::

    catalog.sqlite            the catalog (WAL mode); its rows ARE the committed episodes
    episodes/<id>.npz         one compressed npz per episode, immutable once written
    episodes/.<id>.<pid>.<random>.tmp   an episode being written (never read as an episode)
    .writers.lock             shared-locked by every writer while it adds an episode

**File format.** `np.savez_compressed`, keys = `ARRAY_KEYS` (see `polybot.data.episode`) plus
`meta_json` (the metadata at write time, UTF-8 JSON as uint8) and `format_version`. Why npz:
it needs nothing beyond numpy; members load lazily one key at a time, so a loader that wants
only the wrist camera never inflates the exterior images; the zip container has a CRC per
member, so a damaged file fails loudly instead of loading garbage; deflate shrinks rendered
64×64 frames several-fold; and one self-contained file per episode is what makes the
write-to-temp-then-rename protocol atomic. HDF5 would add a dependency and a file format that is
not safe to kill mid-write; parquet suits tables, not image tensors.

**Where fixed states live.** In the catalog, authoritatively. `set_fixed_states` and friends
update the catalog row only; `get` builds the episode's metadata from the catalog, so what it
returns always agrees with `meta`/`list`. The copy inside the file's `meta_json` is a snapshot
from recording time, used only to `adopt` a file that lost its row. The checksum covers the
arrays alone, so editing fixed states never invalidates it.

**Atomic writes.** `add` writes the npz to a temp file in `episodes/`, flushes and fsyncs it,
gives it its final name (a hard link, so an existing file is never clobbered; `os.replace` where
the file system has no hard links), fsyncs the directory, and only then inserts the catalog
row in a transaction. A crash at any point leaves either nothing, a temp file (deleted on the
next open), or a complete, checksum-valid file without a row (reported by `verify` as an orphan;
`adopt` registers it, `discard_orphan` removes it) — never a row without its file, and never a
half-written file under an episode name. `delete` removes the row first and the file second
for the same reason.

**Concurrency.** Many processes may add at once: SQLite serialises the catalog transactions
(busy timeout), the files have unique names. Temp files of live writers are protected by file
locks (`flock`): every writer holds `.writers.lock` shared while it adds, and an exclusive lock
on its own temp file; opening the store deletes temp files only when it can prove their writer
is gone. One `DatasetStore` object may be shared by threads; do not share one across `fork`.
"""

from __future__ import annotations

import builtins
import contextlib
import json
import os
import secrets
import sqlite3
import threading
import time
import zipfile
import zlib
from collections.abc import Callable, Collection, Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np

from polybot.atomic import fsync_dir
from polybot.data.episode import ARRAY_KEYS, SOURCES, Episode, EpisodeMeta, normalize_fixed_states
from polybot.data.errors import CorruptEpisodeError, DatasetError, EpisodeNotFoundError, InvalidEpisodeError
from polybot.errors import InvalidArgumentError

try:  # POSIX file locks protect live writers' temp files; without them we fall back to age.
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

FORMAT_VERSION: Final = 1
SCHEMA_VERSION: Final = 1
CATALOG_NAME: Final = "catalog.sqlite"
EPISODES_DIR: Final = "episodes"
WRITERS_LOCK_NAME: Final = ".writers.lock"
EPISODE_SUFFIX: Final = ".npz"
TEMP_SUFFIX: Final = ".tmp"
# A temp file whose writer may still be alive is only deleted once it is this old: a live writer
# holds its lock within microseconds of creating the file, so this is a generous bound.
STALE_TEMP_AGE_S: Final = 600.0
_INT64_RANGE = (-(2**63), 2**63 - 1)


class _AnyValue:
    """Type of `ANY`: the "no filter" value, distinct from None (which means "is None")."""

    _instance: _AnyValue | None = None

    def __new__(cls) -> _AnyValue:
        if cls._instance is None:
            cls._instance = super().__new__(cls)
        return cls._instance

    def __repr__(self) -> str:
        return "ANY"

    def __reduce__(self) -> str:  # pickles (e.g. to worker processes) as the same singleton
        return "ANY"


ANY: Final = _AnyValue()
"""Filter value meaning "any value". For `task`/`variant`, None instead means "no task/variant"."""

FilterValue = Any  # ANY, None, a single value, or a collection of values


_SCHEMA = """
CREATE TABLE IF NOT EXISTS episodes (
    id           TEXT PRIMARY KEY,
    robot        TEXT NOT NULL,
    task         TEXT,
    variant      TEXT,
    background   INTEGER NOT NULL,
    seed         INTEGER NOT NULL,
    source       TEXT NOT NULL,
    success      INTEGER NOT NULL,
    fixed_states TEXT NOT NULL,   -- JSON list of observation indices (authoritative)
    length       INTEGER NOT NULL,
    created      TEXT NOT NULL,
    checksum     TEXT NOT NULL,
    image_size   INTEGER NOT NULL,
    joint_dim    INTEGER NOT NULL,
    hz           REAL,
    controller   TEXT,
    extra        TEXT NOT NULL    -- JSON object
);
CREATE INDEX IF NOT EXISTS episodes_by_key ON episodes (robot, task, variant, background, source, seed);
"""
_COLUMNS = (
    "id", "robot", "task", "variant", "background", "seed", "source", "success", "fixed_states",
    "length", "created", "checksum", "image_size", "joint_dim", "hz", "controller", "extra",
)
GROUPABLE_COLUMNS: Final = ("robot", "task", "variant", "background", "source", "success", "seed")


# -- reports ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class VerifyReport:
    """Result of `DatasetStore.verify`: every inconsistency between catalog and files.

    Attributes:
        checked: catalog rows examined.
        missing_files: ids of catalog rows whose episode file does not exist.
        corrupt: (id, reason) for rows whose file is unreadable, or fails validation/checksum.
        orphan_files: episode files that no catalog row refers to (complete writes whose row was
            never committed, or deletes interrupted after the row went). See `adopt`.
        temp_files: temp files present (normal while another process is writing).
        checksums_verified: whether file contents were hashed (False: existence checked only).
    """

    checked: int
    missing_files: tuple[str, ...] = ()
    corrupt: tuple[tuple[str, str], ...] = ()
    orphan_files: tuple[Path, ...] = ()
    temp_files: tuple[Path, ...] = ()
    checksums_verified: bool = True

    @property
    def ok(self) -> bool:
        """True when every row has a valid file and every file has a row."""
        return not (self.missing_files or self.corrupt or self.orphan_files)

    def problems(self) -> list[str]:
        """One human-readable line per problem."""
        lines = [f"catalog row {i} has no episode file" for i in self.missing_files]
        lines += [f"episode {i} is corrupt: {why}" for i, why in self.corrupt]
        lines += [f"episode file {p} has no catalog row" for p in self.orphan_files]
        return lines

    def __str__(self) -> str:
        head = f"checked {self.checked} episodes" + ("" if self.checksums_verified else " (existence only)")
        if self.ok:
            return f"{head}: ok"
        return "\n".join([f"{head}: {len(self.problems())} problems", *("  " + p for p in self.problems())])


@dataclass(frozen=True)
class OpenReport:
    """What opening the store found and did.

    Attributes:
        removed_temp_files: temp files of dead writers, deleted.
        temp_files_in_use: temp files that may belong to a live writer, left alone.
        consistency: existence-only `verify(checksums=False)` taken at open (rows without
            files, files without rows), or None if the store was opened with `check=False`.
    """

    removed_temp_files: tuple[Path, ...] = ()
    temp_files_in_use: tuple[Path, ...] = ()
    consistency: VerifyReport | None = None

    @property
    def ok(self) -> bool:
        """False when the open-time check found rows without files or files without rows."""
        return self.consistency is None or self.consistency.ok


# -- helpers ------------------------------------------------------------------------------------
def _is_collection(value: Any) -> bool:
    return isinstance(value, Collection) and not isinstance(value, (str, bytes, Mapping))


def _row_to_meta(row: sqlite3.Row) -> EpisodeMeta:
    return EpisodeMeta(
        id=row["id"],
        robot=row["robot"],
        task=row["task"],
        variant=row["variant"],
        background=row["background"],
        seed=row["seed"],
        source=row["source"],
        success=bool(row["success"]),
        fixed_states=tuple(json.loads(row["fixed_states"])),
        length=row["length"],
        created=row["created"],
        checksum=row["checksum"],
        image_size=row["image_size"],
        joint_dim=row["joint_dim"],
        hz=row["hz"],
        controller=row["controller"],
        extra=json.loads(row["extra"]),
    )


def _meta_to_row(meta: EpisodeMeta) -> tuple[Any, ...]:
    d = meta.to_dict()
    d["success"] = int(meta.success)
    d["fixed_states"] = json.dumps(list(meta.fixed_states))
    d["extra"] = json.dumps(dict(meta.extra), sort_keys=True)
    return tuple(d[c] for c in _COLUMNS)


def read_episode_file(path: Path, keys: Iterable[str] | None = None) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Arrays and embedded metadata dict of one episode file (no validation, no checksum).

    Args:
        path: the npz file.
        keys: which ARRAY_KEYS to read; all by default. Unread members are never inflated.

    Raises:
        CorruptEpisodeError: the file cannot be read or lacks a requested key.
    """
    wanted = tuple(ARRAY_KEYS if keys is None else keys)
    try:
        with np.load(path, allow_pickle=False) as npz:
            members = set(npz.files)
            missing = [k for k in (*wanted, "meta_json") if k not in members]
            if missing:
                raise CorruptEpisodeError(f"episode file {path} lacks arrays {missing}")
            arrays = {k: npz[k] for k in wanted}
            meta = json.loads(npz["meta_json"].tobytes().decode("utf-8"))
    except CorruptEpisodeError:
        raise
    except FileNotFoundError:
        raise CorruptEpisodeError(f"episode file {path} does not exist") from None
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile, zlib.error, UnicodeDecodeError) as exc:
        raise CorruptEpisodeError(f"episode file {path} cannot be read: {type(exc).__name__}: {exc}") from None
    if not isinstance(meta, dict):
        raise CorruptEpisodeError(f"episode file {path} has malformed metadata")
    return arrays, meta


# -- the store ----------------------------------------------------------------------------------
class DatasetStore:
    """A catalog of episodes on disk (see the module docstring for layout and guarantees).

    Args:
        root: dataset folder; created (with parents) unless `create` is False.
        create: make the folder and catalog if they do not exist.
        busy_timeout_s: how long a catalog write waits for other processes' transactions.
        check: run an existence-only consistency check at open (a directory listing and one
            stat per row; no file is read) and put it in `open_report.consistency`.

    Attributes:
        root: the dataset folder.
        open_report: what opening found and did (see `OpenReport`).

    Raises:
        DatasetError: `root` does not hold a dataset and `create` is False, or the catalog has
            a schema version this code does not know.
    """

    def __init__(self, root: Path | str, *, create: bool = True, busy_timeout_s: float = 60.0, check: bool = True) -> None:
        self.root = Path(root)
        self.catalog_path = self.root / CATALOG_NAME
        self.episodes_dir = self.root / EPISODES_DIR
        if not self.catalog_path.exists() and not create:
            raise DatasetError(f"no dataset at {self.root} (no {CATALOG_NAME}); open it with create=True to make one")
        self.episodes_dir.mkdir(parents=True, exist_ok=True)
        self._lock = threading.RLock()
        self._conn = sqlite3.connect(
            self.catalog_path, timeout=busy_timeout_s, isolation_level=None, check_same_thread=False
        )
        self._conn.row_factory = sqlite3.Row
        try:
            self._conn.execute(f"PRAGMA busy_timeout = {int(busy_timeout_s * 1000)}")
            self._conn.execute("PRAGMA journal_mode = WAL")  # readers never block the writer
            # FULL: a commit is on disk before add() returns. The file and its name were fsynced
            # before the commit, so not even a power cut leaves a row whose file is lost.
            self._conn.execute("PRAGMA synchronous = FULL")
            self._init_schema()
        except BaseException:
            self._conn.close()
            raise
        removed, in_use = self._clean_temp_files()
        self.open_report = OpenReport(removed, in_use, self.verify(checksums=False) if check else None)

    # -- lifecycle ------------------------------------------------------------------------------
    def _init_schema(self) -> None:
        with self._write_txn() as conn:
            version = conn.execute("PRAGMA user_version").fetchone()[0]
            if version == 0:
                for statement in filter(str.strip, _SCHEMA.split(";")):
                    conn.execute(statement)
                conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
            elif version != SCHEMA_VERSION:
                raise DatasetError(
                    f"catalog {self.catalog_path} has schema version {version}; this code reads version {SCHEMA_VERSION}"
                )

    def close(self) -> None:
        """Close the catalog connection (the store is unusable afterwards)."""
        with self._lock:
            self._conn.close()

    def __enter__(self) -> DatasetStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"DatasetStore({str(self.root)!r})"

    # -- transactions and locks -----------------------------------------------------------------
    @contextlib.contextmanager
    def _write_txn(self) -> Iterator[sqlite3.Connection]:
        """A write transaction, taken up front (BEGIN IMMEDIATE) so read-modify-write is safe."""
        with self._lock:
            self._conn.execute("BEGIN IMMEDIATE")
            try:
                yield self._conn
            except BaseException:
                self._conn.execute("ROLLBACK")
                raise
            else:
                self._conn.execute("COMMIT")

    def _query(self, sql: str, params: Iterable[Any] = ()) -> list[sqlite3.Row]:
        with self._lock:
            return self._conn.execute(sql, tuple(params)).fetchall()

    @contextlib.contextmanager
    def _writer_presence(self) -> Iterator[None]:
        """Hold `.writers.lock` shared: tells openers a live writer may own temp files."""
        if fcntl is None:  # pragma: no cover
            yield
            return
        fd = os.open(self.root / WRITERS_LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_SH)
            yield
        finally:
            os.close(fd)  # closing releases the lock (and the kernel releases it if we die)

    def _clean_temp_files(self) -> tuple[tuple[Path, ...], tuple[Path, ...]]:
        """Delete temp files whose writer is provably gone; returns (removed, left in use)."""
        temps = self._temp_files()
        if not temps:
            return (), ()
        removed: list[Path] = []
        in_use: list[Path] = []
        no_live_writer = False
        lock_fd: int | None = None
        if fcntl is not None:
            lock_fd = os.open(self.root / WRITERS_LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(lock_fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                no_live_writer = True  # every writer holds it shared while it works: none is alive
            except BlockingIOError:
                pass
        try:
            now = time.time()
            for path in temps:
                if no_live_writer or self._temp_abandoned(path, now):
                    with contextlib.suppress(FileNotFoundError):
                        path.unlink()
                    removed.append(path)
                else:
                    in_use.append(path)
            if removed:
                fsync_dir(self.episodes_dir)
        finally:
            if lock_fd is not None:
                os.close(lock_fd)
        return tuple(removed), tuple(in_use)

    @staticmethod
    def _temp_abandoned(path: Path, now: float) -> bool:
        """True if no process holds the temp file's lock and it is older than STALE_TEMP_AGE_S."""
        try:
            age = now - path.stat().st_mtime
        except FileNotFoundError:
            return False
        if age < STALE_TEMP_AGE_S:
            return False
        if fcntl is None:  # pragma: no cover
            return True
        try:
            fd = os.open(path, os.O_RDONLY)
        except FileNotFoundError:
            return False
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return True
        except BlockingIOError:
            return False
        finally:
            os.close(fd)

    # -- paths ----------------------------------------------------------------------------------
    def episode_path(self, episode_id: str) -> Path:
        """Where an episode's file lives (whether or not it exists)."""
        return self.episodes_dir / f"{episode_id}{EPISODE_SUFFIX}"

    def _temp_files(self) -> list[Path]:
        return sorted(p for p in self.episodes_dir.iterdir() if p.name.startswith(".") and p.name.endswith(TEMP_SUFFIX))

    def _episode_files(self) -> list[Path]:
        return sorted(
            p for p in self.episodes_dir.iterdir() if not p.name.startswith(".") and p.name.endswith(EPISODE_SUFFIX)
        )

    # -- writing --------------------------------------------------------------------------------
    def add(self, episode: Episode) -> str:
        """Store an episode atomically and return its id.

        Raises:
            InvalidEpisodeError: not an `Episode`, or its seed does not fit 64 bits.
            DatasetError: an episode (or an orphan file) with this id already exists.
        """
        if not isinstance(episode, Episode):
            raise InvalidEpisodeError(f"add() takes an Episode; got {type(episode).__name__}")
        meta = episode.meta
        if not _INT64_RANGE[0] <= meta.seed <= _INT64_RANGE[1]:
            raise InvalidEpisodeError(f"seed must fit a signed 64-bit integer; got {meta.seed}")
        if self._query("SELECT 1 FROM episodes WHERE id = ?", (meta.id,)):
            raise DatasetError(f"episode {meta.id} is already in the dataset at {self.root}")
        final_path = self.episode_path(meta.id)
        if final_path.exists():
            raise DatasetError(
                f"{final_path} exists without a catalog row; adopt() or discard_orphan() it before re-adding {meta.id}"
            )
        with self._writer_presence():
            self._write_file(episode, final_path)
            _hook("before_row_commit")
            try:
                with self._write_txn() as conn:
                    conn.execute(
                        f"INSERT INTO episodes ({', '.join(_COLUMNS)}) VALUES ({', '.join('?' * len(_COLUMNS))})",
                        _meta_to_row(meta),
                    )
            except BaseException:
                # If the row did not commit the file is ours alone: remove it rather than orphan it.
                # (Checked, because an interrupt can arrive just after a successful COMMIT.)
                with contextlib.suppress(Exception):
                    if meta.id not in self:
                        final_path.unlink()
                raise
        return meta.id

    def _write_file(self, episode: Episode, final_path: Path) -> None:
        """Write the episode npz under a temp name, fsync, then give it its final name."""
        tmp_path = self.episodes_dir / f".{episode.id}.{os.getpid()}.{secrets.token_hex(4)}{TEMP_SUFFIX}"
        fd = os.open(tmp_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        try:
            if fcntl is not None:
                fcntl.flock(fd, fcntl.LOCK_EX)  # marks the temp file as owned by a live writer
            meta_bytes = json.dumps(episode.meta.to_dict(), sort_keys=True).encode("utf-8")
            with os.fdopen(fd, "wb", closefd=False) as f:
                np.savez_compressed(
                    f,
                    **episode.arrays(),  # type: ignore[arg-type]  # (numpy's stub types **kwds narrowly)
                    meta_json=np.frombuffer(meta_bytes, dtype=np.uint8),
                    format_version=np.array(FORMAT_VERSION),
                )
                f.flush()
                _hook("temp_written")
                os.fsync(f.fileno())
            _hook("temp_synced")
            try:
                os.link(tmp_path, final_path)  # fails if the name exists: never clobbers an episode
            except FileExistsError:
                raise DatasetError(f"{final_path} appeared while writing; refusing to overwrite it") from None
            except OSError:  # pragma: no cover - file systems without hard links
                if final_path.exists():
                    raise DatasetError(f"{final_path} appeared while writing; refusing to overwrite it") from None
                os.replace(tmp_path, final_path)
            _hook("linked")
            with contextlib.suppress(FileNotFoundError):
                tmp_path.unlink()
            fsync_dir(self.episodes_dir)  # the final name must be durable before its row commits
        except BaseException:
            with contextlib.suppress(OSError):
                tmp_path.unlink()
            raise
        finally:
            os.close(fd)

    def delete(self, episode_id: str) -> None:
        """Remove an episode: its catalog row, then its file.

        Raises:
            EpisodeNotFoundError: no such id.
        """
        with self._write_txn() as conn:
            if conn.execute("DELETE FROM episodes WHERE id = ?", (episode_id,)).rowcount == 0:
                raise EpisodeNotFoundError(episode_id, self.root)
        with contextlib.suppress(FileNotFoundError):
            self.episode_path(episode_id).unlink()
        fsync_dir(self.episodes_dir)

    def set_fixed_states(self, episode_id: str, indices: Iterable[int]) -> EpisodeMeta:
        """Replace an episode's fixed states (observation indices in [0, length]).

        Returns:
            The updated metadata.

        Raises:
            EpisodeNotFoundError: no such id.
            InvalidEpisodeError: an index is not an integer or out of range.
        """
        return self._update_fixed_states(episode_id, lambda _old, n: normalize_fixed_states(indices, n))

    def mark_fixed_state(self, episode_id: str, index: int) -> EpisodeMeta:
        """Add one fixed state (atomic read-modify-write; idempotent)."""
        return self._update_fixed_states(episode_id, lambda old, n: normalize_fixed_states([*old, index], n))

    def unmark_fixed_state(self, episode_id: str, index: int) -> EpisodeMeta:
        """Remove one fixed state (no error if it was not marked)."""
        return self._update_fixed_states(episode_id, lambda old, n: tuple(i for i in old if i != index))

    def _update_fixed_states(
        self, episode_id: str, change: Callable[[tuple[int, ...], int], tuple[int, ...]]
    ) -> EpisodeMeta:
        """Apply `change(old_fixed_states, num_observations)` inside one write transaction."""
        with self._write_txn() as conn:
            row = conn.execute("SELECT * FROM episodes WHERE id = ?", (episode_id,)).fetchone()
            if row is None:
                raise EpisodeNotFoundError(episode_id, self.root)
            old = tuple(json.loads(row["fixed_states"]))
            new = change(old, int(row["length"]) + 1)
            conn.execute("UPDATE episodes SET fixed_states = ? WHERE id = ?", (json.dumps(list(new)), episode_id))
            row = conn.execute("SELECT * FROM episodes WHERE id = ?", (episode_id,)).fetchone()
        return _row_to_meta(row)

    # -- reading --------------------------------------------------------------------------------
    def meta(self, episode_id: str) -> EpisodeMeta:
        """The catalog's metadata for an episode.

        Raises:
            EpisodeNotFoundError: no such id.
        """
        rows = self._query("SELECT * FROM episodes WHERE id = ?", (episode_id,))
        if not rows:
            raise EpisodeNotFoundError(episode_id, self.root)
        return _row_to_meta(rows[0])

    def metas(self, episode_ids: Iterable[str]) -> list[EpisodeMeta]:
        """The catalog's metadata for several episodes, in the order given.

        Raises:
            EpisodeNotFoundError: for the first id the catalog does not hold.
        """
        wanted = list(episode_ids)
        found: dict[str, EpisodeMeta] = {}
        for start in range(0, len(wanted), 500):  # stay under SQLite's bound-parameter limit
            chunk = wanted[start : start + 500]
            rows = self._query(f"SELECT * FROM episodes WHERE id IN ({', '.join('?' * len(chunk))})", chunk)
            found.update((r["id"], _row_to_meta(r)) for r in rows)
        for episode_id in wanted:
            if episode_id not in found:
                raise EpisodeNotFoundError(episode_id, self.root)
        return [found[i] for i in wanted]

    def get(self, episode_id: str) -> Episode:
        """Load an episode, validated and checksum-verified, with the catalog's fixed states.

        Raises:
            EpisodeNotFoundError: no such id.
            CorruptEpisodeError: the file is missing, unreadable or fails its checksum.
        """
        meta = self.meta(episode_id)
        path = self.episode_path(episode_id)
        arrays, file_meta = read_episode_file(path)
        if file_meta.get("id") != episode_id:
            raise CorruptEpisodeError(f"{path} holds episode {file_meta.get('id')!r}, not {episode_id!r}")
        try:
            return Episode.from_arrays(meta, arrays)
        except InvalidEpisodeError as exc:
            raise CorruptEpisodeError(f"episode file {path} fails validation: {exc}") from None

    def read_arrays(self, episode_id: str, keys: Iterable[str]) -> dict[str, np.ndarray]:
        """Some arrays of a stored episode, read without validation (fast path for loaders).

        Raises:
            CorruptEpisodeError: the file is missing or unreadable.
        """
        unknown = [k for k in keys if k not in ARRAY_KEYS]
        if unknown:
            raise InvalidArgumentError(f"unknown episode arrays {unknown}; valid: {list(ARRAY_KEYS)}")
        arrays, _ = read_episode_file(self.episode_path(episode_id), keys)
        return arrays

    def list(
        self,
        robot: FilterValue = ANY,
        task: FilterValue = ANY,
        variant: FilterValue = ANY,
        background: FilterValue = ANY,
        source: FilterValue = ANY,
        success: FilterValue = ANY,
        seed: FilterValue = ANY,
    ) -> builtins.list[EpisodeMeta]:
        """Metadata of the episodes matching every filter, in the order they were added.

        Each filter is `ANY` (the default: no filter), a value, or a collection of values
        (matches any of them). For `task` and `variant`, None means "has no task/variant";
        the other fields are never None, so None there means no filter (handy for CLI options).
        """
        where, params = _where(robot=robot, task=task, variant=variant, background=background, source=source, success=success, seed=seed)
        return [_row_to_meta(r) for r in self._query(f"SELECT * FROM episodes{where} ORDER BY rowid", params)]

    def ids(self, **filters: FilterValue) -> builtins.list[str]:
        """Ids of the episodes matching `filters` (see `list`), in the order they were added."""
        where, params = _where(**filters)
        return [r["id"] for r in self._query(f"SELECT id FROM episodes{where} ORDER BY rowid", params)]

    def find(self, robot: str, task: str | None, variant: str | None, background: int, source: str, seed: int) -> builtins.list[EpisodeMeta]:
        """Episodes recorded with exactly this robot, task, variant, background, source and seed."""
        return self.list(robot=robot, task=task, variant=variant, background=background, source=source, seed=seed)

    def exists(
        self, robot: str, task: str | None, variant: str | None, background: int, source: str, seed: int, *, success: FilterValue = ANY
    ) -> bool:
        """Whether such an episode is committed (for resumable collection; `success=True` to
        count only successful ones)."""
        where, params = _where(robot=robot, task=task, variant=variant, background=background, source=source, seed=seed, success=success)
        return bool(self._query(f"SELECT 1 FROM episodes{where} LIMIT 1", params))

    def missing_seeds(
        self, robot: str, task: str | None, variant: str | None, background: int, source: str, seeds: Iterable[int], *, success: FilterValue = ANY
    ) -> builtins.list[int]:
        """The seeds (in the given order) with no committed episode: what a resumed collection still has to do."""
        where, params = _where(robot=robot, task=task, variant=variant, background=background, source=source, success=success)
        have = {r["seed"] for r in self._query(f"SELECT DISTINCT seed FROM episodes{where}", params)}
        return [s for s in seeds if s not in have]

    def counts(self, by: Iterable[str] = ("robot", "task", "variant", "source"), **filters: FilterValue) -> dict[tuple[Any, ...], int]:
        """Number of episodes per combination of the `by` columns (only combinations present).

        Args:
            by: columns from GROUPABLE_COLUMNS; default robot × task × variant × source.
            filters: as in `list`.
        """
        by = tuple(by)
        bad = [c for c in by if c not in GROUPABLE_COLUMNS]
        if bad or not by:
            raise InvalidArgumentError(f"counts(by=...) takes columns from {list(GROUPABLE_COLUMNS)}; got {list(by)}")
        where, params = _where(**filters)
        cols = ", ".join(by)
        rows = self._query(f"SELECT {cols}, COUNT(*) AS n FROM episodes{where} GROUP BY {cols} ORDER BY {cols}", params)
        return {tuple(bool(r[c]) if c == "success" else r[c] for c in by): int(r["n"]) for r in rows}

    def __len__(self) -> int:
        return int(self._query("SELECT COUNT(*) FROM episodes")[0][0])

    def __contains__(self, episode_id: object) -> bool:
        return bool(self._query("SELECT 1 FROM episodes WHERE id = ?", (episode_id,)))

    # -- consistency ----------------------------------------------------------------------------
    def verify(self, *, checksums: bool = True) -> VerifyReport:
        """Check catalog and files against each other; report, never repair.

        Args:
            checksums: also read every file and check it against its row (validation and
                SHA-256); False checks only that the files exist.

        While other processes write, an episode in flight may show as an orphan file for a moment.
        """
        files = {p.name[: -len(EPISODE_SUFFIX)]: p for p in self._episode_files()}
        temps = tuple(self._temp_files())
        rows = self._query("SELECT * FROM episodes ORDER BY rowid")
        missing: list[str] = []
        corrupt: list[tuple[str, str]] = []
        for row in rows:
            episode_id = row["id"]
            path = self.episode_path(episode_id)
            if not path.exists():
                missing.append(episode_id)
                continue
            if checksums:
                try:
                    self.get(episode_id)
                except CorruptEpisodeError as exc:
                    corrupt.append((episode_id, str(exc)))
                except EpisodeNotFoundError:
                    pass  # deleted meanwhile
        # Re-check candidates so that a concurrent add or delete is not reported as a problem.
        known = {r["id"] for r in self._query("SELECT id FROM episodes")}
        missing = [i for i in missing if i in known and not self.episode_path(i).exists()]
        orphans = tuple(p for i, p in sorted(files.items()) if i not in known and p.exists())
        return VerifyReport(
            checked=len(rows),
            missing_files=tuple(missing),
            corrupt=tuple(corrupt),
            orphan_files=orphans,
            temp_files=temps,
            checksums_verified=checksums,
        )

    check = verify  # the name the console uses

    def adopt(self, path: Path | str) -> str:
        """Register an orphan episode file (one `verify` reported) from its embedded metadata.

        The file must lie in this store's `episodes/` folder under its own id and pass its
        checksum. Returns the id.
        """
        path = Path(path)
        if path.parent.resolve() != self.episodes_dir.resolve() or not path.name.endswith(EPISODE_SUFFIX):
            raise InvalidArgumentError(f"adopt() takes an episode file inside {self.episodes_dir}; got {path}")
        arrays, file_meta = read_episode_file(path)
        try:
            meta = EpisodeMeta.from_dict(file_meta)
            Episode.from_arrays(meta, arrays)
        except InvalidEpisodeError as exc:
            raise CorruptEpisodeError(f"{path} cannot be adopted: {exc}") from None
        if path.name != f"{meta.id}{EPISODE_SUFFIX}":
            raise CorruptEpisodeError(f"{path} holds episode {meta.id}; its name should be {meta.id}{EPISODE_SUFFIX}")
        with self._write_txn() as conn:
            if conn.execute("SELECT 1 FROM episodes WHERE id = ?", (meta.id,)).fetchone():
                raise DatasetError(f"episode {meta.id} already has a catalog row; nothing to adopt")
            conn.execute(
                f"INSERT INTO episodes ({', '.join(_COLUMNS)}) VALUES ({', '.join('?' * len(_COLUMNS))})",
                _meta_to_row(meta),
            )
        return meta.id

    def discard_orphan(self, path: Path | str) -> None:
        """Delete an episode file that has no catalog row (refuses files that do have one)."""
        path = Path(path)
        if path.parent.resolve() != self.episodes_dir.resolve() or not path.name.endswith(EPISODE_SUFFIX):
            raise InvalidArgumentError(f"discard_orphan() takes an episode file inside {self.episodes_dir}; got {path}")
        episode_id = path.name[: -len(EPISODE_SUFFIX)]
        with self._write_txn() as conn:  # holding the write lock: no add can commit this id meanwhile
            if conn.execute("SELECT 1 FROM episodes WHERE id = ?", (episode_id,)).fetchone():
                raise DatasetError(f"{path} belongs to catalogued episode {episode_id}; use delete() to remove it")
            path.unlink()
        fsync_dir(self.episodes_dir)


def _where(**filters: FilterValue) -> tuple[str, list[Any]]:
    """SQL WHERE clause and parameters for `DatasetStore.list`-style filters."""
    clauses: list[str] = []
    params: list[Any] = []
    for column, value in filters.items():
        if column not in GROUPABLE_COLUMNS:
            raise InvalidArgumentError(f"unknown filter {column!r}; valid filters: {list(GROUPABLE_COLUMNS)}")
        if value is ANY:
            continue
        nullable = column in ("task", "variant")
        if value is None and not nullable:
            continue  # never-null columns: None can only mean "no filter"
        values = list(value) if _is_collection(value) else [value]
        for v in values:
            _check_filter_value(column, v)
        non_null = [int(v) if column == "success" else v for v in values if v is not None]
        parts = []
        if non_null:
            parts.append(f"{column} IN ({', '.join('?' * len(non_null))})")
            params.extend(non_null)
        if nullable and any(v is None for v in values):
            parts.append(f"{column} IS NULL")
        clauses.append("(" + " OR ".join(parts) + ")" if parts else "0")  # empty collection: nothing matches
    return (" WHERE " + " AND ".join(clauses)) if clauses else "", params


def _check_filter_value(column: str, value: Any) -> None:
    if value is None:
        if column not in ("task", "variant"):
            raise InvalidArgumentError(f"filter {column} cannot contain None; its values are never None")
        return
    if column in ("robot", "task", "variant", "source"):
        if not isinstance(value, str):
            raise InvalidArgumentError(f"filter {column} takes strings; got {value!r}")
        if column == "source" and value not in SOURCES:
            raise InvalidArgumentError(f"source must be one of {list(SOURCES)}; got {value!r}")
    elif column == "success":
        if not isinstance(value, (bool, np.bool_)):
            raise InvalidArgumentError(f"filter success takes True or False; got {value!r}")
    elif isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise InvalidArgumentError(f"filter {column} takes integers; got {value!r}")


# -- fault injection (tests only) ----------------------------------------------------------------
_CRASH_STAGE_ENV = "POLYBOT_DATA_CRASH_AT"


def _hook(stage: str) -> None:
    """Die abruptly at a named write stage when a test asks for it via POLYBOT_DATA_CRASH_AT.

    Lets tests prove the crash guarantees at each stage deterministically, not only by luck
    of random kills. Costs one environment lookup per stage otherwise.
    """
    if os.environ.get(_CRASH_STAGE_ENV) == stage:
        os.kill(os.getpid(), 9)  # SIGKILL: no cleanup handlers run, like a real crash
