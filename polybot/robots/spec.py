"""Robots are data: a frozen `RobotSpec` describes an arm completely.

The MJCF that MuJoCo simulates and pinocchio solves IK on is generated from a spec
(`polybot.robots.mjcf`); controllers and the environment read their parameters from it. No
robot-specific code exists outside the spec modules (`widowx.py`, `franka.py`, `sawyer.py`).

Frames: lengths in metres, angles in radians, quaternions `w x y z` (may be unnormalised, as in
MJCF). The *gripper frame* is the same for every robot: +z is the approach direction (from the
wrist towards the fingertips), +y is the direction the left finger opens along, +x = y × z. At
each robot's home pose the gripper points straight down with +x pointing away from the base, so
a delta-pose action means the same motion on every arm (the paper's aligned action frame).
"""

from __future__ import annotations

from dataclasses import dataclass, field

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
RGBA = tuple[float, float, float, float]


@dataclass(frozen=True)
class GeomSpec:
    """A primitive shape attached to a body.

    Args:
        kind: MuJoCo geom type: "capsule", "cylinder", "box" or "sphere".
        size: MuJoCo size parameters (radius for capsule/sphere, half extents for box, ...).
        fromto: segment end points for capsules/cylinders (body frame), instead of pos/quat.
        pos: centre (body frame).
        quat: orientation (body frame).
        rgba: colour.
        collide: whether it takes part in contacts (visual-only otherwise).
        friction: sliding friction coefficient (finger pads grip harder).
    """

    kind: str
    size: tuple[float, ...]
    rgba: RGBA
    fromto: tuple[float, float, float, float, float, float] | None = None
    pos: Vec3 | None = None
    quat: Quat | None = None
    collide: bool = True
    friction: float = 1.0


@dataclass(frozen=True)
class LinkSpec:
    """One moving body of the arm and the joint that connects it to its parent.

    Args:
        name: body name.
        pos: body origin in the parent frame.
        quat: body orientation in the parent frame (`None` = identity).
        joint: joint name.
        axis: joint axis in this body's frame.
        range: joint limits (rad).
        mass: body mass (kg).
        geoms: its shapes.
        kp: position-servo stiffness (N·m/rad).
        kv: servo damping (N·m·s/rad); ignored when the spec sets `damp_ratio`.
        force: servo torque limit (N·m), symmetric.
        damping: passive joint damping (N·m·s/rad).
        armature: reflected rotor inertia (kg·m²).
        frictionloss: dry joint friction (N·m).
        speed_limit: the controller's joint speed limit (rad/s).
    """

    name: str
    pos: Vec3
    quat: Quat | None
    joint: str
    axis: Vec3
    range: tuple[float, float]
    mass: float
    geoms: tuple[GeomSpec, ...]
    kp: float
    kv: float
    force: float
    speed_limit: float
    damping: float = 0.0
    armature: float = 0.0
    frictionloss: float = 0.0


@dataclass(frozen=True)
class GripperSpec:
    """A parallel gripper, described in the gripper frame (see module docstring).

    The left finger slides along +y, the right one is the left one turned by π about the
    approach axis and slides along −y; both are coupled so they move together.

    Args:
        name: a label for the design.
        mass: palm mass (kg); each finger has `finger_mass`.
        palm_geoms: palm/housing shapes in the gripper frame.
        finger_base_z: where the finger bodies sit along the approach axis (m).
        finger_geoms: one finger's shapes in its own frame (its inner face is where it grips).
        finger_range: slide-joint range (m): (closed, open).
        tcp_z: tool centre point along the approach axis (between the fingertip pads).
        kp: finger servo stiffness (N/m): stiff enough that a closed grip on a thin object
            saturates at the force limit, as a force-limited electric gripper holds.
        force: finger force limit (N): the grip force.
        speed: finger speed the controller allows (m/s).
    """

    name: str
    mass: float
    palm_geoms: tuple[GeomSpec, ...]
    finger_base_z: float
    finger_geoms: tuple[GeomSpec, ...]
    finger_mass: float
    finger_range: tuple[float, float]
    tcp_z: float
    kp: float
    force: float
    speed: float


@dataclass(frozen=True)
class WristCameraSpec:
    """The front-mounted wrist camera, relative to the tool centre point.

    The paper's wrist views differ across robots only in the mount's height above the fingertips
    and its pitch; everything else is shared.

    Args:
        height_m: distance from the fingertips back along the approach axis.
        offset_m: distance from the approach axis towards −x (the base side of the wrist).
        pitch_rad: tilt of the optical axis from the approach axis towards +x.
        fovy_deg: vertical field of view.
    """

    height_m: float
    offset_m: float
    pitch_rad: float
    fovy_deg: float = 75.0


@dataclass(frozen=True)
class ControllerSpec:
    """What the robot-specific low-level controller does with a joint target.

    These are the hardware differences that make arms interpret the same command differently:
    how often the servo loop runs, how long a command takes to arrive, whether gravity is
    compensated and how fast the joints may move (per-joint limits live in `LinkSpec`).

    Args:
        servo_hz: rate at which the controller updates the joint set points.
        latency_s: delay between a command and the moment the servos start to follow it.
        gravity_compensation: whether the controller cancels gravity (Franka, Sawyer) or the
            servos have to hold the arm up against it (WidowX's Dynamixels).
        move_time_s: minimum duration of a move (a time-based profile, as the Interbotix SDK
            drives Dynamixels with its `moving_time`): the set point covers the distance to a
            new goal no faster than over this time, and a new goal restarts the clock. 0 = none.
        integral_gain: integral action of the servo firmware (1/s): the set point is shifted by
            the integrated tracking error, so an arm without gravity compensation sags when a
            load changes and recovers over ~1/integral_gain seconds instead of sagging forever
            (a steady sag would make every pose-delta command drift, since deltas are added to
            the measured pose). 0 = none.
        integral_limit_rad: anti-windup bound on that shift.
        accel_limit_rad_s2: joint acceleration limit of the set-point profile. The profile is
            trapezoidal and comes to rest at each goal, so a stream of short moves runs slower
            on an arm with a low limit.
        blocking_tol_rad: joint error under which a blocking move counts as arrived.
        blocking_timeout_s: a blocking move gives up after this much simulated time.
    """

    servo_hz: float
    latency_s: float
    gravity_compensation: bool
    accel_limit_rad_s2: float
    move_time_s: float = 0.0
    integral_gain: float = 0.0
    integral_limit_rad: float = 0.2
    blocking_tol_rad: float = 0.01
    blocking_timeout_s: float = 3.0


@dataclass(frozen=True)
class RobotSpec:
    """Everything that defines one arm.

    Args:
        name: registry name.
        display_name: human name.
        links: the arm's moving bodies from the base outwards (one joint each).
        base_geoms: the fixed base's shapes.
        base_mass: kg.
        gripper_parent: name of the link the gripper is mounted on.
        gripper_mount_pos: gripper frame origin in that link's frame.
        gripper_mount_quat: gripper frame orientation in that link's frame.
        gripper: the gripper design.
        wrist_camera: the wrist camera mount.
        controller: low-level controller parameters.
        home: arm joint angles of the home pose (gripper pointing down over the workspace).
        reach_m: the maker's reach figure.
        damp_ratio: if set, servo damping is given as a damping ratio (MuJoCo `dampratio`).
        source: where the kinematic figures come from.
    """

    name: str
    display_name: str
    links: tuple[LinkSpec, ...]
    base_geoms: tuple[GeomSpec, ...]
    base_mass: float
    gripper_parent: str
    gripper_mount_pos: Vec3
    gripper_mount_quat: Quat
    gripper: GripperSpec
    wrist_camera: WristCameraSpec
    controller: ControllerSpec
    home: tuple[float, ...]
    reach_m: float
    damp_ratio: float | None = None
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        if len(self.home) != len(self.links):
            raise ValueError(f"{self.name}: home has {len(self.home)} values for {len(self.links)} joints")
        for q, link in zip(self.home, self.links):
            lo, hi = link.range
            if not lo <= q <= hi:
                raise ValueError(f"{self.name}: home {q} of {link.joint} outside {link.range}")
        if self.gripper_parent not in {link.name for link in self.links}:
            raise ValueError(f"{self.name}: gripper parent {self.gripper_parent!r} is not a link")

    @property
    def n_joints(self) -> int:
        """Number of arm joints (gripper excluded)."""
        return len(self.links)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(link.joint for link in self.links)

    @property
    def joint_lower(self) -> tuple[float, ...]:
        return tuple(link.range[0] for link in self.links)

    @property
    def joint_upper(self) -> tuple[float, ...]:
        return tuple(link.range[1] for link in self.links)

    @property
    def speed_limits(self) -> tuple[float, ...]:
        return tuple(link.speed_limit for link in self.links)


# Names shared by the MJCF generator, the controllers and the IK solver.
TCP_SITE = "tcp"
GRIPPER_BODY = "gripper"
WRIST_CAMERA = "wrist_cam"
FINGER_JOINTS = ("finger_left", "finger_right")
GRIPPER_ACTUATOR = "gripper"
BASE_BODY = "base"


def capsule(fromto: tuple[float, ...], radius: float, rgba: RGBA, **kw: object) -> GeomSpec:
    """Shorthand for a capsule between two points."""
    return GeomSpec("capsule", (radius,), rgba, fromto=tuple(fromto), **kw)  # type: ignore[arg-type]


def cylinder(fromto: tuple[float, ...], radius: float, rgba: RGBA, **kw: object) -> GeomSpec:
    """Shorthand for a cylinder between two points."""
    return GeomSpec("cylinder", (radius,), rgba, fromto=tuple(fromto), **kw)  # type: ignore[arg-type]


def box(pos: Vec3, half: Vec3, rgba: RGBA, **kw: object) -> GeomSpec:
    """Shorthand for a box by centre and half extents."""
    return GeomSpec("box", tuple(half), rgba, pos=pos, **kw)  # type: ignore[arg-type]
