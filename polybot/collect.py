"""Collecting scripted demonstrations at scale: a plan of jobs, run by worker processes.

    plan (data: jobs) ──► drop the jobs the store already holds ──► K worker processes
                                                                      │  env cache, collect_episode,
                                                                      │  DatasetStore.add
                                                                      ▼
                          parent: hands out jobs, progress bar, per-job results ──► summary table

**Jobs.** A job is `(robot, task, variant, background, source, seed)`: one scripted demonstration
(`polybot.experts.collect_episode`) in one environment. A `CollectionPlan` is a named tuple of
jobs, made by `plan_collection` or a preset (`preset("quick")`, `preset("paper")`).

**Seeds** are a pure function of the job's place in the registries, so a plan re-made later, or
a sub-plan (one robot, one background), gives exactly the same seeds::

    seed = seed_base + 10_000_000·r + 100_000·v + 10_000·b + i

with r the robot's position in `polybot.robots.names()`, v the variant's position in
`polybot.sim.tasks.all_variants()` (registration order: pick_place shared, S1, S2, S3, shelf
shared, S4, S5), b the background index and i the episode index within its (robot, variant,
background) group (0 ≤ i < 10,000). Seed 10_200_017 with seed_base 0 is thus franka (r = 1),
pick_place/S2 (v = 2), background 0, episode 17. Distinct groups never share a seed, so every
robot and background sees different start layouts (coverage, as in the paper's data). The
registries only ever append; reordering them would change every seed.

**Presets.**

- `quick` (27 demos): 3 robots × {pick_place, shelf} shared × background 0 × 2 episodes (12),
  plus 3 robots × S1–S5 × background 0 × 1 episode (15) — every robot × variant appears once,
  so `polybot data sheet` has a row for each. Well under a minute on 2 cores.
- `paper` (3,150 demos), the paper's protocol: shared data 3 robots × {pick_place, shelf} ×
  3 backgrounds × 50 (900), and target data for each of S1–S5 on *every* robot × 3 backgrounds
  × 50 (2,250); training configurations later choose which two robots' target data to use.
  The **few-shot target sets** (5 demos on the target robot) are not collected separately: they
  are a subset of the target data, the first 5 successful episodes (in episode order) on
  background 0 — see `few_shot_episodes`. One collection thus serves zero-shot (target data of
  two other robots) and few-shot (plus 5 of the target robot's own) configurations.

**Where the catalog is written from.** The workers: each opens its own `DatasetStore` on the
same folder and adds its episodes itself (the store takes concurrent adds from several
processes; SQLite serialises the catalog rows, files have unique names). That keeps the
expensive part of an add — compressing ~2 MB of frames and fsyncing — parallel, and only a small
`JobResult` travels back to the parent. A crash of anything at any moment therefore leaves what
the store guarantees after a crash: committed episodes, possibly an orphan file (a complete
episode whose row never committed: `polybot data verify` lists it; collection does not adopt it,
the job simply runs again).

**Resumable.** Before running, jobs whose (robot, task, variant, background, source, seed)
already has a row are dropped (whatever its success), and each worker checks once more right
before a job, so two collectors on one store rarely duplicate work. Re-running the same command
after a crash or Ctrl-C finishes the plan; re-running a finished plan does nothing.

**Failures.** A demo whose task predicate does not hold at the end is stored with
`success=False` (the store keeps it flagged; loaders filter it). An exception in a job is caught
in the worker and reported as that job's error; the run goes on, and nothing is stored, so the
next run retries it. A worker process that dies (segfault, OOM kill) has its in-flight job
reported as an error and is replaced. Workers die with the parent (Linux `PR_SET_PDEATHSIG`; on
other systems they notice within a second that their parent is gone), so killing a collection
never leaves writers behind.

Workers are started with the 'spawn' method, one BLAS/OpenMP thread each, `MUJOCO_GL=egl`,
and keep an LRU cache of environments keyed by (robot, task, variant, background); the parent
hands a worker further jobs of the same environment while there are any.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import multiprocessing as mp
import os
import queue
import signal
import sys
import time
import traceback
from collections import OrderedDict, deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Final, TextIO

import polybot
from polybot import robots as robot_registry
from polybot.data.episode import SOURCES, Episode, EpisodeMeta
from polybot.data.store import DatasetStore
from polybot.errors import InvalidArgumentError, UnknownNameError
from polybot.experts.scripted import collect_episode
from polybot.sim.backgrounds import background_indices, get_background
from polybot.sim.tasks import all_variants, get_variant, task_names, variant_names

SEED_ROBOT_STRIDE: Final = 10_000_000
SEED_VARIANT_STRIDE: Final = 100_000
SEED_BACKGROUND_STRIDE: Final = 10_000
MAX_EPISODES_PER_GROUP: Final = SEED_BACKGROUND_STRIDE
DEFAULT_NOISE: Final = 0.06
PAPER_EPISODES: Final = 50
FEW_SHOT_EPISODES: Final = 5
SHARED_TASKS: Final = ("pick_place", "shelf")
TARGET_VARIANTS: Final = (("pick_place", "S1"), ("pick_place", "S2"), ("pick_place", "S3"), ("shelf", "S4"), ("shelf", "S5"))
ENV_CACHE_SIZE: Final = 4
_FAULT_ENV: Final = "POLYBOT_COLLECT_FAULT"  # tests only: "raise:SEED" or "kill:SEED"

EnvKey = tuple[str, str, str | None, int]


# -- the plan -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Job:
    """One demonstration to collect.

    Attributes:
        robot: robot name.
        task: task family ("pick_place", "shelf").
        variant: None for the shared task, else "S1"…"S5".
        background: background index.
        source: episode source recorded in the store ("expert" for the scripted demonstrator).
        seed: the `reset` seed (start layout and the expert's own randomness).
    """

    robot: str
    task: str
    variant: str | None
    background: int
    source: str
    seed: int

    @property
    def env_key(self) -> EnvKey:
        """What identifies the environment the job runs in."""
        return (self.robot, self.task, self.variant, self.background)

    @property
    def group(self) -> tuple[str, str, str | None]:
        """(robot, task, variant): the rows of the summary table."""
        return (self.robot, self.task, self.variant)

    def __str__(self) -> str:
        return f"{self.robot} {self.task}/{self.variant or 'shared'} bg{self.background} seed {self.seed}"


@dataclass(frozen=True)
class CollectionPlan:
    """A named, ordered list of jobs (no duplicates). Plans add: `quick + extra`."""

    name: str
    jobs: tuple[Job, ...]

    def __post_init__(self) -> None:
        seen: dict[Job, None] = dict.fromkeys(self.jobs)
        object.__setattr__(self, "jobs", tuple(seen))

    def __len__(self) -> int:
        return len(self.jobs)

    def __iter__(self) -> Iterator[Job]:
        return iter(self.jobs)

    def __add__(self, other: CollectionPlan) -> CollectionPlan:
        return CollectionPlan(f"{self.name}+{other.name}", self.jobs + other.jobs)

    def counts(self) -> dict[tuple[str, str, str | None, int], int]:
        """Jobs per (robot, task, variant, background), in plan order."""
        out: dict[tuple[str, str, str | None, int], int] = {}
        for job in self.jobs:
            out[job.env_key] = out.get(job.env_key, 0) + 1
        return out

    def describe(self) -> str:
        """A table of the plan: jobs per robot × task × variant × background."""
        lines = [f"plan {self.name!r}: {len(self)} demonstrations", f"  {'robot':8s} {'task':11s} {'variant':7s} {'bg':>3s} {'demos':>6s}"]
        for (robot, task, variant, bg), n in self.counts().items():
            lines.append(f"  {robot:8s} {task:11s} {variant or 'shared':7s} {bg:3d} {n:6d}")
        return "\n".join(lines)


def job_seed(robot: str, task: str, variant: str | None, background: int, episode: int, seed_base: int = 0) -> int:
    """The seed of episode `episode` of a (robot, task, variant, background) group (module docstring)."""
    r = robot_registry.names().index(robot_registry.get(robot).name)
    spec = get_variant(task, variant)
    v = [(s.task, s.variant) for s in all_variants()].index((spec.task, spec.variant))
    get_background(background)
    if not 0 <= episode < MAX_EPISODES_PER_GROUP:
        raise InvalidArgumentError(f"episode index must be in 0..{MAX_EPISODES_PER_GROUP - 1}; got {episode}")
    return seed_base + SEED_ROBOT_STRIDE * r + SEED_VARIANT_STRIDE * v + SEED_BACKGROUND_STRIDE * background + episode


def _parse_variant(value: str | None) -> str | None:
    """'shared' / 'none' / None → None; anything else unchanged (validated later)."""
    if value is None or value.lower() in ("shared", "none"):
        return None
    return value


def _check_int(name: str, value: Any, low: int, high: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < low or (high is not None and value > high):
        bound = f"in {low}..{high}" if high is not None else f">= {low}"
        raise InvalidArgumentError(f"{name} must be an integer {bound}; got {value!r}")
    return value


def resolve_variants(tasks: Sequence[str], variants: Iterable[str | None] | str | None) -> list[tuple[str, str | None]]:
    """(task, variant) pairs for tasks × variants: each variant goes with the task it belongs to.

    Args:
        tasks: task names.
        variants: None / "shared" (the shared task), "S1"…"S5", "all" (every variant of the
            tasks), or a collection of those. A task that gets no variant is an error, as is a
            variant that belongs to none of the tasks.
    """
    tasks = list(dict.fromkeys(tasks))
    if not tasks:
        raise InvalidArgumentError(f"name at least one task; valid tasks: {', '.join(task_names())}")
    for task in tasks:
        variant_names(task)  # unknown task → error listing the valid ones
    if variants is None or isinstance(variants, str):
        variants = [variants]
    wanted = [_parse_variant(v) for v in variants]
    pairs: list[tuple[str, str | None]] = []
    if "all" in wanted:
        pairs = [(t, v) for t in tasks for v in variant_names(t)]
        wanted = [v for v in wanted if v != "all"]
    for v in wanted:
        owners = [t for t in tasks if v in variant_names(t)]
        if not owners:
            valid = sorted({"shared"} | {x for t in tasks for x in variant_names(t) if x is not None})
            raise UnknownNameError(f"variant of {'/'.join(tasks)}", v, valid + ["all"])
        pairs += [(t, v) for t in owners]
    order = {(s.task, s.variant): k for k, s in enumerate(all_variants())}
    pairs = sorted(dict.fromkeys(pairs), key=lambda p: (tasks.index(p[0]), order[p]))
    for task in tasks:
        if not any(t == task for t, _ in pairs):
            shown = ", ".join("shared" if v is None else v for v in variant_names(task))
            raise InvalidArgumentError(f"none of the variants given belong to task {task}; its variants: {shown}")
    return pairs


def plan_collection(
    robots: Iterable[str] | str | None = None,
    tasks: Iterable[str] | str = ("pick_place",),
    backgrounds: Iterable[int] | int = (0,),
    episodes: int = PAPER_EPISODES,
    seed: int = 0,
    *,
    variants: Iterable[str | None] | str | None = None,
    source: str = "expert",
    first_episode: int = 0,
    name: str = "custom",
) -> CollectionPlan:
    """Jobs for robots × (task, variant) × backgrounds × episodes, with deterministic seeds.

    Args:
        robots: robot names; None for every robot.
        tasks: task names.
        backgrounds: background indices.
        episodes: demonstrations per (robot, task, variant, background).
        seed: seed_base of the seed formula (module docstring).
        variants: see `resolve_variants`; None means the shared task only.
        source: episode source ("expert").
        first_episode: index of the first episode of each group (to extend a collection:
            `first_episode=50, episodes=50` gives episodes 50–99).
        name: the plan's name, recorded in each episode's `extra`.

    Raises:
        UnknownNameError: a robot, task, variant or background that does not exist (the message
            lists the valid names).
        InvalidArgumentError: counts out of range.
    """
    robot_list = robot_registry.names() if robots is None else ([robots] if isinstance(robots, str) else list(robots))
    if not robot_list:
        raise InvalidArgumentError(f"name at least one robot; valid robots: {', '.join(robot_registry.names())}")
    for r in robot_list:
        robot_registry.get(r)
    task_list = [tasks] if isinstance(tasks, str) else list(tasks)
    pairs = resolve_variants(task_list, variants)
    bg_list = [backgrounds] if isinstance(backgrounds, int) else list(backgrounds)
    if not bg_list:
        raise InvalidArgumentError(f"name at least one background; valid backgrounds: {background_indices()}")
    for b in bg_list:
        if isinstance(b, bool) or not isinstance(b, int):
            raise InvalidArgumentError(f"backgrounds are integers; got {b!r}")
        get_background(b)
    _check_int("episodes", episodes, 0, MAX_EPISODES_PER_GROUP)
    _check_int("first_episode", first_episode, 0)
    if first_episode + episodes > MAX_EPISODES_PER_GROUP:
        raise InvalidArgumentError(f"episode indices must stay below {MAX_EPISODES_PER_GROUP}; got {first_episode}+{episodes}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InvalidArgumentError(f"seed must be a non-negative integer; got {seed!r}")
    if source not in SOURCES:
        raise InvalidArgumentError(f"source must be one of {list(SOURCES)}; got {source!r}")
    jobs = [
        Job(r, task, variant, b, source, job_seed(r, task, variant, b, i, seed))
        for r in dict.fromkeys(robot_list)
        for task, variant in pairs
        for b in dict.fromkeys(bg_list)
        for i in range(first_episode, first_episode + episodes)
    ]
    return CollectionPlan(name, tuple(jobs))


def preset(name: str, seed: int = 0) -> CollectionPlan:
    """A named plan: "quick" or "paper" (contents in the module docstring)."""
    if name == "quick":
        shared = plan_collection(None, SHARED_TASKS, (0,), 2, seed, name="quick")
        targets = [plan_collection(None, t, (0,), 1, seed, variants=v, name="quick") for t, v in TARGET_VARIANTS]
    elif name == "paper":
        shared = plan_collection(None, SHARED_TASKS, background_indices(), PAPER_EPISODES, seed, name="paper")
        targets = [plan_collection(None, t, background_indices(), PAPER_EPISODES, seed, variants=v, name="paper") for t, v in TARGET_VARIANTS]
    else:
        raise UnknownNameError("preset", name, PRESETS)
    return CollectionPlan(name, shared.jobs + tuple(j for p in targets for j in p.jobs))


PRESETS: Final = ("quick", "paper")


def few_shot_episodes(
    store: DatasetStore,
    robot: str,
    task: str,
    variant: str | None,
    k: int = FEW_SHOT_EPISODES,
    *,
    background: int = 0,
    seed: int = 0,
) -> list[EpisodeMeta]:
    """The few-shot target set: the first `k` successful episodes, in episode order, of the
    paper preset's target data for (robot, task, variant) on `background`.

    Returns fewer than `k` if the store does not hold enough successful ones yet.
    """
    _check_int("k", k, 1)
    seeds = [job_seed(robot, task, variant, background, i, seed) for i in range(MAX_EPISODES_PER_GROUP)]
    by_seed = {m.seed: m for m in store.list(robot=robot, task=task, variant=variant, background=background, source="expert", success=True)}
    return [by_seed[s] for s in seeds if s in by_seed][:k]


# -- results ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class JobResult:
    """What running one job gave.

    Attributes:
        job: the job.
        episode_id: id of the stored episode (None if the job crashed or was found done).
        success: the task predicate at the end of the demo.
        length: steps recorded.
        fixed_states: the episode's fixed states.
        seconds: wall time of the job in its worker (collect + store).
        error: None, or what went wrong (exception type and message; "worker died ...").
        skipped: the worker found the job already stored (by another collector) and did nothing.
        finished_s: when the result reached `collect`, in seconds from its start.
    """

    job: Job
    episode_id: str | None = None
    success: bool = False
    length: int = 0
    fixed_states: tuple[int, ...] = ()
    seconds: float = 0.0
    error: str | None = None
    skipped: bool = False
    finished_s: float = 0.0


@dataclass(frozen=True)
class GroupSummary:
    """One row of the summary table: a robot × task × variant, over its backgrounds.

    Attributes:
        planned: jobs of the plan in this group.
        skipped: already in the store before this run (or found done by a worker).
        attempted: run now (stored or crashed).
        succeeded: stored with success=True.
        failed: stored with success=False.
        errors: crashed (nothing stored).
    """

    robot: str
    task: str
    variant: str | None
    planned: int = 0
    skipped: int = 0
    attempted: int = 0
    succeeded: int = 0
    failed: int = 0
    errors: int = 0

    @property
    def success_rate(self) -> float:
        """Successful among the demos recorded now (NaN if none were)."""
        n = self.succeeded + self.failed
        return self.succeeded / n if n else math.nan


@dataclass(frozen=True)
class CollectionSummary:
    """What `collect` did.

    Attributes:
        plan: the plan's name.
        root: the dataset folder.
        planned: jobs in the plan.
        skipped: jobs already stored before the run.
        results: one per job run now, in completion order.
        groups: per robot × task × variant, in plan order.
        elapsed_s: wall time of the run, worker start-up included.
        workers: worker processes started (0: nothing to run, or it ran in the calling process).
        worker_deaths: worker processes that died and were replaced.
    """

    plan: str
    root: Path
    planned: int
    skipped: int
    results: tuple[JobResult, ...]
    groups: tuple[GroupSummary, ...]
    elapsed_s: float
    workers: int
    worker_deaths: int = 0

    @property
    def attempted(self) -> int:
        return sum(not r.skipped for r in self.results)

    @property
    def succeeded(self) -> int:
        return sum(r.error is None and not r.skipped and r.success for r in self.results)

    @property
    def failed(self) -> int:
        return sum(r.error is None and not r.skipped and not r.success for r in self.results)

    @property
    def errors(self) -> tuple[JobResult, ...]:
        return tuple(r for r in self.results if r.error is not None)

    @property
    def demos_per_min(self) -> float:
        """Demonstrations stored per minute of wall time (start-up included)."""
        stored = self.succeeded + self.failed
        return 60.0 * stored / self.elapsed_s if self.elapsed_s > 0 else math.nan

    @property
    def ok(self) -> bool:
        """No job crashed, and if any demo was recorded now, at least one succeeded."""
        recorded = self.succeeded + self.failed
        return not self.errors and (recorded == 0 or self.succeeded > 0)

    def table(self) -> str:
        """The summary table (per robot × task × variant) and a totals line."""
        head = f"{'robot':8s} {'task':11s} {'variant':7s} {'planned':>7s} {'stored':>7s} {'attempted':>9s} {'succeeded':>9s} {'errors':>6s} {'success':>8s}"
        lines = [head, "-" * len(head)]
        for g in self.groups:
            rate = "-" if math.isnan(g.success_rate) else f"{100 * g.success_rate:7.0f}%"
            lines.append(
                f"{g.robot:8s} {g.task:11s} {g.variant or 'shared':7s} {g.planned:7d} {g.skipped:7d} {g.attempted:9d} "
                f"{g.succeeded:9d} {g.errors:6d} {rate:>8s}"
            )
        lines.append("-" * len(head))
        recorded = self.succeeded + self.failed
        rate = f"{100 * self.succeeded / recorded:.0f}%" if recorded else "-"
        lines.append(
            f"plan {self.plan}: {self.planned} planned, {self.skipped} already stored, {self.attempted} attempted, "
            f"{self.succeeded} succeeded, {self.failed} failed (stored, flagged), {len(self.errors)} errors; "
            f"success {rate}; {self.elapsed_s:.1f} s " + (f"on {self.workers} workers" if self.workers else "in this process")
            + (f" ({self.demos_per_min:.0f} demos/min)" if recorded else "")
        )
        return "\n".join(lines)


def _summarise(plan: CollectionPlan, root: Path, skipped: Sequence[Job], results: Sequence[JobResult], elapsed_s: float, workers: int, deaths: int) -> CollectionSummary:
    rows: OrderedDict[tuple[str, str, str | None], dict[str, int]] = OrderedDict()
    for job in plan:
        rows.setdefault(job.group, dict(planned=0, skipped=0, attempted=0, succeeded=0, failed=0, errors=0))["planned"] += 1
    for job in skipped:
        rows[job.group]["skipped"] += 1
    for r in results:
        row = rows[r.job.group]
        if r.skipped:
            row["skipped"] += 1
            continue
        row["attempted"] += 1
        if r.error is not None:
            row["errors"] += 1
        elif r.success:
            row["succeeded"] += 1
        else:
            row["failed"] += 1
    groups = tuple(GroupSummary(robot, task, variant, **counts) for (robot, task, variant), counts in rows.items())
    return CollectionSummary(plan.name, root, len(plan), len(skipped), tuple(results), groups, elapsed_s, workers, deaths)


# -- running one job (in a worker, or in the calling process) ------------------------------------
class _EnvCache:
    """The last few environments a worker used, keyed by (robot, task, variant, background)."""

    def __init__(self, size: int = ENV_CACHE_SIZE) -> None:
        self.size = size
        self._envs: OrderedDict[EnvKey, Any] = OrderedDict()

    def get(self, job: Job) -> Any:
        key = job.env_key
        if key in self._envs:
            self._envs.move_to_end(key)
            return self._envs[key]
        while len(self._envs) >= self.size:
            self._close(self._envs.popitem(last=False)[1])
        env = polybot.make_env(job.robot, task=job.task, variant=job.variant, background=job.background)
        self._envs[key] = env
        return env

    def drop(self, job: Job) -> None:
        """Forget a job's environment (after an exception its state is suspect)."""
        env = self._envs.pop(job.env_key, None)
        if env is not None:
            self._close(env)

    def close(self) -> None:
        while self._envs:
            self._close(self._envs.popitem()[1])

    @staticmethod
    def _close(env: Any) -> None:
        with contextlib.suppress(Exception):
            env.close()


def _fault(seed: int) -> None:
    """Test-only fault injection (POLYBOT_COLLECT_FAULT="raise:SEED" or "kill:SEED")."""
    spec = os.environ.get(_FAULT_ENV)
    if not spec:
        return
    kind, _, at = spec.partition(":")
    if at and int(at) == seed:
        if kind == "kill":
            os.kill(os.getpid(), signal.SIGKILL)
        raise RuntimeError(f"injected fault at seed {seed}")


def run_job(job: Job, store: DatasetStore, envs: _EnvCache, *, noise: float = DEFAULT_NOISE, plan: str = "custom") -> JobResult:
    """Collect and store one demonstration; exceptions become the result's `error`."""
    t0 = time.perf_counter()
    try:
        if store.exists(job.robot, job.task, job.variant, job.background, job.source, job.seed):
            return JobResult(job, skipped=True, seconds=time.perf_counter() - t0)
        _fault(job.seed)
        env = envs.get(job)
        episode: Episode = collect_episode(env, job.seed, source=job.source, noise=noise)
        extra = {**episode.meta.extra, "collector": "polybot.collect", "expert": "scripted", "noise": noise, "plan": plan, "polybot": polybot.__version__}
        episode = replace(episode, meta=replace(episode.meta, extra=extra))
        episode_id = store.add(episode)
        m = episode.meta
        return JobResult(job, episode_id, m.success, m.length, m.fixed_states, time.perf_counter() - t0)
    except Exception as exc:  # one bad episode must not end the run: report it and go on
        envs.drop(job)
        detail = traceback.format_exc(limit=-3).strip().splitlines()
        where = next((line.strip() for line in reversed(detail) if line.strip().startswith("File ")), "")
        return JobResult(job, error=f"{type(exc).__name__}: {exc}" + (f" ({where})" if where else ""), seconds=time.perf_counter() - t0)


# -- worker processes ---------------------------------------------------------------------------
_THREAD_VARS: Final = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")


@contextlib.contextmanager
def _child_environment() -> Iterator[None]:
    """Environment variables the spawned workers start with: one BLAS/OpenMP thread, EGL."""
    saved = {k: os.environ.get(k) for k in (*_THREAD_VARS, "MUJOCO_GL")}
    for k in _THREAD_VARS:
        os.environ[k] = "1"
    os.environ.setdefault("MUJOCO_GL", "egl")
    # 'spawn' re-runs the parent's main script in each child; a main that is not a file
    # (`python -`, some embedders) cannot be re-run, and the workers never need it.
    main = sys.modules.get("__main__")
    main_file = getattr(main, "__file__", None)
    hide_main = main is not None and main_file is not None and getattr(main, "__spec__", None) is None and not os.path.isfile(main_file)
    if hide_main:
        del main.__file__
    try:
        yield
    finally:
        if hide_main:
            main.__file__ = main_file
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _die_with_parent() -> None:
    """Ask Linux to SIGKILL this process when its parent dies (a no-op elsewhere)."""
    if not sys.platform.startswith("linux"):
        return
    with contextlib.suppress(Exception):
        import ctypes

        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


def _worker_main(worker_id: int, root: str, noise: float, plan: str, parent_pid: int, tasks: Any, results: Any) -> None:
    """A worker's loop: take (index, job) from `tasks`, put ("done", worker_id, index, result)."""
    _die_with_parent()
    if os.getppid() != parent_pid:
        return
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    if "torch" in sys.modules:  # pragma: no cover - the workers never import torch themselves
        sys.modules["torch"].set_num_threads(1)
    store = DatasetStore(root, check=False)
    envs = _EnvCache()
    try:
        while True:
            try:
                item = tasks.get(timeout=1.0)
            except queue.Empty:
                if os.getppid() != parent_pid:
                    return  # orphaned: the parent is gone
                continue
            if item is None:
                return
            index, job = item
            results.put(("done", worker_id, index, run_job(job, store, envs, noise=noise, plan=plan)))
    finally:
        envs.close()
        store.close()


@dataclass
class _Worker:
    id: int
    process: Any
    tasks: Any
    current: int | None = None
    last_key: EnvKey | None = None
    stopping: bool = False


class _Scheduler:
    """Hands jobs to workers, keeping each on one environment while it has jobs left."""

    def __init__(self, jobs: Sequence[Job]) -> None:
        self.jobs = jobs
        self.pending: OrderedDict[EnvKey, deque[int]] = OrderedDict()
        for i, job in enumerate(jobs):
            self.pending.setdefault(job.env_key, deque()).append(i)

    def __bool__(self) -> bool:
        return bool(self.pending)

    def next_for(self, worker: _Worker, busy_keys: set[EnvKey]) -> int | None:
        if not self.pending:
            return None
        key = worker.last_key if worker.last_key in self.pending else None
        if key is None:
            free = [k for k in self.pending if k not in busy_keys]
            key = max(free or self.pending, key=lambda k: len(self.pending[k]))
        q = self.pending[key]
        index = q.popleft()
        if not q:
            del self.pending[key]
        return index

    def drain(self) -> list[int]:
        """Every index not yet handed out (the scheduler is empty afterwards)."""
        out = [i for q in self.pending.values() for i in q]
        self.pending.clear()
        return out


def _run_in_workers(
    jobs: Sequence[Job], root: Path, n_workers: int, noise: float, plan: str, on_result: Callable[[JobResult], None]
) -> int:
    """Run jobs on `n_workers` spawned processes, each result to `on_result`; returns worker deaths."""
    ctx = mp.get_context("spawn")
    results_q = ctx.Queue()
    scheduler = _Scheduler(jobs)
    workers: dict[int, _Worker] = {}
    done: set[int] = set()
    deaths = 0
    max_deaths = max(3, 2 * n_workers)
    next_id = 0

    def start_worker() -> _Worker:
        nonlocal next_id
        tasks_q = ctx.Queue()
        proc = ctx.Process(
            target=_worker_main,
            args=(next_id, str(root), noise, plan, os.getpid(), tasks_q, results_q),
            name=f"polybot-collect-{next_id}",
            daemon=True,
        )
        with _child_environment():
            proc.start()
        w = _Worker(next_id, proc, tasks_q)
        workers[next_id] = w
        next_id += 1
        return w

    def record(result: JobResult, index: int) -> None:
        if index in done:
            return
        done.add(index)
        on_result(result)

    def feed(w: _Worker) -> None:
        busy = {workers[o].last_key for o in workers if o != w.id and workers[o].current is not None and workers[o].last_key is not None}
        index = scheduler.next_for(w, busy)  # type: ignore[arg-type]
        if index is None:
            w.current = None
            if not w.stopping:
                w.tasks.put(None)
                w.stopping = True
            return
        w.current = index
        w.last_key = jobs[index].env_key
        w.tasks.put((index, jobs[index]))

    def handle(msg: tuple[Any, ...]) -> None:
        _, wid, index, result = msg
        record(result, index)
        w = workers.get(wid)
        if w is not None and w.current == index:
            feed(w)

    def reap() -> None:
        nonlocal deaths
        for w in list(workers.values()):
            if w.process.is_alive():
                continue
            del workers[w.id]  # first, so that draining below hands it no new job
            # Its last messages may still be in the pipe: take them before judging.
            with contextlib.suppress(queue.Empty):
                while True:
                    handle(results_q.get(timeout=0.05))
            w.process.join(timeout=0)
            if w.stopping and (w.current is None or w.current in done):
                continue  # a normal exit after its stop sentinel
            deaths += 1
            if w.current is not None and w.current not in done:
                code = w.process.exitcode
                why = f"signal {-code}" if code is not None and code < 0 else f"exit code {code}"
                record(JobResult(jobs[w.current], error=f"worker process died ({why}) while running this job"), w.current)
            if scheduler and deaths <= max_deaths:
                feed(start_worker())
            elif scheduler:
                for i in scheduler.drain():
                    record(JobResult(jobs[i], error="not run: too many worker processes died"), i)

    try:
        for _ in range(min(n_workers, len(jobs))):
            feed(start_worker())
        last_reap = time.monotonic()
        while len(done) < len(jobs):
            try:
                handle(results_q.get(timeout=0.25))
                if time.monotonic() - last_reap < 1.0:
                    continue
            except queue.Empty:
                pass
            reap()  # at least once a second, even while other workers keep reporting
            last_reap = time.monotonic()
            if not workers and len(done) < len(jobs):  # defensive: nothing left to wait on
                for i in scheduler.drain() + [i for i in range(len(jobs)) if i not in done]:
                    record(JobResult(jobs[i], error="not run: no worker left"), i)
    finally:
        for w in workers.values():
            if not w.stopping:
                with contextlib.suppress(Exception):
                    w.tasks.put(None)
        deadline = time.monotonic() + 10.0
        for w in workers.values():
            w.process.join(timeout=max(0.0, deadline - time.monotonic()))
            if w.process.is_alive():
                w.process.terminate()
                w.process.join(timeout=5.0)
        for w in workers.values():
            w.tasks.close()
            w.tasks.cancel_join_thread()
        results_q.close()
        results_q.cancel_join_thread()
    return deaths


# -- progress -----------------------------------------------------------------------------------
class Progress:
    """A progress bar on a stream: tqdm if it is installed, else a one-line printer.

    The fallback redraws one line with `\\r` on a terminal; on a pipe or file it prints a
    line at most every 10 s (and at the end), so logs stay short.
    """

    def __init__(self, total: int, *, desc: str = "collect", stream: TextIO | None = None, enabled: bool = True) -> None:
        self.total = total
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled and total > 0
        self.n = self.ok = self.failed = self.errors = 0
        self.desc = desc
        self._t0 = time.perf_counter()
        self._last_draw = 0.0
        self._tqdm: Any = None
        if self.enabled:
            try:
                from tqdm import tqdm
            except ImportError:
                self._tty = bool(getattr(self.stream, "isatty", lambda: False)())
            else:
                self._tqdm = tqdm(total=total, desc=desc, file=self.stream, unit="demo", dynamic_ncols=True)

    def update(self, result: JobResult) -> None:
        self.n += 1
        if result.error is not None:
            self.errors += 1
        elif not result.skipped:
            self.ok += result.success
            self.failed += not result.success
        if not self.enabled:
            return
        if result.error is not None:
            self._write_line(f"error: {result.job}: {result.error}")
        if self._tqdm is not None:
            self._tqdm.set_postfix(ok=self.ok, failed=self.failed, errors=self.errors, refresh=False)
            self._tqdm.update(1)
            return
        now = time.perf_counter()
        if self.n == self.total or (self._tty and now - self._last_draw > 0.1) or now - self._last_draw > 10.0:
            self._draw(now)

    def _line(self, now: float) -> str:
        elapsed = now - self._t0
        rate = self.n / elapsed if elapsed > 0 else 0.0
        eta = (self.total - self.n) / rate if rate > 0 else math.inf
        eta_s = "--:--" if math.isinf(eta) else f"{int(eta // 60):02d}:{int(eta % 60):02d}"
        width = 24
        filled = int(width * self.n / self.total)
        return (
            f"{self.desc} [{'#' * filled}{'.' * (width - filled)}] {self.n}/{self.total} "
            f"ok {self.ok} failed {self.failed} errors {self.errors}  {60 * rate:.0f}/min  eta {eta_s}"
        )

    def _draw(self, now: float) -> None:
        self._last_draw = now
        if self._tty:
            self.stream.write("\r" + self._line(now) + "\x1b[K")
        else:
            self.stream.write(self._line(now) + "\n")
        self.stream.flush()

    def _write_line(self, text: str) -> None:
        if self._tqdm is not None:
            self._tqdm.write(text, file=self.stream)
            return
        self.stream.write(("\r\x1b[K" if self._tty else "") + text + "\n")
        self.stream.flush()
        if self._tty and self.n:
            self._draw(time.perf_counter())

    def close(self) -> None:
        if not self.enabled:
            return
        if self._tqdm is not None:
            self._tqdm.close()
        elif self._tty:
            self.stream.write("\n")
            self.stream.flush()


# -- the entry point ----------------------------------------------------------------------------
def pending_jobs(plan: CollectionPlan, store: DatasetStore) -> tuple[list[Job], list[Job]]:
    """(to run, already stored): the plan's jobs split by whether the store holds their key."""
    by_key: OrderedDict[tuple[str, str, str | None, int, str], list[Job]] = OrderedDict()
    for job in plan:
        by_key.setdefault((job.robot, job.task, job.variant, job.background, job.source), []).append(job)
    todo: list[Job] = []
    done: list[Job] = []
    for (robot, task, variant, bg, source), jobs in by_key.items():
        missing = set(store.missing_seeds(robot, task, variant, bg, source, [j.seed for j in jobs]))
        for j in jobs:
            (todo if j.seed in missing else done).append(j)
    order = {j: k for k, j in enumerate(plan.jobs)}
    return sorted(todo, key=order.__getitem__), sorted(done, key=order.__getitem__)


def default_workers() -> int:
    """One worker per usable CPU."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def collect(
    plan: CollectionPlan,
    data: Path | str,
    *,
    workers: int | None = None,
    noise: float = DEFAULT_NOISE,
    progress: bool = True,
    stream: TextIO | None = None,
) -> CollectionSummary:
    """Run a plan into the dataset at `data`, skipping jobs already stored.

    Args:
        plan: the jobs.
        data: dataset folder (created if needed).
        workers: worker processes; None for one per CPU; 0 runs the jobs in this process
            (no start-up cost; for debugging and small tests).
        noise: the scripted expert's action-noise level (recorded in each episode's `extra`;
            not part of the resume key).
        progress: draw a progress bar on `stream` (default stderr).

    Returns:
        The summary (see `CollectionSummary`; `.table()` formats it).
    """
    n_workers = default_workers() if workers is None else _check_int("workers", workers, 0)
    if not (isinstance(noise, (int, float)) and math.isfinite(noise) and noise >= 0):
        raise InvalidArgumentError(f"noise must be a non-negative number; got {noise!r}")
    t0 = time.perf_counter()
    root = Path(data)
    results: list[JobResult] = []
    with DatasetStore(root) as store:
        todo, done = pending_jobs(plan, store)
        bar = Progress(len(todo), desc=f"collect {plan.name}", stream=stream, enabled=progress)

        def on_result(result: JobResult) -> None:
            results.append(replace(result, finished_s=time.perf_counter() - t0))
            bar.update(result)

        deaths = 0
        try:
            if n_workers == 0 or not todo:
                envs = _EnvCache()
                try:
                    for job in todo:
                        on_result(run_job(job, store, envs, noise=noise, plan=plan.name))
                finally:
                    envs.close()
            else:
                deaths = _run_in_workers(todo, root, n_workers, noise, plan.name, on_result)
        finally:
            bar.close()
    used = min(n_workers, len(todo))  # 0 when nothing ran or it ran in this process
    return _summarise(plan, root, done, results, time.perf_counter() - t0, used, deaths)


# -- command line (`polybot collect`) ------------------------------------------------------------
def add_cli_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of `polybot collect`."""
    from polybot.data.cli import add_data_argument

    grid = p.add_argument_group("what to collect (or --preset)")
    grid.add_argument("--preset", choices=PRESETS, help="a named plan: quick (27 demos) or paper (3,150 demos)")
    grid.add_argument("--robot", nargs="+", metavar="R", help="robots (default: all)")
    grid.add_argument("--task", nargs="+", metavar="T", help="tasks: pick_place, shelf")
    grid.add_argument("--variant", nargs="+", metavar="V", help="variants: shared (default), S1-S5, or all")
    grid.add_argument("--background", nargs="+", type=int, metavar="B", help="backgrounds (default: 0)")
    grid.add_argument("--episodes", type=int, metavar="N", help=f"demos per robot × variant × background (default {PAPER_EPISODES})")
    grid.add_argument("--first-episode", type=int, default=0, metavar="I", help="index of the first episode of each group (default 0)")
    p.add_argument("--seed", type=int, default=0, help="seed base of the plan's seeds (default 0)")
    p.add_argument("--workers", type=int, default=None, metavar="K", help="worker processes (default: one per CPU; 0: in this process)")
    add_data_argument(p)
    p.add_argument("--dry-run", action="store_true", help="print the plan and what is already stored; collect nothing")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")


def plan_from_args(args: argparse.Namespace) -> CollectionPlan:
    """The plan an argument namespace of `polybot collect` asks for."""
    if args.preset is not None:
        given = [f"--{n.replace('_', '-')}" for n in ("robot", "task", "variant", "background", "episodes") if getattr(args, n) is not None]
        if given or args.first_episode:
            raise InvalidArgumentError(f"--preset fixes the plan; drop {', '.join(given) or '--first-episode'}")
        return preset(args.preset, seed=args.seed)
    if args.task is None:
        raise InvalidArgumentError(f"say what to collect: --task (valid tasks: {', '.join(task_names())}) or --preset ({', '.join(PRESETS)})")
    return plan_collection(
        args.robot,
        args.task,
        args.background if args.background is not None else (0,),
        args.episodes if args.episodes is not None else PAPER_EPISODES,
        args.seed,
        variants=args.variant,
        first_episode=args.first_episode,
    )


def run_cli(args: argparse.Namespace) -> int:
    """`polybot collect`: exit 0 when every job ran; 1 when some crashed or none succeeded."""
    from polybot.data.cli import data_dir

    plan = plan_from_args(args)
    root = data_dir(args)
    if args.dry_run:
        print(plan.describe())
        with DatasetStore(root) as store:
            todo, done = pending_jobs(plan, store)
        print(f"{len(done)} already stored in {root}, {len(todo)} to collect")
        return 0
    try:
        summary = collect(plan, root, workers=args.workers, progress=not args.no_progress)
    except KeyboardInterrupt:
        print("polybot collect: interrupted; what was stored is kept — run the same command again to resume", file=sys.stderr)
        return 130
    print(summary.table())
    print(f"dataset: {root}")
    if summary.errors:
        print(
            f"polybot collect: {len(summary.errors)} of {summary.attempted} episodes crashed (errors above); "
            "nothing was stored for them — run the same command again to retry them",
            file=sys.stderr,
        )
        for r in summary.errors[:10]:
            print(f"  {r.job}: {r.error}", file=sys.stderr)
        return 1
    if not summary.ok:
        print(f"polybot collect: none of the {summary.attempted} demonstrations succeeded; check the expert and the scene", file=sys.stderr)
        return 1
    return 0


__all__ = [
    "CollectionPlan",
    "CollectionSummary",
    "GroupSummary",
    "Job",
    "JobResult",
    "PRESETS",
    "Progress",
    "collect",
    "few_shot_episodes",
    "job_seed",
    "pending_jobs",
    "plan_collection",
    "preset",
    "resolve_variants",
    "run_job",
]
