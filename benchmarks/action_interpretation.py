"""Action-interpretation error: the same commanded delta poses, replayed on every robot.

For each robot the identical sequence of 7-D actions is stepped through the shared environment
with the non-blocking controller; at every step we record the L2 distance between the
commanded translation delta (Δp^c, what the environment asked for) and the achieved one
(p_{t+1} − p_t). The paper's appendix plots this per timestep and finds WidowX > Sawyer > Franka.

Two sequences, shaped like the paper's two task families:
- pick_place: reach down, close the gripper, lift, carry sideways, lower, open, retreat;
- shelf: the same with a yaw and pitch of the wrist while carrying (6-DoF motion).
Each sequence is smoothed and has a little seeded jitter, like a person's teleoperation.

    python benchmarks/action_interpretation.py [--png FILE] [--json]
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import emit, machine, parser  # noqa: E402

import polybot  # noqa: E402


def _segments(rows: list[tuple[int, list[float]]]) -> np.ndarray:
    return np.concatenate([np.tile(np.asarray(a, float), (n, 1)) for n, a in rows])


def action_sequence(kind: str, seed: int = 0) -> np.ndarray:
    """A teleoperation-like action sequence (T × 7) for "pick_place" or "shelf"."""
    if kind == "pick_place":
        rows = [
            (6, [0.3, 0.2, -0.6, 0, 0, 0, -1]),
            (4, [0.0, 0.0, -0.4, 0, 0, 0, -1]),
            (4, [0.0, 0.0, 0.0, 0, 0, 0, 1]),
            (6, [0.0, 0.0, 0.7, 0, 0, 0, 1]),
            (8, [-0.2, -0.6, 0.0, 0, 0, 0, 1]),
            (5, [0.0, 0.0, -0.5, 0, 0, 0, 1]),
            (3, [0.0, 0.0, 0.0, 0, 0, 0, -1]),
            (6, [-0.2, 0.3, 0.6, 0, 0, 0, -1]),
        ]
    elif kind == "shelf":
        rows = [
            (6, [0.2, -0.3, -0.6, 0, 0, 0, -1]),
            (4, [0.0, 0.0, -0.4, 0, 0, 0, -1]),
            (4, [0.0, 0.0, 0.0, 0, 0, 0, 1]),
            (6, [0.0, 0.0, 0.7, 0, 0.0, 0.0, 1]),
            (8, [0.4, 0.5, 0.2, 0.0, 0.5, 0.6, 1]),
            (6, [0.5, 0.0, -0.2, 0.0, 0.3, 0.0, 1]),
            (3, [0.0, 0.0, 0.0, 0, 0, 0, -1]),
            (8, [-0.5, -0.3, 0.2, 0.0, -0.5, -0.6, -1]),
        ]
    else:
        raise ValueError(f"unknown sequence {kind!r}; valid: pick_place, shelf")
    actions = _segments(rows)
    rng = np.random.default_rng(seed)
    actions[:, :6] += rng.normal(0.0, 0.05, size=(len(actions), 6))
    kernel = np.array([0.25, 0.5, 0.25])  # a hand never changes direction instantly
    for j in range(6):
        actions[:, j] = np.convolve(np.pad(actions[:, j], 1, mode="edge"), kernel, mode="valid")
    return np.clip(actions, -1.0, 1.0)


def replay(robot: str, actions: np.ndarray, seed: int = 0) -> np.ndarray:
    """Per-step ‖Δp^c − Δp^achieved‖ (m) of an action sequence on one robot."""
    env = polybot.make_env(robot, controller="nonblocking", seed=seed)
    env.reset()
    errors = []
    for a in actions:
        _, info = env.step(a)
        errors.append(float(np.linalg.norm(info["commanded_delta_pos"] - info["achieved_delta_pos"])))
    env.close()
    return np.array(errors)


def plot(errors: dict[str, dict[str, np.ndarray]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(errors), figsize=(5.5 * len(errors), 3.6), squeeze=False)
    for ax, (kind, per_robot) in zip(axes[0], errors.items()):
        for robot, err in per_robot.items():
            ax.plot(1000 * err, label=f"{robot} (mean {1000 * err.mean():.1f} mm)")
        ax.set_title(f"{kind}: commanded vs achieved Δ translation")
        ax.set_xlabel("timestep")
        ax.set_ylabel("L2 error (mm)")
        ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    p = parser(__doc__.splitlines()[0])
    p.add_argument("--png", type=Path, default=Path("docs/img/action_interpretation.png"))
    p.add_argument("--seeds", type=int, default=3, help="jitter seeds averaged per sequence")
    args = p.parse_args()
    errors: dict[str, dict[str, np.ndarray]] = {}
    figures: dict[str, object] = {"machine": machine()}
    for kind in ("pick_place", "shelf"):
        errors[kind] = {}
        for robot in polybot.robots.names():
            runs = [replay(robot, action_sequence(kind, seed), seed) for seed in range(args.seeds)]
            errors[kind][robot] = np.mean(runs, axis=0)
            figures[f"{kind}_{robot}_mean_err_mm"] = round(1000 * float(np.mean(runs)), 3)
        order = sorted(errors[kind], key=lambda r: -errors[kind][r].mean())
        figures[f"{kind}_order"] = " > ".join(order)
        print(f"{kind:10s} " + "  ".join(f"{r}: {1000 * errors[kind][r].mean():6.2f} mm" for r in polybot.robots.names()) + f"   order: {' > '.join(order)}")
    plot(errors, args.png)
    figures["png"] = str(args.png)
    print(f"plot written to {args.png}")
    emit(figures, args.json)


if __name__ == "__main__":
    main()
