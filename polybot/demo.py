"""`polybot demo`: build every robot, drive a short scripted motion through the shared
environment, and write a contact sheet of wrist and exterior views plus a per-robot summary."""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

import polybot
from polybot.atomic import atomic_write
from polybot.control.env import PolybotEnv

# A reach-grasp-lift-carry motion in the shared action frame (same for every robot).
SCRIPT: tuple[tuple[int, tuple[float, ...]], ...] = (
    (14, (0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0)),
    (5, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)),
    (8, (0.0, 0.0, 0.8, 0.0, 0.0, 0.0, 1.0)),
    (8, (0.0, 0.8, 0.0, 0.0, 0.0, 0.6, 1.0)),
    (5, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0)),
)
SNAPSHOT_STEPS = (0, 19, 27, 35)  # start, grasped, lifted, carried
UPSCALE = 3


@dataclass
class RobotSummary:
    robot: str
    display_name: str
    joints: int
    reach_m: float
    steps_per_s: float
    mean_action_error_mm: float
    ik_failures: int


def _actions() -> list[np.ndarray]:
    return [np.array(a, dtype=float) for n, a in SCRIPT for _ in range(n)]


def run_robot(robot: str, seed: int = 0) -> tuple[RobotSummary, list[tuple[str, np.ndarray]]]:
    """Drive the script on one robot; return its summary and labelled snapshots."""
    env = PolybotEnv(robot, seed=seed)
    obs = env.reset()
    wrist, exterior = [("wrist t=0", obs["wrist"])], [("exterior t=0", obs["exterior"])]
    errors, ik_failures = [], 0
    start = time.perf_counter()
    for k, action in enumerate(_actions(), start=1):
        obs, info = env.step(action)
        errors.append(np.linalg.norm(info["commanded_delta_pos"] - info["achieved_delta_pos"]))
        ik_failures += not info["ik_success"]
        if k in SNAPSHOT_STEPS:
            wrist.append((f"wrist t={k}", obs["wrist"]))
            exterior.append((f"exterior t={k}", obs["exterior"]))
    elapsed = time.perf_counter() - start
    env.close()
    spec = env.spec
    summary = RobotSummary(
        robot=robot,
        display_name=spec.display_name,
        joints=spec.n_joints,
        reach_m=spec.reach_m,
        steps_per_s=len(errors) / elapsed,
        mean_action_error_mm=1000 * float(np.mean(errors)),
        ik_failures=ik_failures,
    )
    return summary, wrist + exterior


def contact_sheet(rows: list[tuple[str, list[tuple[str, np.ndarray]]]]) -> Image.Image:
    """One row per robot of labelled 64×64 frames, shown enlarged without smoothing."""
    size = 64 * UPSCALE
    label_h, pad = 18, 4
    n_cols = max(len(frames) for _, frames in rows)
    sheet = Image.new("RGB", (n_cols * (size + pad) + pad, len(rows) * (size + label_h + pad) + pad), (24, 24, 28))
    draw = ImageDraw.Draw(sheet)
    for r, (robot, frames) in enumerate(rows):
        y = pad + r * (size + label_h + pad)
        for c, (label, img) in enumerate(frames):
            x = pad + c * (size + pad)
            sheet.paste(Image.fromarray(img).resize((size, size), Image.NEAREST), (x, y + label_h))
            draw.text((x + 2, y + 3), f"{robot} {label}", fill=(230, 230, 230))
    return sheet


def run_demo(out: Path) -> list[RobotSummary]:
    """Run the demo on every robot, write the contact sheet to `out`, return the summaries."""
    summaries, rows = [], []
    for robot in polybot.robots.names():
        summary, frames = run_robot(robot)
        summaries.append(summary)
        rows.append((robot, frames))
    with atomic_write(out) as f:
        contact_sheet(rows).save(f, format="PNG")
    return summaries


def format_summary(summaries: list[RobotSummary]) -> str:
    lines = [f"{'robot':8s} {'name':26s} {'joints':>6s} {'reach m':>8s} {'steps/s':>8s} {'|Δp^c−Δp| mm':>13s} {'IK misses':>9s}"]
    for s in summaries:
        lines.append(
            f"{s.robot:8s} {s.display_name:26s} {s.joints:6d} {s.reach_m:8.3f} {s.steps_per_s:8.0f} {s.mean_action_error_mm:13.2f} {s.ik_failures:9d}"
        )
    return "\n".join(lines)
