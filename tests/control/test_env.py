"""The shared high-level environment: the paper's step(), observations, validation, resets."""

import time

import mujoco
import numpy as np
import pytest

import polybot
from polybot.control.controller import BlockingController, NonBlockingController
from polybot.control.env import MAX_LIN_VEL_M_S, MAX_ROT_VEL_RAD_S, limit_velocity
from polybot.control.rotations import euler_to_quat, quat_geodesic_distance, quat_mul
from polybot.errors import InvalidActionError, InvalidArgumentError, PolybotError, UnknownNameError


@pytest.fixture
def env(robot):
    e = polybot.make_env(robot, seed=3)
    yield e
    e.close()


def test_observation_contents(env):
    obs = env.reset()
    n = env.spec.n_joints
    assert obs["wrist"].shape == (64, 64, 3) and obs["wrist"].dtype == np.uint8
    assert obs["exterior"].shape == (64, 64, 3) and obs["exterior"].dtype == np.uint8
    assert obs["ee_pose"].shape == (7,) and obs["joint_positions"].shape == (n,) and obs["joint_velocities"].shape == (n,)
    assert 0.0 <= obs["gripper"] <= 1.0
    assert obs["wrist"].std() > 5 and obs["exterior"].std() > 5  # real pictures, not blank buffers
    assert not np.array_equal(obs["wrist"], obs["exterior"])


def test_ee_pose_is_in_base_frame(env):
    obs = env.reset()
    site_world = env.data.site_xpos[env.index.tcp_site]
    np.testing.assert_allclose(obs["ee_pose"][:3], env.workcell.world_to_base(site_world), atol=1e-9)
    assert np.linalg.norm(obs["ee_pose"][3:]) == pytest.approx(1.0)


def test_reset_is_deterministic_from_seed(env):
    a = env.reset(seed=11)
    block_a = env.object_pose_world()
    b = env.reset(seed=11)
    np.testing.assert_array_equal(a["wrist"], b["wrist"])
    np.testing.assert_array_equal(a["exterior"], b["exterior"])
    np.testing.assert_array_equal(block_a, env.object_pose_world())
    env.reset(seed=12)
    assert not np.allclose(block_a[:2], env.object_pose_world()[:2])


def test_steps_are_deterministic(robot):
    def run():
        e = polybot.make_env(robot, seed=5)
        e.reset()
        for k in range(5):
            obs, _ = e.step([0.5, -0.3, 0.2, 0.1, 0.0, -0.2, 1.0 if k > 2 else -1.0])
        e.close()
        return obs

    a, b = run(), run()
    np.testing.assert_array_equal(a["joint_positions"], b["joint_positions"])
    np.testing.assert_array_equal(a["wrist"], b["wrist"])


def test_commanded_pose_is_current_plus_limited_delta(env):
    env.reset()
    env.step([0.2, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0])  # start from a moving state
    action = np.array([0.4, -0.2, 0.3, 0.2, -0.1, 0.3, -1.0])
    obs, info = env.step(action)
    previous = info["previous_pose"]
    lin, rot = limit_velocity(action[:3], action[3:6], env.hz, env.max_lin_vel, env.max_rot_vel)
    np.testing.assert_allclose(info["commanded_pose"][:3], previous[:3] + lin, atol=1e-12)
    expected_quat = quat_mul(euler_to_quat(rot), previous[3:])
    assert quat_geodesic_distance(info["commanded_pose"][3:], expected_quat) < 1e-7
    np.testing.assert_allclose(info["achieved_pose"], obs["ee_pose"])
    np.testing.assert_allclose(info["achieved_delta_pos"], obs["ee_pose"][:3] - previous[:3])


def test_velocity_limit_normalises_large_commands():
    lin, rot = limit_velocity(np.array([1.0, 1.0, 1.0]), np.array([1.0, -1.0, 0.0]), 10.0, MAX_LIN_VEL_M_S, MAX_ROT_VEL_RAD_S)
    assert np.linalg.norm(lin) == pytest.approx(MAX_LIN_VEL_M_S / 10.0)
    assert np.linalg.norm(rot) == pytest.approx(MAX_ROT_VEL_RAD_S / 10.0)
    small, _ = limit_velocity(np.array([0.5, 0.0, 0.0]), np.zeros(3), 10.0, MAX_LIN_VEL_M_S, MAX_ROT_VEL_RAD_S)
    assert small[0] == pytest.approx(0.5 * MAX_LIN_VEL_M_S / 10.0)


def test_step_simulates_one_control_period(env):
    env.reset()
    for k in range(1, 4):
        _, info = env.step(np.zeros(7))
        assert info["sim_time_s"] == pytest.approx(k / env.hz, abs=1e-9)


@pytest.mark.parametrize(
    "action,needle",
    [
        ([0.0] * 6, "7 values"),
        ([0.0] * 8, "7 values"),
        ([0.0, 0.0, np.nan, 0, 0, 0, 0], "non-finite"),
        ([0.0, np.inf, 0, 0, 0, 0, 0], "non-finite"),
        ([0.0, 0.0, 0.0, 1.0001, 0, 0, 0], r"\[-1, 1\]"),
        ([-3.0, 0, 0, 0, 0, 0, 0], r"\[-1, 1\]"),
        ("forward", "7 numbers"),
        (None, "7 values"),
        ([[0.1] * 7, [0.1] * 7], "7 values"),
    ],
)
def test_bad_actions_are_rejected_before_the_simulator(action, needle):
    env = polybot.make_env("franka", seed=0)
    env.reset()
    time_before, qpos_before, ctrl_before = env.data.time, env.data.qpos.copy(), env.data.ctrl.copy()
    with pytest.raises(InvalidActionError, match=needle):
        env.step(action)
    assert env.data.time == time_before
    np.testing.assert_array_equal(env.data.qpos, qpos_before)
    np.testing.assert_array_equal(env.data.ctrl, ctrl_before)
    assert not env.controller._pending
    env.step(np.zeros(7))  # and the env still works afterwards


def test_zero_action_holds_the_arm_still(env):
    start = env.reset()["ee_pose"]
    for _ in range(30):
        obs, _ = env.step(np.zeros(7))
    assert np.linalg.norm(obs["ee_pose"][:3] - start[:3]) < 1e-3
    assert quat_geodesic_distance(obs["ee_pose"][3:], start[3:]) < 5e-3


def test_gripper_action_maps_to_close_fraction(env):
    env.reset()
    for _ in range(10):
        obs, _ = env.step([0, 0, 0, 0, 0, 0, 1.0])
    assert obs["gripper"] > 0.95
    for _ in range(10):
        obs, _ = env.step([0, 0, 0, 0, 0, 0, -1.0])
    assert obs["gripper"] < 0.05


def test_translation_actions_move_the_same_way_on_every_robot(env):
    """The aligned action frame: +x moves every TCP away from its base, +z up."""
    start = env.reset()["ee_pose"]
    for _ in range(5):
        obs, _ = env.step([1.0, 0, 0, 0, 0, 0, -1])
    for _ in range(5):
        obs, _ = env.step([0, 0, 1.0, 0, 0, 0, -1])
    moved = obs["ee_pose"][:3] - start[:3]
    assert moved[0] > 0.03 and moved[2] > 0.03 and abs(moved[1]) < 0.01


@pytest.mark.parametrize("name,cls", [("nonblocking", NonBlockingController), ("blocking", BlockingController)])
def test_controller_selection(name, cls):
    env = polybot.make_env("widowx", controller=name)
    assert type(env.controller) is cls


def test_blocking_step_takes_at_least_one_period():
    env = polybot.make_env("sawyer", controller="blocking", seed=0)
    env.reset()
    _, info = env.step([1.0, 0, 0, 0, 0, 0, -1])
    assert info["sim_time_s"] >= 1.0 / env.hz - 1e-9


def test_realtime_pacing():
    env = polybot.make_env("widowx", hz=20.0, realtime=True, seed=0)
    env.reset()
    start = time.perf_counter()
    for _ in range(4):
        env.step(np.zeros(7))
    assert time.perf_counter() - start >= 4 / 20.0 - 1e-3


@pytest.mark.parametrize(
    "kwargs,error,needle",
    [
        ({"robot": "kuka"}, UnknownNameError, "widowx, franka, sawyer"),
        ({"robot": "franka", "controller": "torque"}, UnknownNameError, "nonblocking, blocking"),
        ({"robot": "franka", "hz": 0.0}, InvalidArgumentError, "hz"),
        ({"robot": "franka", "hz": float("nan")}, InvalidArgumentError, "hz"),
        ({"robot": "franka", "background": 7}, UnknownNameError, "0, 1, 2"),
        ({"robot": "franka", "task": "stack"}, UnknownNameError, "pick_place, shelf"),
        ({"robot": "franka", "task": "shelf", "variant": "S1"}, UnknownNameError, "None, S4, S5"),
        ({"robot": "franka", "variant": "S1"}, InvalidArgumentError, "needs a task"),
    ],
)
def test_make_env_rejects_bad_arguments(kwargs, error, needle):
    robot = kwargs.pop("robot")
    with pytest.raises(error, match=needle):
        polybot.make_env(robot, **kwargs)
    assert issubclass(error, PolybotError)


def test_render_unknown_camera():
    env = polybot.make_env("franka")
    with pytest.raises(InvalidArgumentError, match="wrist"):
        env.render("top")


def test_arm_stays_clear_of_contacts_at_home(env):
    env.reset()
    arm_bodies = set(range(env.index.base_body, env.model.nbody)) - {mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_BODY, "block")}
    for i in range(env.data.ncon):
        c = env.data.contact[i]
        bodies = {env.model.geom_bodyid[c.geom1], env.model.geom_bodyid[c.geom2]}
        assert not bodies & arm_bodies, "arm touches something at home"
