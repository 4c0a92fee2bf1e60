"""MJCF generation from a `RobotSpec`.

`arm_element(spec)` builds the arm (base, links, gripper, TCP site, wrist camera) as an
ElementTree `<body>` that a scene can place anywhere; `arm_mjcf(spec)` wraps it, with its
actuators, into a stand-alone model with the base at the origin. Both MuJoCo and pinocchio load
that stand-alone text, which is what makes their kinematics identical by construction.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from polybot.robots.spec import (
    BASE_BODY,
    FINGER_JOINTS,
    GRIPPER_ACTUATOR,
    GRIPPER_BODY,
    TCP_SITE,
    WRIST_CAMERA,
    GeomSpec,
    RobotSpec,
)

# Contact groups: arm geoms (contype 2) touch the world and objects (conaffinity includes 2)
# but never each other, so self-collision cannot lock the arm; world geoms use contype 1.
ARM_CONTYPE, ARM_CONAFFINITY = 2, 1
# Rotation by π about the approach axis: turns the left finger into the right one.
_MIRROR_Z = (0.0, 0.0, 0.0, 1.0)


def fmt(values: object) -> str:
    """Numbers as MJCF attribute text."""
    return " ".join(f"{float(v):.10g}" for v in np.ravel(values))  # type: ignore[arg-type]


def _geom(parent: ET.Element, g: GeomSpec, name: str | None = None) -> ET.Element:
    attrs = {"type": g.kind, "size": fmt(g.size), "rgba": fmt(g.rgba)}
    if name:
        attrs["name"] = name
    if g.fromto is not None:
        attrs["fromto"] = fmt(g.fromto)
    if g.pos is not None:
        attrs["pos"] = fmt(g.pos)
    if g.quat is not None:
        attrs["quat"] = fmt(g.quat)
    if g.collide:
        attrs.update(contype=str(ARM_CONTYPE), conaffinity=str(ARM_CONAFFINITY), friction=f"{g.friction} 0.01 0.0001")
        if g.friction > 1.0:  # finger pads: soft, high-friction contact that holds objects
            attrs.update(condim="4", solref="0.005 1", solimp="0.95 0.99 0.001")
    else:
        attrs.update(contype="0", conaffinity="0", group="1", mass="0")
    return ET.SubElement(parent, "geom", attrs)


def _segment_inertial(parent: ET.Element, geoms: tuple[GeomSpec, ...], mass: float) -> None:
    """An explicit inertial: a solid rod along the body's first segment geom (or a sphere)."""
    seg = next((g for g in geoms if g.fromto is not None), None)
    if seg is None:
        pos = next((g.pos for g in geoms if g.pos is not None), (0.0, 0.0, 0.0))
        i = 0.4 * mass * 0.03**2
        ET.SubElement(parent, "inertial", pos=fmt(pos), mass=fmt(mass), diaginertia=fmt([i, i, i]))
        return
    a, b = np.array(seg.fromto[:3]), np.array(seg.fromto[3:])
    length = float(np.linalg.norm(b - a))
    r = seg.size[0]
    i_axial = 0.5 * mass * r * r
    i_perp = mass * (3 * r * r + length * length) / 12.0
    # diaginertia is along the body axes; for rods not aligned with an axis MuJoCo would need
    # fullinertia — the rod's exact tensor, rotated into the body frame.
    d = (b - a) / length if length > 1e-9 else np.array([0.0, 0.0, 1.0])
    tensor = i_perp * np.eye(3) + (i_axial - i_perp) * np.outer(d, d)
    ET.SubElement(
        parent,
        "inertial",
        pos=fmt((a + b) / 2),
        mass=fmt(mass),
        fullinertia=fmt([tensor[0, 0], tensor[1, 1], tensor[2, 2], tensor[0, 1], tensor[0, 2], tensor[1, 2]]),
    )


def wrist_camera_pose(spec: RobotSpec) -> tuple[np.ndarray, np.ndarray]:
    """Wrist camera position and MuJoCo `xyaxes` in the gripper frame.

    The camera sits `height_m` behind the fingertips along the approach axis and `offset_m`
    towards −x, and looks along the approach axis tilted by `pitch_rad` towards +x; image-up is
    +x, so the fingers appear in the lower part of the frame.
    """
    cam = spec.wrist_camera
    pos = np.array([-cam.offset_m, 0.0, spec.gripper.tcp_z - cam.height_m])
    forward = np.array([np.sin(cam.pitch_rad), 0.0, np.cos(cam.pitch_rad)])
    up = np.array([np.cos(cam.pitch_rad), 0.0, -np.sin(cam.pitch_rad)])
    right = np.cross(forward, up)  # MuJoCo cameras look along −z with x right, y up
    return pos, np.concatenate([right, up])


def arm_element(spec: RobotSpec) -> ET.Element:
    """The arm as an MJCF `<body>` tree rooted at its fixed base (joint names are the spec's)."""
    grav = "1" if spec.controller.gravity_compensation else "0"
    base = ET.Element("body", name=BASE_BODY, childclass=f"{spec.name}_arm")
    _segment_inertial(base, spec.base_geoms, spec.base_mass)
    for i, g in enumerate(spec.base_geoms):
        _geom(base, g, f"base_g{i}")

    parent = base
    bodies: dict[str, ET.Element] = {}
    for link in spec.links:
        attrs = {"name": link.name, "pos": fmt(link.pos), "gravcomp": grav}
        if link.quat is not None:
            attrs["quat"] = fmt(link.quat)
        body = ET.SubElement(parent, "body", attrs)
        _segment_inertial(body, link.geoms, link.mass)
        ET.SubElement(
            body,
            "joint",
            name=link.joint,
            type="hinge",
            axis=fmt(link.axis),
            range=fmt(link.range),
            damping=fmt(link.damping),
            armature=fmt(link.armature),
            frictionloss=fmt(link.frictionloss),
        )
        for i, g in enumerate(link.geoms):
            _geom(body, g, f"{link.name}_g{i}")
        bodies[link.name] = body
        parent = body

    gr = spec.gripper
    gripper = ET.SubElement(
        bodies[spec.gripper_parent],
        "body",
        name=GRIPPER_BODY,
        pos=fmt(spec.gripper_mount_pos),
        quat=fmt(spec.gripper_mount_quat),
        gravcomp=grav,
    )
    _segment_inertial(gripper, gr.palm_geoms, gr.mass)
    for i, g in enumerate(gr.palm_geoms):
        _geom(gripper, g, f"palm_g{i}")
    ET.SubElement(gripper, "site", name=TCP_SITE, pos=fmt([0, 0, gr.tcp_z]), size="0.005", rgba="1 0 0 0", group="4")
    cam_pos, cam_xyaxes = wrist_camera_pose(spec)
    ET.SubElement(
        gripper, "camera", name=WRIST_CAMERA, pos=fmt(cam_pos), xyaxes=fmt(cam_xyaxes), fovy=fmt(spec.wrist_camera.fovy_deg)
    )
    # The mount: a small visual-only block just behind the camera, outside its view.
    back = cam_pos - 0.012 * np.cross(cam_xyaxes[:3], cam_xyaxes[3:])
    _geom(gripper, GeomSpec("box", (0.008, 0.015, 0.008), (0.15, 0.15, 0.15, 1.0), pos=tuple(back), collide=False))

    for side, joint in zip(("left", "right"), FINGER_JOINTS):
        attrs = {"name": f"finger_{side}", "pos": fmt([0, 0, gr.finger_base_z]), "gravcomp": grav}
        if side == "right":
            attrs["quat"] = fmt(_MIRROR_Z)
        finger = ET.SubElement(gripper, "body", attrs)
        _segment_inertial(finger, gr.finger_geoms, gr.finger_mass)
        ET.SubElement(finger, "joint", name=joint, type="slide", axis="0 1 0", range=fmt(gr.finger_range), damping="2", armature="0.01")
        for i, g in enumerate(gr.finger_geoms):
            _geom(finger, g, f"finger_{side}_g{i}")
    return base


def _defaults(spec: RobotSpec) -> ET.Element:
    default = ET.Element("default")
    cls = ET.SubElement(default, "default", {"class": f"{spec.name}_arm"})
    ET.SubElement(cls, "geom", solref="0.01 1", solimp="0.9 0.95 0.001", margin="0.001")
    return default


def _actuators(spec: RobotSpec) -> tuple[ET.Element, ET.Element]:
    actuator = ET.Element("actuator")
    for link in spec.links:
        attrs = {
            "name": link.joint,
            "joint": link.joint,
            "kp": fmt(link.kp),
            "ctrlrange": fmt(link.range),
            "forcerange": fmt([-link.force, link.force]),
        }
        if spec.damp_ratio is not None:
            attrs["dampratio"] = fmt(spec.damp_ratio)
        else:
            attrs["kv"] = fmt(link.kv)
        ET.SubElement(actuator, "position", attrs)
    gr = spec.gripper
    ET.SubElement(
        actuator,
        "position",
        name=GRIPPER_ACTUATOR,
        joint=FINGER_JOINTS[0],
        kp=fmt(gr.kp),
        dampratio="1",
        ctrlrange=fmt(gr.finger_range),
        forcerange=fmt([-gr.force, gr.force]),
    )
    equality = ET.Element("equality")
    ET.SubElement(equality, "joint", joint1=FINGER_JOINTS[0], joint2=FINGER_JOINTS[1], polycoef="0 1 0 0 0", solref="0.005 1")
    return actuator, equality


def robot_model_parts(spec: RobotSpec) -> dict[str, ET.Element]:
    """The MJCF sections a robot contributes to any model: defaults, body, actuators, equality."""
    actuator, equality = _actuators(spec)
    return {"default": _defaults(spec), "body": arm_element(spec), "actuator": actuator, "equality": equality}


def home_keyframe(spec: RobotSpec) -> np.ndarray:
    """qpos of the arm alone at home with the gripper open (arm joints, then both fingers)."""
    open_q = spec.gripper.finger_range[1]
    return np.concatenate([np.asarray(spec.home, float), [open_q, open_q]])


def arm_mjcf(spec: RobotSpec) -> str:
    """Stand-alone MJCF text of the arm with its gripper, base at the origin.

    This exact text is what pinocchio's `buildModelFromMJCF` and MuJoCo both load.
    """
    root = ET.Element("mujoco", model=spec.name)
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    ET.SubElement(root, "option", timestep="0.002", integrator="implicitfast")
    parts = robot_model_parts(spec)
    root.append(parts["default"])
    world = ET.SubElement(root, "worldbody")
    world.append(parts["body"])
    root.append(parts["actuator"])
    root.append(parts["equality"])
    keyframe = ET.SubElement(root, "keyframe")
    ET.SubElement(keyframe, "key", name="home", qpos=fmt(home_keyframe(spec)), ctrl=fmt(np.concatenate([spec.home, [spec.gripper.finger_range[1]]])))
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


