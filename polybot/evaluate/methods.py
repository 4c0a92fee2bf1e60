"""The paper's five methods, as data, and their resolution into a dataset query and configs.

A `Method` is a frozen record of switches; `resolve(method, robot, scenario, setting, budget)`
turns it into a `CellPlan`: which episodes to train on (`DataQuery`, data), the contrastive and
BC configs, and how to evaluate (controller, velocity scale, steps). One training code path
(`polybot.learn`) runs every method; nothing here branches on a method's name.

Transfer settings (paper section 4, "Evaluation tasks"):

- shared data: the scenario's task family, shared variant, from **all** robots (every background);
- target-task data: the scenario's variant from the **two other** robots (every background);
- few-shot: plus the first 5 successful target demos on the target robot (background 0, see
  `polybot.collect.few_shot_episodes`); zero-shot: none.

`single_robot` keeps only the target robot's rows of that (its shared data and, few-shot, its
5 demos). Scenario → family: S1–S3 pick_place, S4–S5 shelf.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Final

from polybot.errors import InvalidArgumentError, UnknownNameError
from polybot.evaluate.rollout import DEFAULT_MAX_STEPS, eval_task_key

ROBOTS: Final = ("widowx", "franka", "sawyer")
SCENARIOS: Final = {"S1": "pick_place", "S2": "pick_place", "S3": "pick_place", "S4": "shelf", "S5": "shelf"}
SETTINGS: Final = ("few_shot", "zero_shot")
FEW_SHOT_K: Final = 5
DEFAULT_BLOCK_N: Final = 5  # steps per blocking action; the paper does not give n


# -- queries ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class QueryPart:
    """One slice of a training set.

    Attributes:
        role: "shared", "target_other" or "few_shot".
        robots: robots whose episodes are taken.
        task / variant: the task variant (variant None: the shared task).
        backgrounds: background indices, None for all.
        limit: take only the first `limit` successful episodes in collection-seed order
            (`few_shot_episodes`), one robot only; None for every successful episode.
        seed_base: the collection's seed base (for `few_shot_episodes`).
    """

    role: str
    robots: tuple[str, ...]
    task: str
    variant: str | None
    backgrounds: tuple[int, ...] | None = None
    limit: int | None = None
    seed_base: int = 0


@dataclass(frozen=True)
class DataQuery:
    """A training set as data: the union of its parts (successful episodes only)."""

    parts: tuple[QueryPart, ...]

    @property
    def robots(self) -> tuple[str, ...]:
        return tuple(sorted({r for p in self.parts for r in p.robots}))

    def part(self, role: str) -> tuple[QueryPart, ...]:
        return tuple(p for p in self.parts if p.role == role)

    def to_dict(self) -> dict[str, Any]:
        return {"parts": [asdict(p) for p in self.parts]}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> DataQuery:
        parts = []
        for p in d["parts"]:
            kw = dict(p)
            kw["robots"] = tuple(kw["robots"])
            if kw.get("backgrounds") is not None:
                kw["backgrounds"] = tuple(kw["backgrounds"])
            parts.append(QueryPart(**kw))
        return cls(tuple(parts))

    def digest(self) -> str:
        return stable_hash(self.to_dict())

    def resolve(self, store: Any) -> list[Any]:
        """The episodes' `EpisodeMeta`s in the store, deduplicated, in part order."""
        from polybot.collect import few_shot_episodes

        seen: dict[str, Any] = {}
        for p in self.parts:
            if p.limit is not None:
                if len(p.robots) != 1:
                    raise InvalidArgumentError("a limited (few-shot) part names exactly one robot")
                bgs = p.backgrounds or (0,)
                metas = [m for b in bgs for m in few_shot_episodes(store, p.robots[0], p.task, p.variant, p.limit, background=b, seed=p.seed_base)][: p.limit]
            else:
                filters: dict[str, Any] = {"robot": list(p.robots), "task": p.task, "variant": p.variant, "success": True}
                if p.backgrounds is not None:
                    filters["background"] = list(p.backgrounds)
                metas = store.list(**filters)
            for m in metas:
                seen.setdefault(m.id, m)
        return list(seen.values())


def stable_hash(obj: Any) -> str:
    """A short hash of JSON-able data (sorted keys): cache keys and cell ids."""
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


# -- methods ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Method:
    """A method of the paper, as switches.

    Attributes:
        name: registry key.
        label: the paper's row label.
        camera: "wrist" or "exterior".
        pretrain: contrastive pretraining of the encoder before BC.
        shared_head: one action head for all robots (else one per robot).
        other_robots: train on the other robots' data (False: the target robot's only).
        block_n: relabel actions as achieved pose changes every n steps (`blocking_relabel`)
            and evaluate with the blocking controller at n× speed; None: no relabelling.
    """

    name: str
    label: str
    camera: str = "wrist"
    pretrain: bool = True
    shared_head: bool = False
    other_robots: bool = True
    block_n: int | None = None

    @property
    def controller(self) -> str:
        return "nonblocking" if self.block_n is None else "blocking"


METHODS: Final[dict[str, Method]] = {
    m.name: m
    for m in (
        Method("polybot", "Polybot"),
        Method("no_contrastive", "Polybot w/o Contr.", pretrain=False),
        Method("naive_multi_robot", "Naive Multi-Robot", camera="exterior", pretrain=False),
        Method("single_robot", "Single Robot", pretrain=False, other_robots=False),
        Method("contrastive_blocking", "Contr. + Blocking", shared_head=True, block_n=DEFAULT_BLOCK_N),
    )
}


def get_method(name: str) -> Method:
    """A method by name; an unknown name raises an error listing the valid ones."""
    if name not in METHODS:
        raise UnknownNameError("method", name, list(METHODS))
    return METHODS[name]


# -- budgets and plans --------------------------------------------------------------------------
@dataclass(frozen=True)
class Budget:
    """How much to train and evaluate (the paper: 1000 updates an epoch, 10 layouts).

    Attributes:
        contrastive_epochs / bc_epochs / updates_per_epoch / batch_size: training length.
        layouts: evaluation layouts.
        max_steps: steps per evaluation episode (None: `DEFAULT_MAX_STEPS` of the family).
        checkpoint_every: updates between checkpoints.
        num_threads: torch threads (None: leave).
        augment: image augmentations on (paper) or off.
    """

    contrastive_epochs: int = 1
    bc_epochs: int = 1
    updates_per_epoch: int = 1000
    batch_size: int = 64
    layouts: tuple[int, ...] = tuple(range(10))
    max_steps: int | None = None
    checkpoint_every: int = 1000
    num_threads: int | None = None
    augment: bool = True


@dataclass(frozen=True)
class CellPlan:
    """Everything a grid cell needs, resolved.

    Attributes:
        method / robot / scenario / setting / seed: the cell's coordinates.
        task / variant: the scenario's task variant.
        query: the BC (and contrastive) training set.
        contrastive: pretraining config, None for no pretraining.
        bc: BC config (task vocabulary and heads named explicitly).
        block_n: relabelling block length (None: none).
        controller / speed_scale / max_steps / layouts: evaluation.
    """

    method: str
    robot: str
    scenario: str
    setting: str
    seed: int
    task: str
    variant: str
    query: DataQuery
    contrastive: Any  # ContrastiveConfig | None
    bc: Any  # BCConfig
    block_n: int | None
    controller: str
    speed_scale: float
    max_steps: int
    layouts: tuple[int, ...] = field(default_factory=tuple)

    def to_dict(self) -> dict[str, Any]:
        return {
            "method": self.method,
            "robot": self.robot,
            "scenario": self.scenario,
            "setting": self.setting,
            "seed": self.seed,
            "task": self.task,
            "variant": self.variant,
            "query": self.query.to_dict(),
            "contrastive": None if self.contrastive is None else self.contrastive.to_dict(),
            "bc": self.bc.to_dict(),
            "block_n": self.block_n,
            "controller": self.controller,
            "speed_scale": self.speed_scale,
            "max_steps": self.max_steps,
            "layouts": list(self.layouts),
        }


def build_query(method: Method, robot: str, scenario: str, setting: str, *, seed_base: int = 0, few_shot_k: int = FEW_SHOT_K) -> DataQuery:
    """The training set of a method for a target robot, scenario and setting (module docstring)."""
    task, variant = _scenario(scenario)
    if robot not in ROBOTS:
        raise UnknownNameError("robot", robot, ROBOTS)
    if setting not in SETTINGS:
        raise UnknownNameError("setting", setting, SETTINGS)
    others = tuple(r for r in ROBOTS if r != robot)
    parts = [QueryPart("shared", ROBOTS if method.other_robots else (robot,), task, None)]
    if method.other_robots:
        parts.append(QueryPart("target_other", others, task, variant))
    if setting == "few_shot":
        parts.append(QueryPart("few_shot", (robot,), task, variant, backgrounds=(0,), limit=few_shot_k, seed_base=seed_base))
    return DataQuery(tuple(parts))


def resolve(method: Method | str, robot: str, scenario: str, setting: str, budget: Budget = Budget(), seed: int = 0, *, seed_base: int = 0) -> CellPlan:
    """Resolve a method for (target robot, scenario, setting) into a `CellPlan`."""
    from polybot.learn.augment import AugmentConfig
    from polybot.learn.train import BCConfig, ContrastiveConfig

    m = get_method(method) if isinstance(method, str) else method
    task, variant = _scenario(scenario)
    query = build_query(m, robot, scenario, setting, seed_base=seed_base)
    augment = AugmentConfig() if budget.augment else None
    loop = {
        "batch_size": budget.batch_size,
        "updates_per_epoch": budget.updates_per_epoch,
        "seed": seed,
        "camera": m.camera,
        "augment": augment,
        "checkpoint_every": budget.checkpoint_every,
        "num_threads": budget.num_threads,
    }
    contrastive = ContrastiveConfig(epochs=budget.contrastive_epochs, **loop) if m.pretrain else None
    tasks = tuple(sorted({eval_task_key(p.task, p.variant) for p in query.parts} | {eval_task_key(task, variant)}))
    bc = BCConfig(epochs=budget.bc_epochs, shared_head=m.shared_head, tasks=tasks, robots=query.robots, **loop)
    n = m.block_n
    steps = budget.max_steps if budget.max_steps is not None else DEFAULT_MAX_STEPS[task]
    return CellPlan(
        method=m.name,
        robot=robot,
        scenario=scenario,
        setting=setting,
        seed=seed,
        task=task,
        variant=variant,
        query=query,
        contrastive=contrastive,
        bc=bc,
        block_n=n,
        controller=m.controller,
        speed_scale=float(n or 1),
        max_steps=steps if n is None else -(-steps // n),  # a blocking action covers n steps
        layouts=tuple(budget.layouts),
    )


def with_budget(plan: CellPlan, **changes: Any) -> CellPlan:
    """A copy of a plan with fields replaced (tests, quick runs)."""
    return replace(plan, **changes)


def _scenario(scenario: str) -> tuple[str, str]:
    if scenario not in SCENARIOS:
        raise UnknownNameError("scenario", scenario, list(SCENARIOS))
    return SCENARIOS[scenario], scenario


def describe(methods: Sequence[str] | None = None) -> str:
    """One line per method (for the command line)."""
    rows = [METHODS[n] for n in (methods or METHODS)]
    return "\n".join(f"{m.name:22s} {m.label:20s} camera={m.camera} pretrain={m.pretrain} shared_head={m.shared_head} other_robots={m.other_robots} block_n={m.block_n}" for m in rows)
