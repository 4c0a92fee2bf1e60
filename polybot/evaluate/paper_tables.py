"""The paper's four tables (Yang, Sadigh, Finn, CoRL 2023, section 5), copied from its .tex.

Success rates over 10 evaluation layouts, as {table: {(robot, method): (S1, S2, S3, S4, S5)}}.
The blocking ablation's rows carry no robot label in the paper; its Polybot rows equal the main
table's Franka, Sawyer and WidowX rows in that order, so those labels are given here.
"""

from __future__ import annotations

from typing import Final

SCENARIO_ORDER: Final = ("S1", "S2", "S3", "S4", "S5")

PAPER: Final[dict[str, dict[tuple[str, str], tuple[float, ...]]]] = {
    "main": {  # Table 1: few-shot transfer
        ("franka", "polybot"): (0.9, 0.8, 0.9, 1.0, 0.9),
        ("franka", "naive_multi_robot"): (0.4, 0.3, 0.3, 0.0, 0.0),
        ("franka", "single_robot"): (0.2, 0.2, 0.0, 0.0, 0.0),
        ("sawyer", "polybot"): (0.9, 0.9, 0.7, 0.9, 0.7),
        ("sawyer", "naive_multi_robot"): (0.3, 0.2, 0.2, 0.0, 0.0),
        ("sawyer", "single_robot"): (0.2, 0.1, 0.0, 0.0, 0.0),
        ("widowx", "polybot"): (0.9, 1.0, 0.7, 0.8, 0.7),
        ("widowx", "naive_multi_robot"): (0.4, 0.1, 0.2, 0.0, 0.0),
        ("widowx", "single_robot"): (0.3, 0.2, 0.0, 0.0, 0.0),
    },
    "zero_shot": {  # Table 2
        ("franka", "polybot"): (0.4, 0.6, 0.0, 0.4, 0.0),
        ("franka", "contrastive_blocking"): (0.3, 0.3, 0.0, 0.0, 0.0),
        ("sawyer", "polybot"): (0.6, 0.5, 0.0, 0.4, 0.0),
        ("sawyer", "contrastive_blocking"): (0.6, 0.3, 0.0, 0.0, 0.0),
        ("widowx", "polybot"): (0.4, 0.4, 0.0, 0.5, 0.0),
        ("widowx", "contrastive_blocking"): (0.4, 0.3, 0.0, 0.0, 0.0),
    },
    "contrastive_ablation": {  # Table 3
        ("franka", "polybot"): (0.9, 0.8, 0.9, 1.0, 0.9),
        ("franka", "no_contrastive"): (0.8, 0.5, 0.7, 0.6, 0.7),
        ("sawyer", "polybot"): (0.9, 0.9, 0.7, 0.9, 0.7),
        ("sawyer", "no_contrastive"): (0.7, 0.5, 0.4, 0.6, 0.7),
        ("widowx", "polybot"): (0.9, 1.0, 0.7, 0.8, 0.7),
        ("widowx", "no_contrastive"): (0.8, 0.7, 0.7, 0.6, 0.7),
    },
    "blocking_ablation": {  # Table 4 (few-shot)
        ("franka", "polybot"): (0.9, 0.8, 0.9, 1.0, 0.9),
        ("franka", "contrastive_blocking"): (0.8, 0.6, 0.0, 0.0, 0.0),
        ("sawyer", "polybot"): (0.9, 0.9, 0.7, 0.9, 0.7),
        ("sawyer", "contrastive_blocking"): (0.9, 0.9, 0.0, 0.0, 0.0),
        ("widowx", "polybot"): (0.9, 1.0, 0.7, 0.8, 0.7),
        ("widowx", "contrastive_blocking"): (0.8, 0.9, 0.0, 0.0, 0.0),
    },
}

PAPER_EPISODES: Final = 10
"""Evaluation episodes behind each of the paper's numbers (10 start layouts)."""


def paper_value(table: str, robot: str, method: str, scenario: str) -> float | None:
    """The paper's success rate for a cell, None where the paper has no such cell."""
    row = PAPER.get(table, {}).get((robot, method))
    return None if row is None else row[SCENARIO_ORDER.index(scenario)]
