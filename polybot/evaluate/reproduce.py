"""`polybot reproduce`: collect the data a grid needs, run its cells, write the paper's tables.

Everything is resumable: collection skips stored seeds, the grid skips finished cells and
resumes interrupted training from its last checkpoint, and the tables are rebuilt from every
cell's saved metrics. Runs live under `<data>/runs/<grid>/`; tables under `--out` (default the
runs folder).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

from polybot.evaluate.grid import collection_plan, get_grid, run_grid
from polybot.evaluate.tables import tables_from_runs

# Demonstrations per (robot, task variant, background) collected for each preset: `quick`
# keeps the whole run inside 20 minutes on 2 cores; `probe` gives one scenario enough data to
# learn from; `paper` is the paper's 50 × 3 backgrounds.
COLLECTION = {
    "quick": {"episodes": 20, "target_episodes": 20, "backgrounds": (0,)},
    "probe": {"episodes": 20, "target_episodes": 20, "backgrounds": (0,)},
    "paper": {"episodes": 50, "target_episodes": 50, "backgrounds": (0, 1, 2)},
}


@dataclass
class ReproduceSummary:
    grid: str
    runs_dir: Path
    tables: dict[str, list[Path]]
    collect_s: float
    grid_s: float


def reproduce(preset: str, data: Path, out: Path | None = None, *, workers: int | None = None, progress: bool = True) -> ReproduceSummary:
    """Collect, train and evaluate every cell of a preset grid, then write the tables."""
    from polybot.collect import collect
    from polybot.data import DatasetStore

    grid = get_grid(preset)
    sizes = COLLECTION.get(preset, COLLECTION["quick"])
    t0 = time.perf_counter()
    collect(collection_plan(grid, **sizes), data, workers=workers, progress=progress)
    t1 = time.perf_counter()
    runs_dir = Path(data) / "runs" / grid.name
    log = (lambda line: print(line, file=sys.stderr, flush=True)) if progress else None
    with DatasetStore(data) as store:
        run_grid(grid, store, runs_dir, progress=log)
    t2 = time.perf_counter()
    tables = tables_from_runs(runs_dir, out if out is not None else runs_dir)
    return ReproduceSummary(grid.name, runs_dir, tables, t1 - t0, t2 - t1)
