"""Rethink Robotics Sawyer: 7 joints, red and grey links, long reach, and a gripper of our own.

Arm kinematics, servo gains and masses from `reference/robots.md` (read off MuJoCo Menagerie's
`rethink_robotics_sawyer`). The source model has no gripper: ours is a wide-stroke electric
parallel gripper with long flat fingers — different in size and shape from the Franka hand and
the WidowX gripper, since end-effector morphology is one of the paper's variations.
Controller: Intera's joint position mode — gravity compensated, ~100 Hz command rate, a few
tens of milliseconds of latency, heavy reflected rotor inertia.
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

RED = (0.72, 0.08, 0.08, 1.0)
GREY = (0.5, 0.5, 0.53, 1.0)
DARK = (0.18, 0.18, 0.2, 1.0)


def _link(name, pos, quat, joint, rng, mass, geoms, kp, force, friction, speed):
    return LinkSpec(
        name=name, pos=pos, quat=quat, joint=joint, axis=(0.0, 0.0, 1.0), range=rng, mass=mass,
        geoms=geoms, kp=kp, kv=kp / 10.0, force=force, damping=0.1, armature=1.0,
        frictionloss=friction, speed_limit=speed,
    )


SPEC = RobotSpec(
    name="sawyer",
    display_name="Rethink Robotics Sawyer",
    links=(
        _link("right_l0", (0, 0, 0.08), None, "right_j0", (-3.0503, 3.0503), 5.32,
              (capsule((0, 0, -0.005, 0, 0, 0.25), 0.07, RED),), 800, 80, 0.3, 1.74),
        _link("right_l1", (0.081, 0.05, 0.237), (1, -1, 1, 1), "right_j1", (-3.8095, 2.2736), 4.51,
              (capsule((0, 0, -0.06, 0, 0, 0.13), 0.068, GREY),), 800, 80, 0.3, 1.328),
        _link("right_l2", (0, -0.14, 0.1425), (1, 1, 0, 0), "right_j2", (-3.0426, 3.0426), 1.75,
              (capsule((0, 0, -0.15, 0, 0, 0.26), 0.055, RED),), 800, 40, 0.3, 1.957),
        _link("right_l3", (0, -0.042, 0.26), (1, -1, 0, 0), "right_j3", (-3.0439, 3.0439), 2.51,
              (capsule((0, 0, -0.115, 0, 0, 0.03), 0.055, GREY),), 800, 40, 0.3, 1.957),
        _link("right_l4", (0, -0.125, -0.1265), (1, 1, 0, 0), "right_j4", (-2.9761, 2.9761), 1.11,
              (capsule((0, 0, -0.13, 0, 0, 0.27), 0.045, RED),), 500, 9, 0.1, 3.485),
        _link("right_l5", (0, 0.031, 0.275), (1, -1, 0, 0), "right_j5", (-2.9761, 2.9761), 1.56,
              (capsule((0, 0, -0.02, 0, 0, 0.1), 0.045, GREY),), 500, 9, 0.1, 3.485),
        _link("right_l6", (0, -0.11, 0.1053), (0.0616248, 0.06163, -0.704416, 0.704416), "right_j6", (-4.7124, 4.7124), 0.33,
              (cylinder((0, 0, -0.01, 0, 0, 0.0245), 0.04, DARK),), 500, 9, 0.1, 4.545),
    ),
    base_geoms=(cylinder((0, 0, 0, 0, 0, 0.08), 0.1, DARK),),
    base_mass=8.0,
    gripper_parent="right_l6",
    gripper_mount_pos=(0.0, 0.0, 0.0245),
    gripper_mount_quat=(0.0, 0.0, 0.0, 1.0),
    gripper=GripperSpec(
        name="sawyer_wide_gripper",
        mass=0.6,
        palm_geoms=(box((0, 0, 0.025), (0.03, 0.065, 0.025), GREY), cylinder((0, 0, 0, 0, 0, 0.01), 0.04, DARK)),
        finger_base_z=0.05,
        # Long flat fingers (8 cm) with a wide stroke: 0–84 mm opening.
        finger_geoms=(box((0, 0.006, 0.04), (0.016, 0.006, 0.04), DARK, friction=2.0),
                      box((0, 0.012, 0.072), (0.016, 0.001, 0.008), RED, collide=False)),
        finger_mass=0.03,
        finger_range=(0.0, 0.042),
        tcp_z=0.11,
        kp=4000.0,
        force=40.0,
        speed=0.08,
    ),
    wrist_camera=WristCameraSpec(height_m=0.11, offset_m=0.065, pitch_rad=0.6, fovy_deg=75.0),
    controller=ControllerSpec(servo_hz=100.0, latency_s=0.025, gravity_compensation=True, accel_limit_rad_s2=8.0),
    # Ready pose: TCP 0.6 m ahead of the base, 0.25 m above it, pointing down (solved with the
    # shared IK from the reference home `0 -1.18 0 2.18 0 0.57 3.3161`).
    home=(-0.2944, -1.2041, 0.0349, 1.7101, -0.0143, 1.065, 3.0612),
    reach_m=1.26,
    source="reference/robots.md (MuJoCo Menagerie rethink_robotics_sawyer, Apache-2.0); gripper: ours",
)
