"""The three arms of the paper, as data.

    >>> import polybot.robots as robots
    >>> robots.names()
    ['widowx', 'franka', 'sawyer']
    >>> robots.get("franka").n_joints
    7
"""

from __future__ import annotations

from polybot.registry import Registry
from polybot.robots import franka, sawyer, widowx
from polybot.robots import mjcf as _mjcf
from polybot.robots.spec import RobotSpec

ROBOTS: Registry[RobotSpec] = Registry("robot")
for _module in (widowx, franka, sawyer):
    ROBOTS.register(_module.SPEC.name, _module.SPEC)


def names() -> list[str]:
    """Registered robot names, in the paper's order."""
    return ROBOTS.names()


def get(name: str) -> RobotSpec:
    """The spec of a robot; an unknown name raises `UnknownNameError` listing the valid ones."""
    return ROBOTS.get(name)


def arm_mjcf(name: str) -> str:
    """MJCF text of the arm with its gripper alone, base at the origin."""
    return _mjcf.arm_mjcf(get(name))


__all__ = ["RobotSpec", "ROBOTS", "names", "get", "arm_mjcf"]
