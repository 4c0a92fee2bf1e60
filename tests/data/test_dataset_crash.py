"""Crash safety: a writer killed at any moment never leaves a visible half episode.

Two ways to kill: deterministically at each named stage of `DatasetStore.add` (via the
store's fault-injection hook), and SIGKILL at random moments of a writing loop.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from polybot.data.store import DatasetStore

HERE = Path(__file__).resolve().parent

_LOOP_WRITER = """
import sys
import numpy as np
sys.path.insert(0, {here!r})
from dataset_synthetic import make_episode
from polybot.data.store import DatasetStore
rng = np.random.default_rng(int(sys.argv[1]))
with DatasetStore({root!r}) as s:
    print("ready", flush=True)
    i = 0
    while True:
        s.add(make_episode(rng, length=int(rng.integers(2, 30)), size=16, seed=i))
        i += 1
        if len(sys.argv) > 2 and i >= int(sys.argv[2]):
            break
"""


def _writer(root: Path, seed: int, count: int | None = None, crash_at: str | None = None) -> subprocess.Popen:
    env = dict(os.environ)
    env.pop("POLYBOT_DATA_CRASH_AT", None)
    if crash_at is not None:
        env["POLYBOT_DATA_CRASH_AT"] = crash_at
    args = [sys.executable, "-c", _LOOP_WRITER.format(here=str(HERE), root=str(root)), str(seed)]
    if count is not None:
        args.append(str(count))
    return subprocess.Popen(args, stdout=subprocess.PIPE, env=env, text=True)


def _temp_files(root: Path) -> list[Path]:
    return [p for p in (root / "episodes").iterdir() if p.name.endswith(".tmp")]


def _assert_consistent_after_open(root: Path) -> tuple[int, int]:
    """Open the store and check the crash guarantees; returns (rows, orphans adopted)."""
    with DatasetStore(root) as s:
        assert _temp_files(root) == [], "temp files must be gone after open"
        report = s.verify()
        assert report.missing_files == (), report
        assert report.corrupt == (), report
        # A crash between naming the file and committing its row leaves a complete file: it
        # must be a valid episode, and adopting it must make the store fully consistent.
        # (verify() above already loaded every committed row, checksum-verified.)
        for path in report.orphan_files:
            s.adopt(path)
        if report.orphan_files:
            assert s.verify().ok
        return len(s), len(report.orphan_files)


@pytest.mark.parametrize("stage", ["temp_written", "temp_synced", "linked", "before_row_commit"])
def test_crash_at_each_write_stage(tmp_path: Path, stage: str) -> None:
    root = tmp_path / "ds"
    DatasetStore(root).close()
    proc = _writer(root, seed=1, crash_at=stage)
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    leftover_temps = _temp_files(root)
    assert bool(leftover_temps) == (stage in ("temp_written", "temp_synced", "linked"))
    rows, adopted = _assert_consistent_after_open(root)
    # Killed before the row committed: nothing was catalogued; from "linked" on the file is whole.
    assert adopted == (1 if stage in ("linked", "before_row_commit") else 0)
    assert rows == adopted


@pytest.mark.slow  # ~3 s: five writer processes start and die
def test_random_sigkills_leave_the_store_consistent(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    rng = np.random.default_rng(2024)
    total_rows = 0
    for round_ in range(5):
        proc = _writer(root, seed=round_)
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == "ready"
        time.sleep(float(rng.uniform(0.02, 0.2)))
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        proc.stdout.close()
        rows, _ = _assert_consistent_after_open(root)
        assert rows >= total_rows  # nothing committed was ever lost
        total_rows = rows
    assert total_rows > 0  # the writers did get episodes in between the kills


def test_writer_that_finishes_leaves_no_debris(tmp_path: Path) -> None:
    root = tmp_path / "ds"
    proc = _writer(root, seed=9, count=3)
    proc.communicate(timeout=60)
    assert proc.returncode == 0
    assert _temp_files(root) == []
    with DatasetStore(root) as s:
        assert len(s) == 3 and s.verify().ok
