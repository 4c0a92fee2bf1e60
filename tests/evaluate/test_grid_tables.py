"""End to end: a tiny grid (collect → pretrain → BC → evaluate 2 layouts → metrics) and tables."""

import csv
import json
from pathlib import Path

import pytest

from polybot.evaluate.grid import PAPER_GRID, QUICK_GRID, Grid, GridBlock, read_metrics, run_grid
from polybot.evaluate.methods import METHODS, Budget
from polybot.evaluate.tables import TABLES, build_tables, write_tables

TINY = Grid(
    "tiny",
    (GridBlock(("polybot", "contrastive_blocking"), robots=("franka",), scenarios=("S1",), settings=("few_shot",)),),
    budget=Budget(updates_per_epoch=6, batch_size=8, layouts=(0, 1), max_steps=10, checkpoint_every=3, num_threads=2),
)


def test_grid_definitions_are_data() -> None:
    paper = PAPER_GRID.cells()
    assert len(paper) == 5 * 3 * 5 + 2 * 3 * 5
    quick = QUICK_GRID.cells()
    assert {c.method for c in quick} == set(METHODS)
    assert {c.scenario for c in quick} >= {"S1", "S4"}  # one scenario of each family
    assert len({c.id for c in quick}) == len(quick)


def test_tiny_grid_end_to_end(tiny_store_dir: Path, tmp_path: Path) -> None:
    from polybot.data import DatasetStore

    runs = tmp_path / "runs"
    log: list[str] = []
    with DatasetStore(tiny_store_dir) as store:
        first = run_grid(TINY, store, runs, progress=log.append)
        assert len(first.ran) == 2 and not first.skipped
        assert first.encoders_trained == 1 and first.encoders_reused == 1  # shared by both cells
        for cell in TINY.cells():
            folder = runs / cell.id
            m = json.loads((folder / "metrics.json").read_text())
            plan = json.loads((folder / "plan.json").read_text())
            assert (folder / "policy.ckpt").exists()
            assert m["n"] == 2 and 0 <= m["k"] <= 2 and m["bc_steps"] == 6 and m["plan_hash"] == plan["plan_hash"]
            assert m["episodes_by_role"] == {"shared": 3, "target_other": 2, "few_shot": 5}
            assert plan["plan"]["query"]["parts"][0]["role"] == "shared"
        blocking = json.loads((runs / "contrastive_blocking__franka__S1__few_shot__s0" / "metrics.json").read_text())
        assert blocking["controller"] == "blocking" and blocking["train_rows"] < first.outcomes[0].metrics["train_rows"]

        second = run_grid(TINY, store, runs)
        assert second.skipped == first.ran and not second.ran and second.encoders_trained == 0

        # a cell killed after training but before its metrics resumes from its checkpoint
        victim = runs / TINY.cells()[0].id / "metrics.json"
        victim.unlink()
        third = run_grid(TINY, store, runs)
        assert third.ran == [TINY.cells()[0].id] and third.outcomes[0].metrics["bc_resumed_from"] == 6
        assert third.encoders_trained == 0  # finished encoder loaded from disk

    assert len(read_metrics(runs)) == 2
    tables = build_tables(read_metrics(runs))
    out = tmp_path / "out"
    written = write_tables(tables, out)
    for spec in TABLES:
        for ext in ("json", "csv", "md", "png"):
            assert (out / "tables" / f"{spec.name}.{ext}").stat().st_size > 0
    main = json.loads((out / "tables" / "main.json").read_text())["cells"]
    cell = next(c for c in main if (c["robot"], c["method"], c["scenario"]) == ("franka", "polybot", "S1"))
    assert cell["paper"] == 0.9 and cell["episodes"] == 2 and cell["interval"] is not None
    assert {"robot", "scenario", "method", "success_rate", "interval", "episodes"} <= set(cell)
    blk = json.loads((out / "tables" / "blocking_ablation.json").read_text())["cells"]
    assert next(c for c in blk if (c["robot"], c["method"], c["scenario"]) == ("sawyer", "contrastive_blocking", "S2"))["paper"] == 0.9
    rows = list(csv.DictReader((out / "tables" / "zero_shot.csv").open()))
    assert any(r["robot"] == "widowx" and r["method"] == "polybot" and r["scenario"] == "S4" and float(r["paper"]) == 0.5 for r in rows)
    md = (out / "tables" / "contrastive_ablation.md").read_text()
    assert "Polybot w/o Contr." in md and "| franka | Polybot w/o Contr. | — · 0.80 | — · 0.50 |" in md
    assert written.keys() == {s.name for s in TABLES}


@pytest.mark.parametrize("table", [s.name for s in TABLES])
def test_tables_list_every_paper_cell(table: str) -> None:
    from polybot.evaluate.paper_tables import PAPER

    cells = build_tables([])[table]
    assert len(cells) == len(PAPER[table]) * 5
    assert all(c["success_rate"] is None and c["episodes"] == 0 and c["paper"] is not None for c in cells)
