"""Task objects built from primitives, as MJCF `<body>` elements.

Movable objects are free bodies (`<name>_free` joint); fixtures (containers, cups, shelves) are
mocap bodies, static for the physics but placed per start layout. Every geom of an object is
named `<name>_<i>` so contacts can be attributed to it. World geoms collide with each other and
with the arm (see `polybot.sim.scene`).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from polybot.robots.mjcf import fmt
from polybot.sim.scene import WORLD_CONAFFINITY, WORLD_CONTYPE

WHITE = (0.93, 0.93, 0.93, 1.0)


@dataclass(frozen=True)
class Part:
    """One primitive of an object (object frame)."""

    kind: str
    size: tuple[float, ...]
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rgba: tuple[float, float, float, float] = WHITE
    euler: tuple[float, float, float] | None = None
    fromto: tuple[float, ...] | None = None


def _add_parts(body: ET.Element, name: str, parts: Sequence[Part], friction: float) -> None:
    for i, p in enumerate(parts):
        attrs = {
            "name": f"{name}_{i}",
            "type": p.kind,
            "size": fmt(p.size),
            "rgba": fmt(p.rgba),
            "contype": str(WORLD_CONTYPE),
            "conaffinity": str(WORLD_CONAFFINITY),
            "friction": f"{friction} 0.01 0.0001",
            "condim": "4",
        }
        if p.fromto is not None:
            attrs["fromto"] = fmt(p.fromto)
        else:
            attrs["pos"] = fmt(p.pos)
        if p.euler is not None:
            attrs["euler"] = fmt(p.euler)
        ET.SubElement(body, "geom", attrs)


def free_object(name: str, parts: Sequence[Part], mass: float, friction: float = 1.2) -> ET.Element:
    """A movable object; its geoms share `mass` (kg) by volume."""
    body = ET.Element("body", name=name, pos="0 0 0.2")
    ET.SubElement(body, "freejoint", name=f"{name}_free")
    volumes = np.array([_volume(p) for p in parts])
    _add_parts(body, name, parts, friction)
    for geom, m in zip(body.findall("geom"), mass * volumes / volumes.sum()):
        geom.set("mass", fmt(m))
    return body


def fixture(name: str, parts: Sequence[Part], friction: float = 1.0) -> ET.Element:
    """A static object placed per layout (a mocap body)."""
    body = ET.Element("body", name=name, mocap="true", pos="0 0 -1")
    _add_parts(body, name, parts, friction)
    return body


def _volume(p: Part) -> float:
    if p.kind == "box":
        return 8 * float(np.prod(p.size))
    if p.kind in ("capsule", "cylinder"):
        r = p.size[0]
        length = np.linalg.norm(np.subtract(p.fromto[3:], p.fromto[:3])) if p.fromto else 2 * p.size[1]
        return float(np.pi * r * r * length + (4 / 3 * np.pi * r**3 if p.kind == "capsule" else 0))
    return 4 / 3 * np.pi * p.size[0] ** 3


# -- the objects of the paper's tasks ----------------------------------------------------------
MARKER_RADIUS, MARKER_HALF_LENGTH = 0.011, 0.05


def marker(name: str = "marker") -> ET.Element:
    """A whiteboard marker lying along its x axis: dark barrel, coloured cap."""
    r, h = MARKER_RADIUS, MARKER_HALF_LENGTH
    return free_object(
        name,
        [
            Part("capsule", (r,), fromto=(-h, 0, 0, h - 0.025, 0, 0), rgba=(0.1, 0.1, 0.12, 1)),
            Part("capsule", (r + 0.0005,), fromto=(h - 0.025, 0, 0, h, 0, 0), rgba=(0.85, 0.1, 0.1, 1)),
        ],
        mass=0.015,
    )


def banana(name: str = "banana") -> ET.Element:
    """A banana: three yellow capsules along a gentle arc, grasped in the middle."""
    r, y = 0.016, 0.018
    return free_object(
        name,
        [
            Part("capsule", (r,), fromto=(-0.07, y, 0, -0.025, 0.004, 0), rgba=(0.95, 0.82, 0.15, 1)),
            Part("capsule", (r,), fromto=(-0.025, 0.004, 0, 0.025, 0.004, 0), rgba=(0.95, 0.85, 0.2, 1)),
            Part("capsule", (r * 0.9,), fromto=(0.025, 0.004, 0, 0.07, y, 0), rgba=(0.9, 0.8, 0.15, 1)),
        ],
        mass=0.03,
    )


PEN_RADIUS, PEN_HALF_LENGTH = 0.007, 0.065


def pen(name: str = "pen") -> ET.Element:
    """A slim pen lying along x; it has to stand upright to go into the cup."""
    return free_object(
        name,
        [
            Part("capsule", (PEN_RADIUS,), fromto=(-PEN_HALF_LENGTH, 0, 0, PEN_HALF_LENGTH - 0.02, 0, 0), rgba=(0.15, 0.3, 0.8, 1)),
            Part("capsule", (PEN_RADIUS,), fromto=(PEN_HALF_LENGTH - 0.02, 0, 0, PEN_HALF_LENGTH, 0, 0), rgba=(0.9, 0.9, 0.9, 1)),
        ],
        mass=0.01,
    )


def distractor(name: str = "distractor") -> ET.Element:
    """A squat red mug-like block that is not part of the task."""
    return free_object(name, [Part("cylinder", (0.03, 0.035), pos=(0, 0, 0), rgba=(0.8, 0.2, 0.2, 1))], mass=0.15)


BIN_INNER_HALF, BIN_WALL_HEIGHT, WALL = 0.07, 0.045, 0.006


def container(name: str = "container") -> ET.Element:
    """The white open container of the pick/place tasks (origin at its floor's centre)."""
    a, h, t = BIN_INNER_HALF, BIN_WALL_HEIGHT, WALL
    return fixture(
        name,
        [
            Part("box", (a + t, a + t, t / 2), pos=(0, 0, t / 2)),
            Part("box", (t / 2, a + t, h / 2), pos=(a + t / 2, 0, h / 2)),
            Part("box", (t / 2, a + t, h / 2), pos=(-a - t / 2, 0, h / 2)),
            Part("box", (a, t / 2, h / 2), pos=(0, a + t / 2, h / 2)),
            Part("box", (a, t / 2, h / 2), pos=(0, -a - t / 2, h / 2)),
        ],
    )


CUP_RADIUS, CUP_HEIGHT = 0.04, 0.075


def cup(name: str = "cup", segments: int = 10) -> ET.Element:
    """A round cup (a ring of wall segments on a base) that a pen fits into only upright."""
    r, h, t = CUP_RADIUS, CUP_HEIGHT, WALL
    half_w = r * np.tan(np.pi / segments) + t / 2
    parts = [Part("cylinder", (r + t, t / 2), pos=(0, 0, t / 2), rgba=(0.95, 0.95, 0.9, 1))]
    for k in range(segments):
        ang = 2 * np.pi * k / segments
        parts.append(
            Part("box", (t / 2, half_w, h / 2), pos=((r + t / 2) * np.cos(ang), (r + t / 2) * np.sin(ang), h / 2), euler=(0, 0, ang), rgba=(0.95, 0.95, 0.9, 1))
        )
    return fixture(name, parts)


BOOK_HALF = (0.045, 0.011, 0.055)  # x (width), y (thickness), z (height)


def book(name: str = "book") -> ET.Element:
    """A book standing upright, thin along y: cover, pages and spine colours."""
    bx, by, bz = BOOK_HALF
    return free_object(
        name,
        [
            Part("box", (bx, by, bz), rgba=(0.15, 0.45, 0.25, 1)),
            Part("box", (bx * 0.96, by * 0.8, 0.002), pos=(0.0, 0.0, bz), rgba=(0.95, 0.93, 0.85, 1)),
        ],
        mass=0.08,
        friction=1.5,
    )


BOOK_SLOT_HALF = 0.019  # half gap between the holder's long walls


def book_holder(name: str = "holder", reversed_: bool = False) -> ET.Element:
    """The container the book starts in: a slot between two walls, one end wall tall.

    `reversed_` turns the holder round (the S4 variant): the tall end sits on the other side;
    the slot, and so the grasp, stay where they were.
    """
    g, h, t = BOOK_SLOT_HALF, 0.05, WALL
    length = BOOK_HALF[0] + 0.02
    tall = -1.0 if reversed_ else 1.0
    colour = (0.55, 0.35, 0.2, 1)
    return fixture(
        name,
        [
            Part("box", (length + t, g + t, t / 2), pos=(0, 0, t / 2), rgba=colour),
            Part("box", (length, t / 2, h / 2), pos=(0, g + t / 2, h / 2), rgba=colour),
            Part("box", (length, t / 2, h / 2), pos=(0, -g - t / 2, h / 2), rgba=colour),
            Part("box", (t / 2, g + t, 0.06), pos=(tall * (length + t / 2), 0, 0.06), rgba=(0.75, 0.55, 0.3, 1)),
            Part("box", (t / 2, g + t, 0.015), pos=(-tall * (length + t / 2), 0, 0.015), rgba=colour),
        ],
    )


SHELF_TOP_Z, SHELF_LOW_Z = 0.08, 0.03
SHELF_HALF_WIDTH = 0.09  # boards' half extent along y
SHELF_SLOT_HALF = 0.02
SHELF_LOW_OFFSET_X = -0.11  # the lower compartment sits in front of (nearer the robot than) the top one


def shelf(name: str = "shelf") -> ET.Element:
    """A two-level shelf (origin under the top compartment's slot centre).

    Each compartment is a board with two rails forming a slot that is thin along x, so a book
    carried as it came out of its holder (thin along y) must be turned by 90° about the vertical
    to drop in. The lower compartment is a step in front of (nearer the robot than) the top one,
    open from above as well.
    """
    t, g = WALL, SHELF_SLOT_HALF
    wood, rail = (0.6, 0.45, 0.3, 1), (0.45, 0.32, 0.2, 1)
    half_depth, half_width = 0.05, SHELF_HALF_WIDTH
    parts = [
        # top compartment: legs, board, rails along y making a slot thin in x
        Part("box", (half_depth, half_width, SHELF_TOP_Z / 2), pos=(0.0, 0.0, SHELF_TOP_Z / 2), rgba=wood),
        Part("box", (t / 2, half_width, 0.015), pos=(g + t / 2, 0.0, SHELF_TOP_Z + 0.015), rgba=rail),
        Part("box", (t / 2, half_width, 0.015), pos=(-g - t / 2, 0.0, SHELF_TOP_Z + 0.015), rgba=rail),
        Part("box", (half_depth, t / 2, 0.06), pos=(0.0, half_width + t / 2, SHELF_TOP_Z + 0.06), rgba=wood),
        # lower compartment: a lower step in front
        Part("box", (half_depth, half_width, SHELF_LOW_Z / 2), pos=(SHELF_LOW_OFFSET_X, 0.0, SHELF_LOW_Z / 2), rgba=wood),
        Part("box", (t / 2, half_width, 0.015), pos=(SHELF_LOW_OFFSET_X + g + t / 2, 0.0, SHELF_LOW_Z + 0.015), rgba=rail),
        Part("box", (t / 2, half_width, 0.015), pos=(SHELF_LOW_OFFSET_X - g - t / 2, 0.0, SHELF_LOW_Z + 0.015), rgba=rail),
    ]
    return fixture(name, parts)
