"""Robot-specific low-level controllers behind the paper's API.

One implementation serves every robot; what differs per robot is data (`ControllerSpec` and
the per-joint speed limits and servo gains of its `RobotSpec`):

- commands reach the servos after the robot's `latency_s` (bus/network delay);
- a servo loop at `servo_hz` moves the joint set points towards the goal along a trapezoidal
  velocity profile bounded by the joint speed limits and the acceleration limit (an
  interpolating position controller, as the arms' own firmware does);
- MuJoCo position actuators with the spec's gains track the set points, with or without
  gravity compensation, optionally with the firmware's integral action.

`NonBlockingController` sets targets and returns: the caller keeps stepping physics
(`advance`), and a new target interrupts the old one. `BlockingController` runs physics inside
`update_pose` / `update_joints` until the move has finished or times out. Both turn pose
targets into joint targets with the one shared IK solver.
"""

from __future__ import annotations

import heapq
import itertools

import mujoco
import numpy as np

from polybot.control.ik import IKResult, IKSolver
from polybot.control.rotations import euler_to_quat, quat_normalize
from polybot.errors import InvalidArgumentError
from polybot.registry import Registry
from polybot.robots.spec import RobotSpec
from polybot.sim.scene import SceneIndex

# Joint speed under which a blocking move that cannot close its last error (e.g. a servo
# sagging under gravity) counts as settled.
_SETTLED_SPEED_RAD_S = 0.02


class RobotController:
    """The paper's controller API for one robot in a MuJoCo scene (non-blocking semantics).

    Args:
        spec: the robot.
        model: the compiled scene.
        data: its state.
        index: the robot's addresses in the scene.
        ik: the shared IK solver for this robot.
    """

    blocking = False

    def __init__(self, spec: RobotSpec, model: mujoco.MjModel, data: mujoco.MjData, index: SceneIndex, ik: IKSolver) -> None:
        self.spec = spec
        self.model = model
        self.data = data
        self.index = index
        self.ik = ik
        timestep = float(model.opt.timestep)
        self.substeps_per_tick = max(1, int(round(1.0 / (spec.controller.servo_hz * timestep))))
        self.tick_s = self.substeps_per_tick * timestep
        self._vmax = np.asarray(spec.speed_limits, float)
        self._dv = spec.controller.accel_limit_rad_s2 * self.tick_s
        self._two_a = 2.0 * spec.controller.accel_limit_rad_s2
        self._move_time = spec.controller.move_time_s
        self._ki_dt = spec.controller.integral_gain * self.tick_s
        self._i_limit = spec.controller.integral_limit_rad
        self._finger_speed = spec.gripper.speed * self.tick_s
        self._lower = np.asarray(spec.joint_lower, float)
        self._upper = np.asarray(spec.joint_upper, float)
        self._closed, self._open = spec.gripper.finger_range
        self.last_ik: IKResult | None = None
        self.last_move_arrived: bool | None = None  # set by blocking moves
        self.sync_to_state()

    # -- the paper's API ----------------------------------------------------------------------
    def update_pose(self, pos: np.ndarray, angle: np.ndarray) -> IKResult:
        """Move the TCP to a base-frame pose.

        Args:
            pos: position (m), base frame.
            angle: orientation as extrinsic `xyz` Euler angles (3 values, rad) or a quaternion
                `w x y z` (4 values).

        Returns:
            The IK result for the target (best effort with `success=False` if unreachable).
        """
        pos = np.asarray(pos, dtype=float)
        angle = np.asarray(angle, dtype=float)
        if pos.shape != (3,) or angle.shape not in ((3,), (4,)) or not (np.isfinite(pos).all() and np.isfinite(angle).all()):
            raise InvalidArgumentError("update_pose needs a finite position (3) and Euler angles (3) or a quaternion (4)")
        quat = euler_to_quat(angle) if angle.shape == (3,) else quat_normalize(angle)
        result = self.ik.solve(pos, quat, self.get_joint_positions())
        self.last_ik = result
        self._command("arm", result.q)
        return result

    def update_joints(self, joints: np.ndarray) -> None:
        """Move the arm to joint angles (rad); clipped into the joint limits."""
        joints = np.asarray(joints, dtype=float)
        if joints.shape != (self.spec.n_joints,) or not np.isfinite(joints).all():
            raise InvalidArgumentError(f"update_joints needs {self.spec.n_joints} finite joint angles for {self.spec.name}")
        self._command("arm", np.clip(joints, self._lower, self._upper))

    def update_gripper(self, close_percentage: float) -> None:
        """Close the gripper to a fraction of its stroke: 0 = fully open, 1 = fully closed."""
        frac = float(close_percentage)
        if not np.isfinite(frac):
            raise InvalidArgumentError("update_gripper needs a finite close fraction in [0, 1]")
        frac = min(max(frac, 0.0), 1.0)
        self._command("gripper", self._open - frac * (self._open - self._closed))

    def get_joint_positions(self) -> np.ndarray:
        """Measured arm joint angles (rad)."""
        return self.data.qpos[self.index.arm_qpos].copy()

    def get_joint_velocities(self) -> np.ndarray:
        """Measured arm joint velocities (rad/s)."""
        return self.data.qvel[self.index.arm_dof].copy()

    def get_gripper_state(self) -> float:
        """Measured close fraction of the gripper (0 open … 1 closed)."""
        q = float(self.data.qpos[self.index.finger_qpos[0]])
        return min(max((self._open - q) / (self._open - self._closed), 0.0), 1.0)

    def get_ee_pose(self) -> np.ndarray:
        """TCP pose in the base frame: `x y z qw qx qy qz` (shared FK on measured joints)."""
        pos, quat = self.ik.fk(self.get_joint_positions())
        return np.concatenate([pos, quat])

    # -- simulation -----------------------------------------------------------------------------
    def sync_to_state(self) -> None:
        """Adopt the simulator's servo targets as set point and goal; drop pending commands."""
        self._i_offset = np.zeros(self.spec.n_joints)
        self._q_sp = np.clip(self.data.ctrl[self.index.arm_act].copy(), self._lower, self._upper)
        self._q_goal = self._q_sp.copy()
        self._v_sp = np.zeros(self.spec.n_joints)
        self._goal_time = float(self.data.time)
        self._finger_sp = float(self.data.ctrl[self.index.gripper_act])
        self._finger_goal = self._finger_sp
        self._pending: list[tuple[float, int, str, object]] = []
        self._seq = itertools.count()

    def _command(self, kind: str, value: object) -> None:
        arrival = float(self.data.time) + self.spec.controller.latency_s
        heapq.heappush(self._pending, (arrival, next(self._seq), kind, value))

    def _deliver(self) -> None:
        now = float(self.data.time) + 1e-9
        while self._pending and self._pending[0][0] <= now:
            _, _, kind, value = heapq.heappop(self._pending)
            if kind == "arm":
                self._q_goal = np.asarray(value, float)  # interrupts whatever move was under way
                self._goal_time = float(self.data.time)
            else:
                self._finger_goal = float(value)  # type: ignore[arg-type]

    def _tick(self, substeps: int | None = None) -> None:
        """One servo-loop period: deliver due commands, advance set points, step physics."""
        if self._pending:
            self._deliver()
        self._advance_set_point()
        self._finger_sp += min(max(self._finger_goal - self._finger_sp, -self._finger_speed), self._finger_speed)
        ctrl = self._q_sp
        if self._ki_dt:
            err = self._q_sp - self.data.qpos[self.index.arm_qpos]
            self._i_offset = np.clip(self._i_offset + self._ki_dt * err, -self._i_limit, self._i_limit)
            ctrl = ctrl + self._i_offset
        self.data.ctrl[self.index.arm_act] = ctrl
        self.data.ctrl[self.index.gripper_act] = self._finger_sp
        mujoco.mj_step(self.model, self.data, nstep=substeps or self.substeps_per_tick)

    def _advance_set_point(self) -> None:
        """One step of the trapezoidal profile (np.minimum/maximum: np.clip is slower here)."""
        err = self._q_goal - self._q_sp
        dist = np.abs(err)
        # Fastest speed from which the goal can still be reached without overshoot, and no
        # faster than the time-based profile allows.
        remaining = max(self._move_time - (float(self.data.time) - self._goal_time), self.tick_s)
        v_des = np.sign(err) * np.minimum(np.minimum(self._vmax, np.sqrt(self._two_a * dist)), dist / remaining)
        self._v_sp += np.maximum(np.minimum(v_des - self._v_sp, self._dv), -self._dv)
        step = self._v_sp * self.tick_s
        # Never step past the goal (the last tick of a move lands exactly on it).
        landed = np.abs(step) >= dist
        self._q_sp = np.where(landed, self._q_goal, self._q_sp + step)
        self._v_sp[landed & (dist < self._dv * self.tick_s)] = 0.0

    def advance(self, duration_s: float) -> None:
        """Run the servo loop and physics for `duration_s` of simulated time.

        Time advances in whole physics substeps; when the duration is not a whole number of
        servo ticks, the last tick is shortened so that a control period is exactly 1/hz.
        """
        substeps = int(round(duration_s / float(self.model.opt.timestep)))
        while substeps > 0:
            n = min(self.substeps_per_tick, substeps)
            self._tick(n)
            substeps -= n

    def move_finished(self) -> bool:
        """Whether no command is pending and the set points have reached their goals."""
        return not self._pending and np.array_equal(self._q_sp, self._q_goal) and self._finger_sp == self._finger_goal

    def arrived(self) -> bool:
        """Whether the arm is within the blocking tolerance of its goal."""
        err = np.abs(self.get_joint_positions() - self._q_goal).max()
        return bool(err <= self.spec.controller.blocking_tol_rad)


class NonBlockingController(RobotController):
    """Sets targets and returns; a new target interrupts the old one."""


class BlockingController(RobotController):
    """Runs physics until each move has finished (or timed out) before returning.

    A move ends when its set points have reached the goal and the arm is either within
    `blocking_tol_rad` of it or has settled (a servo without gravity compensation may never
    close its last error), or when `blocking_timeout_s` of simulated time has passed.
    """

    blocking = True

    def _wait(self) -> bool:
        deadline = float(self.data.time) + self.spec.controller.blocking_timeout_s
        while float(self.data.time) < deadline:
            self._tick()
            if self.move_finished():
                if self.arrived():
                    return True
                if np.abs(self.get_joint_velocities()).max() < _SETTLED_SPEED_RAD_S:
                    return False
        return False

    def update_pose(self, pos: np.ndarray, angle: np.ndarray) -> IKResult:
        result = super().update_pose(pos, angle)
        self.last_move_arrived = self._wait()
        return result

    def update_joints(self, joints: np.ndarray) -> None:
        super().update_joints(joints)
        self.last_move_arrived = self._wait()

    def update_gripper(self, close_percentage: float) -> None:
        super().update_gripper(close_percentage)
        self._wait()


CONTROLLERS: Registry[type[RobotController]] = Registry("controller")
CONTROLLERS.register("nonblocking", NonBlockingController)
CONTROLLERS.register("blocking", BlockingController)
