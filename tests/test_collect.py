"""`polybot.collect`: plans and seeds, presets, collection on worker processes, resuming, faults,
a SIGKILLed `polybot collect`, and the command's name checking."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from polybot import cli
from polybot.collect import (
    PAPER_EPISODES,
    CollectionPlan,
    Job,
    collect,
    few_shot_episodes,
    job_seed,
    pending_jobs,
    plan_collection,
    preset,
)
from polybot.data.store import DatasetStore
from polybot.errors import InvalidArgumentError, UnknownNameError

ROBOTS = ["widowx", "franka", "sawyer"]


def _key(x) -> tuple:
    return (x.robot, x.task, x.variant, x.background, x.source, x.seed)


# -- plans ----------------------------------------------------------------------------------------
def test_plan_is_deterministic_and_seeds_follow_the_formula():
    kwargs = dict(variants=["shared", "S1", "S4"])
    a = plan_collection(["widowx", "franka"], ["pick_place", "shelf"], [0, 2], 3, 100, **kwargs)
    b = plan_collection(["widowx", "franka"], ["pick_place", "shelf"], [0, 2], 3, 100, **kwargs)
    assert a == b and isinstance(a, CollectionPlan)
    # 2 robots × (pick_place shared, S1; shelf shared, S4) × 2 backgrounds × 3 episodes
    assert len(a) == 48 and len({j.seed for j in a}) == 48
    assert {(j.task, j.variant) for j in a} == {("pick_place", None), ("pick_place", "S1"), ("shelf", None), ("shelf", "S4")}
    # seed = base + 10,000,000·robot + 100,000·variant + 10,000·background + episode
    assert Job("franka", "pick_place", "S1", 2, "expert", 100 + 10_000_000 + 100_000 + 20_000 + 1) in a.jobs
    assert job_seed("sawyer", "shelf", "S5", 1, 7) == 2 * 10_000_000 + 6 * 100_000 + 10_000 + 7
    # A sub-plan, made on its own, has exactly the seeds of its part of the larger plan.
    sub = plan_collection("franka", "pick_place", 2, 3, 100, variants="S1")
    assert set(sub.jobs) <= set(a.jobs) and len(sub) == 3
    # Extending a collection continues the episode indices; a different base moves every seed.
    more = plan_collection("franka", "pick_place", 2, 3, 100, variants="S1", first_episode=3)
    assert not set(more.jobs) & set(sub.jobs)
    assert [j.seed for j in more] == [j.seed + 3 for j in sub]
    other = plan_collection("franka", "pick_place", 2, 3, 101, variants="S1")
    assert [j.seed for j in other] == [j.seed + 1 for j in sub]
    # "all" expands to every variant of the tasks.
    assert {j.variant for j in plan_collection("widowx", "shelf", 0, 1, variants="all")} == {None, "S4", "S5"}


def test_presets_have_the_documented_contents():
    quick = preset("quick")
    assert len(quick) == 27
    counts = quick.counts()
    for r in ROBOTS:
        for task in ("pick_place", "shelf"):
            assert counts[(r, task, None, 0)] == 2
        for task, v in [("pick_place", "S1"), ("pick_place", "S2"), ("pick_place", "S3"), ("shelf", "S4"), ("shelf", "S5")]:
            assert counts[(r, task, v, 0)] == 1
    paper = preset("paper")
    assert len(paper) == 3 * 7 * 3 * PAPER_EPISODES == 3150
    assert set(paper.counts().values()) == {PAPER_EPISODES}
    assert {k[3] for k in paper.counts()} == {0, 1, 2}
    # The quick demos are the first episodes of the paper protocol: collecting quick first saves work.
    assert set(quick.jobs) <= set(paper.jobs)
    assert preset("paper") == paper
    with pytest.raises(UnknownNameError, match="quick"):
        preset("huge")


@pytest.mark.parametrize(
    "kwargs, valid",
    [
        (dict(robots=["ur5"]), "widowx"),
        (dict(tasks=["stack"]), "pick_place"),
        (dict(tasks=["pick_place"], variants=["S4"]), "S1"),
        (dict(tasks=["pick_place"], variants=["S9"]), "S3"),
        (dict(backgrounds=[7]), "0, 1, 2"),
    ],
)
def test_bad_names_list_the_valid_ones(kwargs, valid):
    with pytest.raises(UnknownNameError) as err:
        plan_collection(**kwargs)
    assert valid in str(err.value)


def test_bad_counts_are_refused():
    with pytest.raises(InvalidArgumentError):
        plan_collection("franka", episodes=-1)
    with pytest.raises(InvalidArgumentError):
        plan_collection("franka", seed=-5)
    with pytest.raises(InvalidArgumentError, match="shelf"):  # shelf gets no variant
        plan_collection("franka", ["pick_place", "shelf"], variants=["S1"])


# -- collection -----------------------------------------------------------------------------------
def test_collect_on_two_workers_stores_the_plan_and_resumes(tmp_path: Path):
    root = tmp_path / "ds"
    plan = plan_collection(["widowx", "franka"], "pick_place", 0, 2, name="tiny")
    summary = collect(plan, root, workers=2, progress=False)
    assert summary.attempted == 4 and summary.skipped == 0 and not summary.errors
    assert summary.succeeded + summary.failed == 4 and summary.workers == 2
    assert [(g.robot, g.planned, g.attempted) for g in summary.groups] == [("widowx", 2, 2), ("franka", 2, 2)]
    with DatasetStore(root) as store:
        metas = store.list()
        assert sorted(_key(m) for m in metas) == sorted(_key(j) for j in plan)
        for m in metas:
            assert m.length > 10 and m.image_size == 64 and m.hz and m.controller
            assert m.extra["plan"] == "tiny" and m.extra["expert"] == "scripted"
            if m.success:
                assert len(m.fixed_states) >= 1  # subtask events became fixed states
        assert store.verify().ok
    table = summary.table()
    assert "widowx" in table and "franka" in table and "4 attempted" in table

    again = collect(plan, root, workers=2, progress=False)
    assert again.attempted == 0 and again.skipped == 4 and again.ok and again.workers == 0
    with DatasetStore(root) as store:
        assert len(store) == 4
        assert pending_jobs(plan, store) == ([], list(plan.jobs))


def test_failures_do_not_stop_a_run_and_are_retried_later(tmp_path: Path, monkeypatch):
    root = tmp_path / "ds"
    plan = plan_collection("franka", "pick_place", 0, 3, name="faults")
    killed, raised = plan.jobs[0].seed, plan.jobs[2].seed
    # A worker killed mid-job: its job is an error, a new worker takes over the rest.
    monkeypatch.setenv("POLYBOT_COLLECT_FAULT", f"kill:{killed}")
    s = collect(plan, root, workers=2, progress=False)
    assert s.worker_deaths == 1 and len(s.errors) == 1 and not s.ok
    assert s.errors[0].job.seed == killed and "worker process died (signal 9)" in s.errors[0].error
    assert s.succeeded + s.failed == 2
    # An exception inside a job (here in this process): reported, the run goes on.
    with DatasetStore(root) as store:
        store.delete(store.find("franka", "pick_place", None, 0, "expert", raised)[0].id)
    monkeypatch.setenv("POLYBOT_COLLECT_FAULT", f"raise:{raised}")
    s = collect(plan, root, workers=0, progress=False)
    assert s.skipped == 1 and s.attempted == 2 and len(s.errors) == 1
    assert "RuntimeError: injected fault" in s.errors[0].error and s.errors[0].job.seed == raised
    # Nothing was stored for the crashed jobs, so the next run does exactly them.
    monkeypatch.delenv("POLYBOT_COLLECT_FAULT")
    s = collect(plan, root, workers=0, progress=False)
    assert s.skipped == 2 and s.attempted == 1 and s.ok
    with DatasetStore(root) as store:
        assert sorted(m.seed for m in store.list()) == sorted(j.seed for j in plan)


def test_few_shot_set_is_the_first_successful_target_demos(tmp_path: Path):
    root = tmp_path / "ds"
    collect(plan_collection("franka", "pick_place", 0, 3, variants="S1"), root, workers=0, progress=False)
    with DatasetStore(root) as store:
        ok = sorted((m for m in store.list(success=True)), key=lambda m: m.seed)
        few = few_shot_episodes(store, "franka", "pick_place", "S1", k=2)
    assert [m.id for m in few] == [m.id for m in ok[:2]]


# -- the command ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "argv, valid",
    [
        (["--robot", "ur5", "--task", "pick_place"], "widowx, franka, sawyer"),
        (["--task", "stack"], "pick_place, shelf"),
        (["--task", "shelf", "--variant", "S2"], "S4"),
        (["--task", "shelf", "--background", "9"], "0, 1, 2"),
        (["--preset", "quick", "--robot", "franka"], "--robot"),
        ([], "--preset"),
    ],
)
def test_collect_command_bad_names_exit_2_with_valid_names(tmp_path: Path, capsys, argv, valid):
    assert cli.main(["collect", *argv, "--data", str(tmp_path / "ds"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert valid in err and "Traceback" not in err
    assert not (tmp_path / "ds").exists()  # nothing was created for a bad command


def test_collect_command_runs_and_dry_run_reports(tmp_path: Path, capsys, monkeypatch):
    root = tmp_path / "ds"
    monkeypatch.setenv("POLYBOT_DATA", str(root))  # the default for --data
    argv = ["collect", "--robot", "sawyer", "--task", "shelf", "--episodes", "1", "--workers", "0", "--no-progress"]
    assert cli.main([*argv, "--dry-run"]) == 0
    assert "0 already stored" in capsys.readouterr().out
    assert cli.main(argv) == 0
    out = capsys.readouterr().out
    assert "sawyer" in out and "1 attempted" in out
    assert cli.main([*argv, "--dry-run"]) == 0
    assert "1 already stored" in capsys.readouterr().out


def _rows(root: Path) -> int:
    try:
        with sqlite3.connect(f"file:{root / 'catalog.sqlite'}?mode=ro", uri=True, timeout=5) as conn:
            return int(conn.execute("SELECT COUNT(*) FROM episodes").fetchone()[0])
    except sqlite3.OperationalError:  # not created yet
        return 0


def _live_members(pgid: int) -> list[int]:
    """Pids of the not-yet-dead (non-zombie) processes in a process group."""
    pids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            text = stat.read_text()
        except OSError:
            continue
        fields = text[text.rindex(")") + 2 :].split()
        if int(fields[2]) == pgid and fields[0] not in ("Z", "X"):
            pids.append(int(stat.parent.name))
    return pids


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="uses /proc and process groups")
def test_sigkilled_collection_verifies_clean_and_resumes(tmp_path: Path):
    root = tmp_path / "ds"
    argv = [sys.executable, "-m", "polybot.cli", "collect", "--robot", "widowx", "franka", "--task", "pick_place",
            "--episodes", "4", "--workers", "2", "--data", str(root), "--no-progress"]
    proc = subprocess.Popen(argv, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while _rows(root) < 2 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.02)
        assert proc.poll() is None, "collection finished before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)  # the parent only: its workers must follow it
        proc.wait(timeout=10)
        deadline = time.monotonic() + 10
        while _live_members(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _live_members(proc.pid) == [], "worker processes outlived the killed collection"
    finally:
        if _live_members(proc.pid):
            os.killpg(proc.pid, signal.SIGKILL)
    assert 2 <= _rows(root) < 8

    verify = subprocess.run([sys.executable, "-m", "polybot.cli", "data", "verify", "--data", str(root)], capture_output=True, text=True, timeout=60)
    assert verify.returncode == 0, verify.stdout + verify.stderr

    resumed = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert resumed.returncode == 0, resumed.stderr
    plan = plan_collection(["widowx", "franka"], "pick_place", 0, 4)
    with DatasetStore(root) as store:
        keys = [_key(m) for m in store.list()]
        assert sorted(keys) == sorted(_key(j) for j in plan)  # every job once: nothing lost, nothing twice
        report = store.verify()
        assert report.missing_files == () and report.corrupt == ()


@pytest.mark.slow  # ~15 s on 2 cores: 27 demos in 21 different environments
def test_quick_preset_collects_and_draws_contact_sheets(tmp_path: Path, capsys):
    root = tmp_path / "ds"
    t0 = time.perf_counter()
    assert cli.main(["collect", "--preset", "quick", "--workers", "2", "--data", str(root), "--no-progress"]) == 0
    assert time.perf_counter() - t0 < 60
    out = capsys.readouterr().out
    assert "plan quick: 27 planned" in out
    assert cli.main(["data", "sheet", "--data", str(root)]) == 0
    for robot in ROBOTS:
        sheet = np.asarray(Image.open(root / "sheets" / f"{robot}.png"))
        assert sheet.shape[0] > 7 * 128  # a row per variant: 2 shared tasks + S1–S5
        assert sheet.std() > 20
    assert cli.main(["data", "verify", "--data", str(root)]) == 0
