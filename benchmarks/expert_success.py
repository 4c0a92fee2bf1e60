"""Scripted-expert success rate per robot × task × variant (the issue's ≥ 90% target).

Each cell runs `--episodes` demonstrations with seeds 0…N−1 on background 0 through the shared
environment (non-blocking controller) and counts the task's success predicate at the end.
Cells run in `--workers` processes.

    python benchmarks/expert_success.py [--episodes N] [--workers K] [--json]
"""

from __future__ import annotations

import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit, machine, parser  # noqa: E402


def run_cell(args: tuple[str, str, str | None, int, int]) -> tuple[str, str, str | None, int, int, float]:
    import polybot
    from polybot.experts import collect_episode

    robot, task, variant, episodes, background = args
    env = polybot.make_env(robot, task=task, variant=variant, background=background)
    t0 = time.perf_counter()
    ok = sum(collect_episode(env, seed).meta.success for seed in range(episodes))
    env.close()
    return robot, task, variant, ok, episodes, time.perf_counter() - t0


def main() -> None:
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=30)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--background", type=int, default=0)
    args = p.parse_args()
    import polybot
    from polybot.sim.tasks import all_variants

    cells = [(r, v.task, v.variant, args.episodes, args.background) for v in all_variants() for r in polybot.robots.names()]
    figures: dict[str, object] = {"machine": machine(), "episodes": args.episodes}
    with ProcessPoolExecutor(args.workers) as pool:
        results = list(pool.map(run_cell, cells))
    print(f"{'task':10s} {'variant':7s} " + " ".join(f"{r:>14s}" for r in polybot.robots.names()))
    for v in all_variants():
        row = [res for res in results if res[1] == v.task and res[2] == v.variant]
        print(f"{v.task:10s} {v.key:7s} " + " ".join(f"{ok:3d}/{n:<3d} {100 * ok / n:5.1f}%" for _, _, _, ok, n, _ in row))
        for robot, _, _, ok, n, _ in row:
            figures[f"{robot}/{v.task}/{v.key}"] = round(ok / n, 4)
    total = sum(r[5] for r in results)
    demos = sum(r[4] for r in results)
    print(f"{demos} demonstrations, {total / demos:.2f} s each on one core")
    emit(figures, args.json)


if __name__ == "__main__":
    main()
