"""Scene composition: arm + workcell + task objects + cameras + lights → one MuJoCo model.

Tasks (a later layer) contribute their objects as MJCF `<body>` elements through `props`; the
bare scene has a table and one coloured block. `SceneIndex` resolves, once, every address the
controllers and the environment touch, so the hot loop never looks names up.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from polybot.robots.mjcf import fmt, home_keyframe, robot_model_parts
from polybot.robots.spec import BASE_BODY, FINGER_JOINTS, GRIPPER_ACTUATOR, TCP_SITE, WRIST_CAMERA, RobotSpec
from polybot.sim.backgrounds import TABLE_TEXTURE, TEXTURE_PX, WALL_TEXTURE
from polybot.sim.workcell import WorkcellSpec

EXTERIOR_CAMERA = "exterior_cam"
PHYSICS_TIMESTEP_S = 0.0025
# World geoms (table, objects) collide with each other (1) and with the arm (2).
WORLD_CONTYPE, WORLD_CONAFFINITY = 1, 3


def block_prop(name: str = "block", half_m: float = 0.02, rgba: Sequence[float] = (0.1, 0.35, 0.85, 1.0)) -> ET.Element:
    """A free-moving coloured cube resting at the world origin (a placeholder task object)."""
    body = ET.Element("body", name=name, pos=fmt([0, 0, half_m]))
    ET.SubElement(body, "freejoint", name=f"{name}_free")
    ET.SubElement(
        body,
        "geom",
        name=f"{name}_geom",
        type="box",
        size=fmt([half_m] * 3),
        rgba=fmt(rgba),
        mass="0.05",
        contype=str(WORLD_CONTYPE),
        conaffinity=str(WORLD_CONAFFINITY),
        friction="1.5 0.01 0.0001",
        condim="4",
    )
    return body


def scene_mjcf(spec: RobotSpec, workcell: WorkcellSpec, props: Sequence[ET.Element] = (), offscreen_px: int = 64) -> str:
    """MJCF text of a complete scene.

    Args:
        spec: the robot.
        workcell: its surroundings (must be the robot's own).
        props: task objects, as `<body>` elements in world coordinates.
        offscreen_px: off-screen buffer size; make it the largest image you will render.
    """
    root = ET.Element("mujoco", model=f"{spec.name}_scene")
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")
    ET.SubElement(root, "option", timestep=fmt(PHYSICS_TIMESTEP_S), integrator="implicitfast", cone="elliptic")
    visual = ET.SubElement(root, "visual")
    # Software rendering here is dominated by shadows and by the tessellation of curved
    # primitives; at 64×64 coarse meshes look the same (benchmarks/render.py measures it).
    # The off-screen buffer is sized to the largest image rendered.
    ET.SubElement(visual, "quality", shadowsize="0", numslices="8", numstacks="4", numquads="1")
    ET.SubElement(visual, "global", offwidth=str(offscreen_px), offheight=str(offscreen_px))
    ET.SubElement(visual, "headlight", ambient="0.35 0.35 0.35", diffuse="0.4 0.4 0.4", specular="0.05 0.05 0.05")
    asset = ET.SubElement(root, "asset")
    ET.SubElement(asset, "texture", name="floor_tex", type="2d", builtin="checker", rgb1="0.32 0.33 0.35", rgb2="0.27 0.28 0.3", width="64", height="64")
    ET.SubElement(asset, "material", name="floor_mat", texture="floor_tex", texrepeat="6 6")
    # Background textures: flat placeholders whose pixels `apply_background` paints after compiling.
    for tex, mat, repeat in ((WALL_TEXTURE, "wall_mat", "4 2"), (TABLE_TEXTURE, "table_mat", "3 3")):
        ET.SubElement(asset, "texture", name=tex, type="2d", builtin="flat", rgb1="0.5 0.5 0.5", width=str(TEXTURE_PX), height=str(TEXTURE_PX))
        ET.SubElement(asset, "material", name=mat, texture=tex, texrepeat=repeat, specular="0.1")
    parts = robot_model_parts(spec)
    root.append(parts["default"])

    world = ET.SubElement(root, "worldbody")
    ET.SubElement(world, "light", name="key", pos="0.3 -0.5 1.6", dir="-0.2 0.3 -1", diffuse="0.55 0.55 0.55", directional="true")
    # A thin box, not a plane: MuJoCo draws a plane as a grid of quads, which is slow in the
    # software rasteriser; a box is 12 triangles.
    ET.SubElement(world, "geom", name="floor", type="box", size="3 3 0.01", pos="0 0 -0.76", material="floor_mat", contype="0", conaffinity="0")
    tx, ty = workcell.table_center_xy
    hx, hy, hz = workcell.table_half
    ET.SubElement(
        world,
        "geom",
        name="table",
        type="box",
        size=fmt([hx, hy, hz]),
        pos=fmt([tx, ty, -hz]),
        material="table_mat",
        contype=str(WORLD_CONTYPE),
        conaffinity=str(WORLD_CONAFFINITY),
        friction="1 0.01 0.0001",
    )
    # Four wallpapered walls around the workcell, seen by the exterior and the wrist cameras.
    for i, (pos, size) in enumerate(
        (((-1.1, 0, 0.25), (0.01, 1.2, 1.0)), ((0.8, 0, 0.25), (0.01, 1.2, 1.0)), ((0, 1.1, 0.25), (1.2, 0.01, 1.0)), ((0, -1.1, 0.25), (1.2, 0.01, 1.0)))
    ):
        ET.SubElement(world, "geom", name=f"wall{i}", type="box", pos=fmt(pos), size=fmt(size), material="wall_mat", contype="0", conaffinity="0")
    cam = workcell.exterior_camera
    ET.SubElement(world, "camera", name=EXTERIOR_CAMERA, pos=fmt(cam.pos), xyaxes=fmt(cam.xyaxes()), fovy=fmt(cam.fovy_deg))
    arm = parts["body"]
    arm.set("pos", fmt(workcell.base_pos))
    world.append(arm)
    for prop in props:
        world.append(prop)
    root.append(parts["actuator"])
    root.append(parts["equality"])
    ET.indent(root)
    return ET.tostring(root, encoding="unicode")


@dataclass(frozen=True)
class SceneIndex:
    """Model addresses of one robot in a compiled scene (resolved once, by name).

    Attributes:
        arm_qpos: qpos addresses of the arm joints, in spec order.
        arm_dof: dof (qvel) addresses of the arm joints.
        arm_act: actuator ids of the arm servos.
        finger_qpos: qpos addresses of the two finger joints.
        gripper_act: actuator id of the gripper servo.
        tcp_site: TCP site id.
        base_body: base body id.
        wrist_cam: wrist camera id.
        exterior_cam: exterior camera id.
    """

    arm_qpos: np.ndarray
    arm_dof: np.ndarray
    arm_act: np.ndarray
    finger_qpos: np.ndarray
    gripper_act: int
    tcp_site: int
    base_body: int
    wrist_cam: int
    exterior_cam: int

    @classmethod
    def resolve(cls, model: mujoco.MjModel, spec: RobotSpec) -> "SceneIndex":
        def jid(name: str) -> int:
            return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)

        def obj(kind: mujoco.mjtObj, name: str) -> int:
            i = mujoco.mj_name2id(model, kind, name)
            if i < 0:
                raise RuntimeError(f"scene has no {kind.name} named {name!r}")
            return i

        arm_j = [jid(n) for n in spec.joint_names]
        return cls(
            arm_qpos=np.array([model.jnt_qposadr[j] for j in arm_j]),
            arm_dof=np.array([model.jnt_dofadr[j] for j in arm_j]),
            arm_act=np.array([obj(mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in spec.joint_names]),
            finger_qpos=np.array([model.jnt_qposadr[jid(n)] for n in FINGER_JOINTS]),
            gripper_act=obj(mujoco.mjtObj.mjOBJ_ACTUATOR, GRIPPER_ACTUATOR),
            tcp_site=obj(mujoco.mjtObj.mjOBJ_SITE, TCP_SITE),
            base_body=obj(mujoco.mjtObj.mjOBJ_BODY, BASE_BODY),
            wrist_cam=obj(mujoco.mjtObj.mjOBJ_CAMERA, WRIST_CAMERA),
            exterior_cam=obj(mujoco.mjtObj.mjOBJ_CAMERA, EXTERIOR_CAMERA),
        )


def set_robot_home(model: mujoco.MjModel, data: mujoco.MjData, spec: RobotSpec, index: SceneIndex) -> None:
    """Put the arm at home with the gripper open and servos holding that pose."""
    q = home_keyframe(spec)
    data.qpos[index.arm_qpos] = q[: spec.n_joints]
    data.qpos[index.finger_qpos] = q[spec.n_joints :]
    data.qvel[index.arm_dof] = 0.0
    data.ctrl[index.arm_act] = spec.home
    data.ctrl[index.gripper_act] = spec.gripper.finger_range[1]
