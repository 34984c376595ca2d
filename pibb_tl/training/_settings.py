"""The settings of a training run: the methods' defaults, the task file, explicit overrides.

Two methods are offered (``docs/training.md`` has the measurements behind the
choice of default):

``reliable`` (the default of :func:`pibb_tl.training.train` and ``pibb-tl train``)
    The DMP in its length parameterization, exploration, smoothing and margin
    derived from the task's scales (:mod:`pibb_tl.task`), the margin cost
    and several independent PI^BB restarts over the formula's routes.
``paper``
    The paper's method: the paper's DMP parameterization (forcing scaled by
    ``g - y0``), ``lambda = 0.05``, ``k1 = k2 = 75``, cost
    ``J = max(0, -rho~)`` (no path-length term), one run, stopped as soon as
    the mean's cost is 0.

:func:`settings_for` resolves a :class:`TrainSettings`; PI^BB's
hyperparameters are the one :class:`pibb_tl.optim.PIBBConfig` it holds
(:attr:`TrainSettings.pibb`), the one way a run builds them.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from pibb_tl.logic.robustness import DEFAULT_K1, DEFAULT_K2
from pibb_tl.optim import PIBBConfig
from pibb_tl.task import CostSettings, Task, load_task

__all__ = [
    "METHODS", "DEFAULT_RESTARTS", "DEFAULT_EXTRA_RESTARTS", "DEFAULT_MAX_UPDATES", "DEFAULT_PATIENCE",
    "DEFAULT_STALL_UPDATES", "DEFAULT_TIGHTENING",
    "PAPER_LAMBDA", "PAPER_COST", "COST_SETTINGS", "TrainSettings", "settings_for", "method_task", "paper_task",
]

METHODS = ("reliable", "paper")
DEFAULT_RESTARTS = 4
DEFAULT_EXTRA_RESTARTS = 4
DEFAULT_MAX_UPDATES = 300
#: Margin-mode stopping rule: a restart stops once its best mean cost has not
#: improved by more than ``min_improvement`` (the task's plateau tolerance,
#: :mod:`pibb_tl.task`) in ``patience`` updates.
DEFAULT_PATIENCE = 25
#: Exploration that grows again: the updates without a better mean after which
#: PI^BB draws from ``lambda_init`` again (:class:`pibb_tl.optim.PIBBConfig`).
DEFAULT_STALL_UPDATES = 10
#: Smoothing that is tight where it matters: a restart whose result is solved
#: goes on for ``patience`` updates with ``k1`` and ``k2`` this many times the
#: task's (the soft-min gap bound ``ln(T) / k`` this many times smaller), at
#: the exploration floor; the result of that refinement is kept only where the
#: physics judges it solved and more robust (:func:`pibb_tl.training.train`).
DEFAULT_TIGHTENING = 4.0
#: The paper's exploration (SPEC section 6), in its own parameterization.
PAPER_LAMBDA = 0.05


@dataclasses.dataclass(frozen=True)
class TrainSettings:
    """Everything that decides a training run besides the task.

    Resolved by :func:`settings_for` from (lowest to highest priority) the
    method's defaults (scaled to the task, :mod:`pibb_tl.task`), the task
    file's ``[cost]`` and ``[pibb]`` tables, and explicit overrides.
    """

    method: str = "reliable"
    #: The episode cost (``[cost]``): its defaults have one home, :class:`pibb_tl.task.CostSettings`.
    cost: CostSettings = CostSettings()
    restarts: int = DEFAULT_RESTARTS
    #: When none of the ``restarts`` satisfies the formula, up to this many
    #: more run (over the routes, most preferred first) until one does.
    extra_restarts: int = DEFAULT_EXTRA_RESTARTS
    #: False (default): once a restart satisfies the formula, the remaining
    #: restarts of its route and of every less preferred one are skipped; they
    #: could not change the route of the result, only its margin, at the price
    #: of a whole restart each. True: every restart of a route runs, and the
    #: most robust satisfying one is returned (``pibb-tl train --all-restarts``).
    all_restarts: bool = False
    seed: int = 0
    max_updates: int = DEFAULT_MAX_UPDATES
    max_rollouts: int | None = None
    converge_updates: int = 1
    patience: int | None = DEFAULT_PATIENCE
    min_improvement: float = 1e-4
    branch_routes: bool = True
    #: Return each restart's lowest-cost parameters seen (a sample or a mean),
    #: not its final mean: PI^BB's mean is not monotone, and a restart that
    #: stops on a plateau may have wandered off its best satisfying path.
    keep_best: bool = True
    #: The fidelity a UR5e restart's updates begin in (:data:`TRAIN_FIDELITIES`):
    #: "plan" (the reliable default) runs them on the DMP path and its IK, lets
    #: the physics judge the result and goes on in the kinematic fidelity, then in
    #: physics, where they disagree; "kinematic" begins there (the two-fidelity
    #: rule before the plan fidelity); "physics": every episode in physics (the
    #: paper's method). Other robots have one fidelity (docs/training.md,
    #: "Three fidelities").
    fidelity: str = "plan"
    #: The smoothing of a restart's last updates, as a factor on ``k1`` and
    #: ``k2`` (:data:`DEFAULT_TIGHTENING` for the reliable method); ``None``
    #: or 0: no such refinement (the paper's method).
    tightening: float | None = None
    #: PI^BB's hyperparameters (samples, eliteness, lambda_init, lambda_min,
    #: lambda_max): their defaults have one home, :class:`pibb_tl.optim.PIBBConfig`.
    pibb: PIBBConfig = PIBBConfig()

    def record(self) -> dict[str, Any]:
        """The settings as one flat table, the cost's and PI^BB's keys beside the others: what
        ``result.json`` and ``checkpoints/run.json`` record (the run's identity,
        :func:`pibb_tl.training.run_identity`), under the names of :func:`settings_for`'s overrides."""
        cost = {name: getattr(self.cost, key) for name, key in COST_SETTINGS.items()}
        rest = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in ("method", "cost",
                                                                                                  "pibb")}
        return {"method": self.method, **cost, **rest, **self.pibb.to_dict()}


#: The settings of the cost by their names among the settings (``cost_mode=`` ...) -> CostSettings' fields.
COST_SETTINGS = {"cost_mode": "mode", "margin": "margin", "path_length": "path_length", "goal": "goal"}


def settings_for(task: Task, method: str = "reliable", **overrides: Any) -> TrainSettings:
    """Resolve the training settings of ``task`` for ``method``.

    Parameters
    ----------
    task : Task
    method : {"reliable", "paper"}
    **overrides
        Any :class:`TrainSettings` field; ``None`` values are ignored so that
        unset command-line options fall through to the task file.

    Raises
    ------
    ValueError
        For an unknown method or setting.
    """
    if method not in METHODS:
        raise ValueError(f"unknown training method {method!r}; choose one of {', '.join(METHODS)}")
    # the keys a task file's [pibb] table and the overrides may set: TrainSettings', the cost's, PIBBConfig's
    fields = ({f.name for f in dataclasses.fields(TrainSettings) if f.name not in ("cost", "pibb")}
              | set(COST_SETTINGS) | set(PIBBConfig.names()))
    values: dict[str, Any] = {"method": method}
    task = method_task(task, method)
    if method == "reliable":
        # Exploration in metres of displacement only makes sense for the
        # length parameterization; another one chosen in the file gets the paper's.
        length = task.scaling == "length"
        lam = task.scales.exploration_variance if length else PAPER_LAMBDA
        values.update(cost_mode=task.cost_mode, margin=task.margin, path_length=task.path_weight,
                      goal=task.goal_weight, restarts=DEFAULT_RESTARTS, lambda_init=lam,
                      lambda_min=task.scales.exploration_floor if length else lam,
                      stall_updates=DEFAULT_STALL_UPDATES, tightening=DEFAULT_TIGHTENING,
                      min_improvement=task.scales.plateau_tolerance)
        if task.init is not None:
            # A demonstration fixes its route: one restart refines it on the whole
            # formula; the extra restarts (other seeds, from the demo too) run only
            # if it fails (docs/training.md, "Starting from a demonstration").
            values.update(restarts=1, branch_routes=False)
    else:
        # The paper's cost exactly: no path-length term.
        values.update(cost_mode="satisfy", path_length=0.0, goal=0.0, restarts=1, extra_restarts=0,
                      patience=None, branch_routes=False, fidelity="physics",
                      keep_best=False,
                      lambda_init=PAPER_LAMBDA, lambda_min=PAPER_LAMBDA)
    for key, value in task.pibb.items():
        if key in fields and not (method == "paper" and key == "restarts"):
            values[key] = value
    for key, value in overrides.items():
        if key not in fields:
            raise ValueError(f"unknown training setting {key!r}")
        if value is not None:
            values[key] = value
    if values.get("fidelity", "plan") not in TRAIN_FIDELITIES:
        raise ValueError(f"fidelity must be one of {', '.join(TRAIN_FIDELITIES)}, got {values['fidelity']!r}")
    if values["cost_mode"] == "satisfy" and overrides.get("patience") is None:
        # Cost 0 is reachable and final in satisfy mode: stop there, not on a plateau.
        values["patience"] = None
    cost = CostSettings(**{key: values.pop(name) for name, key in COST_SETTINGS.items() if name in values})
    pibb = PIBBConfig(**{k: values.pop(k) for k in PIBBConfig.names() if k in values})
    return TrainSettings(**values, cost=cost, pibb=pibb)


#: The fidelities a training can run its UR5e episodes in (:attr:`TrainSettings.fidelity`).
TRAIN_FIDELITIES = ("plan", "kinematic", "physics")

#: The paper's cost exactly (SPEC section 5): no margin, no path or goal term.
PAPER_COST = {"cost.mode": "satisfy", "cost.path_length": 0.0, "cost.goal": 0.0}


def paper_task(task: Task | str) -> Task:
    """``task`` exactly as the paper poses it: its parameterization, smoothing and cost."""
    return method_task(load_task(task), "paper").replace(**PAPER_COST)


def method_task(task: Task, method: str) -> Task:
    """``task`` with the method's own DMP parameterization and smoothing.

    The paper's method uses the paper's forcing scale ``g - y0`` and
    ``k1 = k2 = 75`` (SPEC sections 1 and 4) wherever the task file did not
    set them itself; the reliable method keeps the task's defaults (length
    parameterization, smoothing from the task's scales).
    """
    if method != "paper":
        return task
    paper = {"dmp.scaling": "g-y0", "smoothing.k1": DEFAULT_K1, "smoothing.k2": DEFAULT_K2}
    changes = {k: v for k, v in paper.items() if k not in task.explicit}
    current = {"dmp.scaling": task.scaling, "smoothing.k1": task.k1, "smoothing.k2": task.k2}
    if all(current[k] == v for k, v in changes.items()):
        return task
    return task.replace(**changes)
