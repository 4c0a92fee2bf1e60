"""Control steps per second of the shared environment, both 64×64 cameras rendered, one core.

Each robot runs `--steps` control steps at 10 Hz (0.1 s of simulated time each: 50 physics
substeps, the robot's servo loop, IK, and two 64×64 renders) under a smooth teleoperation-like
action stream. The process is pinned to one core first. Also reports the shared IK's solve
times as met inside those episodes (warm-started from the current joints).

    python benchmarks/env_step.py [--steps N] [--json]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit, machine, parser, pin_to_one_core  # noqa: E402

import polybot  # noqa: E402


def smooth_actions(n: int, seed: int) -> np.ndarray:
    t = np.arange(n)[:, None]
    rng = np.random.default_rng(seed)
    freq, phase = rng.uniform(0.03, 0.12, size=(1, 7)), rng.uniform(0, 2 * np.pi, size=(1, 7))
    actions = 0.6 * np.sin(freq * t + phase)
    actions[:, 3:6] *= 0.4
    actions[:, 6] = np.sign(actions[:, 6])
    return actions


def run(robot: str, steps: int, hz: float) -> dict[str, float]:
    env = polybot.make_env(robot, hz=hz, seed=0)
    env.reset()
    solve_s: list[float] = []
    solve = env.ik.solve

    def timed_solve(*args, **kwargs):
        t0 = time.perf_counter()
        result = solve(*args, **kwargs)
        solve_s.append(time.perf_counter() - t0)
        return result

    env.ik.solve = timed_solve  # type: ignore[method-assign]
    actions = smooth_actions(steps, seed=1)
    for a in actions[:20]:  # warm-up: caches, first renders
        env.step(a)
    solve_s.clear()
    t0 = time.perf_counter()
    for k, a in enumerate(actions):
        if k and k % 200 == 0:
            env.reset()
        env.step(a)
    elapsed = time.perf_counter() - t0
    env.close()
    solve_ms = 1e3 * np.array(solve_s)
    return {
        "steps_per_s": steps / elapsed,
        "x_real_time": steps / elapsed / hz,
        "ik_median_ms": float(np.median(solve_ms)),
        "ik_p99_ms": float(np.percentile(solve_ms, 99)),
    }


def main() -> None:
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=1000)
    p.add_argument("--hz", type=float, default=10.0)
    args = p.parse_args()
    core = pin_to_one_core()
    figures: dict[str, object] = {"machine": machine(), "core": core, "steps": args.steps, "hz": args.hz}
    print(f"{'robot':8s} {'steps/s':>9s} {'×real':>7s} {'IK med ms':>10s} {'IK p99 ms':>10s}")
    for robot in polybot.robots.names():
        r = run(robot, args.steps, args.hz)
        print(f"{robot:8s} {r['steps_per_s']:9.0f} {r['x_real_time']:7.1f} {r['ik_median_ms']:10.3f} {r['ik_p99_ms']:10.3f}")
        figures.update({f"{robot}_{k}": round(v, 4) for k, v in r.items()})
    emit(figures, args.json)


if __name__ == "__main__":
    main()
