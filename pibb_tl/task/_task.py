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

This module holds the task as one concept: the :class:`Task` dataclass, what
it derives (formula, DMP, scales), what it makes of trajectories (their
robustness, whole-robot included, and the episode cost, :meth:`Task.episode_cost`,
the one function the environments and training call) and :func:`load_task`.
The task-file schema, the reader and the checks are the package's other
modules (:mod:`pibb_tl.task`); what a robot checks is the robot registry's
(:mod:`pibb_tl.envs.robots`).
"""


from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from functools import cached_property
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from pibb_tl.dmp import DMP
from pibb_tl.envs.robots import Robot, robot_for
from pibb_tl.logic import Formula
from pibb_tl.logic.parser import parse
from pibb_tl.logic.robustness import DEFAULT_K1, DEFAULT_K2
from pibb_tl.regions import Region
from pibb_tl.task._checks import objects_problems
from pibb_tl.task._demo import fit_demo
from pibb_tl.task._reader import TaskReader, read_task_file
from pibb_tl.task._scales import TaskScales, task_scales
from pibb_tl.task._schema import DEFAULT_MARGIN, DMP_DEFAULTS, KEYS, CostSettings

__all__ = [
    "CostTerms",
    "DIRECT_COST",
    "Task",
    "load_task",
]

#: The cost settings of a :class:`Task` built directly (not from a task file): no
#: path or goal term, the SPEC's robustness cost with the margin :data:`DEFAULT_MARGIN`.
DIRECT_COST = CostSettings(margin=DEFAULT_MARGIN, path_length=0.0, goal=0.0)


class CostTerms(NamedTuple):
    """An episode's cost ``J`` and its terms (SPEC section 5), per trajectory.

    Attributes
    ----------
    robustness : float or numpy.ndarray
        ``max(0, margin - rho~)`` (mode ``margin``) or ``max(0, -rho~)`` (mode ``satisfy``).
    path : float or numpy.ndarray
        ``path_length`` times the path's length.
    goal : float or numpy.ndarray
        ``goal`` times the distance from the path's last point to the goal.
    total : float or numpy.ndarray
        ``robustness + path + goal``.
    """

    robustness: Any
    path: Any
    goal: Any
    total: Any


@dataclasses.dataclass(frozen=True, eq=False)
class Task:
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
        Which environment executes the task by default: a name of the robot
        registry (:attr:`robot_spec`, :mod:`pibb_tl.envs.robots`).
    plane_height : float
        Height (m, world z; the table top is z = 0) of the end-effector plane
        of a planar UR5e task. 2-D tasks only: a 3-D task file refuses the
        key, and ``to_dict`` writes it for 2-D tasks only.
    n_basis, alpha_z, beta_z, scaling, amplitude
        DMP settings (SPEC section 1), by default the DMP's own
        (:data:`~pibb_tl.task.DMP_DEFAULTS`); a task file's default scaling is
        ``"length"`` (a unit weight is one metre of displacement).
    k1, k2 : float
        Smoothing sharpness of the soft min and soft max (SPEC section 4), in
        1/m. A task file derives them from the task's scales
        (:mod:`pibb_tl.task`) unless ``[smoothing]`` sets them.
    cost_settings : CostSettings
        The cost's mode (``J = max(0, margin - rho~)``, default, or the
        paper's ``J = max(0, -rho~)``), margin (m), cost per metre of path
        (``path_length``) and per metre between the last point and the goal
        (``goal``), task file ``[cost]``. A task file derives the margin from
        the task's scales unless ``[cost] margin`` sets it; a Task built
        directly has :data:`DIRECT_COST`, no path or goal term. Read also as
        :attr:`cost_mode`, :attr:`margin`, :attr:`path_weight`, :attr:`goal_weight`.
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
    checked : bool
        Whether the task came through the loader (:meth:`from_dict`,
        :meth:`replace`), which ran its robot's checks: :meth:`load_problems`
        does not run them again. Not a parameter: a task built directly, or
        copied with ``dataclasses.replace``, is unchecked.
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
    n_basis: int = DMP_DEFAULTS["n_basis"]
    alpha_z: float = DMP_DEFAULTS["alpha_z"]
    beta_z: float | None = DMP_DEFAULTS["beta_z"]
    scaling: str = DMP_DEFAULTS["scaling"]
    amplitude: tuple[float, ...] | None = DMP_DEFAULTS["amplitude"]
    init: str | None = None
    k1: float = DEFAULT_K1
    k2: float = DEFAULT_K2
    cost_settings: CostSettings = DIRECT_COST
    pibb: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    description: str = ""
    source: str = "<dict>"
    explicit: frozenset[str] = frozenset()
    objects: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    checked: bool = dataclasses.field(default=False, init=False, repr=False)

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
        return None if self.init is None else fit_demo(self, self.init)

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

    @property
    def robot_spec(self) -> Robot:
        """The robot registry's entry for :attr:`robot` (:func:`pibb_tl.envs.robots.robot_for`)."""
        return robot_for(self.robot)

    # -- the cost settings, read one by one -------------------------------
    cost_mode = property(lambda self: self.cost_settings.mode,
                         doc='``cost_settings.mode``: ``"margin"`` or ``"satisfy"``.')
    margin = property(lambda self: self.cost_settings.margin, doc="``cost_settings.margin`` (m).")
    path_weight = property(lambda self: self.cost_settings.path_length,
                           doc="``cost_settings.path_length``: cost per metre of path.")
    goal_weight = property(lambda self: self.cost_settings.goal,
                           doc="``cost_settings.goal``: cost per metre between the last point and the goal.")

    def load_problems(self) -> list[tuple[str, str]]:
        """The ``(key, message)`` problems the loader finds beyond single keys, for a task built without it.

        The robot's reach (:meth:`pibb_tl.envs.robots.Robot.reach_problems`)
        and no time window with objects; empty for a task that came through
        the loader (:attr:`checked`): it was checked once, there.
        """
        if self.checked:
            return []
        return self.robot_spec.reach_problems(self) + objects_problems(self.objects, self.formula)

    # -- what the task makes of trajectories: robustness and cost ------
    def evaluator(self, smooth: bool = False) -> Callable[[np.ndarray], np.ndarray]:
        """Compiled robustness of a batch, cached per smoothing flag (compiled once per task).

        Parameters
        ----------
        smooth : bool, default False
            The smoothed under-approximation ``rho~`` (the task's ``k1``,
            ``k2``) rather than the exact robustness.

        Returns
        -------
        callable
            ``Y (M, T, D) -> rho (M,)``, in metres.
        """
        cache = self.__dict__.setdefault("_evaluators", {})
        if smooth not in cache:
            cache[smooth] = self.formula.compile(
                regions=self.regions, smooth=smooth, k1=self.k1, k2=self.k2, dt=self.dt
            )
        return cache[smooth]

    @property
    def robot_obstacles(self) -> tuple[str, ...]:
        """Obstacles the formula names that a robot task measures on the whole robot."""
        if not self.robot_spec.simulated:  # a kinematic point is its point
            return ()
        return tuple(n for n in self.obstacles if n in self.formula.names and n not in self.end_effector_obstacles)

    def robustness(
        self, Y: np.ndarray, smooth: bool = False, clearances: Mapping[str, np.ndarray] | None = None
    ) -> float | np.ndarray:
        """Robustness of trajectories, exact or smoothed.

        Parameters
        ----------
        Y : array_like, shape (T, D) or (M, T, D)
            Trajectories, in metres.
        smooth : bool, default False
            The sound under-approximation ``rho~`` with the task's ``k1``,
            ``k2`` rather than the exact robustness.
        clearances : Mapping[str, numpy.ndarray], optional
            Obstacle name -> ``(T,)`` or ``(M, T)`` metres: the robot's signed
            distance to it, as the UR5e environment measures it. Each of
            :attr:`robot_obstacles` given one becomes a whole-robot predicate:
            its signed distance is the smaller of the end effector's and the
            robot's.

        Returns
        -------
        float or numpy.ndarray, shape (M,)
            In metres: a float for one trajectory.

        Raises
        ------
        ValueError
            Trajectories of the wrong shape.
        """
        Y = np.asarray(Y, dtype=float)
        single = Y.ndim == 2
        batch = Y[None] if single else Y
        if batch.ndim != 3 or batch.shape[-1] != self.dimension:
            raise ValueError(
                f"task {self.name}: trajectories must have shape (T, {self.dimension}) "
                f"or (M, T, {self.dimension}), got {Y.shape}"
            )
        batch, regions = self.with_clearances(batch, clearances)
        if regions is self.regions:
            rho = self.evaluator(smooth)(batch)
        else:
            cache = self.__dict__.setdefault("_robot_evaluators", {})
            key = (smooth, id(regions))  # one cached regions mapping per set of measured obstacles
            if key not in cache:
                cache[key] = self.formula.compile(regions=regions, smooth=smooth, k1=self.k1, k2=self.k2,
                                                  dt=self.dt)
            rho = cache[key](batch)
        return float(rho[0]) if single else rho

    def with_clearances(
        self, Y: np.ndarray, clearances: Mapping[str, np.ndarray] | None
    ) -> tuple[np.ndarray, Mapping[str, Region]]:
        """Trajectories and regions on which the whole-robot semantics is plain evaluation.

        Parameters
        ----------
        Y : numpy.ndarray, shape (T, D) or (M, T, D)
            Trajectories, in metres.
        clearances : Mapping[str, numpy.ndarray] or None
            As in :meth:`robustness`.

        Returns
        -------
        Y : numpy.ndarray, shape (T, D + K) or (M, T, D + K)
            ``Y`` itself when there is nothing to measure on the robot (``K =
            0``); otherwise with one column appended per
            :attr:`robot_obstacles` entry in ``clearances``, its clearance.
        regions : Mapping[str, Region]
            ``task.regions``, or regions that read the appended columns: any
            formula then evaluates (``Formula.robustness``, ``signal``) with
            the whole-robot obstacles.
        """
        names = tuple(n for n in self.robot_obstacles if clearances is not None and n in clearances)
        if not names:
            return Y, self.regions
        cols = [np.broadcast_to(np.asarray(clearances[n], dtype=float), Y.shape[:-1]) for n in names]
        Y = np.concatenate([Y, np.stack(cols, axis=-1)], axis=-1)
        cache = self.__dict__.setdefault("_robot_regions", {})
        if names not in cache:
            width = self.dimension + len(names)
            regions = {n: _Augmented(r, self.dimension, width) for n, r in self.regions.items()}
            for k, n in enumerate(names):
                regions[n] = _Augmented(self.regions[n], self.dimension, width, column=self.dimension + k)
            cache[names] = regions
        return Y, cache[names]

    def path_cost(self, Y: np.ndarray) -> float | np.ndarray:
        """``path_weight`` times the length of trajectories.

        Parameters
        ----------
        Y : array_like, shape (T, D) or (M, T, D)
            Trajectories, in metres.

        Returns
        -------
        float or numpy.ndarray, shape (M,)
            In metres of robustness, like the rest of the cost.
        """
        return _weighted(self.path_weight, Y, lambda Y: np.linalg.norm(np.diff(Y, axis=-2), axis=-1).sum(axis=-1))

    def goal_cost(self, Y: np.ndarray) -> float | np.ndarray:
        """``goal_weight`` times the distance from the last point of a trajectory to the goal.

        Parameters
        ----------
        Y : array_like
            As in :meth:`path_cost`.

        Returns
        -------
        float or numpy.ndarray
            One value per trajectory, 0 when the motion ends on the goal.
        """
        return _weighted(self.goal_weight, Y, lambda Y: np.linalg.norm(Y[..., -1, :] - self.goal, axis=-1))

    def episode_cost(self, rho_smooth: np.ndarray | float, Y: np.ndarray) -> CostTerms:
        """The cost ``J`` of trajectories and its terms (SPEC section 5): the one place it is computed.

        Training (:meth:`cost`) and the environments
        (:meth:`pibb_tl.envs.base.DMPEnvBase.step`) both call it.

        Parameters
        ----------
        rho_smooth : float or numpy.ndarray
            ``rho~`` of one or more trajectories, in metres (a robot's implicit
            conjuncts included).
        Y : array_like, shape (T, D) or (M, T, D)
            The trajectories, in metres.

        Returns
        -------
        CostTerms
            ``max(0, margin - rho~)`` (mode ``margin``) or ``max(0, -rho~)``
            (mode ``satisfy``), :meth:`path_cost`, :meth:`goal_cost` and their sum.
        """
        offset = self.margin if self.cost_mode == "margin" else 0.0
        robustness = np.maximum(0.0, offset - np.asarray(rho_smooth, dtype=float))
        robustness = float(robustness) if robustness.ndim == 0 else robustness
        path, goal = self.path_cost(Y), self.goal_cost(Y)
        return CostTerms(robustness, path, goal, robustness + path + goal)

    def cost(self, Y: np.ndarray, clearances: Mapping[str, np.ndarray] | None = None) -> float | np.ndarray:
        """Cost ``J`` of trajectories (:meth:`episode_cost` of their smoothed robustness).

        Parameters
        ----------
        Y : array_like, shape (T, D) or (M, T, D)
            Trajectories, in metres.
        clearances : Mapping[str, numpy.ndarray], optional
            As in :meth:`robustness`.

        Returns
        -------
        float or numpy.ndarray, shape (M,)
        """
        return self.episode_cost(self.robustness(Y, smooth=True, clearances=clearances), Y).total

    def replace(self, **changes: Any) -> Task:
        """A copy with some task-file keys changed, checked as the task file would be.

        Only the reader's rules that the changed keys reach run again
        (:data:`pibb_tl.task.RULES`): a new ``[cost]`` is checked alone, a new
        formula with its windows, scales, memory and objects; the task is not
        validated again as a whole.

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
        known = _Known(self)
        fields = TaskReader(data, self.source).reread(known, {key.partition(".")[0] for key in changes})
        copy = dataclasses.replace(self, **fields)
        # Checked when this task was: the rules the change reaches ran, the others held already.
        return copy._as_checked() if self.checked else copy

    def _as_checked(self) -> Task:
        """This task, marked as checked by the reader (``dataclasses.replace`` makes an unchecked copy)."""
        object.__setattr__(self, "checked", True)
        return self

    # -- (de)serialisation ----------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """The task as a dictionary in the task-file schema (its keys: :data:`pibb_tl.task.KEYS`).

        Returns
        -------
        dict
            What :meth:`from_dict` reads back into the same task (which
            :meth:`replace` relies on); method settings appear only where the
            file set them (:attr:`explicit`), optional keys only when set.
        """
        data: dict[str, Any] = {}
        for key in KEYS:
            value = self._file_value(key.key)
            if value is None or (key.method and key.key not in self.explicit):
                continue
            section, _, name = key.key.partition(".")
            if not name or name.startswith("<"):
                data[section] = value
            else:
                data.setdefault(section, {})[name] = value
        data.setdefault("dmp", {})
        return data

    def _file_value(self, key: str) -> Any:
        """The task-file value of dotted ``key`` (:data:`pibb_tl.task.KEYS`), None when the file leaves it out."""
        values: dict[str, Callable[[], Any]] = {
            "start": lambda: self.start.tolist(), "goal": lambda: self.goal.tolist(),
            "formula": lambda: self.formula_text,
            # a 3-D task file refuses the key (the plane is for 2-D tasks)
            "plane_height": lambda: self.plane_height if self.dimension == 2 else None,
            "description": lambda: self.description or None,
            "regions.<name>": lambda: {k: r.to_dict() for k, r in self.regions.items() if k not in self.obstacles},
            "obstacles.<name>": lambda: {
                k: {**self.regions[k].to_dict(),
                    **({"measured_on": "end_effector"} if k in self.end_effector_obstacles else {})}
                for k in self.obstacles},
            "human_workspace": lambda: None if self.human_workspace is None else self.human_workspace.to_dict(),
            "dmp.basis": lambda: self.n_basis, "dmp.amplitude": lambda: None if self.amplitude is None else list(self.amplitude),
            "smoothing.k1": lambda: self.k1, "smoothing.k2": lambda: self.k2,
            "cost.mode": lambda: self.cost_mode, "cost.margin": lambda: self.margin,
            "cost.path_length": lambda: self.path_weight, "cost.goal": lambda: self.goal_weight,
            "pibb.<key>": lambda: dict(self.pibb),
            "objects.bottles": lambda: list(self.objects["bottles"]) if self.objects else None,
            "objects.rack": lambda: self.objects.get("rack"),
        }
        if key in values:
            return values[key]()
        return getattr(self, key.rpartition(".")[2])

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
            Every key checked (:attr:`checked`); the derived objects
            (:attr:`formula`, :attr:`dmp`...) are built on first use.

        Raises
        ------
        TaskFileError
            For unknown keys, missing fields, wrong types or shapes, bad
            regions, and a formula that does not parse or names an undefined
            region.
        """
        return cls(**TaskReader(data, source).read())._as_checked()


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


def _weighted(weight: float, Y: np.ndarray, measure: Callable[[np.ndarray], np.ndarray]) -> float | np.ndarray:
    """``weight * measure(Y)`` per trajectory of ``Y`` (``(T, D)`` or ``(M, T, D)``); not measured for weight 0."""
    Y = np.asarray(Y, dtype=float)
    if weight == 0.0:
        return 0.0 if Y.ndim == 2 else np.zeros(Y.shape[0])
    value = measure(Y)
    return weight * (float(value) if Y.ndim == 2 else value)


@dataclasses.dataclass(frozen=True)
class _Augmented:
    """A region read from trajectories with extra columns: ``(..., D + K)``.

    Its signed distance is the region's own on the first ``D`` columns; with a
    ``column`` (a whole-robot obstacle), the smaller of that and the measured
    clearance in the column.
    """

    region: Region
    points: int
    dimension: int
    column: int | None = None

    def signed_distance(self, P: np.ndarray) -> np.ndarray:
        """Signed distance (m) of points ``P`` of shape ``(..., D + K)``: negative inside."""
        sd = self.region.signed_distance(P[..., : self.points])
        return sd if self.column is None else np.minimum(sd, P[..., self.column])


class _Known(dict):
    """A task's fields, and on demand what the reader derives of them (for :meth:`Task.replace`)."""

    def __init__(self, task: Task) -> None:
        super().__init__()
        self.task = task

    def __missing__(self, key: str) -> Any:
        return getattr(self.task, {"parsed": "formula"}.get(key, key))
