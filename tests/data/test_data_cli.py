"""`polybot data ...` on a small synthetic store: list, show, fixed, verify, export, counts,
delete, sheet, and the errors a user can make (exit 2, valid names listed)."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest
from dataset_synthetic import make_episode
from PIL import Image

from polybot import cli
from polybot.data.export import read_robomimic
from polybot.data.store import DatasetStore

# (robot, task, variant, background, seed, success, fixed states)
EPISODES = [
    ("franka", "pick_place", None, 0, 1, True, (2, 5)),
    ("franka", "pick_place", "S1", 1, 2, False, ()),
    ("widowx", "shelf", None, 0, 3, True, (1,)),
    ("widowx", "shelf", "S4", 2, 4, True, (6,)),  # 6 = the terminal observation
    ("sawyer", "pick_place", "S3", 0, 5, True, (3,)),
]


@pytest.fixture
def root(tmp_path: Path) -> Path:
    rng = np.random.default_rng(0)
    path = tmp_path / "ds"
    with DatasetStore(path) as s:
        for robot, task, variant, bg, seed, ok, fixed in EPISODES:
            s.add(make_episode(rng, length=6, size=16, robot=robot, task=task, variant=variant, background=bg, seed=seed, success=ok, fixed_states=fixed))
    return path


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = cli.main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def ids(root: Path, **filters) -> list[str]:
    with DatasetStore(root) as s:
        return s.ids(**filters)


def test_list_filters_and_ids(root, capsys):
    code, out, _ = run(capsys, "data", "list", "--data", str(root))
    assert code == 0 and "5 episodes (4 successful, 1 failed)" in out
    for i in ids(root):
        assert i[:12] in out
    code, out, _ = run(capsys, "data", "list", "--data", str(root), "--robot", "franka", "--ids")
    assert code == 0 and out.split() == ids(root, robot="franka")
    _, out, _ = run(capsys, "data", "list", "--data", str(root), "--success", "no", "--ids")
    assert out.split() == ids(root, success=False)
    _, out, _ = run(capsys, "data", "list", "--data", str(root), "--variant", "shared", "--ids")
    assert out.split() == ids(root, variant=None)
    _, out, _ = run(capsys, "data", "list", "--data", str(root), "--task", "pick_place", "--background", "0", "1", "--ids")
    assert out.split() == ids(root, task="pick_place", background=[0, 1])


def test_data_dir_defaults_to_the_environment(root, capsys, monkeypatch):
    monkeypatch.setenv("POLYBOT_DATA", str(root))
    code, out, _ = run(capsys, "data", "list")
    assert code == 0 and "5 episodes" in out


@pytest.mark.parametrize(
    "argv, valid",
    [
        (["list", "--robot", "ur5"], "widowx, franka, sawyer"),
        (["list", "--task", "stack"], "pick_place, shelf"),
        (["list", "--task", "shelf", "--variant", "S1"], "S4"),
        (["list", "--background", "5"], "0, 1, 2"),
        (["list", "--source", "robot"], "expert"),
        (["counts", "--by", "colour"], "background"),
        (["show", "ffffffff"], "no episode"),
        (["sheet", "--robot", "ur5"], "widowx"),
    ],
)
def test_bad_names_exit_2_with_valid_names(root, capsys, argv, valid):
    code, _, err = run(capsys, "data", *argv, "--data", str(root))
    assert code == 2 and valid in err and "Traceback" not in err


def test_commands_need_an_existing_dataset(tmp_path, capsys):
    code, _, err = run(capsys, "data", "verify", "--data", str(tmp_path / "nothing"))
    assert code == 2 and "no dataset" in err
    assert not (tmp_path / "nothing").exists()


def test_show_by_prefix(root, capsys):
    first = ids(root)[0]
    code, out, _ = run(capsys, "data", "show", first[:8], "--data", str(root))
    assert code == 0
    assert first in out and "franka" in out and "2, 5" in out and "checksum matches" in out


def test_fixed_set_add_remove_clear(root, capsys):
    episode_id = ids(root, robot="widowx", variant=None)[0]
    base = ["data", "fixed", episode_id, "--data", str(root)]

    def fixed() -> tuple[int, ...]:
        with DatasetStore(root) as s:
            return s.meta(episode_id).fixed_states

    assert run(capsys, *base)[0] == 0 and fixed() == (1,)
    assert run(capsys, *base, "--set", "4,0,2")[0] == 0 and fixed() == (0, 2, 4)
    assert run(capsys, *base, "--add", "6")[0] == 0 and fixed() == (0, 2, 4, 6)
    code, out, _ = run(capsys, *base, "--remove", "0,2")
    assert code == 0 and fixed() == (4, 6) and "4, 6" in out
    assert run(capsys, *base, "--clear")[0] == 0 and fixed() == ()
    code, _, err = run(capsys, *base, "--add", "7")  # length 6: indices 0..6
    assert code == 2 and "0..6" in err and fixed() == ()
    code, _, err = run(capsys, *base, "--set", "1,x")
    assert code == 2 and "comma-separated" in err


def test_verify_reports_problems_and_orphans(root, capsys):
    code, out, _ = run(capsys, "data", "verify", "--data", str(root))
    assert code == 0 and "5 episodes checked" in out and out.strip().endswith("ok")
    victim, orphan = ids(root)[1], ids(root)[2]
    # An orphan file (its row never committed): a warning, an error only with --strict.
    with sqlite3.connect(root / "catalog.sqlite") as conn:
        conn.execute("DELETE FROM episodes WHERE id = ?", (orphan,))
    code, out, _ = run(capsys, "data", "verify", "--data", str(root))
    assert code == 0 and "warning" in out and orphan in out
    assert run(capsys, "data", "verify", "--data", str(root), "--strict")[0] == 1
    code, out, _ = run(capsys, "data", "verify", "--data", str(root), "--adopt-orphans")
    assert code == 0 and f"adopted orphan episode {orphan}" in out
    assert orphan in ids(root)
    # A damaged file and a missing one: exit 1, each listed.
    path = root / "episodes" / f"{victim}.npz"
    data = bytearray(path.read_bytes())
    data[len(data) // 2 : len(data) // 2 + 64] = bytes(64)
    path.write_bytes(bytes(data))
    (root / "episodes" / f"{ids(root)[0]}.npz").unlink()
    code, out, err = run(capsys, "data", "verify", "--data", str(root))
    assert code == 1 and "2 problems" in err
    assert f"episode {victim} is corrupt" in out and f"catalog row {ids(root)[0]} has no episode file" in out
    assert run(capsys, "data", "verify", "--data", str(root), "--quick")[0] == 1  # the missing file still counts


def test_export_successful_by_default(root, tmp_path, capsys):
    out_file = tmp_path / "export" / "demos.hdf5"
    code, out, _ = run(capsys, "data", "export", "--out", str(out_file), "--data", str(root))
    assert code == 0 and "exported 4 episodes" in out
    exported = read_robomimic(out_file)
    assert sorted(e.id for e in exported.episodes) == sorted(ids(root, success=True))
    assert exported.total == 4 * 6
    code, _, _ = run(capsys, "data", "export", "--out", str(out_file), "--robot", "franka", "--success", "any", "--data", str(root))
    assert code == 0 and len(read_robomimic(out_file).episodes) == 2
    code, _, err = run(capsys, "data", "export", "--out", str(out_file), "--robot", "sawyer", "--success", "no", "--data", str(root))
    assert code == 2 and "nothing to export" in err


def test_counts(root, capsys):
    code, out, _ = run(capsys, "data", "counts", "--data", str(root))
    lines = out.splitlines()
    assert code == 0 and lines[-1] == "total: 5 episodes, 4 successful"
    assert [line.split()[0] for line in lines[1:-1]] == ["widowx", "widowx", "franka", "franka", "sawyer"]  # registry order
    code, out, _ = run(capsys, "data", "counts", "--by", "background", "--data", str(root))
    assert code == 0 and out.splitlines()[1].split()[:4] == ["0", "3", "3", "0"]


def test_delete_by_prefix(root, capsys):
    victim = ids(root)[3]
    code, out, _ = run(capsys, "data", "delete", victim[:10], "--data", str(root))
    assert code == 0 and f"deleted {victim}" in out
    assert victim not in ids(root) and not (root / "episodes" / f"{victim}.npz").exists()
    code, _, err = run(capsys, "data", "delete", ids(root)[0], "nope", "--data", str(root))
    assert code == 2 and "nope" in err and len(ids(root)) == 4  # a bad id deletes nothing
    assert run(capsys, "data", "verify", "--data", str(root))[0] == 0


def test_sheet_draws_each_robot(root, tmp_path, capsys):
    out_dir = tmp_path / "sheets"
    code, out, _ = run(capsys, "data", "sheet", "--out", str(out_dir), "--data", str(root))
    assert code == 0
    assert sorted(p.name for p in out_dir.iterdir()) == ["franka.png", "sawyer.png", "widowx.png"]
    widowx = np.asarray(Image.open(out_dir / "widowx.png"))
    sawyer = np.asarray(Image.open(out_dir / "sawyer.png"))
    assert widowx.shape[0] > sawyer.shape[0]  # two variant rows against one
    assert widowx.shape[1] > 4 * 128 and widowx.std() > 20
    code, _, _ = run(capsys, "data", "sheet", "--robot", "franka", "--data", str(root))
    assert code == 0 and (root / "sheets" / "franka.png").exists() and not (root / "sheets" / "widowx.png").exists()
