"""What a task makes of trajectories: their robustness, whole-robot included, and their cost.

:class:`TaskSemantics` holds the methods of :class:`~pibb_tl.task.Task` that
evaluate trajectories against the task's formula, regions and cost weights
(SPEC sections 5 and 8), apart from the dataclass that stores and derives the
task (:mod:`pibb_tl.task`). It is a mixin: it keeps no state of its own but
the compiled evaluators it caches in the task's ``__dict__`` (where the
``cached_property`` values are), and reads the task's fields (``name``,
``dimension``, ``goal``, ``dt``, ``regions``, ``obstacles``,
``end_effector_obstacles``, ``robot``, ``k1``, ``k2``, ``cost_mode``,
``margin``, ``path_weight``, ``goal_weight``) and its ``formula``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping

import numpy as np

from pibb_tl.regions import Region

__all__ = ["TaskSemantics"]


class TaskSemantics:
    """Robustness and cost of trajectories, for :class:`~pibb_tl.task.Task`."""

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
        if self.robot == "point":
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

    def cost_from_smooth_robustness(self, rho_smooth: np.ndarray | float) -> np.ndarray | float:
        """The cost of SPEC section 5 from the smoothed robustness.

        Parameters
        ----------
        rho_smooth : float or numpy.ndarray
            ``rho~`` of one or more trajectories, in metres.

        Returns
        -------
        float or numpy.ndarray
            ``max(0, margin - rho~)`` (mode ``margin``) or ``max(0, -rho~)``
            (mode ``satisfy``), same shape.
        """
        offset = self.margin if self.cost_mode == "margin" else 0.0
        cost = np.maximum(0.0, offset - np.asarray(rho_smooth, dtype=float))
        return float(cost) if cost.ndim == 0 else cost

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

    def cost(self, Y: np.ndarray, clearances: Mapping[str, np.ndarray] | None = None) -> float | np.ndarray:
        """Cost ``J`` of trajectories: :meth:`cost_from_smooth_robustness` plus :meth:`path_cost` and :meth:`goal_cost`.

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
        rho_s = self.robustness(Y, smooth=True, clearances=clearances)
        return self.cost_from_smooth_robustness(rho_s) + self.path_cost(Y) + self.goal_cost(Y)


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
