"""Robots are data: the registry, the specs and the MJCF generated from them."""

import dataclasses

import mujoco
import numpy as np
import pytest

import polybot.robots as robots
from polybot.control.ik import IKSolver
from polybot.errors import PolybotError, UnknownNameError
from polybot.robots.mjcf import wrist_camera_pose
from polybot.robots.spec import FINGER_JOINTS, TCP_SITE, WRIST_CAMERA

EXPECTED_JOINTS = {"widowx": 6, "franka": 7, "sawyer": 7}


def compiled(name):
    model = mujoco.MjModel.from_xml_string(robots.arm_mjcf(name))
    return model, mujoco.MjData(model)


def test_names_in_paper_order():
    assert robots.names() == ["widowx", "franka", "sawyer"]


def test_unknown_robot_lists_valid_names():
    with pytest.raises(UnknownNameError) as err:
        robots.get("ur5")
    message = str(err.value)
    assert "ur5" in message
    for name in ("widowx", "franka", "sawyer"):
        assert name in message
    assert isinstance(err.value, PolybotError) and isinstance(err.value, KeyError)


def test_spec_is_frozen(robot):
    spec = robots.get(robot)
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.home = ()  # type: ignore[misc]


def test_joint_counts_and_home_within_limits(robot):
    spec = robots.get(robot)
    assert spec.n_joints == EXPECTED_JOINTS[robot]
    model, _ = compiled(robot)
    assert model.nu == spec.n_joints + 1  # arm servos + one gripper servo
    assert model.njnt == spec.n_joints + 2  # arm + two finger slides
    lower, upper = np.array(spec.joint_lower), np.array(spec.joint_upper)
    assert np.all(lower <= spec.home) and np.all(np.array(spec.home) <= upper)


def test_arm_mjcf_base_at_origin_and_named_parts(robot):
    model, data = compiled(robot)
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "base")], 0.0)
    for kind, name in ((mujoco.mjtObj.mjOBJ_SITE, TCP_SITE), (mujoco.mjtObj.mjOBJ_CAMERA, WRIST_CAMERA)):
        assert mujoco.mj_name2id(model, kind, name) >= 0


def test_known_forward_kinematics_at_zero():
    # Hand-computed from the reference tables: Franka straight up (flange at 0.926 m, tool
    # 0.1 m further along the flipped hand axis); WidowX stretched out along x.
    expected = {"franka": [0.088, 0.0, 0.826], "widowx": [0.04975 + 0.175 + 0.075 + 0.065 + 0.096, 0.0, 0.072 + 0.03865 + 0.25]}
    for name, tcp in expected.items():
        model, data = compiled(name)
        data.qpos[:] = 0.0
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(data.site_xpos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, TCP_SITE)], tcp, atol=1e-9)


def test_reach_matches_makers_figure(robot):
    spec = robots.get(robot)
    ik = IKSolver(spec)
    rng = np.random.default_rng(0)
    reach = max(np.linalg.norm(ik.fk(rng.uniform(ik.lower, ik.upper))[0][:2]) for _ in range(3000))
    assert 0.85 * spec.reach_m <= reach <= 1.15 * spec.reach_m


def test_home_points_gripper_down_with_x_forward(robot):
    """The aligned action frame: at home every TCP points down with +x away from the base."""
    spec = robots.get(robot)
    pos, quat = IKSolver(spec).fk(np.array(spec.home))
    np.testing.assert_allclose(np.abs(quat), [0, 1, 0, 0], atol=1e-3)
    assert pos[0] > 0.2 and abs(pos[1]) < 1e-3


def test_grippers_differ_in_size_and_shape():
    grippers = {name: robots.get(name).gripper for name in robots.names()}
    strokes = {name: g.finger_range[1] - g.finger_range[0] for name, g in grippers.items()}
    assert len(set(strokes.values())) == 3
    assert strokes["sawyer"] > strokes["franka"] > strokes["widowx"]
    shapes = {name: tuple(g.finger_geoms) for name, g in grippers.items()}
    assert len(set(shapes.values())) == 3


def test_wrist_mounts_differ_only_in_height_and_pitch():
    cams = [robots.get(name).wrist_camera for name in robots.names()]
    assert len({c.height_m for c in cams}) == 3 and len({c.pitch_rad for c in cams}) == 3


def test_controllers_interpret_commands_differently():
    ctrl = {name: robots.get(name).controller for name in robots.names()}
    assert len({c.latency_s for c in ctrl.values()}) == 3
    assert len({c.servo_hz for c in ctrl.values()}) == 3
    assert not ctrl["widowx"].gravity_compensation and ctrl["franka"].gravity_compensation


@pytest.mark.parametrize("close", [0.0, 1.0])
def test_wrist_camera_sees_fingertips(robot, close):
    """Project both fingertips into the 64×64 wrist image: they must land inside it."""
    spec = robots.get(robot)
    model, data = compiled(robot)
    lo, hi = spec.gripper.finger_range
    data.qpos[: spec.n_joints] = spec.home
    for j in FINGER_JOINTS:
        data.qpos[model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)]] = hi - close * (hi - lo)
    mujoco.mj_forward(model, data)  # camera poses come from mj_camlight, not mj_kinematics
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, WRIST_CAMERA)
    cam_pos, cam_rot = data.cam_xpos[cam], data.cam_xmat[cam].reshape(3, 3)
    f = 32.0 / np.tan(np.deg2rad(model.cam_fovy[cam]) / 2)
    for side in ("left", "right"):
        geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"finger_{side}_g0")
        half = model.geom_size[geom]
        tip = data.geom_xpos[geom] + data.geom_xmat[geom].reshape(3, 3) @ [0, 0, half[2]]  # fingertip end
        x, y, z = cam_rot.T @ (tip - cam_pos)
        assert z < 0, "fingertip behind the camera"
        u, v = 32 + f * x / -z, 32 - f * y / -z
        assert 2 <= u <= 62 and 2 <= v <= 62, (side, u, v)


def test_wrist_camera_pose_pitch():
    spec = robots.get("franka")
    pos, xyaxes = wrist_camera_pose(spec)
    forward = -np.cross(xyaxes[:3], xyaxes[3:])
    assert np.degrees(np.arccos(forward @ [0, 0, 1])) == pytest.approx(np.degrees(spec.wrist_camera.pitch_rad))
    assert pos[2] == pytest.approx(spec.gripper.tcp_z - spec.wrist_camera.height_m)
