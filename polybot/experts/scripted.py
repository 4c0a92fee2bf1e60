"""Scripted expert demonstrations, driven like a person teleoperating.

The expert never touches the simulator: it reads the TCP pose and (privileged) object poses,
and sends 7-D delta actions through `PolybotEnv.step` with the non-blocking controller, at the
environment's rate. A demonstration is a plan of waypoints (world-frame TCP poses with a
gripper command) followed by a proportional controller on the pose error — closed loop, so each
arm's own way of interpreting commands is what the data records. Variation that makes it look
like teleoperation rather than a planner: per-episode approach heights, carry via points,
speed and grasp yaw offsets, and a smooth (Ornstein–Uhlenbeck) noise on every action.

Subtask events reported by the task (grasped, placed) become the episode's fixed states.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from polybot.control.env import PolybotEnv
from polybot.control.rotations import axis_angle_to_quat, euler_to_quat, quat_error_rotvec, quat_mul, quat_to_mat
from polybot.errors import InvalidArgumentError
from polybot.robots.spec import RobotSpec
from polybot.sim import objects as ob
from polybot.sim.tasks import PickPlace, Shelf, Task

# Gripper pointing down, +x away from the base: the home orientation of every robot.
DOWN = np.array([0.0, 1.0, 0.0, 0.0])
OPEN, CLOSE = -1.0, 1.0


@dataclass(frozen=True)
class Waypoint:
    """A TCP target (world frame) with a gripper command.

    Args:
        name: phase label.
        pos: TCP position (m, world).
        quat: TCP orientation `w x y z` (world axes = base axes).
        gripper: gripper action (−1 open … +1 closed) held during the phase.
        tol_m: position tolerance for the phase to count as reached.
        tol_rad: orientation tolerance.
        hold: steps to stay once reached (e.g. while the fingers close).
        max_steps: give up on reaching after this many steps and move on.
        speed: scale of the expert's gain in this phase (careful turns are slower).
        align_tip: steer so that the carried item's lowest point, not the TCP, reaches the
            target's x and y (a person lines up what they see hanging from the gripper).
    """

    name: str
    pos: np.ndarray
    quat: np.ndarray
    gripper: float
    tol_m: float = 0.008
    tol_rad: float = 0.08
    hold: int = 0
    max_steps: int = 40
    speed: float = 1.0
    align_tip: bool = False


def fingertip_below_tcp(spec: RobotSpec) -> float:
    """How far the fingertips reach past the TCP along the approach axis (m)."""
    g = spec.gripper
    tips = [gs.pos[2] + gs.size[2] for gs in g.finger_geoms if gs.pos is not None and gs.collide]
    return g.finger_base_z + max(tips) - g.tcp_z


def yaw_quat(yaw: float, base: np.ndarray = DOWN) -> np.ndarray:
    """`base` orientation turned by `yaw` about the world vertical."""
    return quat_mul(euler_to_quat([0.0, 0.0, yaw]), base)


def _fold_yaw(yaw: float) -> float:
    """A symmetric object's yaw folded into [−π/2, π/2] (the gripper need not turn further)."""
    return float((yaw + np.pi / 2) % np.pi - np.pi / 2)


def plan_pick_place(env: PolybotEnv, task: PickPlace, rng: np.random.Generator) -> list[Waypoint]:
    """Reach above the item, descend, grasp, lift, carry over the target, lower, release."""
    item = task.item_pose(env.data)
    target, _ = task.fixture_pose(env.data, task.spec.target)
    tip = fingertip_below_tcp(env.spec)
    hover = 0.11 + rng.uniform(0.0, 0.04)
    carry = 0.16 + rng.uniform(0.0, 0.04)
    yaw_item = float(2 * np.arctan2(item[6], item[3]))  # objects lie flat: yaw only
    if task.spec.item == "pen":
        return _plan_pen(env, task, rng, item, yaw_item, target, tip, hover)
    # Fingers close across the item's long (x) axis: the TCP's x follows the item's axis.
    yaw = _fold_yaw(yaw_item) + rng.normal(0.0, 0.05)
    grasp_z = max(item[2], tip + 0.003)
    q_grasp = yaw_quat(yaw)
    xy = item[:2] + rng.normal(0.0, 0.003, size=2)
    via = (xy + target[:2]) / 2 + rng.uniform(-0.02, 0.02, size=2)
    drop_z = ob.BIN_WALL_HEIGHT + 0.05 + rng.uniform(0.0, 0.02)
    return [
        Waypoint("reach", np.r_[xy, hover], q_grasp, OPEN, tol_m=0.015, tol_rad=0.1),
        Waypoint("descend", np.r_[xy, grasp_z], q_grasp, OPEN, tol_m=0.005, tol_rad=0.08),
        Waypoint("grasp", np.r_[xy, grasp_z], q_grasp, CLOSE, tol_m=0.01, hold=5),
        Waypoint("lift", np.r_[xy, carry], q_grasp, CLOSE, tol_m=0.02, tol_rad=0.2),
        Waypoint("carry", np.r_[via, carry], DOWN, CLOSE, tol_m=0.03, tol_rad=0.2),
        Waypoint("over", np.r_[target[:2], drop_z], DOWN, CLOSE, tol_m=0.012, tol_rad=0.15),
        Waypoint("release", np.r_[target[:2], drop_z], DOWN, OPEN, tol_m=0.03, tol_rad=0.3, hold=4),
        Waypoint("retreat", np.r_[target[:2], carry], DOWN, OPEN, tol_m=0.03, tol_rad=0.3),
    ]


def _plan_pen(env, task, rng, item, yaw_item, target, tip, hover) -> list[Waypoint]:
    """S3: grasp the pen near its end, stand it upright with a pitch, lower it into the cup."""
    axis = np.array([np.cos(yaw_item), np.sin(yaw_item)])
    forward = axis if axis[0] >= 0 else -axis  # pen direction pointing away from the base
    # Hold it near the end away from the robot; its long part lies towards the robot.
    grasp_xy = item[:2] + 0.035 * forward
    yaw = float(np.arctan2(forward[1], forward[0])) + rng.normal(0.0, 0.04)
    q_grasp = yaw_quat(yaw)
    # Pitch by +90° about the finger axis: the TCP's −x (the pen's long part, towards the
    # robot) turns to point down, so the pen hangs below the fingers and the gripper points
    # forward, away from the base — a motion no shared-task demonstration contains.
    finger_axis = quat_to_mat(q_grasp)[:, 1]
    q_upright = quat_mul(axis_angle_to_quat(finger_axis * np.pi / 2), q_grasp)
    grasp_z = max(item[2], tip + 0.003)
    carry = 0.2 + rng.uniform(0.0, 0.03)
    pen_below = ob.PEN_HALF_LENGTH + 0.035  # pen length below the grasp point once upright
    insert_z = ob.CUP_HEIGHT + pen_below - 0.04
    return [
        Waypoint("reach", np.r_[grasp_xy, hover], q_grasp, OPEN, tol_m=0.015),
        Waypoint("descend", np.r_[grasp_xy, grasp_z], q_grasp, OPEN, tol_m=0.005),
        Waypoint("grasp", np.r_[grasp_xy, grasp_z], q_grasp, CLOSE, tol_m=0.01, hold=5),
        Waypoint("lift", np.r_[grasp_xy, carry], q_grasp, CLOSE, tol_m=0.02, tol_rad=0.15),
        Waypoint("carry", np.r_[target[:2] - 0.04 * forward, carry], q_grasp, CLOSE, tol_m=0.02, tol_rad=0.15),
        Waypoint("turn", np.r_[target[:2], carry], q_upright, CLOSE, tol_m=0.03, tol_rad=0.1, max_steps=50, align_tip=True),
        Waypoint("over", np.r_[target[:2], insert_z + 0.04], q_upright, CLOSE, tol_m=0.008, tol_rad=0.08, align_tip=True),
        Waypoint("insert", np.r_[target[:2], insert_z], q_upright, CLOSE, tol_m=0.008, tol_rad=0.1, align_tip=True),
        Waypoint("release", np.r_[target[:2], insert_z], q_upright, OPEN, tol_m=0.03, tol_rad=0.3, hold=4),
        Waypoint("retreat", np.r_[target[:2], insert_z + 0.06], q_upright, OPEN, tol_m=0.03, tol_rad=0.3),
    ]


def plan_shelf(env: PolybotEnv, task: Shelf, rng: np.random.Generator) -> list[Waypoint]:
    """Grasp the book's top edge, lift it out, turn it 90° while carrying, drop it in the slot."""
    book = task.item_pose(env.data)
    slot_xy, board = task.compartment(env.data)
    top = book[2] + ob.BOOK_HALF[2]
    grip_depth = 0.02 + rng.uniform(0.0, 0.008)  # how far down the book the pads hold it
    grasp_z = top - grip_depth
    hover = top + 0.06 + rng.uniform(0.0, 0.03)
    # The book's bottom must clear the holder and the shelf's rails while carried.
    below = 2 * ob.BOOK_HALF[2] - grip_depth
    carry = max(ob.SHELF_TOP_Z + 0.03, 0.06) + below + 0.03 + rng.uniform(0.0, 0.02)
    place_z = board + below + 0.012
    q_grasp = yaw_quat(rng.normal(0.0, 0.03))
    q_turned = yaw_quat(np.pi / 2 + rng.normal(0.0, 0.03))
    xy = book[:2] + rng.normal(0.0, 0.002, size=2)
    via = (xy + slot_xy) / 2 + rng.uniform(-0.015, 0.015, size=2)
    return [
        Waypoint("reach", np.r_[xy, hover], q_grasp, OPEN, tol_m=0.015),
        Waypoint("descend", np.r_[xy, grasp_z], q_grasp, OPEN, tol_m=0.005, tol_rad=0.06),
        Waypoint("grasp", np.r_[xy, grasp_z], q_grasp, CLOSE, tol_m=0.01, hold=5),
        Waypoint("lift", np.r_[xy, carry], q_grasp, CLOSE, tol_m=0.015, tol_rad=0.1),
        Waypoint("turn", np.r_[via, carry], q_turned, CLOSE, tol_m=0.03, tol_rad=0.1, max_steps=50),
        Waypoint("over", np.r_[slot_xy, carry], q_turned, CLOSE, tol_m=0.006, tol_rad=0.06),
        Waypoint("lower", np.r_[slot_xy, place_z], q_turned, CLOSE, tol_m=0.006, tol_rad=0.06),
        Waypoint("release", np.r_[slot_xy, place_z], q_turned, OPEN, tol_m=0.03, tol_rad=0.3, hold=4),
        Waypoint("retreat", np.r_[slot_xy, carry], q_turned, OPEN, tol_m=0.03, tol_rad=0.3),
    ]


PLANNERS: dict[type[Task], Callable[[PolybotEnv, Task, np.random.Generator], list[Waypoint]]] = {
    PickPlace: plan_pick_place,  # type: ignore[dict-item]
    Shelf: plan_shelf,  # type: ignore[dict-item]
}


def plan_for(env: PolybotEnv, rng: np.random.Generator) -> list[Waypoint]:
    """The waypoint plan for the env's task from its current (just reset) state."""
    planner = PLANNERS.get(type(env.task))
    if planner is None:
        raise InvalidArgumentError(f"no scripted expert for task {env.task.spec.task!r}; experts exist for pick_place and shelf")
    return planner(env, env.task, rng)


class ScriptedExpert:
    """Turns a waypoint plan into teleoperation-like actions, closed loop on the TCP pose.

    Args:
        env: the environment, just reset.
        rng: randomness for the plan and the noise.
        noise: standard deviation of the smooth action noise (action units).
        gain: proportional gain (fraction of the remaining error asked for per step).
    """

    def __init__(self, env: PolybotEnv, rng: np.random.Generator, noise: float = 0.06, gain: float | None = None) -> None:
        self.env = env
        self.rng = rng
        self.plan = plan_for(env, rng)
        self.noise = noise
        self.gain = gain if gain is not None else rng.uniform(0.7, 1.0)
        self._phase = 0
        self._steps_in_phase = 0
        self._held = 0
        self.retries_left = 2
        self._ou = np.zeros(6)
        self._step_m = env.max_lin_vel / env.hz
        self._step_rad = env.max_rot_vel / env.hz

    @property
    def done(self) -> bool:
        return self._phase >= len(self.plan)

    @property
    def phase(self) -> str:
        return self.plan[self._phase].name if not self.done else "done"

    def act(self) -> np.ndarray:
        """The next action (7-D, in [-1, 1])."""
        wp = self.plan[min(self._phase, len(self.plan) - 1)]
        tcp = self.env.tcp_pose_world()
        err = wp.pos - tcp[:3]
        if wp.align_tip and self.env.task.touching_both_fingers(self.env.data):
            err[:2] -= self.env.task.item_lowest_point(self.env.data)[:2] - tcp[:2]
        rot = quat_error_rotvec(wp.quat, tcp[3:])
        reached = np.linalg.norm(err) < wp.tol_m and np.linalg.norm(rot) < wp.tol_rad
        self._advance(wp, reached)
        action = np.zeros(7)
        action[:3] = self.gain * wp.speed * err / self._step_m
        action[3:6] = self.gain * wp.speed * rot / self._step_rad
        self._ou = 0.7 * self._ou + self.rng.normal(0.0, self.noise, size=6)
        action[:6] += self._ou * np.r_[1.0, 1.0, 1.0, 0.5, 0.5, 0.5]
        for sl in (slice(0, 3), slice(3, 6)):  # keep the direction when saturating
            n = np.abs(action[sl]).max()
            if n > 1.0:
                action[sl] /= n
        action[6] = wp.gripper
        return np.clip(action, -1.0, 1.0)

    def _advance(self, wp: Waypoint, reached: bool) -> None:
        self._steps_in_phase += 1
        if reached:
            self._held += 1
        if (reached and self._held > wp.hold) or self._steps_in_phase >= wp.max_steps:
            self._phase += 1
            self._steps_in_phase = 0
            self._held = 0
            if wp.name == "lift" and self.retries_left and not self.env.task.touching_both_fingers(self.env.data):
                # The grasp missed: like a person, go back and try again from where it lies.
                self.retries_left -= 1
                self.plan = plan_for(self.env, self.rng)
                self._phase = 0


MAX_EPISODE_STEPS = 300


def collect_episode(env: PolybotEnv, seed: int, *, source: str = "expert", noise: float = 0.06, layout: int | None = None):
    """Run one scripted demonstration and return it as a recorded `Episode`.

    The episode's fixed states are the observations at which the task's events first held.
    """
    from polybot.data.episode import EpisodeRecorder

    rng = np.random.default_rng([seed, 7])
    obs = env.reset(seed=seed, layout=layout)
    expert = ScriptedExpert(env, rng, noise=noise)
    spec = env.task.spec
    recorder = EpisodeRecorder(
        env.spec.name,
        task=spec.task,
        variant=spec.variant,
        background=env.background,
        seed=seed,
        source=source,
        hz=env.hz,
        controller=type(env.controller).__name__,
    )
    recorder.start(obs)
    info: dict = {"success": False}
    steps_after_done = 0
    for _ in range(MAX_EPISODE_STEPS):
        action = expert.act()
        obs, info = env.step(action)
        recorder.add(action, obs, info)
        if info["new_events"]:
            recorder.mark_fixed_state()
        if expert.done:
            steps_after_done += 1
            if steps_after_done >= 3:
                break
    return recorder.finish(success=bool(info["success"]))
