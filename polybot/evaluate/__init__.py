"""Evaluation: rollouts from the fixed layouts, the paper's methods as data, the experiment
grid, and the paper's four tables.

    methods.resolve(method, robot, scenario, setting, budget) ──► CellPlan (query + configs)
    grid.run_grid(grid, store, runs_dir) ──► per cell: rows → [shared encoder] → BC → rollout.evaluate_policy
                                         ──► <runs_dir>/<cell_id>/{plan,metrics}.json, policy.ckpt
    tables.tables_from_runs(runs_dir, out) ──► <out>/tables/{main,zero_shot,contrastive_ablation,
                                               blocking_ablation}.{json,csv,md,png}

`stats` (Wilson interval), `methods`, `paper_tables` and `tables` import no simulator; the
rollouts import MuJoCo when they run.
"""

from polybot.evaluate.grid import GRIDS, PAPER_GRID, QUICK_GRID, Cell, Grid, GridBlock, GridSummary, collection_plan, get_grid, read_metrics, run_grid, write_json_atomic
from polybot.evaluate.methods import METHODS, SCENARIOS, SETTINGS, Budget, CellPlan, DataQuery, Method, QueryPart, build_query, get_method, resolve
from polybot.evaluate.paper_tables import PAPER, paper_value
from polybot.evaluate.rollout import DEFAULT_MAX_STEPS, EvalResult, LayoutResult, RandomPolicy, evaluate_policy, runner_policy
from polybot.evaluate.stats import wilson_interval
from polybot.evaluate.tables import TABLES, TableSpec, build_tables, tables_from_runs, write_tables

__all__ = [
    "DEFAULT_MAX_STEPS",
    "GRIDS",
    "METHODS",
    "PAPER",
    "PAPER_GRID",
    "QUICK_GRID",
    "SCENARIOS",
    "SETTINGS",
    "TABLES",
    "Budget",
    "Cell",
    "CellPlan",
    "DataQuery",
    "EvalResult",
    "Grid",
    "GridBlock",
    "GridSummary",
    "LayoutResult",
    "Method",
    "QueryPart",
    "RandomPolicy",
    "TableSpec",
    "build_query",
    "build_tables",
    "collection_plan",
    "evaluate_policy",
    "get_grid",
    "get_method",
    "paper_value",
    "read_metrics",
    "resolve",
    "run_grid",
    "runner_policy",
    "tables_from_runs",
    "wilson_interval",
    "write_json_atomic",
    "write_tables",
]
