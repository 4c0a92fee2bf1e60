"""Tasks, variants, backgrounds, evaluation layouts and success predicates."""

import json

import mujoco
import numpy as np
import pytest

import polybot
from polybot.control.rotations import euler_to_quat
from polybot.errors import InvalidArgumentError, UnknownNameError
from polybot.sim import objects as ob
from polybot.sim.backgrounds import background_indices
from polybot.sim.tasks import EVAL_LAYOUTS_FILE, all_variants, generate_eval_layouts, task_names, variant_names

COMBOS = [(v.task, v.variant) for v in all_variants()]


def test_task_and_variant_names():
    assert task_names() == ["pick_place", "shelf"]
    assert variant_names("pick_place") == [None, "S1", "S2", "S3"]
    assert variant_names("shelf") == [None, "S4", "S5"]
    assert background_indices() == [0, 1, 2]


@pytest.mark.parametrize("task,variant", COMBOS)
@pytest.mark.parametrize("background", [0, 1, 2])
def test_every_combination_builds_and_steps(robot, task, variant, background):
    env = polybot.make_env(robot, task=task, variant=variant, background=background, seed=1)
    obs = env.reset()
    for _ in range(2):
        obs, info = env.step([0.2, 0.0, -0.2, 0.0, 0.0, 0.0, -1.0])
    assert set(info["events"]) == {"grasped", "placed"} and info["success"] is False
    assert obs["wrist"].shape == (64, 64, 3) and obs["wrist"].std() > 5
    env.close()


def test_backgrounds_change_the_pictures():
    frames = []
    for b in (0, 1, 2):
        env = polybot.make_env("franka", task="pick_place", background=b, seed=0)
        frames.append(env.reset()["exterior"].astype(int))
    assert all(np.abs(frames[i] - frames[j]).mean() > 10 for i, j in ((0, 1), (0, 2), (1, 2)))


def test_bad_names_list_valid_ones():
    with pytest.raises(UnknownNameError, match="pick_place, shelf"):
        polybot.make_env("franka", task="stack")
    with pytest.raises(UnknownNameError, match="None, S1, S2, S3"):
        polybot.make_env("franka", task="pick_place", variant="S4")
    with pytest.raises(UnknownNameError, match="0, 1, 2"):
        polybot.make_env("franka", task="pick_place", background=3)


@pytest.mark.parametrize("task,variant", COMBOS)
def test_reset_is_deterministic_from_seed(task, variant):
    env = polybot.make_env("sawyer", task=task, variant=variant)
    a = env.reset(seed=4)
    layout_a, item_a = dict(env.layout), env.task.item_pose(env.data)
    b = env.reset(seed=4)
    assert env.layout == layout_a
    np.testing.assert_array_equal(env.task.item_pose(env.data), item_a)
    np.testing.assert_array_equal(a["wrist"], b["wrist"])
    env.reset(seed=5)
    assert env.layout != layout_a


def test_eval_layouts_are_stored_and_reproducible():
    stored = json.loads(EVAL_LAYOUTS_FILE.read_text())
    assert stored == generate_eval_layouts()
    assert set(stored) == {f"{t}/{v or 'shared'}" for t, v in COMBOS}
    assert all(len(layouts) == 10 for layouts in stored.values())


@pytest.mark.parametrize("task,variant", COMBOS)
def test_reset_to_eval_layout_places_objects_there(task, variant):
    stored = json.loads(EVAL_LAYOUTS_FILE.read_text())[f"{task}/{variant or 'shared'}"]
    for robot in ("widowx", "franka"):  # the same world layout on every robot
        env = polybot.make_env(robot, task=task, variant=variant)
        env.reset(layout=3)
        x, y, _ = stored[3][env.task.spec.item]
        np.testing.assert_allclose(env.task.item_pose(env.data)[:2], [x, y], atol=0.01)


def test_eval_layout_index_checked():
    env = polybot.make_env("franka", task="shelf")
    for bad in (-1, 10, 2.5, "3"):
        with pytest.raises(InvalidArgumentError, match="0–9"):
            env.reset(layout=bad)
    with pytest.raises(InvalidArgumentError, match="no evaluation layouts"):
        polybot.make_env("franka").reset(layout=0)


def test_same_task_differs_across_robots_by_a_base_translation():
    """The property fixed-state differences rely on: object poses seen from each base differ
    only by that robot's base offset."""
    seen = {}
    for robot in polybot.robots.names():
        env = polybot.make_env(robot, task="pick_place")
        env.reset(layout=0)
        seen[robot] = env.workcell.world_to_base(env.task.item_pose(env.data)[:3])
    offsets = {r: np.asarray(polybot.sim.workcell.WORKCELLS.get(r).base_pos) for r in seen}
    for r in seen:
        np.testing.assert_allclose(seen[r] + offsets[r], seen["widowx"] + offsets["widowx"], atol=1e-6)


# -- success predicates on hand-made states ------------------------------------------------------
def settle(env, steps=30):
    for _ in range(steps):
        env.step(np.zeros(7))


def put_item(env, pos, euler=(0.0, 0.0, 0.0)):
    adr = env.task.ids.item_qpos
    env.data.qpos[adr : adr + 3] = pos
    env.data.qpos[adr + 3 : adr + 7] = euler_to_quat(euler)
    env.data.qvel[:] = 0.0
    mujoco.mj_forward(env.model, env.data)


@pytest.mark.parametrize("variant", [None, "S1", "S2"])
def test_pick_place_predicate(variant):
    env = polybot.make_env("franka", task="pick_place", variant=variant)
    env.reset(layout=0)
    settle(env, 2)
    assert not env.step(np.zeros(7))[1]["success"]  # on the table: not placed
    centre, _ = env.task.fixture_pose(env.data, "container")
    put_item(env, centre + [0.01, -0.01, 0.03])
    settle(env)
    assert env.step(np.zeros(7))[1]["success"]
    put_item(env, centre + [ob.BIN_INNER_HALF + 0.05, 0.0, 0.02])  # beside the container
    settle(env)
    assert not env.step(np.zeros(7))[1]["success"]


def test_pen_predicate():
    env = polybot.make_env("widowx", task="pick_place", variant="S3")
    env.reset(layout=0)
    centre, _ = env.task.fixture_pose(env.data, "cup")
    put_item(env, centre + [0.0, 0.0, ob.PEN_HALF_LENGTH + 0.012], euler=(0.0, np.pi / 2, 0.0))  # upright in the cup
    settle(env)
    assert env.step(np.zeros(7))[1]["success"]
    put_item(env, centre + [0.0, -0.09, ob.PEN_RADIUS])  # lying beside it
    settle(env)
    assert not env.step(np.zeros(7))[1]["success"]


@pytest.mark.parametrize("variant,board,other", [(None, ob.SHELF_TOP_Z, ob.SHELF_LOW_Z), ("S4", ob.SHELF_TOP_Z, ob.SHELF_LOW_Z), ("S5", ob.SHELF_LOW_Z, ob.SHELF_TOP_Z)])
def test_shelf_predicate(variant, board, other):
    env = polybot.make_env("sawyer", task="shelf", variant=variant)
    env.reset(layout=1)
    settle(env, 2)
    assert not env.step(np.zeros(7))[1]["success"]  # still in its holder
    slot, target_board = env.task.compartment(env.data)
    assert target_board == board
    put_item(env, np.r_[slot, board + ob.BOOK_HALF[2] + 0.003], euler=(0.0, 0.0, np.pi / 2))
    settle(env)
    assert env.step(np.zeros(7))[1]["success"]
    shelf_pos, _ = env.task.fixture_pose(env.data, "shelf")
    other_xy = shelf_pos[:2] + ([ob.SHELF_LOW_OFFSET_X, 0.0] if other == ob.SHELF_LOW_Z else [0.0, 0.0])
    put_item(env, np.r_[other_xy, other + ob.BOOK_HALF[2] + 0.003], euler=(0.0, 0.0, np.pi / 2))
    settle(env)
    assert not env.step(np.zeros(7))[1]["success"]  # the wrong compartment


def test_grasped_needs_both_fingers_and_a_lift():
    env = polybot.make_env("franka", task="pick_place")
    env.reset(layout=0)
    _, info = env.step(np.zeros(7))
    assert not info["events"]["grasped"]
    assert not env.task.touching_both_fingers(env.data)
