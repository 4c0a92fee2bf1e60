"""The one inverse-kinematics solver shared by every robot (pinocchio, damped least squares).

The model is built from the very MJCF text MuJoCo simulates (`polybot.robots.arm_mjcf`), with
the finger joints locked, so the solver and the simulator agree on kinematics by construction.
Poses are in the robot's base frame; quaternions are `w x y z` (pinocchio's own `x y z w`
never leaks out of this module).

Algorithm (one iteration):
    e = [p* − p, log(R* Rᵀ)]                       (6-D error, base frame)
    λ = c‖e‖² + λ₀                                  (Levenberg–Marquardt damping, Sugihara 2011)
    Δq = Jᵀ (J Jᵀ + λ I)⁻¹ e  [+ (I − J⁺J) k (q_rest − q) on redundant arms]
    q ← clamp(q + Δq, limits); joints pushed past a limit are frozen and Δq recomputed once.

Convergence rule: stop as soon as ‖p* − p‖ ≤ `pos_tol_m` and the rotation error ≤ `rot_tol_rad`
(`IKResult.success = True`); give up when the best error has not improved by 1% over the last
`stall_iters` iterations (a target behind a joint limit or out of reach), or after `max_iters`
iterations. An unreachable target never
raises: the result holds the best iterate found (lowest `pos_err + rot_weight·rot_err`) with
`success = False` and its residual errors, so a controller can still move towards it.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from polybot.control.rotations import quat_to_mat, mat_to_quat
from polybot.robots.mjcf import arm_mjcf
from polybot.robots.spec import FINGER_JOINTS, TCP_SITE, RobotSpec


@dataclass(frozen=True)
class IKResult:
    """Outcome of one solve.

    Attributes:
        q: joint angles (rad), always within limits — the solution or the best effort.
        success: whether the convergence rule was met.
        pos_err_m: remaining position error of `q`.
        rot_err_rad: remaining orientation error of `q`.
        iterations: updates performed.
    """

    q: np.ndarray
    success: bool
    pos_err_m: float
    rot_err_rad: float
    iterations: int


def _load_pinocchio_model(spec: RobotSpec) -> pin.Model:
    """Parse the arm MJCF with pinocchio and lock the finger joints."""
    fd, path = tempfile.mkstemp(suffix=".xml", prefix=f"polybot_{spec.name}_")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(arm_mjcf(spec))
        full = pin.buildModelFromMJCF(path)
    finally:
        os.unlink(path)
    lock = [full.getJointId(name) for name in FINGER_JOINTS]
    q_ref = pin.neutral(full)
    return pin.buildReducedModel(full, lock, q_ref)


class IKSolver:
    """Damped-least-squares IK on a robot's pinocchio model (see module docstring).

    Args:
        spec: the robot.
        pos_tol_m: position tolerance of the convergence rule.
        rot_tol_rad: orientation tolerance of the convergence rule.
        max_iters: iteration cap.
        damping: the constant part λ₀ of the damping.
        error_damping: c, the part of the damping that grows with the squared error (keeps
            steps short far from the target, vanishes near it).
        posture_gain: pull towards the rest posture in the null space (redundant arms only).
        rot_weight: metres per radian when ranking best-effort iterates.
        stall_iters: give up after this many iterations without 1% progress.
    """

    def __init__(
        self,
        spec: RobotSpec,
        *,
        pos_tol_m: float = 1e-4,
        rot_tol_rad: float = 1e-3,
        max_iters: int = 50,
        damping: float = 1e-6,
        error_damping: float = 0.2,
        posture_gain: float = 0.1,
        rot_weight: float = 0.1,
        stall_iters: int = 15,
    ) -> None:
        self.spec = spec
        self.model = _load_pinocchio_model(spec)
        self.data = self.model.createData()
        if self.model.nq != spec.n_joints:
            raise RuntimeError(f"{spec.name}: pinocchio model has {self.model.nq} joints, spec {spec.n_joints}")
        self.frame_id = self.model.getFrameId(TCP_SITE)
        self.lower = np.array(self.model.lowerPositionLimit, dtype=float)
        self.upper = np.array(self.model.upperPositionLimit, dtype=float)
        self.q_rest = np.asarray(spec.home, dtype=float)
        self.pos_tol_m = pos_tol_m
        self.rot_tol_rad = rot_tol_rad
        self.max_iters = max_iters
        self.damping = damping
        self.error_damping = error_damping
        self.posture_gain = posture_gain if spec.n_joints > 6 else 0.0
        self.rot_weight = rot_weight
        self.stall_iters = stall_iters

    # -- forward kinematics -------------------------------------------------------------------
    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """TCP position (m) and quaternion `w x y z` in the base frame at joint angles `q`."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))
        placement = self.data.oMf[self.frame_id]
        return placement.translation.copy(), mat_to_quat(placement.rotation)

    def _placement(self, q: np.ndarray) -> pin.SE3:
        pin.computeJointJacobians(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, self.frame_id)

    # -- inverse kinematics -------------------------------------------------------------------
    def solve(
        self,
        target_pos: np.ndarray,
        target_quat: np.ndarray,
        q_init: np.ndarray,
        q_rest: np.ndarray | None = None,
    ) -> IKResult:
        """Joint angles that put the TCP at a base-frame pose.

        Args:
            target_pos: TCP position (m), base frame.
            target_quat: TCP orientation, `w x y z`, base frame.
            q_init: warm start (usually the current joint angles); clipped into the limits.
            q_rest: posture the null-space term pulls towards (default: home).

        Returns:
            An `IKResult`; never raises for an unreachable target.
        """
        p_star = np.asarray(target_pos, dtype=float)
        r_star = quat_to_mat(target_quat)
        rest = self.q_rest if q_rest is None else np.asarray(q_rest, dtype=float)
        q = np.clip(np.asarray(q_init, dtype=float), self.lower, self.upper)
        best_q, best_cost, best_errs, best_it = q.copy(), np.inf, (np.inf, np.inf), 0
        eye6 = np.eye(6)
        it = 0
        while True:
            placement = self._placement(q)
            e_pos = p_star - placement.translation
            e_rot = pin.log3(r_star @ placement.rotation.T)
            pos_err, rot_err = float(np.linalg.norm(e_pos)), float(np.linalg.norm(e_rot))
            cost = pos_err + self.rot_weight * rot_err
            if cost < 0.99 * best_cost:
                best_it = it
            if cost < best_cost:
                best_q, best_cost, best_errs = q.copy(), cost, (pos_err, rot_err)
            if pos_err <= self.pos_tol_m and rot_err <= self.rot_tol_rad:
                return IKResult(q, True, pos_err, rot_err, it)
            if it >= self.max_iters or it - best_it >= self.stall_iters:
                return IKResult(best_q, False, best_errs[0], best_errs[1], it)
            err = np.concatenate([e_pos, e_rot])
            jac = pin.getFrameJacobian(self.model, self.data, self.frame_id, pin.LOCAL_WORLD_ALIGNED)
            lam = self.error_damping * float(err @ err) + self.damping
            dq = self._step(jac, err, lam, eye6, rest - q)
            q_new = q + dq
            pinned = ((q_new < self.lower) & (dq < 0)) | ((q_new > self.upper) & (dq > 0))
            if pinned.any():  # freeze the joints at their limits and redistribute the motion
                jac = jac.copy()
                jac[:, pinned] = 0.0
                dq = self._step(jac, err, lam, eye6, np.where(pinned, 0.0, rest - q))
                q_new = q + dq
            q = np.clip(q_new, self.lower, self.upper)
            it += 1

    def _step(self, jac: np.ndarray, err: np.ndarray, lam: float, eye6: np.ndarray, to_rest: np.ndarray) -> np.ndarray:
        jjt = jac @ jac.T
        dq = jac.T @ np.linalg.solve(jjt + lam * eye6, err)
        if self.posture_gain:
            # Project the posture pull with the *undamped* pseudo-inverse: a damped projector
            # leaks into the task and fights convergence near the target.
            pull = self.posture_gain * to_rest
            dq += pull - jac.T @ np.linalg.solve(jjt + 1e-10 * eye6, jac @ pull)
        return dq
