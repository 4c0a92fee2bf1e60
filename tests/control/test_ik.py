"""The shared IK solver: FK agreement with MuJoCo, reach rates, limits, unreachable targets."""

import mujoco
import numpy as np
import pinocchio as pin
import pytest

import polybot.robots as robots
from polybot.control.ik import IKSolver
from polybot.control.rotations import mat_to_quat, quat_from_xyzw, quat_geodesic_distance, quat_to_mat
from polybot.robots.spec import TCP_SITE


@pytest.fixture(scope="module")
def solvers():
    return {name: IKSolver(robots.get(name)) for name in robots.names()}


def random_targets(ik, rng, n, spread=0.5):
    """Reachable targets: FK of random in-limit configurations near home."""
    home = np.array(ik.spec.home)
    qs = np.clip(home + rng.uniform(-spread, spread, size=(n, len(home))), ik.lower, ik.upper)
    return [ik.fk(q) for q in qs]


def test_fk_matches_mujoco(robot, solvers, rng):
    ik = solvers[robot]
    model = mujoco.MjModel.from_xml_string(robots.arm_mjcf(robot))
    data = mujoco.MjData(model)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, TCP_SITE)
    n = ik.spec.n_joints
    for _ in range(200):
        q = rng.uniform(ik.lower, ik.upper)
        data.qpos[:n] = q
        mujoco.mj_kinematics(model, data)
        pos, quat = ik.fk(q)
        assert np.abs(pos - data.site_xpos[site]).max() < 1e-6
        assert quat_geodesic_distance(quat, mat_to_quat(data.site_xmat[site].reshape(3, 3))) < 1e-6


def test_fk_quaternion_convention_at_pinocchio_boundary(robot, solvers, rng):
    """pinocchio's coefficients are x y z w; ours are w x y z with w ≥ 0."""
    ik = solvers[robot]
    q = rng.uniform(ik.lower, ik.upper)
    _, quat = ik.fk(q)
    rotation = ik.data.oMf[ik.frame_id].rotation
    coeffs = pin.Quaternion(rotation).coeffs()  # x y z w
    np.testing.assert_allclose(quat_from_xyzw(coeffs), quat, atol=1e-12)
    assert quat[0] >= 0
    np.testing.assert_allclose(quat_to_mat(quat), rotation, atol=1e-12)


def test_target_quaternion_sign_does_not_matter(solvers, rng):
    ik = solvers["franka"]
    pos, quat = random_targets(ik, rng, 1)[0]
    a = ik.solve(pos, quat, np.array(ik.spec.home))
    b = ik.solve(pos, -quat, np.array(ik.spec.home))
    assert a.success and b.success
    np.testing.assert_allclose(a.q, b.q, atol=1e-6)


@pytest.mark.parametrize("name,min_rate", [("franka", 0.99), ("sawyer", 0.99), ("widowx", 0.95)])
def test_ik_reaches_random_reachable_targets(name, min_rate, solvers):
    """≥ 99% within 1 mm / 0.01 rad on the 7-joint arms; the 6-joint WidowX is reported in
    docs/BENCHMARKS.md (benchmarks/ik_reach.py) and held to its measured floor here."""
    ik = solvers[name]
    rng = np.random.default_rng(7)
    targets = random_targets(ik, rng, 300)
    hits = 0
    for pos, quat in targets:
        res = ik.solve(pos, quat, np.array(ik.spec.home))
        reached_pos, reached_quat = ik.fk(res.q)
        hits += np.linalg.norm(reached_pos - pos) <= 1e-3 and quat_geodesic_distance(reached_quat, quat) <= 0.01
        assert np.all(res.q >= ik.lower - 1e-12) and np.all(res.q <= ik.upper + 1e-12)
    assert hits / len(targets) >= min_rate


def test_convergence_rule_and_result_fields(solvers, rng):
    ik = solvers["sawyer"]
    pos, quat = random_targets(ik, rng, 1)[0]
    res = ik.solve(pos, quat, np.array(ik.spec.home))
    assert res.success and res.pos_err_m <= ik.pos_tol_m and res.rot_err_rad <= ik.rot_tol_rad
    assert 0 < res.iterations < ik.max_iters
    already_there = ik.solve(pos, quat, res.q)
    assert already_there.success and already_there.iterations == 0


def test_unreachable_target_gives_best_effort_flag_not_exception(robot, solvers):
    ik = solvers[robot]
    home = np.array(ik.spec.home)
    start_pos, quat = ik.fk(home)
    far = np.array([3.0, 0.0, 0.5])  # metres beyond every arm's reach
    res = ik.solve(far, quat, home)
    assert not res.success
    assert np.all(res.q >= ik.lower) and np.all(res.q <= ik.upper)
    reached, _ = ik.fk(res.q)
    assert np.linalg.norm(reached - far) < np.linalg.norm(start_pos - far) - 0.1  # moved towards it
    assert res.pos_err_m == pytest.approx(np.linalg.norm(reached - far), abs=1e-9)


def test_joint_limits_respected_when_target_needs_more(solvers):
    """A target behind a joint limit: the answer stays inside the limits."""
    ik = solvers["franka"]
    q = np.array(ik.spec.home)
    q[3] = ik.upper[3]  # joint4 at its upper limit (-0.0698)
    pos, quat = ik.fk(q)
    q_beyond = q.copy()
    q_beyond[3] += 0.5  # physically impossible configuration
    pin.framesForwardKinematics(ik.model, ik.data, q_beyond)
    placement = ik.data.oMf[ik.frame_id]
    res = ik.solve(placement.translation, mat_to_quat(placement.rotation), np.array(ik.spec.home))
    assert np.all(res.q <= ik.upper) and np.all(res.q >= ik.lower)
