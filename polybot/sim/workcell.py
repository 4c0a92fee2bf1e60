"""One workcell per robot: where the arm stands, the table, the exterior camera, the lights.

World frame: the table top is z = 0 and the middle of the task area is the world origin, so a
task's object layout is the same in world coordinates for every robot while, seen from each
robot's base, it is shifted by that robot's base offset — the translation the paper's
fixed-state differences cancel out. The exterior cameras differ in all six pose dimensions
across robots (the wrist camera only in mount height and pitch).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from polybot.registry import Registry

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class CameraPose:
    """A fixed camera aimed at a point.

    Args:
        pos: camera position (world, m).
        lookat: the point at the image centre (world, m).
        roll_rad: rotation of the image about the optical axis.
        fovy_deg: vertical field of view.
    """

    pos: Vec3
    lookat: Vec3
    roll_rad: float = 0.0
    fovy_deg: float = 55.0

    def xyaxes(self) -> np.ndarray:
        """MuJoCo `xyaxes` (camera x and y axes in world), looking along −z."""
        forward = np.asarray(self.lookat, float) - np.asarray(self.pos, float)
        forward /= np.linalg.norm(forward)
        world_up = np.array([0.0, 0.0, 1.0])
        right = np.cross(forward, world_up)
        right /= np.linalg.norm(right)
        up = np.cross(right, forward)
        c, s = np.cos(self.roll_rad), np.sin(self.roll_rad)
        right, up = c * right + s * up, -s * right + c * up
        return np.concatenate([right, up])


@dataclass(frozen=True)
class WorkcellSpec:
    """The fixed surroundings of one robot.

    Args:
        robot: robot name.
        base_pos: robot base position (world, m); its axes are the world's.
        table_half: table half extents (m); the top is at z = 0.
        table_center_xy: table centre (world, m).
        exterior_camera: the exterior camera.
    """

    robot: str
    base_pos: Vec3
    table_half: Vec3
    table_center_xy: tuple[float, float]
    exterior_camera: CameraPose

    def world_to_base(self, p_world: np.ndarray) -> np.ndarray:
        """A world point in this robot's base frame (the base is not rotated)."""
        return np.asarray(p_world, float) - np.asarray(self.base_pos, float)

    def base_to_world(self, p_base: np.ndarray) -> np.ndarray:
        """A base-frame point in world coordinates."""
        return np.asarray(p_base, float) + np.asarray(self.base_pos, float)


WORKCELLS: Registry[WorkcellSpec] = Registry("workcell")
# Each base sits so that the robot's ready pose hovers over the world origin.
WORKCELLS.register(
    "widowx",
    WorkcellSpec(
        robot="widowx",
        base_pos=(-0.26, 0.0, 0.0),
        table_half=(0.45, 0.4, 0.02),
        table_center_xy=(-0.05, 0.0),
        exterior_camera=CameraPose(pos=(0.42, -0.38, 0.42), lookat=(-0.1, 0.0, 0.08), roll_rad=0.05, fovy_deg=60.0),
    ),
)
WORKCELLS.register(
    "franka",
    WorkcellSpec(
        robot="franka",
        base_pos=(-0.45, 0.0, 0.0),
        table_half=(0.6, 0.5, 0.02),
        table_center_xy=(-0.1, 0.0),
        exterior_camera=CameraPose(pos=(0.55, 0.62, 0.7), lookat=(-0.2, 0.0, 0.2), roll_rad=-0.08, fovy_deg=58.0),
    ),
)
WORKCELLS.register(
    "sawyer",
    WorkcellSpec(
        robot="sawyer",
        base_pos=(-0.6, 0.0, 0.0),
        table_half=(0.7, 0.55, 0.02),
        table_center_xy=(-0.15, 0.0),
        exterior_camera=CameraPose(pos=(0.35, -0.95, 0.85), lookat=(-0.3, 0.05, 0.2), roll_rad=0.1, fovy_deg=55.0),
    ),
)
