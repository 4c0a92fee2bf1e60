"""Low-level controllers: the paper's API, non-blocking vs blocking, latency, limits, gripper."""

import dataclasses

import numpy as np
import pytest

import polybot
from polybot.control.controller import CONTROLLERS, BlockingController, NonBlockingController
from polybot.errors import InvalidArgumentError, UnknownNameError

PAPER_API = ["update_pose", "update_joints", "update_gripper", "get_joint_positions", "get_joint_velocities", "get_gripper_state", "get_ee_pose"]


def env_for(robot, controller="nonblocking"):
    env = polybot.make_env(robot, controller=controller, seed=0)
    env.reset()
    return env


@pytest.mark.parametrize("cls", [NonBlockingController, BlockingController])
def test_paper_api_is_exposed(cls):
    for name in PAPER_API:
        assert callable(getattr(cls, name))


def test_registry_lists_controllers():
    assert CONTROLLERS.names() == ["nonblocking", "blocking"]
    with pytest.raises(UnknownNameError, match="nonblocking"):
        polybot.make_env("franka", controller="impedance")


def test_nonblocking_sets_target_and_returns(robot):
    env = env_for(robot)
    c = env.controller
    t0, q0 = env.data.time, c.get_joint_positions()
    target = c.get_ee_pose()
    target[:3] += [0.0, 0.05, 0.03]
    res = c.update_pose(target[:3], target[3:])
    assert res.success
    assert env.data.time == t0 and np.array_equal(c.get_joint_positions(), q0)  # nothing moved yet
    c.advance(1.5)
    assert np.linalg.norm(c.get_ee_pose()[:3] - target[:3]) < 3e-3


def test_command_latency_delays_motion(robot):
    env = env_for(robot)
    c = env.controller
    latency = env.spec.controller.latency_s
    ctrl0 = env.data.ctrl[env.index.arm_act].copy()
    c.update_joints(c.get_joint_positions() + 0.2)
    before = int(np.floor(latency / c.tick_s - 1e-9))
    for _ in range(before):
        c._tick()
        np.testing.assert_allclose(env.data.ctrl[env.index.arm_act], ctrl0, atol=2e-3)  # integral action only
    c.advance(0.3)
    assert np.abs(env.data.ctrl[env.index.arm_act] - ctrl0).max() > 0.05


def test_new_target_interrupts_old(robot):
    env = env_for(robot)
    c = env.controller
    start = c.get_ee_pose()
    away, back = start.copy(), start.copy()
    away[:3] += [0.0, 0.12, 0.0]
    back[:3] += [0.0, -0.04, 0.02]
    c.update_pose(away[:3], away[3:])
    c.advance(0.1)
    c.update_pose(back[:3], back[3:])
    c.advance(2.0)
    assert np.linalg.norm(c.get_ee_pose()[:3] - back[:3]) < 3e-3


def test_joint_speed_limits_hold(robot):
    env = env_for(robot)
    c = env.controller
    limits = np.array(env.spec.speed_limits)
    c.update_joints(np.array(env.spec.home) + 0.6 * np.sign(np.random.default_rng(0).normal(size=env.spec.n_joints)))
    peak = np.zeros(env.spec.n_joints)
    for _ in range(100):
        c._tick()
        peak = np.maximum(peak, np.abs(c.get_joint_velocities()))
    assert np.all(peak <= limits * 1.3), (peak, limits)  # servo overshoot allowance
    assert np.any(peak >= limits * 0.8)  # and the limit is actually what bounds the motion


def test_blocking_waits_until_arrived(robot):
    env = env_for(robot, "blocking")
    c = env.controller
    target = c.get_ee_pose()
    target[:3] += [0.03, -0.04, 0.02]
    t0 = env.data.time
    res = c.update_pose(target[:3], target[3:])
    assert res.success and c.last_move_arrived
    assert env.data.time > t0
    assert np.linalg.norm(c.get_ee_pose()[:3] - target[:3]) < 5e-3
    assert np.abs(c.get_joint_positions() - res.q).max() <= env.spec.controller.blocking_tol_rad


def test_blocking_times_out(robot):
    env = env_for(robot, "blocking")
    spec = dataclasses.replace(env.spec, controller=dataclasses.replace(env.spec.controller, blocking_timeout_s=0.05))
    c = BlockingController(spec, env.model, env.data, env.index, env.ik)
    t0 = env.data.time
    c.update_joints(np.array(spec.home) + 0.8)
    assert c.last_move_arrived is False
    assert env.data.time - t0 == pytest.approx(0.05, abs=2 * c.tick_s)


@pytest.mark.parametrize("close", [0.0, 0.5, 1.0])
def test_gripper_close_fraction(robot, close):
    env = env_for(robot)
    c = env.controller
    c.update_gripper(close)
    c.advance(1.5)
    assert c.get_gripper_state() == pytest.approx(close, abs=0.03)


def test_update_gripper_clips_fraction(robot):
    env = env_for(robot)
    env.controller.update_gripper(7.0)
    env.controller.advance(1.5)
    assert env.controller.get_gripper_state() == pytest.approx(1.0, abs=0.03)


@pytest.mark.parametrize(
    "call",
    [
        lambda c: c.update_pose([0.3, 0.0], [0, 0, 0]),
        lambda c: c.update_pose([0.3, 0.0, np.nan], [0, 0, 0]),
        lambda c: c.update_joints([0.0, 1.0]),
        lambda c: c.update_joints([np.inf] * c.spec.n_joints),
        lambda c: c.update_gripper(float("nan")),
    ],
)
def test_bad_controller_input_is_rejected(call):
    env = env_for("franka")
    before = env.data.time, env.data.qpos.copy()
    with pytest.raises(InvalidArgumentError):
        call(env.controller)
    assert not env.controller._pending
    assert env.data.time == before[0] and np.array_equal(env.data.qpos, before[1])


def test_euler_and_quaternion_targets_agree():
    from polybot.control.rotations import quat_to_euler

    env = env_for("sawyer")
    pose = env.controller.get_ee_pose()
    a = env.controller.update_pose(pose[:3] + 0.02, pose[3:])
    b = env.controller.update_pose(pose[:3] + 0.02, quat_to_euler(pose[3:]))
    np.testing.assert_allclose(a.q, b.q, atol=1e-6)


def test_robots_interpret_the_same_command_differently():
    """One identical delta-pose command from home: each arm achieves a different fraction."""
    achieved = {}
    for robot in polybot.robots.names():
        env = env_for(robot)
        start = env.controller.get_ee_pose()
        env.controller.update_pose(start[:3] + [0.03, 0.0, 0.0], start[3:])
        env.controller.advance(0.2)
        achieved[robot] = (env.controller.get_ee_pose()[0] - start[0]) / 0.03
    values = sorted(achieved.values())
    assert min(np.diff(values)) > 0.02, achieved
    assert max(values) < 1.0  # nobody has finished the move in 0.2 s
