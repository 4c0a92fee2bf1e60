"""Trossen WidowX 250 S: 6 joints, black links, short reach, Dynamixel servos.

Kinematics, servo gains and masses from `reference/robots.md` (read off MuJoCo Menagerie's
`trossen_wx250s`, from the maker's URDF). Controller: Dynamixel position servos on a USB bus —
low stiffness, no gravity compensation (the arm sags under load until the servos' integral
action catches up), tens of
milliseconds of command latency, modest joint speeds and time-based move profiles (each goal
is approached over at least `move_time_s`, the SDK's `moving_time`). With only 6 joints a 6-D pose target
is exactly determined, so there is no slack near the edge of the workspace.
"""

from polybot.robots.spec import (
    ControllerSpec,
    GripperSpec,
    LinkSpec,
    RobotSpec,
    WristCameraSpec,
    box,
    capsule,
    cylinder,
)

BLACK = (0.07, 0.07, 0.08, 1.0)
GREY = (0.28, 0.28, 0.3, 1.0)
PAD = (0.45, 0.45, 0.48, 1.0)
Y, X, Z = (0.0, 1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)


def _link(name, pos, joint, axis, rng, mass, geoms, speed):
    # Same Dynamixel servo settings on every joint: kp 50, force ±35 (damping ratio 0.95 below).
    return LinkSpec(
        name=name, pos=pos, quat=None, joint=joint, axis=axis, range=rng, mass=mass, geoms=geoms,
        kp=50.0, kv=0.0, force=35.0, armature=0.01, damping=0.05, speed_limit=speed,
    )


SPEC = RobotSpec(
    name="widowx",
    display_name="WidowX 250 S",
    links=(
        _link("shoulder_link", (0, 0, 0.072), "waist", Z, (-3.14158, 3.14158), 0.48,
              (cylinder((0, 0, 0.0, 0, 0, 0.036), 0.045, GREY),), 1.0),
        _link("upper_arm_link", (0, 0, 0.03865), "shoulder", Y, (-1.88496, 1.98968), 0.43,
              (capsule((0, 0, 0, 0.04975, 0, 0.25), 0.024, BLACK), cylinder((0, -0.03, 0, 0, 0.03, 0), 0.026, GREY)), 1.0),
        _link("upper_forearm_link", (0.04975, 0, 0.25), "elbow", Y, (-2.14675, 1.6057), 0.23,
              (capsule((0, 0, 0, 0.175, 0, 0), 0.022, BLACK), cylinder((0, -0.028, 0, 0, 0.028, 0), 0.024, GREY)), 1.0),
        _link("lower_forearm_link", (0.175, 0, 0), "forearm_roll", X, (-3.14158, 3.14158), 0.22,
              (capsule((0, 0, 0, 0.075, 0, 0), 0.02, BLACK),), 1.5),
        _link("wrist_link", (0.075, 0, 0), "wrist_angle", Y, (-1.74533, 2.14675), 0.085,
              (capsule((0, 0, 0, 0.05, 0, 0), 0.019, BLACK), cylinder((0, -0.024, 0, 0, 0.024, 0), 0.02, GREY)), 1.5),
        _link("gripper_link", (0.065, 0, 0), "wrist_rotate", X, (-3.14158, 3.14158), 0.11,
              (cylinder((-0.01, 0, 0, 0.012, 0, 0), 0.022, GREY),), 1.5),
    ),
    base_geoms=(box((0, 0, 0.036), (0.07, 0.07, 0.036), BLACK),),
    base_mass=0.54,
    gripper_parent="gripper_link",
    # Gripper frame: approach (+z) along gripper_link's +x, x along its +z, y along its −y
    # (a half turn about (x + z)/√2).
    gripper_mount_pos=(0.0, 0.0, 0.0),
    gripper_mount_quat=(0.0, 0.70710678, 0.0, 0.70710678),
    gripper=GripperSpec(
        name="widowx_gripper",
        mass=0.11,
        palm_geoms=(box((0, 0, 0.04), (0.018, 0.042, 0.026), BLACK),),
        finger_base_z=0.066,
        # Narrow fingers whose inner face sits 13.5 mm inside the slide position, so the
        # 15–37 mm stroke of the real gripper closes to a 3 mm gap and opens to 47 mm.
        finger_geoms=(box((0, -0.0095, 0.022), (0.009, 0.004, 0.022), PAD, friction=2.0),),
        finger_mass=0.016,
        finger_range=(0.015, 0.037),
        tcp_z=0.096,
        kp=3000.0,
        force=15.0,
        speed=0.06,
    ),
    wrist_camera=WristCameraSpec(height_m=0.085, offset_m=0.045, pitch_rad=0.5, fovy_deg=80.0),
    controller=ControllerSpec(
        servo_hz=50.0, latency_s=0.04, gravity_compensation=False, accel_limit_rad_s2=6.0, move_time_s=0.2,
        integral_gain=3.0,
    ),
    # Ready pose: TCP 0.26 m ahead of the base, 0.2 m above it, pointing down (solved with the
    # shared IK; the maker's sleep-like home `0 -0.96 1.16 0 -0.3 0` points the gripper forward).
    home=(0.0, -0.157, 0.1745, 0.0, 1.5534, 0.0),
    reach_m=0.65,
    damp_ratio=0.95,
    source="reference/robots.md (MuJoCo Menagerie trossen_wx250s, BSD-3-Clause)",
)
