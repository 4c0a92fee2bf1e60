"""The experiment grid: methods × target robots × scenarios × settings × seeds, as data.

    Grid (blocks of methods × robots × scenarios × settings) ──► cells ──► run_grid
        per cell: resolve → load rows → [shared encoder, cached] → BC (resumable) → evaluate
        <runs_dir>/<cell_id>/plan.json      resolved config + dataset query (+ its hash)
                             policy.ckpt    BC checkpoint (atomic, optimizer + RNG state)
                             metrics.json   success rate, Wilson interval, per layout, losses
                             frames/        optional uint8 rollouts for replay
        <runs_dir>/_shared/encoders/<key>/encoder.ckpt   one per (query, contrastive config)

**Resumable.** A cell whose `metrics.json` exists with the same plan hash is skipped. A cell
with a `policy.ckpt` but no metrics resumes BC from it (`train_bc(resume=True)`); an encoder
checkpoint resumes the same way, and a finished one is loaded, not retrained. A cell whose saved
plan differs from the grid's (the config changed) is refused: use a new runs folder.

**Shared pieces.** Contrastive pretraining depends only on the training set and its config, so
`polybot` and `contrastive_blocking` cells of the same (robot, scenario, setting, seed) share
one encoder (keyed by `stable_hash(query, config)`); loaded rows are cached per query within a
`run_grid` call.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

from polybot.atomic import atomic_write
from polybot.errors import InvalidArgumentError, UnknownNameError
from polybot.evaluate.methods import METHODS, ROBOTS, SCENARIOS, SETTINGS, Budget, CellPlan, get_method, resolve, stable_hash
from polybot.evaluate.rollout import evaluate_policy

SHARED_DIR: Final = "_shared"
PLAN_FILE: Final = "plan.json"
METRICS_FILE: Final = "metrics.json"
POLICY_FILE: Final = "policy.ckpt"
ENCODER_FILE: Final = "encoder.ckpt"

Progress = Callable[[str], None]


# -- the grid as data ---------------------------------------------------------------------------
@dataclass(frozen=True)
class GridBlock:
    """A full product of methods × robots × scenarios × settings."""

    methods: tuple[str, ...]
    robots: tuple[str, ...] = ROBOTS
    scenarios: tuple[str, ...] = tuple(SCENARIOS)
    settings: tuple[str, ...] = ("few_shot",)

    def __post_init__(self) -> None:
        for m in self.methods:
            get_method(m)
        for name, values, valid in (("robot", self.robots, ROBOTS), ("scenario", self.scenarios, tuple(SCENARIOS)), ("setting", self.settings, SETTINGS)):
            for v in values:
                if v not in valid:
                    raise UnknownNameError(name, v, valid)


@dataclass(frozen=True)
class Cell:
    method: str
    robot: str
    scenario: str
    setting: str
    seed: int

    @property
    def id(self) -> str:
        return f"{self.method}__{self.robot}__{self.scenario}__{self.setting}__s{self.seed}"


@dataclass(frozen=True)
class Grid:
    """An experiment grid: the union of its blocks, for each seed, with one budget.

    Attributes:
        name: "quick", "paper", or your own.
        blocks: the products of methods × robots × scenarios × settings (deduplicated).
        seeds: training seeds.
        budget: training and evaluation sizes.
        collection_seed: the seed base the data was collected with (for the few-shot set).
        save_frames: keep evaluation rollouts' frames under each cell.
    """

    name: str
    blocks: tuple[GridBlock, ...]
    seeds: tuple[int, ...] = (0,)
    budget: Budget = Budget()
    collection_seed: int = 0
    save_frames: bool = False

    def cells(self) -> list[Cell]:
        seen: dict[str, Cell] = {}
        for seed in self.seeds:
            for b in self.blocks:
                for m in b.methods:
                    for r in b.robots:
                        for s in b.scenarios:
                            for st in b.settings:
                                c = Cell(m, r, s, st, seed)
                                seen.setdefault(c.id, c)
        return list(seen.values())

    def plan(self, cell: Cell) -> CellPlan:
        return resolve(cell.method, cell.robot, cell.scenario, cell.setting, self.budget, cell.seed, seed_base=self.collection_seed)


PAPER_GRID: Final = Grid(
    "paper",
    blocks=(
        GridBlock(tuple(METHODS), settings=("few_shot",)),  # main table + both ablations
        GridBlock(("polybot", "contrastive_blocking"), settings=("zero_shot",)),  # zero-shot table
    ),
    seeds=(0,),
    budget=Budget(),  # the paper's: 1000 updates, batch 64, 10 layouts
)
"""The paper's protocol: 5 methods × 3 robots × S1–S5 few-shot, plus 2 methods zero-shot (105 cells)."""

QUICK_GRID: Final = Grid(
    "quick",
    blocks=(
        GridBlock(tuple(METHODS), robots=("franka",), scenarios=("S1", "S4"), settings=("few_shot",)),
        GridBlock(("polybot", "contrastive_blocking"), robots=("franka",), scenarios=("S1", "S4"), settings=("zero_shot",)),
    ),
    budget=Budget(contrastive_epochs=1, bc_epochs=3, updates_per_epoch=500, batch_size=64, layouts=tuple(range(6)), checkpoint_every=500, num_threads=2),
)
"""Every method, one scenario of each family, the Franka as target: 14 cells; encoders of 500
updates and BC of 1500, sized to finish inside 20 minutes on 2 cores with the collection."""

PROBE_GRID: Final = Grid(
    "probe",
    blocks=(GridBlock(("polybot", "no_contrastive", "single_robot"), robots=("franka",), scenarios=("S1",), settings=("few_shot",)),),
    budget=Budget(contrastive_epochs=1, bc_epochs=3, updates_per_epoch=1000, batch_size=64, layouts=tuple(range(6)), checkpoint_every=1000, num_threads=2),
)
"""Does anything learn? Three methods on one scenario with paper-sized updates (~6 min here)."""

GRIDS: Final = {"quick": QUICK_GRID, "probe": PROBE_GRID, "paper": PAPER_GRID}


def get_grid(name: str) -> Grid:
    if name not in GRIDS:
        raise UnknownNameError("grid", name, list(GRIDS))
    return GRIDS[name]


# -- files --------------------------------------------------------------------------------------
def write_json_atomic(path: str | os.PathLike[str], obj: Any) -> Path:
    """Write JSON atomically (`polybot.atomic`): readers see the old or the new file."""
    with atomic_write(path, "w") as f:
        json.dump(obj, f, indent=1, sort_keys=True, default=_json_default)
    return Path(path)


def _json_default(o: Any) -> Any:
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (tuple, set)):
        return list(o)
    raise TypeError(f"not JSON-serialisable: {type(o).__name__}")


def read_metrics(runs_dir: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Every finished cell's metrics under a runs folder."""
    out = []
    for p in sorted(Path(runs_dir).glob(f"*/{METRICS_FILE}")):
        if p.parent.name.startswith("_"):
            continue
        out.append(json.loads(p.read_text()))
    return out


# -- running ------------------------------------------------------------------------------------
@dataclass
class CellOutcome:
    cell_id: str
    status: str  # "done" | "skipped"
    metrics: dict[str, Any]
    seconds: float


@dataclass
class GridSummary:
    outcomes: list[CellOutcome] = field(default_factory=list)
    encoders_trained: int = 0
    encoders_reused: int = 0
    seconds: float = 0.0

    @property
    def ran(self) -> list[str]:
        return [o.cell_id for o in self.outcomes if o.status == "done"]

    @property
    def skipped(self) -> list[str]:
        return [o.cell_id for o in self.outcomes if o.status == "skipped"]


class _Context:
    """Per-`run_grid` caches: loaded rows per (query, camera), encoders per key."""

    def __init__(self, store: Any, runs_dir: Path, progress: Progress | None, summary: GridSummary) -> None:
        self.store = store
        self.runs_dir = runs_dir
        self.progress = progress or (lambda msg: None)
        self.summary = summary
        self.arrays: dict[str, Any] = {}
        self.encoders: dict[str, Any] = {}

    def load(self, plan: CellPlan) -> Any:
        from polybot.data import load_arrays
        from polybot.learn.errors import DatasetUnusableError

        key = f"{plan.query.digest()}:{plan.bc.camera}"
        if key not in self.arrays:
            metas = plan.query.resolve(self.store)
            if not metas:
                raise DatasetUnusableError(f"the query of {plan.method}/{plan.robot}/{plan.scenario}/{plan.setting} matches no successful episode; collect data first")
            self.arrays[key] = load_arrays(self.store, metas, cameras=(plan.bc.camera,), lowdim=("ee_pose", "action"))
        return self.arrays[key]

    def encoder(self, plan: CellPlan, arrays: Any) -> tuple[Any, str | None]:
        from polybot.learn.inference import load_encoder
        from polybot.learn.train import pretrain_contrastive

        if plan.contrastive is None:
            return None, None
        key = stable_hash({"query": plan.query.to_dict(), "config": plan.contrastive.to_dict()})
        if key in self.encoders:
            self.summary.encoders_reused += 1
            return self.encoders[key], key
        folder = self.runs_dir / SHARED_DIR / "encoders" / key
        path = folder / ENCODER_FILE
        done = folder / "done.json"
        if done.exists() and path.exists():
            enc = load_encoder(path)
            self.summary.encoders_reused += 1
            self.progress(f"encoder {key}: reused from {path}")
        else:
            write_json_atomic(folder / "config.json", {"query": plan.query.to_dict(), "config": plan.contrastive.to_dict()})
            t0 = time.perf_counter()
            result = pretrain_contrastive(arrays, plan.contrastive, checkpoint_path=path, resume=True)
            enc = result.model
            write_json_atomic(done, {"steps": result.steps, "resumed_from": result.resumed_from, "seconds": time.perf_counter() - t0, "final_loss": result.losses[-1] if result.losses else None, "stats": result.stats})
            self.summary.encoders_trained += 1
            self.progress(f"encoder {key}: {result.steps} updates in {time.perf_counter() - t0:.1f} s")
        self.encoders[key] = enc
        return enc, key


def run_cell(grid: Grid, cell: Cell, ctx: _Context) -> CellOutcome:
    """Run (or skip) one cell; see the module docstring."""
    from polybot.learn.inference import PolicyRunner
    from polybot.learn.train import ENV_MAX_LIN_VEL_M_S, ENV_MAX_ROT_VEL_RAD_S, blocking_relabel, train_bc

    t0 = time.perf_counter()
    plan = grid.plan(cell)
    plan_dict = plan.to_dict()
    plan_hash = stable_hash(plan_dict)
    folder = ctx.runs_dir / cell.id
    metrics_path = folder / METRICS_FILE
    plan_path = folder / PLAN_FILE
    if plan_path.exists():
        saved = json.loads(plan_path.read_text())
        if saved.get("plan_hash") != plan_hash:
            raise InvalidArgumentError(f"{folder} holds a run of a different plan (the grid's config changed); use a new runs folder or delete that cell")
        if metrics_path.exists():
            metrics = json.loads(metrics_path.read_text())
            if metrics.get("plan_hash") == plan_hash:
                ctx.progress(f"{cell.id}: done already, skipped")
                return CellOutcome(cell.id, "skipped", metrics, time.perf_counter() - t0)
    write_json_atomic(plan_path, {"plan_hash": plan_hash, "plan": plan_dict})

    arrays = ctx.load(plan)
    encoder, encoder_key = ctx.encoder(plan, arrays)
    bc_arrays = blocking_relabel(arrays, plan.block_n) if plan.block_n is not None else arrays
    t_train = time.perf_counter()
    result = train_bc(bc_arrays, plan.bc, encoder, checkpoint_path=folder / POLICY_FILE, resume=True)
    train_s = time.perf_counter() - t_train
    ctx.progress(f"{cell.id}: BC {result.steps} updates in {train_s:.1f} s (resumed from {result.resumed_from})")
    assert result.normalizer is not None
    runner = PolicyRunner(result.model, result.normalizer, result.tasks, plan.bc.camera)
    env_kwargs = {"max_lin_vel": ENV_MAX_LIN_VEL_M_S * plan.speed_scale, "max_rot_vel": ENV_MAX_ROT_VEL_RAD_S * plan.speed_scale}
    t_eval = time.perf_counter()
    ev = evaluate_policy(runner, plan.robot, plan.task, plan.variant, layouts=plan.layouts, controller=plan.controller, max_steps=plan.max_steps, save_frames=grid.save_frames, env_kwargs=env_kwargs)
    eval_s = time.perf_counter() - t_eval
    if grid.save_frames:
        ev.save_frames(folder / "frames")
    roles = {role: sum(_in_part(m, plan.query.part(role)) for m in arrays.metas) for role in ("shared", "target_other", "few_shot")}
    metrics = {
        "cell_id": cell.id,
        "plan_hash": plan_hash,
        "method": cell.method,
        "robot": cell.robot,
        "scenario": cell.scenario,
        "setting": cell.setting,
        "seed": cell.seed,
        "success_rate": ev.success_rate,
        "k": ev.k,
        "n": ev.n,
        "interval": list(ev.interval),
        "per_layout": [vars(r) for r in ev.per_layout],
        "controller": plan.controller,
        "train_episodes": arrays.num_episodes,
        "train_rows": bc_arrays.num_steps,
        "episodes_by_role": roles,
        "encoder_key": encoder_key,
        "bc_steps": result.steps,
        "bc_resumed_from": result.resumed_from,
        "bc_first_loss": result.losses[0] if result.losses else None,
        "bc_last_loss": result.losses[-1] if result.losses else None,
        "train_s": train_s,
        "eval_s": eval_s,
        "checkpoint": POLICY_FILE,
    }
    write_json_atomic(metrics_path, metrics)
    ctx.progress(f"{cell.id}: success {ev.k}/{ev.n} (evaluation {eval_s:.1f} s, whole cell {time.perf_counter() - t0:.1f} s)")
    return CellOutcome(cell.id, "done", metrics, time.perf_counter() - t0)


def _in_part(meta: Any, parts: tuple[Any, ...]) -> bool:
    return any(meta.robot in p.robots and meta.task == p.task and meta.variant == p.variant and (p.backgrounds is None or meta.background in p.backgrounds) for p in parts)


def iter_cells(grid: Grid, only: Callable[[Cell], bool] | None = None) -> Iterator[Cell]:
    for c in grid.cells():
        if only is None or only(c):
            yield c


def run_grid(grid: Grid, store: Any, runs_dir: str | os.PathLike[str], *, progress: Progress | None = None, only: Callable[[Cell], bool] | None = None) -> GridSummary:
    """Run every cell of a grid (skipping finished ones), saving each under `runs_dir`.

    Args:
        grid: the grid.
        store: an open `DatasetStore` holding the data (collect it first, e.g. `collect_for_grid`).
        runs_dir: where cells and shared encoders are written.
        progress: called with one line per event.
        only: run only the cells it accepts.
    """
    summary = GridSummary()
    t0 = time.perf_counter()
    runs = Path(runs_dir)
    runs.mkdir(parents=True, exist_ok=True)
    write_json_atomic(runs / SHARED_DIR / f"grid_{grid.name}.json", {"name": grid.name, "cells": [c.id for c in grid.cells()]})
    ctx = _Context(store, runs, progress, summary)
    for cell in iter_cells(grid, only):
        summary.outcomes.append(run_cell(grid, cell, ctx))
    summary.seconds = time.perf_counter() - t0
    return summary


def collection_plan(grid: Grid, episodes: int = 2, target_episodes: int | None = None, backgrounds: tuple[int, ...] = (0,)) -> Any:
    """A `CollectionPlan` with the data a grid's cells query (shared + target variants, all robots).

    Args:
        episodes: demonstrations per (robot, shared task, background).
        target_episodes: per (robot, target variant, background); default `episodes`. For
            few-shot cells the target robot needs at least 5 on background 0.
    """
    from polybot.collect import CollectionPlan, plan_collection

    fams = sorted({SCENARIOS[s] for b in grid.blocks for s in b.scenarios})
    scen = sorted({s for b in grid.blocks for s in b.scenarios})
    te = episodes if target_episodes is None else target_episodes
    shared = plan_collection(None, fams, backgrounds, episodes, grid.collection_seed, name=grid.name)
    jobs = list(shared.jobs)
    for s in scen:
        jobs += plan_collection(None, SCENARIOS[s], backgrounds, te, grid.collection_seed, variants=s, name=grid.name).jobs
    return CollectionPlan(grid.name, tuple(jobs))
