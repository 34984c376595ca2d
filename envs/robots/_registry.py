"""The robot registry: robot name -> :class:`~pibb_tl.envs.robots.Robot`.

The one place that maps the task file's ``robot`` to what the robot is; the
task loader, the environments and training ask it instead of comparing names.
Adding a robot: write its entry (a :class:`~pibb_tl.envs.robots.Robot`, with
its checks) beside ``_point`` and ``_ur5e`` and list it in :data:`ROBOTS`.
"""

from __future__ import annotations

from pibb_tl.errors import PibbTlError
from pibb_tl.envs.robots._point import POINT
from pibb_tl.envs.robots._robot import Robot
from pibb_tl.envs.robots._ur5e import UR5E

__all__ = ["DEFAULT_ROBOT", "ROBOTS", "UnknownRobot", "robot_for", "robot_names"]

#: Every robot a task file may name, by name.
ROBOTS: dict[str, Robot] = {robot.name: robot for robot in (POINT, UR5E)}
#: The robot of a task file without a ``robot`` key.
DEFAULT_ROBOT = POINT.name


class UnknownRobot(PibbTlError):
    """A robot name the registry does not hold."""


def robot_names() -> tuple[str, ...]:
    """The names a task file's ``robot`` may take, in registry order."""
    return tuple(ROBOTS)


def robot_for(name: str) -> Robot:
    """The registry's entry for robot ``name``.

    Raises
    ------
    UnknownRobot
        No such robot (the task loader refuses the name first, naming the key).
    """
    try:
        return ROBOTS[name]
    except (KeyError, TypeError):
        raise UnknownRobot(f"unknown robot {name!r} (one of: {', '.join(ROBOTS)})") from None
