"""Tasks: the geometry, the wTLTL formula, the DMP and the cost, loaded from TOML.

A task is everything PI^BB-TL needs to turn a formula into a motion: where the
motion starts and ends, the regions and obstacles its formula names, the DMP
that generates the trajectory, the smoothing of the robustness and the cost
(SPEC sections 5, 7, 8 and 9). Tasks are written as TOML files; the built-in
ones live in ``pibb_tl/tasks/*.toml`` and load by name::

    task = pibb_tl.load_task("case1")            # built-in
    task = pibb_tl.load_task("my_task.toml")     # a file of your own

Every problem in a task file is reported as a :class:`TaskFileError` that names
the file and the key (``case9.toml: key 'regions.A.radius': must be a positive
number, got -1``), never as a traceback from inside the loader.

This module holds the :class:`Task` dataclass, what it derives (formula, DMP,
scales) and :func:`load_task`. The rest lives in private modules, every public
name re-exported here: the task-file schema and :class:`TaskFileError`
(:mod:`pibb_tl.task`), finding a task and checking each key
(:mod:`pibb_tl.task`, with :mod:`pibb_tl.task`), and the
robustness and cost of trajectories, which :class:`Task` inherits from
:class:`pibb_tl.task.TaskSemantics`.
"""


from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from pibb_tl.task._reader import TaskReader, builtin_tasks, read_task_file
# Re-exported: the schema's public names have always been importable from here, and Task's docstring cites them.
from pibb_tl.task._schema import (
    COST_MODES,
    DEFAULT_COST_MODE,
    DEFAULT_GOAL_WEIGHT,
    DEFAULT_MARGIN,
    DEFAULT_PATH_WEIGHT,
    DEFAULT_SCALING,
    MEASURED_ON,
    PIBB_KEYS,
    ROBOTS,
    TaskFileError,
)
from pibb_tl.task._semantics import TaskSemantics
from pibb_tl.dmp import DMP
from pibb_tl.logic.robustness import DEFAULT_K1, DEFAULT_K2
from pibb_tl.logic import Formula
from pibb_tl.logic.parser import parse
from pibb_tl.regions import Region
from pibb_tl.task._scales import TaskScales, task_scales

__all__ = [
    "Task",
    "load_task",
]


@dataclasses.dataclass(frozen=True, eq=False)
class Task(TaskSemantics):
    """A PI^BB-TL task.

    Parameters
    ----------
    name : str
        Identifier, used in messages and output folders.
    dimension : int
        2 (planar) or 3.
    start, goal : array_like, shape (dimension,)
        DMP start point and goal, in metres.
    duration, dt : float
        Movement duration and sample period, in seconds; the trajectory has
        ``round(duration / dt) + 1`` samples.
    formula_text : str
        The wTLTL formula (see ``docs/grammar.md``).
    regions : Mapping[str, Region]
        Every name the formula may use, obstacles included.
    obstacles : tuple of str
        The names in ``regions`` that are physical obstacles (collision bodies
        in MuJoCo).
    end_effector_obstacles : tuple of str
        Obstacles that a robot task evaluates on the end effector's point
        alone (task file ``measured_on = "end_effector"`` in the obstacle's
        table). Every other obstacle of a robot task is measured on the whole
        robot: its atom's robustness is minus the smaller of the end
        effector's signed distance and the arm's collision clearance
        (SPEC section 8). A point robot is its point.
    human_workspace : Region or None
        Shaded area of the reagent task (drawn only, never a predicate).
    robot : {"point", "ur5e"}
        Which environment executes the task by default.
    plane_height : float
        Height (m, world z; the table top is z = 0) of the end-effector plane
        of a planar UR5e task. 2-D tasks only: a 3-D task file refuses the
        key, and ``to_dict`` writes it for 2-D tasks only.
    n_basis, alpha_z, beta_z, scaling, amplitude
        DMP settings (SPEC section 1); a task file's default scaling is
        ``"length"`` (a unit weight is one metre of displacement).
    k1, k2 : float
        Smoothing sharpness of the soft min and soft max (SPEC section 4), in
        1/m. A task file derives them from the task's scales
        (:mod:`pibb_tl.task`) unless ``[smoothing]`` sets them.
    cost_mode : {"margin", "satisfy"}
        ``J = max(0, margin - rho~)`` (default) or ``J = max(0, -rho~)`` (the paper).
    margin : float
        Margin of the ``margin`` mode, in metres; a task file derives it from
        the task's scales unless ``[cost] margin`` sets it.
    path_weight : float
        Cost per metre of path length added to ``J`` (task file
        ``[cost] path_length``; a task file's default is
        :data:`DEFAULT_PATH_WEIGHT`, a dataclass built directly has 0, the
        SPEC's cost exactly). A small weight keeps PI^BB from wandering once
        the formula is satisfied.
    goal_weight : float
        Cost per metre of distance between the trajectory's last point and
        the goal (task file ``[cost] goal``; a task file's default is
        :data:`DEFAULT_GOAL_WEIGHT`, a dataclass built directly has 0): the
        motion ends where the task says it ends.
    init : str or None
        A demonstration the training starts from (task file ``[dmp] init``,
        resolved relative to the task file): PI^BB's initial mean is
        :attr:`theta_init`, the DMP fitted to it (:mod:`pibb_tl.task`).
    pibb : Mapping[str, Any]
        ``[pibb]`` settings of the task file (see :data:`PIBB_KEYS`).
    description, source : str
        Free text, and the file the task was loaded from.
    explicit : frozenset of str
        The dotted keys of method settings (``dmp.scaling``, ``smoothing.k1``,
        ``cost.margin``...) that the task file set itself; every other one is
        a default that a training method may choose (``--method paper`` picks
        the paper's).
    objects : Mapping[str, Any]
        Task file ``[objects]``: ``{"bottles": (region, ...), "rack": region}``,
        the regions where a reagent bottle stands and the one holding the
        rack (:mod:`pibb_tl.envs.grasp`); empty when the task has none.
    """

    name: str
    dimension: int
    start: np.ndarray
    goal: np.ndarray
    duration: float
    dt: float
    formula_text: str
    regions: Mapping[str, Region]
    obstacles: tuple[str, ...] = ()
    end_effector_obstacles: tuple[str, ...] = ()
    human_workspace: Region | None = None
    robot: str = "point"
    plane_height: float = 0.0
    n_basis: int = 10
    alpha_z: float = 25.0
    beta_z: float | None = None
    scaling: str = "g-y0"
    amplitude: tuple[float, ...] | None = None
    init: str | None = None
    k1: float = DEFAULT_K1
    k2: float = DEFAULT_K2
    cost_mode: str = "margin"
    margin: float = DEFAULT_MARGIN
    path_weight: float = 0.0
    goal_weight: float = 0.0
    pibb: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    description: str = ""
    source: str = "<dict>"
    explicit: frozenset[str] = frozenset()
    objects: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        # Validation lives in from_dict (which knows the keys to blame); this
        # only normalises what the dataclass stores.
        object.__setattr__(self, "start", np.asarray(self.start, dtype=float))
        object.__setattr__(self, "goal", np.asarray(self.goal, dtype=float))
        object.__setattr__(self, "regions", dict(self.regions))
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        object.__setattr__(self, "end_effector_obstacles", tuple(self.end_effector_obstacles))
        object.__setattr__(self, "explicit", frozenset(self.explicit))
        object.__setattr__(self, "objects", dict(self.objects))

    # -- derived objects -------------------------------------------------
    @cached_property
    def formula(self) -> Formula:
        """The parsed formula, its names checked against the task's regions."""
        return parse(self.formula_text, names=self.regions, context=f"task {self.name}")

    @cached_property
    def dmp(self) -> DMP:
        """The task's DMP (its response matrix is computed once, here)."""
        return DMP(
            self.start,
            self.goal,
            duration=self.duration,
            dt=self.dt,
            n_basis=self.n_basis,
            alpha_z=self.alpha_z,
            beta_z=self.beta_z,
            scaling=self.scaling,
            amplitude=self.amplitude,
        )

    @cached_property
    def theta_init(self) -> np.ndarray | None:
        """PI^BB's initial mean: the DMP fitted to the :attr:`init` demonstration, or None (theta = 0)."""
        if self.init is None:
            return None
        from pibb_tl.task._demo import fit_demo

        return fit_demo(self, self.init)

    @cached_property
    def scales(self) -> TaskScales:
        """The task's length scales and the defaults derived from them (:mod:`pibb_tl.task`)."""
        return task_scales((self.start, self.goal), self.regions, self.formula.names, self.n_steps)

    @property
    def n_params(self) -> int:
        """Length of the DMP parameter vector ``theta``."""
        return self.dimension * self.n_basis

    @property
    def n_steps(self) -> int:
        """Samples per trajectory, ``round(duration / dt) + 1``."""
        return int(round(self.duration / self.dt)) + 1

    def replace(self, **changes: Any) -> Task:
        """A copy with some task-file keys changed, re-validated through :meth:`from_dict`.

        Parameters
        ----------
        **changes
            Task-file keys and their new values; a dotted key (``"cost.margin"``)
            sets a key of a table.

        Returns
        -------
        Task
            A new task (this one is frozen); a change the task file would
            refuse raises :class:`TaskFileError`.
        """
        data = self.to_dict()
        for key, value in changes.items():
            section, _, field = key.partition(".")
            if field:
                data.setdefault(section, {})[field] = value
            else:
                data[key] = value
        return Task.from_dict(data, source=self.source)

    # -- (de)serialisation ----------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The task as a dictionary in the task-file schema.

        Returns
        -------
        dict
            What :meth:`from_dict` reads back into the same task (which
            :meth:`replace` relies on); method settings appear only where the
            file set them (:attr:`explicit`).
        """
        data: dict[str, Any] = {
            "name": self.name,
            "dimension": self.dimension,
            "start": self.start.tolist(),
            "goal": self.goal.tolist(),
            "duration": self.duration,
            "dt": self.dt,
            "formula": self.formula_text,
            "robot": self.robot,
            "regions": {
                k: r.to_dict() for k, r in self.regions.items() if k not in self.obstacles
            },
            "obstacles": {
                k: {**self.regions[k].to_dict(), **({"measured_on": "end_effector"}
                                                    if k in self.end_effector_obstacles else {})}
                for k in self.obstacles
            },
            "dmp": {"basis": self.n_basis, "alpha_z": self.alpha_z},
            "pibb": dict(self.pibb),
        }
        # Method settings only where the file set them: the others stay
        # defaults, derived again (and choosable by a method) on reading.
        values = {"dmp.scaling": self.scaling, "smoothing.k1": self.k1, "smoothing.k2": self.k2,
                  "cost.mode": self.cost_mode, "cost.margin": self.margin, "cost.path_length": self.path_weight,
                  "cost.goal": self.goal_weight}
        for key in sorted(self.explicit):
            section, _, field = key.partition(".")
            data.setdefault(section, {})[field] = values[key]
        if self.dimension == 2:  # a 3-D task file refuses the key (the plane is for 2-D tasks)
            data["plane_height"] = self.plane_height
        if self.description:
            data["description"] = self.description
        if self.beta_z is not None:
            data["dmp"]["beta_z"] = self.beta_z
        if self.amplitude is not None:
            data["dmp"]["amplitude"] = list(self.amplitude)
        if self.init is not None:
            data["dmp"]["init"] = self.init
        if self.human_workspace is not None:
            data["human_workspace"] = self.human_workspace.to_dict()
        if self.objects:
            data["objects"] = {"bottles": list(self.objects["bottles"]), "rack": self.objects["rack"]}
        return data

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "<dict>") -> Task:
        """Build and validate a task from a task-file dictionary.

        Parameters
        ----------
        data : Mapping
            A task file's content, or a dictionary in its schema.
        source : str, default "<dict>"
            The file it came from: errors name it, and ``[dmp] init`` is
            resolved relative to it.

        Returns
        -------
        Task
            Every key checked; the derived objects (:attr:`formula`,
            :attr:`dmp`...) are built on first use.

        Raises
        ------
        TaskFileError
            For unknown keys, missing fields, wrong types or shapes, bad
            regions, and a formula that does not parse or names an undefined
            region.
        """
        return cls(**TaskReader(data, source).read())


def load_task(task: str | Path | Task) -> Task:
    """Load a task by built-in name or from a TOML file.

    Parameters
    ----------
    task : str, Path or Task
        A built-in name (see :func:`builtin_tasks`), a path to a task file, or
        a :class:`Task` (returned as is).

    Returns
    -------
    Task
        A new task for a name or a file: the file is read again on each call.

    Raises
    ------
    TaskFileError
        If the name is neither a built-in task nor an existing file, the file
        cannot be read or decoded (not UTF-8 text, binary, too large, not
        valid TOML), or its content is malformed or beyond a documented limit
        (docs/reliability.md, "Bad task files").
    """
    if isinstance(task, Task):
        return task
    source, data = read_task_file(task)
    return Task.from_dict(data, source=source)
