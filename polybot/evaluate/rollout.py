"""Rollouts: run a policy on a robot from a task's fixed evaluation layouts.

    policy(obs) -> action ──► PolybotEnv.step ──► info["success"]   (layout 0 … 9, one episode each)
                                   │
                      EvalResult: k of n, success rate, Wilson 95% interval, per-layout rows,
                                  optional uint8 frames (wrist / exterior) for replay

A policy is any callable `obs -> action` (7-D in [-1, 1]); an object with a `reset()` method has
it called at the start of every episode. A `PolicyRunner` (a trained BC policy) is wrapped by
`runner_policy` with the variant's task key, the robot and the runner's camera. `RandomPolicy`
is the floor every learned policy must beat.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Final

import numpy as np

from polybot.errors import InvalidArgumentError
from polybot.evaluate.stats import wilson_interval

PolicyFn = Callable[[Mapping[str, Any]], np.ndarray]

DEFAULT_MAX_STEPS: Final = {"pick_place": 120, "shelf": 160}
"""Steps per evaluation episode (the scripted expert needs ~65–75 on pick/place; ours, not the paper's)."""
FRAME_CAMERAS: Final = ("wrist", "exterior")


def eval_task_key(task: str, variant: str | None) -> str:
    """The one-hot vocabulary name of a task variant (as `polybot.learn.task_key`)."""
    return f"{task}/{variant}" if variant else task


class RandomPolicy:
    """Uniform random actions in [-1, 1]^7 (gripper included), reproducible from a seed.

    `reset()` restarts the stream, so every episode of an evaluation sees the same sequence.
    """

    def __init__(self, seed: int = 0) -> None:
        self.seed = int(seed)
        self._rng = np.random.default_rng(self.seed)

    def reset(self) -> None:
        self._rng = np.random.default_rng(self.seed)

    def __call__(self, obs: Mapping[str, Any]) -> np.ndarray:
        return self._rng.uniform(-1.0, 1.0, size=7)


class runner_policy:  # noqa: N801  (a callable adaptor; reads like a function at call sites)
    """Adapt a `PolicyRunner` to `obs -> action` for one task variant and robot.

    Args:
        runner: the trained policy.
        task_key: task name in the runner's vocabulary ("pick_place/S1").
        robot: the head to act with.
    """

    def __init__(self, runner: Any, task_key: str, robot: str) -> None:
        self.runner = runner
        self.task = runner.task_index(task_key)
        self.robot = robot
        self.camera = runner.camera
        if robot not in runner.robots:
            from polybot.errors import UnknownNameError

            raise UnknownNameError("robot", robot, runner.robots)

    def __call__(self, obs: Mapping[str, Any]) -> np.ndarray:
        return self.runner.act(obs[self.camera], self.task, self.robot)


@dataclass
class LayoutResult:
    """One evaluation episode.

    Attributes:
        layout: fixed evaluation layout index.
        success: the task predicate held (`info["success"]`) at some step.
        steps: steps run (stops at the first success).
        events: subtask events reached, with the step each first held.
    """

    layout: int
    success: bool
    steps: int
    events: dict[str, int] = field(default_factory=dict)


@dataclass
class EvalResult:
    """An evaluation of one policy on one robot × task variant.

    Attributes:
        robot / task / variant / background / controller: what ran.
        k / n: successes and episodes.
        success_rate: k / n (0.0 when n = 0).
        interval: Wilson 95% interval (lower, upper).
        per_layout: one `LayoutResult` per episode, in layout order.
        frames: with `save_frames`, {camera: [(T+1, S, S, 3) uint8 per episode]} (first frame is
            the reset observation); else None.
    """

    robot: str
    task: str
    variant: str | None
    background: int
    controller: str
    k: int
    n: int
    success_rate: float
    interval: tuple[float, float]
    per_layout: list[LayoutResult]
    frames: dict[str, list[np.ndarray]] | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values (frames left out; see `save_frames`)."""
        d = asdict(self)
        d.pop("frames")
        d["interval"] = list(self.interval)
        return d

    def save_frames(self, folder: str | Path) -> list[Path]:
        """Write each episode's frames to `<folder>/layout_<i>.npz` (keys: the cameras)."""
        if self.frames is None:
            raise InvalidArgumentError("this evaluation kept no frames; run it with save_frames=True")
        out = Path(folder)
        out.mkdir(parents=True, exist_ok=True)
        paths = []
        for i, row in enumerate(self.per_layout):
            p = out / f"layout_{row.layout}.npz"
            np.savez_compressed(p, **{cam: self.frames[cam][i] for cam in self.frames})
            paths.append(p)
        (out / "index.json").write_text(json.dumps(self.to_dict(), indent=1))
        return paths


def evaluate_policy(
    policy: PolicyFn | Any,
    robot: str,
    task: str,
    variant: str | None,
    *,
    layouts: Iterable[int] = range(10),
    background: int = 0,
    controller: str = "nonblocking",
    max_steps: int | None = None,
    save_frames: bool = False,
    env_kwargs: Mapping[str, Any] | None = None,
    stop_on_success: bool = True,
    progress: Callable[[LayoutResult], None] | None = None,
) -> EvalResult:
    """Run `policy` once from each fixed evaluation layout of (task, variant) on `robot`.

    Args:
        policy: `obs -> action` callable (optionally with `reset()`), or a `PolicyRunner`
            (wrapped by `runner_policy` with the variant's task key and this robot).
        robot / task / variant / background: the environment (`polybot.make_env`).
        layouts: evaluation layout indices (0–9).
        controller: "nonblocking" or "blocking".
        max_steps: steps per episode; default `DEFAULT_MAX_STEPS[task]`.
        save_frames: keep the wrist and exterior frames of every episode.
        env_kwargs: further `make_env` arguments (e.g. `max_lin_vel` for the blocking baseline).
        stop_on_success: end an episode at its first success (else run `max_steps`; success is
            then "held at some step").
        progress: called with each finished episode.
    """
    import polybot  # the simulator; imported here so the package's pure parts stay light

    from polybot.learn.inference import PolicyRunner

    layout_list = [int(i) for i in layouts]
    steps_cap = DEFAULT_MAX_STEPS.get(task, 150) if max_steps is None else int(max_steps)
    if steps_cap < 1:
        raise InvalidArgumentError(f"max_steps must be >= 1; got {max_steps}")
    fn = runner_policy(policy, eval_task_key(task, variant), robot) if isinstance(policy, PolicyRunner) else policy
    if not callable(fn):
        raise InvalidArgumentError(f"policy must be a callable obs -> action or a PolicyRunner; got {type(policy).__name__}")
    rows: list[LayoutResult] = []
    frames: dict[str, list[np.ndarray]] | None = {c: [] for c in FRAME_CAMERAS} if save_frames else None
    env = polybot.make_env(robot, task=task, variant=variant, background=background, controller=controller, **dict(env_kwargs or {}))
    try:
        for layout in layout_list:
            if hasattr(fn, "reset"):
                fn.reset()
            obs = env.reset(layout=layout)
            kept = {c: [obs[c].copy()] for c in FRAME_CAMERAS} if save_frames else None
            success, steps = False, 0
            while steps < steps_cap:
                action = np.clip(np.asarray(fn(obs), dtype=np.float64).reshape(-1), -1.0, 1.0)
                obs, info = env.step(action)
                steps += 1
                if kept is not None:
                    for c in FRAME_CAMERAS:
                        kept[c].append(obs[c].copy())
                if info["success"]:
                    success = True
                    if stop_on_success:
                        break
            row = LayoutResult(layout, success, steps, dict(env.event_steps))
            rows.append(row)
            if frames is not None and kept is not None:
                for c in FRAME_CAMERAS:
                    frames[c].append(np.stack(kept[c]).astype(np.uint8))
            if progress is not None:
                progress(row)
    finally:
        env.close()
    k, n = sum(r.success for r in rows), len(rows)
    return EvalResult(
        robot=robot,
        task=task,
        variant=variant,
        background=background,
        controller=controller,
        k=k,
        n=n,
        success_rate=k / n if n else 0.0,
        interval=wilson_interval(k, n),
        per_layout=rows,
        frames=frames,
    )
