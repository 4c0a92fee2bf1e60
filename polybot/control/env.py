"""The shared high-level environment: one class for every robot (the paper's `step`).

    action a ∈ [-1, 1]^7 ──► check ──► format ──► limit velocity ──► p_t + Δp ──► controller
    (3 translation, 3 rotation as delta Euler angles, 1 gripper close fraction)

`step` checks the action's length, finiteness and range (raising `InvalidActionError` before
anything reaches the simulator), scales it to a commanded delta pose, adds the delta to the
*measured* current pose (rotation composed in the base frame, the paper's `add_angles`), sends
the target to the robot's controller and then simulates until 1/hz seconds have passed since
the step began. Real-time pacing (sleeping out the rest of 1/hz of wall time) is only for a
person teleoperating.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from polybot.action_space import ACTION_DIM, DEFAULT_HZ, MAX_LIN_VEL_M_S, MAX_ROT_VEL_RAD_S
from polybot.control.controller import CONTROLLERS, RobotController
from polybot.control.ik import IKSolver
from polybot.control.rotations import euler_to_quat, quat_mul, quat_normalize
from polybot.errors import InvalidActionError, InvalidArgumentError
from polybot.robots import get as get_robot
from polybot.robots.spec import RobotSpec
from polybot.sim.backgrounds import apply_background, get_background
from polybot.sim.scene import SceneIndex, scene_mjcf, set_robot_home
from polybot.sim.tasks import Task, eval_layout, make_task
from polybot.sim.workcell import WORKCELLS

_SETTLE_S = 1.5


def validate_action(action: Any) -> np.ndarray:
    """A checked copy of an action, or `InvalidActionError` saying what is wrong."""
    try:
        a = np.array(action, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidActionError(f"action must be {ACTION_DIM} numbers; got {action!r}") from None
    if a.shape != (ACTION_DIM,):
        raise InvalidActionError(
            f"action must have {ACTION_DIM} values (3 translation, 3 rotation, 1 gripper); got {a.size}"
        )
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise InvalidActionError(f"action has non-finite values at indices {bad.tolist()}: {a[bad].tolist()}")
    out = np.flatnonzero(np.abs(a) > 1.0)
    if out.size:
        raise InvalidActionError(f"action values must lie in [-1, 1]; indices {out.tolist()} are {a[out].tolist()}")
    return a


def format_action(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Split a checked action into translation, rotation and gripper close fraction in [0, 1]."""
    return a[:3], a[3:6], float((a[6] + 1.0) / 2.0)


def limit_velocity(pos_action: np.ndarray, rot_action: np.ndarray, hz: float, max_lin_vel: float, max_rot_vel: float) -> tuple[np.ndarray, np.ndarray]:
    """Commanded per-step deltas: vectors longer than 1 are scaled to unit norm, then to speed/hz."""
    lin_norm, rot_norm = np.linalg.norm(pos_action), np.linalg.norm(rot_action)
    if lin_norm > 1.0:
        pos_action = pos_action / lin_norm
    if rot_norm > 1.0:
        rot_action = rot_action / rot_norm
    return pos_action * (max_lin_vel / hz), rot_action * (max_rot_vel / hz)


class PolybotEnv:
    """The shared environment (see module docstring).

    Args:
        robot: robot name or spec.
        controller: "nonblocking" (default) or "blocking".
        hz: control rate (steps per simulated second).
        seed: default seed for `reset`.
        image_size: side of the square camera images (the paper uses 64).
        max_lin_vel: translation speed of a full-scale action (m/s).
        max_rot_vel: rotation speed of a full-scale action (rad/s).
        realtime: pace steps to wall-clock 1/hz (for a person teleoperating).
        task: task name ("pick_place", "shelf") or None for the bare workcell with a block.
        variant: None (the shared task) or "S1"…"S5".
        background: workcell background index (0, 1, 2).
    """

    def __init__(
        self,
        robot: str | RobotSpec,
        *,
        task: str | None = None,
        variant: str | None = None,
        background: int = 0,
        controller: str = "nonblocking",
        hz: float = DEFAULT_HZ,
        seed: int | None = None,
        image_size: int = 64,
        max_lin_vel: float = MAX_LIN_VEL_M_S,
        max_rot_vel: float = MAX_ROT_VEL_RAD_S,
        realtime: bool = False,
    ) -> None:
        self.spec = robot if isinstance(robot, RobotSpec) else get_robot(robot)
        controller_cls = CONTROLLERS.get(controller)
        if not (np.isfinite(hz) and 0.5 <= hz <= 100.0):
            raise InvalidArgumentError(f"hz must be in [0.5, 100]; got {hz}")
        get_background(background)  # validates the index
        self.task: Task = make_task(task, variant)
        if not 16 <= int(image_size) <= 512:
            raise InvalidArgumentError(f"image_size must be in [16, 512]; got {image_size}")
        self.hz = float(hz)
        self.image_size = int(image_size)
        self.max_lin_vel = float(max_lin_vel)
        self.max_rot_vel = float(max_rot_vel)
        self.realtime = realtime
        self.background = background
        self.workcell = WORKCELLS.get(self.spec.name)
        self.model = mujoco.MjModel.from_xml_string(scene_mjcf(self.spec, self.workcell, self.task.props(), offscreen_px=self.image_size))
        apply_background(self.model, background)  # before the renderer uploads textures
        self.data = mujoco.MjData(self.model)
        self.index = SceneIndex.resolve(self.model, self.spec)
        self.task.bind(self.model)
        self.ik = IKSolver(self.spec)
        self.controller: RobotController = controller_cls(self.spec, self.model, self.data, self.index, self.ik)
        self._renderer = mujoco.Renderer(self.model, self.image_size, self.image_size)
        self._seed = seed
        self._rng = np.random.default_rng(seed)
        self.steps = 0
        self.layout: dict[str, tuple[float, float, float]] = {}
        self.event_steps: dict[str, int] = {}
        self._item_start_z = 0.0

    # -- episode --------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, layout: int | None = None) -> dict[str, Any]:
        """Start an episode: arm at home, gripper open, objects placed.

        Args:
            seed: seeds the random start layout (default: the env's seed, else fresh entropy).
            layout: use fixed evaluation layout 0–9 of the task instead of a random one.
        """
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        elif self._seed is not None:
            self._rng = np.random.default_rng(self._seed)
        if layout is not None:
            if self.task.spec.task == "none":
                raise InvalidArgumentError("the bare workcell has no evaluation layouts; pass a task")
            self.layout = eval_layout(self.task.spec, layout)
        else:
            self.layout = self.task.sample_layout(self._rng)
        mujoco.mj_resetData(self.model, self.data)
        set_robot_home(self.model, self.data, self.spec, self.index)
        self.task.place(self.model, self.data, self.layout)
        mujoco.mj_forward(self.model, self.data)
        self.controller.sync_to_state()
        self.controller.advance(_SETTLE_S)  # let the servos take the arm's weight
        self.data.time = 0.0  # nothing is pending after settling, so the clock can restart
        self.steps = 0
        self.event_steps = {}
        self._item_start_z = float(self.task.item_pose(self.data)[2])
        return self._observe()

    def step(self, action: Sequence[float] | np.ndarray) -> tuple[dict[str, Any], dict[str, Any]]:
        """Apply one 7-D action (see module docstring) and simulate 1/hz seconds.

        Returns:
            (observation, info) — info holds `commanded_pose` (p_t + Δp^c) and `achieved_pose`
            (p_{t+1}), both `x y z qw qx qy qz` in the base frame, the commanded and achieved
            translation deltas, and the IK outcome.
        """
        wall_start = time.perf_counter()
        a = validate_action(action)
        pos_action, rot_action, close = format_action(a)
        lin_delta, rot_delta = limit_velocity(pos_action, rot_action, self.hz, self.max_lin_vel, self.max_rot_vel)
        current = self.controller.get_ee_pose()
        desired_pos = current[:3] + lin_delta
        desired_quat = quat_normalize(quat_mul(euler_to_quat(rot_delta), current[3:]))  # add_angles

        t0 = float(self.data.time)
        ik = self.controller.update_pose(desired_pos, desired_quat)
        self.controller.update_gripper(close)
        remaining = 1.0 / self.hz - (float(self.data.time) - t0)
        if remaining > 0:
            self.controller.advance(remaining)
        self.steps += 1

        obs = self._observe()
        events = self.task.check(self.data, self._item_start_z)
        new_events = [name for name, now in events.items() if now and name not in self.event_steps]
        for name in new_events:
            self.event_steps[name] = self.steps
        achieved = obs["ee_pose"]
        commanded = np.concatenate([desired_pos, desired_quat])
        info = {
            "commanded_pose": commanded,
            "achieved_pose": achieved.copy(),
            "previous_pose": current,
            "commanded_delta_pos": lin_delta,
            "achieved_delta_pos": achieved[:3] - current[:3],
            "ik_success": ik.success,
            "ik_pos_err_m": ik.pos_err_m,
            "ik_rot_err_rad": ik.rot_err_rad,
            "sim_time_s": float(self.data.time),
            "events": events,
            "new_events": new_events,
            "success": bool(events.get("placed", False)),
        }
        if self.realtime:
            time.sleep(max(0.0, 1.0 / self.hz - (time.perf_counter() - wall_start)))
        return obs, info

    # -- observation ------------------------------------------------------------------------------
    def render(self, camera: str) -> np.ndarray:
        """An `image_size`² RGB frame (uint8) from "wrist" or "exterior"."""
        cams = {"wrist": self.index.wrist_cam, "exterior": self.index.exterior_cam}
        if camera not in cams:
            raise InvalidArgumentError(f"unknown camera {camera!r}; valid: {list(cams)}")
        self._renderer.update_scene(self.data, camera=cams[camera])
        return self._renderer.render()

    def _observe(self) -> dict[str, Any]:
        # mj_step leaves positions-dependent quantities (body/site/camera poses) one substep
        # behind qpos; recompute them so images and poses describe the same state.
        mujoco.mj_forward(self.model, self.data)
        c = self.controller
        return {
            "wrist": self.render("wrist"),
            "exterior": self.render("exterior"),
            "ee_pose": c.get_ee_pose(),
            "joint_positions": c.get_joint_positions(),
            "joint_velocities": c.get_joint_velocities(),
            "gripper": c.get_gripper_state(),
        }

    def tcp_pose_world(self) -> np.ndarray:
        """TCP pose in world coordinates (bases are not rotated, so only the position shifts)."""
        pose = self.controller.get_ee_pose()
        pose[:3] = self.workcell.base_to_world(pose[:3])
        return pose

    def object_pose_world(self, name: str = "block") -> np.ndarray:
        """World pose `x y z qw qx qy qz` of a free object."""
        adr = self.model.jnt_qposadr[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, f"{name}_free")]
        return self.data.qpos[adr : adr + 7].copy()

    def close(self) -> None:
        """Release the renderer's GL context."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None  # type: ignore[assignment]

    def __enter__(self) -> "PolybotEnv":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def make_env(
    robot: str,
    *,
    task: str | None = None,
    variant: str | None = None,
    background: int = 0,
    controller: str = "nonblocking",
    hz: float = DEFAULT_HZ,
    seed: int | None = None,
    **kwargs: Any,
) -> PolybotEnv:
    """The shared environment for a robot × task × variant × background.

    See `PolybotEnv` for the other keyword arguments; `task=None` is the bare workcell.
    """
    return PolybotEnv(robot, task=task, variant=variant, background=background, controller=controller, hz=hz, seed=seed, **kwargs)
