"""A tiny real dataset, collected once per test session (~5 s on 2 cores).

Franka is the target robot of scenario S1: shared pick/place on every robot (1 demo each),
S1 on the two other robots (1 each) and 5 S1 demos on the Franka (the few-shot set).
"""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def tiny_store_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from polybot.collect import CollectionPlan, collect, plan_collection

    root = tmp_path_factory.mktemp("evaluate_store")
    jobs = (
        plan_collection(None, "pick_place", (0,), 1).jobs
        + plan_collection(["widowx", "sawyer"], "pick_place", (0,), 1, variants="S1").jobs
        + plan_collection(["franka"], "pick_place", (0,), 5, variants="S1").jobs
    )
    summary = collect(CollectionPlan("tiny", jobs), root, workers=0, progress=False)
    assert summary.succeeded >= 9, summary.table()
    return root
