"""What every optimisation run of a task reports, however it was driven.

A restart of :func:`pibb_tl.training.train` (:class:`~pibb_tl.training.RestartSummary`)
and a run of the paper's reproduction (:class:`~pibb_tl.reproduction.Run`)
both report the same figures of one optimisation; they are declared here
once, and :meth:`RunFigures.of` reads them off an optimizer's result in one
way for both.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from pibb_tl.training._rollouts import first_satisfied_update

__all__ = ["RunFigures"]


@dataclasses.dataclass(kw_only=True)
class RunFigures:
    """The figures of one optimisation run (keyword-only fields, shared by the run records).

    Attributes
    ----------
    updates : int
        Updates made.
    rollouts : int
        Cost evaluations (rollouts) made.
    wall_time_s : float
        Wall-clock time of the run (s).
    first_satisfied_update : int or None
        First update (1-based) whose mean satisfies the formula
        (:func:`pibb_tl.training.first_satisfied_update`), None if none did.
    curve : list of float
        The cost of each update's mean.
    trajectory : numpy.ndarray, shape (T, D)
        The result's trajectory (m).
    """

    updates: int
    rollouts: int
    wall_time_s: float
    first_satisfied_update: int | None
    curve: list[float]
    trajectory: np.ndarray

    @staticmethod
    def of(task: Any, result: Any, trajectory: np.ndarray) -> dict[str, Any]:
        """The figures of an optimizer's ``result``, as keywords of a run record.

        Parameters
        ----------
        task : pibb_tl.task.Task
            The task that judges the run (its exact robustness).
        result : pibb_tl.optim.PIBBResult
            What PI^BB's or CMA-ES's ``optimize`` returned.
        trajectory : array_like, shape (T, D)
            The trajectory of the theta the run keeps (m).

        Returns
        -------
        dict
            ``updates``, ``rollouts``, ``wall_time_s``,
            ``first_satisfied_update``, ``curve`` and ``trajectory``.
        """
        return {
            "updates": int(result.updates),
            "rollouts": int(result.rollouts),
            "wall_time_s": float(result.wall_time_s),
            "first_satisfied_update": first_satisfied_update(task, result.history.mean),
            "curve": [float(c) for c in result.history.mean_cost],
            "trajectory": np.asarray(trajectory),
        }
