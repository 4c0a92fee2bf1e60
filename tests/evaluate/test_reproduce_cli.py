"""`polybot reproduce`: collection → grid → tables, end to end on a tiny grid, then resumed."""

import json

from polybot import cli
from polybot.evaluate import grid as grid_module
from polybot.evaluate import reproduce as reproduce_module
from polybot.evaluate.grid import Grid, GridBlock
from polybot.evaluate.methods import Budget

TINY = Grid(
    "tiny",
    (GridBlock(("polybot", "single_robot"), robots=("franka",), scenarios=("S1",), settings=("few_shot",)),),
    budget=Budget(updates_per_epoch=4, batch_size=8, layouts=(0,), max_steps=8, checkpoint_every=2, num_threads=2),
)


def test_reproduce_writes_tables_and_resumes(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(grid_module.GRIDS, "quick", TINY)
    monkeypatch.setitem(reproduce_module.COLLECTION, "quick", {"episodes": 1, "target_episodes": 5, "backgrounds": (0,)})
    data = tmp_path / "data"
    args = ["reproduce", "--preset", "quick", "--data", str(data), "--workers", "0"]
    assert cli.main(args) == 0
    runs = data / "runs" / "tiny"
    main = json.loads((runs / "tables" / "main.json").read_text())
    ours = [c for c in (main["cells"] if isinstance(main, dict) else main) if c.get("episodes")]
    assert {(c["method"], c["robot"], c["scenario"]) for c in ours} == {("polybot", "franka", "S1"), ("single_robot", "franka", "S1")}
    for fmt in ("csv", "md"):
        assert (runs / "tables" / f"main.{fmt}").stat().st_size > 0
    metrics = sorted(p.stat().st_mtime for p in runs.glob("*/metrics.json"))
    capsys.readouterr()
    assert cli.main(args) == 0  # everything stored: nothing is recollected or retrained
    assert sorted(p.stat().st_mtime for p in runs.glob("*/metrics.json")) == metrics
