"""How often the shared IK reaches random reachable targets, and how long a cold solve takes.

Targets are the forward kinematics of random in-limit joint configurations within ±`spread`
rad of home; each is solved from home. A target counts as reached within 1 mm and 0.01 rad.
The 6-joint WidowX has no redundancy, so some targets near the edge of its workspace (or
behind a joint limit from where the solver starts) are missed; this reports its rate honestly.

    python benchmarks/ik_reach.py [--targets N] [--json]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit, machine, parser, pin_to_one_core  # noqa: E402

import polybot  # noqa: E402
from polybot.control.ik import IKSolver  # noqa: E402
from polybot.control.rotations import quat_geodesic_distance  # noqa: E402


def reach_rate(robot: str, targets: int, spread: float, seed: int = 0) -> dict[str, float]:
    ik = IKSolver(polybot.robots.get(robot))
    home = np.array(ik.spec.home)
    rng = np.random.default_rng(seed)
    hits, times = 0, []
    for _ in range(targets):
        q = np.clip(home + rng.uniform(-spread, spread, len(home)), ik.lower, ik.upper)
        pos, quat = ik.fk(q)
        t0 = time.perf_counter()
        res = ik.solve(pos, quat, home)
        times.append(time.perf_counter() - t0)
        got_pos, got_quat = ik.fk(res.q)
        hits += np.linalg.norm(got_pos - pos) <= 1e-3 and quat_geodesic_distance(got_quat, quat) <= 0.01
    ms = 1e3 * np.array(times)
    return {"rate": hits / targets, "cold_median_ms": float(np.median(ms)), "cold_p99_ms": float(np.percentile(ms, 99))}


def main() -> None:
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--targets", type=int, default=1000)
    args = p.parse_args()
    pin_to_one_core()
    figures: dict[str, object] = {"machine": machine(), "targets": args.targets}
    print(f"{'robot':8s} {'spread':>7s} {'reached':>8s} {'median ms':>10s} {'p99 ms':>8s}")
    for robot in polybot.robots.names():
        for spread in (0.5, 1.0):
            r = reach_rate(robot, args.targets, spread)
            print(f"{robot:8s} {spread:7.1f} {100 * r['rate']:7.1f}% {r['cold_median_ms']:10.3f} {r['cold_p99_ms']:8.3f}")
            figures.update({f"{robot}_spread{spread}_{k}": round(v, 4) for k, v in r.items()})
    emit(figures, args.json)


if __name__ == "__main__":
    main()
