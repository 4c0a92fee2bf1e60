"""Franka Emika Panda: 7 joints, white links, the maker's parallel hand.

Kinematics, servo gains and masses from `reference/robots.md` (read off MuJoCo Menagerie's
`franka_emika_panda`, from the maker's URDF). Controller: Franka's 1 kHz torque interface with
gravity compensation, so commands arrive fast and the arm tracks them tightly.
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

WHITE = (0.93, 0.93, 0.92, 1.0)
DARK = (0.12, 0.12, 0.13, 1.0)
R1, R2, R3 = 0.06, 0.055, 0.045


def _link(name, pos, quat, joint, rng, mass, geoms, kp, kv, force, damping, speed):
    return LinkSpec(
        name=name, pos=pos, quat=quat, joint=joint, axis=(0.0, 0.0, 1.0), range=rng, mass=mass,
        geoms=geoms, kp=kp, kv=kv, force=force, damping=damping, armature=0.1, speed_limit=speed,
    )


SPEC = RobotSpec(
    name="franka",
    display_name="Franka Emika Panda",
    links=(
        _link("link1", (0, 0, 0.333), None, "joint1", (-2.8973, 2.8973), 4.97,
              (capsule((0, 0, -0.19, 0, 0, -0.02), R1, WHITE), cylinder((0, 0, -0.04, 0, 0, 0.04), R1 + 0.002, DARK)),
              1000, 20, 87, 40, 2.175),
        _link("link2", (0, 0, 0), (1, -1, 0, 0), "joint2", (-1.7628, 1.7628), 0.65,
              (capsule((0, 0, 0, 0, -0.19, 0), R1, WHITE), cylinder((0, 0, -0.065, 0, 0, 0.065), R1, DARK)),
              1000, 20, 87, 40, 2.175),
        _link("link3", (0, -0.316, 0), (1, 1, 0, 0), "joint3", (-2.8973, 2.8973), 3.23,
              (capsule((0, 0, -0.12, 0, 0, 0), R2, WHITE), capsule((0, 0, 0, 0.0825, 0, 0), R2, WHITE)),
              750, 4, 87, 40, 2.175),
        _link("link4", (0.0825, 0, 0), (1, 1, 0, 0), "joint4", (-3.0718, -0.0698), 3.59,
              (cylinder((0, 0, -0.06, 0, 0, 0.06), R2, DARK), capsule((0, 0, 0, -0.0825, 0.0, 0), R2, WHITE),
               capsule((-0.0825, 0, 0, -0.0825, 0.13, 0), R2, WHITE)),
              750, 4, 87, 40, 2.175),
        _link("link5", (-0.0825, 0.384, 0), (1, -1, 0, 0), "joint5", (-2.8973, 2.8973), 1.23,
              (capsule((0, 0, -0.25, 0, 0, -0.01), R3 + 0.005, WHITE),),
              300, 2, 12, 2, 2.61),
        _link("link6", (0, 0, 0), (1, 1, 0, 0), "joint6", (-0.0175, 3.7525), 1.67,
              (capsule((0, 0, 0, 0.088, 0, 0), R3, WHITE), cylinder((0, 0, -0.05, 0, 0, 0.05), R3, DARK)),
              300, 2, 12, 2, 2.61),
        _link("link7", (0.088, 0, 0), (1, 1, 0, 0), "joint7", (-2.8973, 2.8973), 0.74,
              (cylinder((0, 0, -0.02, 0, 0, 0.1), 0.04, WHITE),),
              300, 2, 12, 2, 2.61),
    ),
    base_geoms=(cylinder((0, 0, 0, 0, 0, 0.14), 0.07, WHITE), box((-0.06, 0, 0.03), (0.06, 0.07, 0.03), WHITE)),
    base_mass=4.0,
    gripper_parent="link7",
    gripper_mount_pos=(0.0, 0.0, 0.107),
    gripper_mount_quat=(0.9238795, 0.0, 0.0, -0.3826834),
    gripper=GripperSpec(
        name="franka_hand",
        mass=0.73,
        palm_geoms=(box((0, 0, 0.03), (0.022, 0.1, 0.028), WHITE), box((0, 0, 0.0075), (0.03, 0.03, 0.0075), DARK)),
        finger_base_z=0.0584,
        # Flat-faced fingers of ~2 cm, inner face at y = slide position: they meet at 0.
        finger_geoms=(box((0, 0.009, 0.024), (0.01, 0.009, 0.024), DARK, friction=2.0),),
        finger_mass=0.015,
        finger_range=(0.0, 0.04),
        tcp_z=0.1,
        kp=3000.0,
        force=70.0,
        speed=0.1,
    ),
    wrist_camera=WristCameraSpec(height_m=0.13, offset_m=0.075, pitch_rad=0.42, fovy_deg=70.0),
    controller=ControllerSpec(
        servo_hz=133.0, latency_s=0.004, gravity_compensation=True, accel_limit_rad_s2=12.0
    ),
    # Ready pose: TCP 0.45 m ahead of the base, 0.25 m above it, pointing down (solved with the
    # shared IK from the usual Panda ready pose `0 -π/4 0 -3π/4 0 π/2 π/4`).
    home=(0.0, -0.1789, 0.0, -2.5005, 0.0, 2.3215, 0.7854),
    reach_m=0.855,
    source="reference/robots.md (MuJoCo Menagerie franka_emika_panda, Apache-2.0)",
)
