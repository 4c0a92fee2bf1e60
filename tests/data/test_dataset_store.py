"""DatasetStore: round trip, filters, fixed states, consistency checks, concurrency."""

from __future__ import annotations

import os
import shutil
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from dataset_synthetic import assert_episodes_identical, make_episode

from polybot.data import store as store_module
from polybot.data.errors import CorruptEpisodeError, DatasetError, EpisodeNotFoundError, InvalidEpisodeError
from polybot.data.store import ANY, DatasetStore
from polybot.errors import InvalidArgumentError, PolybotError

HERE = Path(__file__).resolve().parent


def test_add_get_round_trip_is_bit_exact(store: DatasetStore, rng: np.random.Generator) -> None:
    ep = make_episode(rng, length=7, size=16, joint_dim=6, fixed_states=(3, 7), extra={"expert": "v1"})
    assert store.add(ep) == ep.id
    back = store.get(ep.id)
    assert_episodes_identical(ep, back)
    assert store.meta(ep.id) == ep.meta
    assert len(store) == 1 and ep.id in store
    assert store.episode_path(ep.id).is_file()
    # and after reopening from disk
    with DatasetStore(store.root, create=False) as again:
        assert_episodes_identical(ep, again.get(ep.id))


def test_add_refuses_duplicates_and_non_episodes(store: DatasetStore, rng: np.random.Generator) -> None:
    ep = make_episode(rng)
    store.add(ep)
    with pytest.raises(DatasetError, match="already"):
        store.add(ep)
    with pytest.raises(InvalidEpisodeError):
        store.add(ep.meta)  # type: ignore[arg-type]
    assert len(store) == 1


def test_unknown_ids_raise_episode_not_found(store: DatasetStore) -> None:
    for call in (store.get, store.meta, store.delete, lambda i: store.set_fixed_states(i, [0]), lambda i: store.metas([i])):
        with pytest.raises(EpisodeNotFoundError, match="nope") as info:
            call("nope")
        assert isinstance(info.value, PolybotError) and isinstance(info.value, KeyError)


def test_open_without_create_refuses_missing_dataset(tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="no dataset"):
        DatasetStore(tmp_path / "absent", create=False)


@pytest.fixture
def populated(store: DatasetStore, rng: np.random.Generator) -> DatasetStore:
    specs = [
        dict(robot="franka", task="pick_place", variant=None, background=0, source="expert", success=True, seed=0),
        dict(robot="franka", task="pick_place", variant="S1", background=1, source="expert", success=False, seed=1),
        dict(robot="widowx", task="pick_place", variant="S1", background=0, source="teleop", success=True, seed=0, joint_dim=6),
        dict(robot="sawyer", task="shelf", variant="S4", background=2, source="expert", success=True, seed=2),
        dict(robot="sawyer", task=None, variant=None, background=0, source="teleop", success=True, seed=3),
    ]
    for spec in specs:
        store.add(make_episode(rng, **spec))
    return store


def _robots_seeds(metas: list) -> list[tuple[str, int]]:
    return [(m.robot, m.seed) for m in metas]


def test_filters(populated: DatasetStore) -> None:
    s = populated
    assert len(s.list()) == 5
    assert _robots_seeds(s.list(robot="franka")) == [("franka", 0), ("franka", 1)]
    assert _robots_seeds(s.list(variant=None)) == [("franka", 0), ("sawyer", 3)]  # None = no variant
    assert len(s.list(variant=ANY)) == 5  # ANY = no filter
    assert _robots_seeds(s.list(variant="S1")) == [("franka", 1), ("widowx", 0)]
    assert _robots_seeds(s.list(variant=["S4", None])) == [("franka", 0), ("sawyer", 2), ("sawyer", 3)]
    assert _robots_seeds(s.list(task=None)) == [("sawyer", 3)]
    assert _robots_seeds(s.list(background=1)) == [("franka", 1)]
    assert _robots_seeds(s.list(source="teleop")) == [("widowx", 0), ("sawyer", 3)]
    assert _robots_seeds(s.list(success=False)) == [("franka", 1)]
    assert _robots_seeds(s.list(robot=("widowx", "sawyer"), success=True, task="pick_place")) == [("widowx", 0)]
    assert s.list(robot=[]) == []
    assert len(s.list(robot=None)) == 5  # robot is never None, so None is "no filter"
    assert s.ids(robot="sawyer") == [m.id for m in s.list(robot="sawyer")]
    for bad in (dict(source="human"), dict(success=1), dict(background="0"), dict(robot=3)):
        with pytest.raises(InvalidArgumentError):
            s.list(**bad)
    with pytest.raises(InvalidArgumentError, match="unknown filter"):
        s.ids(colour="red")


def test_counts_exists_and_missing_seeds(populated: DatasetStore) -> None:
    s = populated
    counts = s.counts()
    assert counts[("franka", "pick_place", None, "expert")] == 1
    assert counts[("franka", "pick_place", "S1", "expert")] == 1
    assert sum(counts.values()) == 5
    assert s.counts(by=["robot"]) == {("franka",): 2, ("sawyer",): 2, ("widowx",): 1}
    assert s.counts(by=["success"], robot="franka") == {(False,): 1, (True,): 1}
    with pytest.raises(InvalidArgumentError):
        s.counts(by=["checksum"])
    assert s.exists("franka", "pick_place", "S1", 1, "expert", 1)
    assert not s.exists("franka", "pick_place", "S1", 1, "expert", 1, success=True)
    assert not s.exists("franka", "pick_place", None, 1, "expert", 1)
    assert len(s.find("sawyer", None, None, 0, "teleop", 3)) == 1
    assert s.missing_seeds("franka", "pick_place", None, 0, "expert", range(3)) == [1, 2]


def test_delete(populated: DatasetStore) -> None:
    victim = populated.list(robot="widowx")[0]
    path = populated.episode_path(victim.id)
    populated.delete(victim.id)
    assert victim.id not in populated and not path.exists()
    assert len(populated) == 4
    with pytest.raises(EpisodeNotFoundError):
        populated.get(victim.id)
    assert populated.verify().ok


def test_fixed_states_live_in_the_catalog(store: DatasetStore, rng: np.random.Generator) -> None:
    ep = make_episode(rng, length=5, fixed_states=(1,))
    store.add(ep)
    before = store.episode_path(ep.id).read_bytes()
    meta = store.set_fixed_states(ep.id, [5, 2, 2, np.int64(0)])
    assert meta.fixed_states == (0, 2, 5)  # 5 = the terminal observation
    assert store.meta(ep.id).fixed_states == (0, 2, 5)
    assert store.get(ep.id).meta.fixed_states == (0, 2, 5)  # get agrees with the catalog
    assert store.list()[0].fixed_states == (0, 2, 5)
    assert store.episode_path(ep.id).read_bytes() == before  # the file is immutable
    assert store.mark_fixed_state(ep.id, 3).fixed_states == (0, 2, 3, 5)
    assert store.unmark_fixed_state(ep.id, 0).fixed_states == (2, 3, 5)
    for bad, match in (([6], "out of range"), ([-1], "out of range"), ([1.0], "integers"), ([True], "integers"), ("12", "sequence")):
        with pytest.raises(InvalidEpisodeError, match=match):
            store.set_fixed_states(ep.id, bad)  # type: ignore[arg-type]
    assert store.meta(ep.id).fixed_states == (2, 3, 5)  # refused updates changed nothing
    assert store.set_fixed_states(ep.id, []).fixed_states == ()
    assert store.verify().ok


def _flip_byte(path: Path, offset: int) -> None:
    data = bytearray(path.read_bytes())
    data[offset] ^= 0xFF
    path.write_bytes(bytes(data))


def test_verify_detects_a_corrupted_file(store: DatasetStore, rng: np.random.Generator) -> None:
    eps = [make_episode(rng) for _ in range(3)]
    for ep in eps:
        store.add(ep)
    assert store.verify().ok
    path = store.episode_path(eps[1].id)
    _flip_byte(path, path.stat().st_size // 3)  # inside compressed member data
    report = store.verify()
    assert not report.ok and [i for i, _ in report.corrupt] == [eps[1].id]
    assert "corrupt" in str(report)
    with pytest.raises(CorruptEpisodeError):
        store.get(eps[1].id)
    store.get(eps[0].id)  # the others are fine


def test_verify_detects_a_checksum_mismatch_in_a_valid_file(store: DatasetStore, rng: np.random.Generator) -> None:
    ep = make_episode(rng)
    store.add(ep)
    path = store.episode_path(ep.id)
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["action"] = arrays["action"].copy()
    arrays["action"][0, 0] = -arrays["action"][0, 0]  # still a valid action: only the checksum knows
    np.savez_compressed(path, **arrays)
    report = store.verify()
    assert [i for i, _ in report.corrupt] == [ep.id]
    assert "checksum" in report.corrupt[0][1]


def test_verify_reports_file_without_row_and_row_without_file(store: DatasetStore, rng: np.random.Generator) -> None:
    a, b, c = (make_episode(rng) for _ in range(3))
    for ep in (a, b, c):
        store.add(ep)
    store.episode_path(b.id).unlink()  # row without file
    with sqlite3.connect(store.catalog_path) as conn:  # file without row, behind the store's back
        conn.execute("DELETE FROM episodes WHERE id = ?", (c.id,))
    report = store.verify()
    assert report.missing_files == (b.id,)
    assert report.orphan_files == (store.episode_path(c.id),)
    assert not report.ok and len(report.problems()) == 2
    # reported, never silently dropped: opening again changes nothing
    with DatasetStore(store.root) as again:
        assert not again.open_report.ok  # the cheap open-time check already sees both
        assert again.open_report.consistency is not None
        assert again.open_report.consistency.missing_files == (b.id,)
        assert again.open_report.consistency.orphan_files == (store.episode_path(c.id),)
        assert again.verify().missing_files == (b.id,)
        assert store.episode_path(c.id).exists()
    assert store.verify(checksums=False).orphan_files == report.orphan_files
    # the repairs are explicit
    assert store.adopt(store.episode_path(c.id)) == c.id
    assert_episodes_identical(store.get(c.id), c)
    store.delete(b.id)  # a row whose file is gone can still be deleted
    assert store.verify().ok


def test_discard_orphan(store: DatasetStore, rng: np.random.Generator) -> None:
    a, b = make_episode(rng), make_episode(rng)
    store.add(a)
    store.add(b)
    with pytest.raises(DatasetError, match="catalogued"):
        store.discard_orphan(store.episode_path(a.id))
    with sqlite3.connect(store.catalog_path) as conn:
        conn.execute("DELETE FROM episodes WHERE id = ?", (b.id,))
    with pytest.raises(DatasetError, match="without a catalog row"):
        store.add(b)  # re-adding over an orphan is refused until it is adopted or discarded
    store.discard_orphan(store.episode_path(b.id))
    assert store.verify().ok
    store.add(b)
    assert store.verify().ok


def test_orphan_temp_files_are_removed_on_open(tmp_path: Path, rng: np.random.Generator) -> None:
    root = tmp_path / "ds"
    with DatasetStore(root) as s:
        s.add(make_episode(rng))
    leftover = root / "episodes" / ".deadbeef.12345.0000.tmp"
    leftover.write_bytes(b"half an episode")
    with DatasetStore(root) as s:
        assert s.open_report.removed_temp_files == (leftover,)
        assert s.open_report.ok
        assert not leftover.exists()
        assert s.verify().ok and len(s) == 1


def test_temp_file_of_a_live_writer_is_kept(tmp_path: Path) -> None:
    import fcntl

    root = tmp_path / "ds"
    DatasetStore(root).close()
    live = root / "episodes" / ".live.1.0000.tmp"
    stale = root / "episodes" / ".stale.2.0000.tmp"
    live.write_bytes(b"being written")
    stale.write_bytes(b"abandoned long ago")
    old = time.time() - 2 * store_module.STALE_TEMP_AGE_S
    os.utime(stale, (old, old))
    os.utime(live, (old, old))
    writers = os.open(root / ".writers.lock", os.O_RDWR | os.O_CREAT)
    held = os.open(live, os.O_RDONLY)
    try:
        fcntl.flock(writers, fcntl.LOCK_SH)  # a writer is alive ...
        fcntl.flock(held, fcntl.LOCK_EX)  # ... and owns `live`
        with DatasetStore(root) as s:
            assert s.open_report.temp_files_in_use == (live,)
            assert s.open_report.removed_temp_files == (stale,)
        assert live.exists() and not stale.exists()
    finally:
        os.close(held)
        os.close(writers)


def test_threads_share_one_store(store: DatasetStore) -> None:
    errors: list[BaseException] = []

    def work(k: int) -> None:
        try:
            r = np.random.default_rng(k)
            for i in range(3):
                store.add(make_episode(r, seed=10 * k + i))
                store.list(robot="franka")
        except Exception as exc:  # pragma: no cover - reported below
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert sorted(m.seed for m in store.list()) == sorted(10 * k + i for k in range(4) for i in range(3))
    assert store.verify().ok


_WRITER = """
import sys
import numpy as np
sys.path.insert(0, {here!r})
from dataset_synthetic import make_episode
from polybot.data.store import DatasetStore
k = int(sys.argv[1])
rng = np.random.default_rng(k)
with DatasetStore({root!r}) as s:
    for i in range(4):
        s.add(make_episode(rng, seed=100 * k + i, robot="widowx", joint_dim=6))
"""


def test_processes_add_concurrently(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    script = _WRITER.format(here=str(HERE), root=str(root))
    procs = [subprocess.Popen([sys.executable, "-c", script, str(k)]) for k in range(3)]
    assert [p.wait(timeout=60) for p in procs] == [0, 0, 0]
    with DatasetStore(root) as s:
        assert sorted(m.seed for m in s.list()) == sorted(100 * k + i for k in range(3) for i in range(4))
        assert s.verify().ok


def test_store_survives_being_copied(tmp_path: Path, rng: np.random.Generator) -> None:
    # A dataset folder is self-contained: copying it (e.g. to another machine) keeps it valid.
    with DatasetStore(tmp_path / "a") as s:
        ep = make_episode(rng)
        s.add(ep)
    shutil.copytree(tmp_path / "a", tmp_path / "b")
    with DatasetStore(tmp_path / "b", create=False) as s:
        assert s.verify().ok
        assert_episodes_identical(s.get(ep.id), ep)
