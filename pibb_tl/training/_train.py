"""Training a task with PI^BB: the restarts over the formula's routes, their stopping, their resume.

``train`` runs the method's restarts (:mod:`pibb_tl.training` resolves
the settings): with the ``reliable`` default, several independent PI^BB
restarts (default 4, seeds spawned from the run's seed) spread over the
formula's routes (:func:`pibb_tl.logic.routes`), most preferred route first;
among the restarts that satisfy the original formula the most preferred route
wins (the largest weight), then the highest smoothed robustness. Once a
restart satisfies the formula, the restarts left on its route and on the less
preferred ones are skipped (``all_restarts=True`` runs them and keeps the most
robust). A restart stops converged, on its budget, or on the plateau rule
(:func:`plateau_rule`). On the UR5e a restart's updates run on the kinematic
fidelity and a physics episode judges its result, the restart going on in
physics where the two disagree (``TrainSettings.fidelity``, docs/training.md,
"Two fidelities").

The cost functions and the evaluation of a result are
:mod:`pibb_tl.training`; the output folder, the run's identity and the files
are :mod:`pibb_tl.training`. Every public name of those three modules that
training used to hold is importable from here too.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from pibb_tl.training._figures import RunFigures
from pibb_tl.optim import CheckpointError
from pibb_tl.logic.routes import Route, routes
from pibb_tl.optim import PIBB
from pibb_tl.training._results import (
    FRESH_HINT,
    RunMismatchError,
    claim_checkpoints,
    run_identity,
    save_result,
    start_afresh,
)
from pibb_tl.training._rollouts import (
    CostFunction,
    Evaluator,
    evaluate,
    first_satisfied_update,
    make_cost_function,
    regions_visited,
)
from pibb_tl.envs import env_id_for
from pibb_tl.task import Task, load_task
from pibb_tl.training._settings import (
    DEFAULT_EXTRA_RESTARTS,
    DEFAULT_MAX_UPDATES,
    DEFAULT_PATIENCE,
    DEFAULT_RESTARTS,
    METHODS,
    PAPER_COST,
    PAPER_LAMBDA,
    TrainSettings,
    method_task,
    paper_task,
    settings_for,
)

__all__ = [
    "RestartSummary",
    "TrainResult",
    "train",
    "resolve",
    "plateau_rule",
    "route_of_restart",
    "select_restart",
]


class _LazyCost:
    """:func:`make_cost_function`, built on the first call: a finished restart loads without one."""

    def __init__(self, task: Task, **kwargs: Any) -> None:
        self.task, self.kwargs, self.fn = task, kwargs, None

    def __call__(self, thetas: np.ndarray) -> np.ndarray:
        if self.fn is None:
            self.fn = make_cost_function(self.task, **self.kwargs)
        return self.fn(thetas)

    def close(self) -> None:
        if self.fn is not None:
            self.fn.close()


#: ``info`` keys of an episode with objects that a result keeps (pibb_tl.envs.grasp).
OBJECT_KEYS = ("grasped", "placed", "dropped", "disturbed", "solved")
#: The robot figures a restart keeps of its physics episode.
TRACKING_KEYS = ("tracking_errors", "tracking_error_max", "contacts", "table_contacts", "self_contacts",
                 "joint_limit_hits", "joint_speed_max", "joint_speed_violations", *OBJECT_KEYS)

@dataclasses.dataclass
class RestartSummary(RunFigures):
    """One PI^BB run of a training job (the figures of :class:`~pibb_tl.training.RunFigures`, and these)."""

    seed: int
    theta: np.ndarray
    cost: float
    robustness: float
    smooth_robustness: float
    satisfied: bool
    branch: str = ""
    preference: tuple[float, ...] = ()
    stop_reason: str = ""
    tracking: dict[str, Any] = dataclasses.field(default_factory=dict)
    last_sample_costs: np.ndarray | None = None
    #: How the restart was trained and the kinematic-versus-physics gap of its
    #: first result (``training``, ``physics_continued``, ``kinematic_robustness``,
    #: ``physics_robustness_of_kinematic_result``).
    fidelity: dict[str, Any] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass
class TrainResult:
    """What :func:`train` found; :func:`save_result` writes it to a folder."""

    task: Task
    settings: TrainSettings
    theta: np.ndarray
    trajectory: np.ndarray
    robustness: float
    smooth_robustness: float
    cost: float
    satisfied: bool
    route: list[str]
    updates: int
    rollouts: int
    wall_time_s: float
    best_restart: int
    restarts: list[RestartSummary]

    @property
    def outcome(self) -> dict[str, Any]:
        """The chosen restart's robot figures: arm-obstacle ``contacts``, ``table_contacts``,
        ``self_contacts``, ``joint_limit_hits``, ``joint_speed_violations``, ``solved`` and,
        for a task with objects (the reagent tasks), ``grasped``, ``placed``, ``dropped``."""
        tracking = self.restarts[self.best_restart].tracking
        return {k: tracking[k] for k in ("contacts", "table_contacts", "self_contacts", "joint_limit_hits",
                                         "joint_speed_violations", *OBJECT_KEYS) if k in tracking}

    @property
    def solved(self) -> bool:
        """The task's success: the formula satisfied, and for a task with objects the bottle
        placed and no other bottle disturbed (the env's ``info["solved"]``)."""
        return bool(self.satisfied and self.outcome.get("solved", True))

    @property
    def findings(self) -> list:
        """Why the result holds or fails, where it binds (:func:`pibb_tl.diagnosis.diagnose`)."""
        from pibb_tl.diagnosis import diagnose

        chosen = self.restarts[self.best_restart]
        return diagnose(self.task, self.trajectory, chosen.tracking or None, chosen.last_sample_costs)

    def summary(self) -> dict[str, Any]:
        """The JSON-ready summary written to ``result.json``."""
        return {
            "task": self.task.name,
            "method": self.settings.method,
            "cost_mode": self.settings.cost_mode,
            "margin": self.settings.margin if self.settings.cost_mode == "margin" else None,
            "seed": self.settings.seed,
            "satisfied": self.satisfied,
            **({"solved": self.solved} if "solved" in self.outcome else {}),
            **({"tracking_error_max": self.restarts[self.best_restart].tracking["tracking_error_max"]}
               if "tracking_error_max" in self.restarts[self.best_restart].tracking else {}),
            **self.outcome,
            "robustness": self.robustness,
            "smooth_robustness": self.smooth_robustness,
            "cost": self.cost,
            "route": self.route,
            "updates": self.updates,
            "rollouts": self.rollouts,
            "wall_time_s": self.wall_time_s,
            "best_restart": self.best_restart,
            "diagnosis": [f.message for f in self.findings],
            "theta": "theta.npy",
            "restarts": [
                {
                    "seed": r.seed, "satisfied": r.satisfied, "robustness": r.robustness,
                    "smooth_robustness": r.smooth_robustness, "cost": r.cost, "updates": r.updates,
                    "rollouts": r.rollouts, "wall_time_s": r.wall_time_s,
                    "first_satisfied_update": r.first_satisfied_update,
                    "branch": r.branch, "preference": list(r.preference), "stop_reason": r.stop_reason,
                    "fidelity": r.fidelity,
                }
                for r in self.restarts
            ],
            "settings": dataclasses.asdict(self.settings),
        }


def _restart_seeds(seed: int, restarts: int) -> list[int]:
    # Restart 0 uses the run's own seed, so `--restarts 1` reproduces a plain
    # PI^BB run; further restarts draw independent seeds from it.
    extra = np.random.SeedSequence(seed).generate_state(max(0, restarts - 1), dtype=np.uint32)
    return [seed, *map(int, extra)]


def train(
    task: Task | str,
    *,
    method: str = "reliable",
    seed: int = 0,
    out_dir: str | Path | None = None,
    backend: str = "auto",
    workers: int = 0,
    progress: bool = True,
    fresh: bool = False,
    **overrides: Any,
) -> TrainResult:
    """Learn DMP parameters that satisfy ``task``'s formula.

    Parameters
    ----------
    task : Task or str
        A task or anything :func:`pibb_tl.load_task` accepts.
    method : {"reliable", "paper"}
        See the module docstring.
    seed : int
        Seeds everything; the same seed gives the same result.
    out_dir : path, optional
        Where checkpoints go (``out_dir/checkpoints/restart-K.npz``). A run
        interrupted at any moment and started again with the same arguments
        resumes from the last checkpoint and ends where an uninterrupted run
        ends; a finished restart is loaded, not extended, so a finished run
        started again trains nothing and returns the same result. A folder
        of another run is refused (:class:`RunMismatchError`).
    backend, workers
        See :func:`make_cost_function`.
    progress : bool
        Show a progress bar per restart.
    fresh : bool
        Delete the run files in ``out_dir`` first (``--fresh``): start again
        instead of resuming, or instead of refusing another run's folder.
    **overrides
        Any :class:`TrainSettings` field (``restarts=1``, ``max_updates=50``...).

    Returns
    -------
    TrainResult
    """
    task, settings = resolve(task, method, seed=seed, **overrides)
    checkpoint_dir = Path(out_dir) / "checkpoints" if out_dir is not None else None
    identity = None
    if checkpoint_dir is not None:
        if fresh:
            start_afresh(out_dir)
        record, identity = run_identity(task.to_dict(), dataclasses.asdict(settings))
        claim_checkpoints(checkpoint_dir, record, identity)
    branches = routes(task.formula) if settings.branch_routes else [Route(task.formula, ())]
    steered = [task if b.formula == task.formula else task.replace(formula=str(b.formula)) for b in branches]
    restarts = max(settings.restarts, len(steered))
    cost_fns: dict[int, dict[str, _LazyCost]] = {}
    # the judges of every restart's result, one environment each for the whole run
    judges = {f: Evaluator(task, backend=backend, fidelity=f) for f in ("physics", "kinematic")}
    summaries: list[RestartSummary] = []
    total = restarts + settings.extra_restarts
    try:
        for k, restart_seed in enumerate(_restart_seeds(settings.seed, total)):
            if k >= restarts and any(s.satisfied for s in summaries):
                break  # the extra restarts are only for a run that has nothing satisfied yet
            b = route_of_restart(k, restarts, len(steered)) if k < restarts else (k - restarts) % len(steered)
            if any(s.satisfied and _outranks(s.preference, branches[b].preference, settings.all_restarts)
                   for s in summaries):
                continue  # a route as preferred (or more) is satisfied: this restart cannot change the route
            if b not in cost_fns:
                cost_fns[b] = {f: _LazyCost(steered[b], backend=backend, workers=workers, seed=seed, fidelity=f)
                               for f in ("kinematic", "physics")}
            try:
                summary = _run_restart(task, steered[b], settings, cost_fns[b], judges, restart_seed, k,
                                       restarts if k < restarts else total, checkpoint_dir, progress, backend,
                                       identity=None if identity is None else f"{identity}/restart-{k}")
            except CheckpointError as exc:
                raise RunMismatchError(f"{exc.detail}; {FRESH_HINT}") from None
            summary.branch = "" if len(steered) == 1 else str(branches[b].formula)
            summary.preference = branches[b].preference
            summaries.append(summary)
    finally:
        for fn in [*(f for fns in cost_fns.values() for f in fns.values()), *judges.values()]:
            fn.close()
    best = select_restart(summaries)
    chosen = summaries[best]
    # Each restart was already measured with the task's own formula; the
    # chosen one is not run again.
    return TrainResult(
        task=task, settings=settings, theta=chosen.theta, trajectory=chosen.trajectory,
        robustness=chosen.robustness, smooth_robustness=chosen.smooth_robustness,
        cost=chosen.cost, satisfied=chosen.satisfied,
        route=regions_visited(task, chosen.trajectory),
        updates=sum(s.updates for s in summaries), rollouts=sum(s.rollouts for s in summaries),
        # The restarts' optimisation time, stored in their checkpoints: a
        # finished run started again reports the same figure, not its reload time.
        wall_time_s=sum(s.wall_time_s for s in summaries), best_restart=best, restarts=summaries,
    )


def resolve(task: Task | str, method: str = "reliable", **overrides: Any) -> tuple[Task, TrainSettings]:
    """The task and settings a :func:`train` call of these arguments trains: what its run identity records.

    The task in the method's parameterization (:func:`method_task`) with the
    settings' cost (``[cost]``), and the settings (:func:`settings_for`).
    """
    task = method_task(load_task(task), method)
    settings = settings_for(task, method, **overrides)
    cost = {"cost.mode": settings.cost_mode, "cost.margin": settings.margin,
            "cost.path_length": settings.path_length, "cost.goal": settings.goal}
    if (task.cost_mode, task.margin, task.path_weight, task.goal_weight) != tuple(cost.values()):
        task = task.replace(**cost)
    return task, settings


def _outranks(satisfied: tuple[float, ...], route: tuple[float, ...], all_restarts: bool) -> bool:
    """Whether a restart satisfied on a route of preference ``satisfied`` makes one of ``route`` useless.

    A more preferred satisfied route always does (the route of the result is
    decided); an equally preferred one does unless ``all_restarts`` asks for
    the most robust of all restarts.
    """
    return satisfied > route or (satisfied == route and not all_restarts)


def route_of_restart(k: int, restarts: int, n_routes: int) -> int:
    """The route restart ``k`` trains on: the routes' restarts run one route after another.

    Routes come most preferred first (:func:`pibb_tl.logic.routes`); each gets
    ``restarts // n_routes`` restarts, the first ``restarts % n_routes`` one
    more. Trying the preferred route first lets :func:`train` skip the
    restarts of every route that can no longer win.
    """
    base, extra = divmod(restarts, n_routes)
    bounds = np.cumsum([base + (1 if b < extra else 0) for b in range(n_routes)])
    return int(np.searchsorted(bounds, k, side="right"))


def select_restart(summaries: list[RestartSummary]) -> int:
    """Index of the restart a training run returns.

    Satisfying restarts first; among them the most preferred route (the
    largest weight of the first route-deciding ``|``, then the nested ones:
    :func:`pibb_tl.logic.routes`), so the preferred route wins whenever some
    restart satisfied it; then the highest smoothed robustness (the margin
    cost saturates, the robustness keeps ranking). Without a satisfying
    restart: the highest smoothed robustness.
    """
    def key(i: int):
        s = summaries[i]
        return (s.satisfied, s.preference if s.satisfied else (), s.smooth_robustness)

    return max(range(len(summaries)), key=key)


def plateau_rule(
    patience: int | None, min_improvement: float, task: Task | None = None
) -> Callable[[PIBB], bool] | None:
    """A PI^BB callback that stops once the mean's cost has stopped improving.

    Stops when the best mean cost of the last ``patience`` updates is not
    lower than the best before them by more than ``min_improvement``. With a
    ``task``, only once some update's mean has satisfied its formula (on the
    planned trajectory, as :func:`first_satisfied_update`): a restart that has
    not yet found a satisfying path is not given up on a plateau, it runs to
    its budget. It reads only the optimizer's history, so a resumed run stops
    where an uninterrupted one does.
    """
    if patience is None:
        return None
    seen = {"updates": 0, "satisfied": False}  # means checked so far (a resumed history included)

    def stop(pibb: PIBB) -> bool:
        costs = pibb.history.mean_cost
        if task is not None and not seen["satisfied"]:
            # One mean at a time, as an uninterrupted run sees them: a resumed
            # history checked in one batch could round differently.
            while not seen["satisfied"] and seen["updates"] < len(pibb.history.mean):
                mean = pibb.history.mean[seen["updates"]]
                seen["updates"] += 1
                seen["satisfied"] = first_satisfied_update(task, mean[None, :]) is not None
            if not seen["satisfied"]:
                return False
        if len(costs) <= patience:
            return False
        return min(costs[:-patience]) - min(costs[-patience:]) <= min_improvement

    return stop


def _multi_fidelity(task: Task, settings: TrainSettings, backend: str) -> bool:
    """Whether a restart trains on kinematic episodes and lets the physics judge (the UR5e under ``multi``)."""
    return settings.fidelity == "multi" and task.robot == "ur5e" and backend in ("auto", "env")


def _run_restart(
    task: Task,
    trained: Task,
    settings: TrainSettings,
    cost_fns: dict[str, CostFunction],
    judges: dict[str, Evaluator],
    seed: int,
    index: int,
    restarts: int,
    checkpoint_dir: Path | None,
    progress: bool,
    backend: str,
    identity: str | None = None,
) -> RestartSummary:
    """One PI^BB run on ``trained``'s cost (``task`` steered to one route), judged by ``task`` in physics.

    ``cost_fns`` holds the cost of each fidelity (``"kinematic"``,
    ``"physics"``), ``judges`` an :class:`~pibb_tl.training.Evaluator` of
    ``task`` of each. Under the multi-fidelity rule (:func:`_multi_fidelity`)
    the updates run on kinematic episodes; the physics judges the result.
    Where the kinematic episode says satisfied and the physics does not, the
    restart goes on from that result on physics episodes, with the budget
    left (at least ``patience`` updates), and the physics judges again
    (docs/training.md, "Two fidelities"). ``identity`` names the restart of
    the run in its checkpoints, which a resume compares (:mod:`pibb_tl.optim`).
    """
    multi = _multi_fidelity(task, settings, backend)
    phases = [("kinematic" if multi else "physics", task.theta_init, seed, "", settings.max_updates)]
    done: list = []
    while phases:
        fidelity, theta_init, phase_seed, suffix, budget = phases.pop(0)
        # A task with a demonstration ([dmp] init) starts every restart from its fit.
        pibb = PIBB(task.n_params, seed=phase_seed, theta_init=theta_init, config=settings.pibb_config())
        checkpoint = None
        if checkpoint_dir is not None:
            checkpoint_dir.mkdir(parents=True, exist_ok=True)
            checkpoint = checkpoint_dir / f"restart-{index}{suffix}.npz"
        result = pibb.optimize(
            cost_fns[fidelity],
            max_updates=budget,
            max_rollouts=settings.max_rollouts,
            converge_updates=settings.converge_updates,
            checkpoint=checkpoint,
            progress=progress,
            callback=plateau_rule(settings.patience, settings.min_improvement, trained),
            callback_reason="plateau",
            description=f"{task.name} restart {index + 1}/{restarts}" + (f" ({fidelity})" if multi else ""),
            identity=None if identity is None else identity + suffix,
        )
        theta = result.best_theta if settings.keep_best and result.best_theta is not None else result.theta
        final = judges["physics"](theta)
        judged = judges["kinematic"](theta) if fidelity == "kinematic" else final
        done.append((fidelity, result, theta, final, judged))
        if fidelity == "kinematic" and judged["satisfied"] and not _solved(final):
            # the fidelities disagree: the physics goes on from the kinematic result
            left = max(settings.max_updates - result.updates, settings.patience or 1)
            phases.append(("physics", np.asarray(theta), seed + 1, "-physics", left))
    fidelity, result, theta, final, _ = done[-1]
    first_kin = done[0][4]
    return RestartSummary(
        seed=seed, theta=np.asarray(theta), cost=float(final["cost"]),
        robustness=float(final["robustness"]), smooth_robustness=float(final["smooth_robustness"]),
        satisfied=bool(final["satisfied"]),
        **{**RunFigures.of(task, result, final["trajectory"]),
           "updates": sum(int(r.updates) for _, r, *_ in done),
           "rollouts": sum(int(r.rollouts) for _, r, *_ in done),
           "wall_time_s": sum(float(r.wall_time_s) for _, r, *_ in done)},
        stop_reason=result.stop_reason,
        tracking={k: final[k] for k in TRACKING_KEYS if k in final},
        last_sample_costs=np.asarray(result.history.sample_costs[-1]) if len(result.history) else None,
        fidelity={"training": "multi" if multi else "physics",
                  "physics_continued": len(done) > 1,
                  "kinematic_robustness": float(first_kin["robustness"]) if multi else None,
                  "physics_robustness_of_kinematic_result": float(done[0][3]["robustness"]) if multi else None},
    )


def _solved(info: dict[str, Any]) -> bool:
    """A physics episode's verdict: satisfied, and for a task with objects solved."""
    return bool(info["satisfied"] and info.get("solved", True))
