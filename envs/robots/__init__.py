"""The robot registry (installed as ``pibb_tl.envs.robots``): what each robot of a task file is.

Per robot (:class:`Robot`): the environment that executes it (``env_id``),
whether that environment simulates an arm (``simulated``), whether it may
hold ``[objects]``, and what a task must satisfy to load for it
(:meth:`Robot.load_problems`, which the task loader asks once). The entries:
:data:`POINT` (``_point``, the kinematic point) and :data:`UR5E` (``_ur5e``:
its scene files, the table and the reach); the registry itself is
``_registry`` (:func:`robot_for`). Nothing here imports above the robot layer:
the UR5e's bare scene is loaded from its scene file, not through
:mod:`pibb_tl.envs.scene`.
"""

from __future__ import annotations

from ._point import POINT
from ._registry import DEFAULT_ROBOT, ROBOTS, UnknownRobot, robot_for, robot_names
from ._robot import Problem, Robot, TaskGeometry
from . import _ur5e
from ._ur5e import *  # noqa: F403 - its __all__, listed there once

__all__ = [
    *_ur5e.__all__,
    "DEFAULT_ROBOT",
    "POINT",
    "Problem",
    "ROBOTS",
    "Robot",
    "TaskGeometry",
    "UnknownRobot",
    "robot_for",
    "robot_names",
]
