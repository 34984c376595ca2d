"""What the registry knows of a robot: the :class:`Robot` every entry is, and the task it checks.

A robot entry answers the questions that used to be a comparison of the
robot's name (``task.robot == "ur5e"``) in five modules: which environment
executes it, whether that environment simulates an arm (fidelities, cameras,
obstacles measured on the whole robot), whether it may hold ``[objects]``,
and what a task must satisfy to load for it. The entries themselves live in
:mod:`pibb_tl.envs.robots` (``_point``, ``_ur5e``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

__all__ = ["Problem", "Robot", "TaskGeometry"]

#: One problem of a task: the dotted task-file key at fault and the message.
Problem = tuple[str, str]


class TaskGeometry(Protocol):
    """What a robot's checks read of a task (a :class:`~pibb_tl.task.Task`, or the loader's fields).

    A protocol, not the Task itself: the registry sits below the task layer.
    """

    dimension: int
    start: np.ndarray
    goal: np.ndarray
    plane_height: float
    dt: float
    regions: Mapping[str, Any]
    obstacles: tuple[str, ...]
    objects: Mapping[str, Any] | None


@dataclass(frozen=True)
class Robot:
    """One robot a task file may name (``robot = "<name>"``).

    Attributes
    ----------
    name : str
        The task file's value.
    env_id : str
        The Gymnasium id of the environment that executes its tasks.
    entry_point, vector_entry_point : str
        Where Gymnasium finds the environment and its vector form.
    simulated : bool
        Whether the environment simulates an arm in MuJoCo: it has the
        ``physics`` and ``kinematic`` fidelities, cameras and render presets,
        and its obstacles are measured on the whole robot (SPEC section 8).
        A kinematic point executes the plan itself.
    holds_objects : bool
        Whether a (planar) task of this robot may have ``[objects]``.
    """

    name: str
    env_id: str
    entry_point: str
    vector_entry_point: str
    simulated: bool = False
    holds_objects: bool = False

    def load_problems(self, task: TaskGeometry) -> list[Problem]:
        """What a task of this robot must satisfy to load (the task loader asks once); none by default."""
        return []

    def reach_problems(self, task: TaskGeometry) -> list[Problem]:
        """The part of :meth:`load_problems` an environment needs of a task built without the loader."""
        return []

    def layout_problems(self, bottles: Sequence[str], rack: str, regions: Mapping[str, Any],
                        obstacles: Sequence[str]) -> list[Problem]:
        """The problems of where a task's bottles and rack stand (only for :attr:`holds_objects`)."""
        return []
