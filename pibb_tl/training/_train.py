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
plan fidelity (the DMP path and its IK) and a physics episode judges its
result, the restart going on in the kinematic fidelity, then in physics, where
they disagree (``TrainSettings.fidelity``, docs/training.md, "Three fidelities").

The cost functions and the evaluation of a result are in ``_rollouts``; the
result, the output folder, the run's identity and the files in ``_results``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Hashable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from pibb_tl.training._figures import RunFigures
from pibb_tl.optim import CheckpointError
from pibb_tl.logic.routes import Route, routes
from pibb_tl.optim import PIBB, PIBBConfig
from pibb_tl.training._results import (
    FRESH_HINT, OBJECT_KEYS, RestartSummary, RunMismatchError, TrainResult, claim_checkpoints, run_identity,
    start_afresh,
)
from pibb_tl.training._rollouts import (
    FIDELITIES, CostFunction, Episodes, Evaluator, first_satisfied_update, make_cost_function, regions_visited,
)
from pibb_tl.task import Task, detour_theta, load_task
from pibb_tl.training._settings import TrainSettings, method_task, settings_for

__all__ = [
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


#: The robot figures a restart keeps of its physics episode.
TRACKING_KEYS = ("tracking_errors", "tracking_error_max", "contacts", "table_contacts", "self_contacts",
                 "joint_limit_hits", "joint_speed_max", "joint_speed_violations", *OBJECT_KEYS)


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
    checkpoint_dir, identity = _claim_out_dir(out_dir, fresh, task, settings)
    branches = routes(task.formula) if settings.branch_routes else [Route(task.formula, ())]
    # one environment per fidelity for the whole run: every route's cost and every restart's judge step it
    episodes = Episodes(task)
    judges = {f: Evaluator(task, backend=backend, fidelity=f, episodes=episodes) for f in FIDELITIES}
    cost_fns: dict[Hashable, dict[str, _LazyCost]] = {}

    def costs_of(b: Hashable, trained: Task) -> dict[str, _LazyCost]:
        # a route's cost functions, built on its first restart
        if b not in cost_fns:
            cost_fns[b] = {f: _LazyCost(trained, backend=backend, workers=workers, seed=seed, fidelity=f,
                                        episodes=episodes)
                           for f in FIDELITIES}
        return cost_fns[b]

    try:
        summaries = _run_restarts(task, settings, branches, costs_of, judges, checkpoint_dir, identity,
                                  progress, backend)
    finally:
        for fn in [*(f for fns in cost_fns.values() for f in fns.values()), *judges.values(), episodes]:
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


def _claim_out_dir(out_dir: str | Path | None, fresh: bool, task: Task,
                   settings: TrainSettings) -> tuple[Path | None, str | None]:
    """The run's checkpoint folder and identity digest, the folder claimed for this run (None, None
    without ``out_dir``); with ``fresh`` the run files in it are deleted first."""
    if out_dir is None:
        return None, None
    if fresh:
        start_afresh(out_dir)
    checkpoint_dir = Path(out_dir) / "checkpoints"
    record, identity = run_identity(task.to_dict(), settings.record())
    claim_checkpoints(checkpoint_dir, record, identity)
    return checkpoint_dir, identity


def _run_restarts(
    task: Task,
    settings: TrainSettings,
    branches: list[Route],
    costs_of: Callable[[Hashable, Task], dict[str, _LazyCost]],
    judges: dict[str, Evaluator],
    checkpoint_dir: Path | None,
    identity: str | None,
    progress: bool,
    backend: str,
) -> list[RestartSummary]:
    """The restarts of a run, over the routes ``branches``, skipping those that cannot change its route.

    ``costs_of(b, trained)`` gives route ``b``'s cost functions (``trained``
    the task steered to it; ``(b, "tight")`` those of its tight smoothing); see
    :func:`train` for the rules.
    """
    steered = [task if b.formula == task.formula else task.replace(formula=str(b.formula)) for b in branches]
    restarts = max(settings.restarts, len(steered))
    total = restarts + settings.extra_restarts
    summaries: list[RestartSummary] = []
    detour: list[np.ndarray | None] = []  # planned once, for the first extra restart
    for k, restart_seed in enumerate(_restart_seeds(settings.seed, total)):
        if k >= restarts and any(s.satisfied for s in summaries):
            break  # the extra restarts are only for a run that has nothing satisfied yet
        b = route_of_restart(k, restarts, len(steered)) if k < restarts else (k - restarts) % len(steered)
        if any(s.satisfied and _outranks(s.preference, branches[b].preference, settings.all_restarts)
               for s in summaries):
            continue  # a route as preferred (or more) is satisfied: this restart cannot change the route
        if k >= restarts and not detour:
            # nothing satisfied yet: the extra restarts begin round the obstacles (a demonstration stays the start)
            detour.append(detour_theta(task, _visited_by_best(task, summaries)) if task.init is None else None)
        try:
            summary = _run_restart(task, steered[b], settings, costs_of(b, steered[b]), judges, restart_seed, k,
                                   restarts if k < restarts else total, checkpoint_dir, progress, backend,
                                   identity=None if identity is None else f"{identity}/restart-{k}",
                                   theta_init=detour[0] if k >= restarts else None,
                                   tight_costs=lambda b=b: costs_of((b, "tight"), _tight(steered[b], settings)))
        except CheckpointError as exc:
            raise RunMismatchError(f"{exc.detail}; {FRESH_HINT}") from None
        summary.branch = "" if len(steered) == 1 else str(branches[b].formula)
        summary.preference = branches[b].preference
        summaries.append(summary)
    return summaries


def _visited_by_best(task: Task, summaries: list[RestartSummary]) -> list[np.ndarray]:
    """The centres of the regions the most robust restart so far entered, in order, but those holding the start.

    The detour of the extra restarts passes them (:func:`pibb_tl.task.detour_theta`): a restart that
    failed still found which places the formula sends the path to and in which order; the detour finds
    the way between them round the obstacles.
    """
    if not summaries:
        return []
    best = max(summaries, key=lambda s: s.smooth_robustness)
    start = np.asarray(task.start, float)[None]
    return [np.asarray(task.regions[n].center, float) for n in regions_visited(task, best.trajectory)
            if task.regions[n].signed_distance(start)[0] > 0.0]


def resolve(task: Task | str, method: str = "reliable", **overrides: Any) -> tuple[Task, TrainSettings]:
    """The task and settings a :func:`train` call of these arguments trains: what its run identity records.

    The task in the method's parameterization (:func:`method_task`) with the
    settings' cost (``[cost]``), and the settings (:func:`settings_for`).
    """
    task = method_task(load_task(task), method)
    settings = settings_for(task, method, **overrides)
    if task.cost_settings != settings.cost:
        task = task.replace(**{f"cost.{key}": value for key, value in dataclasses.asdict(settings.cost).items()})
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


def _first_fidelity(task: Task, settings: TrainSettings, backend: str) -> str:
    """The fidelity a restart's updates begin in: ``settings.fidelity`` for the UR5e's environment, else physics."""
    return settings.fidelity if task.robot_spec.simulated and backend in ("auto", "env") else "physics"


#: Where a phase's result satisfies its own fidelity and the physics does not solve it, the restart goes
#: on in the next fidelity: its checkpoint suffix and the offset of its seed from the restart's.
_GOES_ON = {"plan": ("kinematic", "-kinematic", 3), "kinematic": ("physics", "-physics", 1)}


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
    theta_init: np.ndarray | None = None,
    tight_costs: Callable[[], dict[str, CostFunction]] | None = None,
) -> RestartSummary:
    """One PI^BB run on ``trained``'s cost (``task`` steered to one route), judged by ``task`` in physics.

    ``cost_fns`` holds the cost of each fidelity (``"plan"``, ``"kinematic"``,
    ``"physics"``), ``judges`` an :class:`~pibb_tl.training.Evaluator` of
    ``task`` of each. The updates begin in the first fidelity
    (:func:`_first_fidelity`); the physics judges the result. Where the
    result satisfies its own fidelity and the physics does not solve it, the
    restart goes on from that result in the next fidelity (plan, kinematic,
    physics: :data:`_GOES_ON`), with the budget left (at least ``patience``
    updates), and the physics judges again (docs/training.md, "Three
    fidelities"). ``identity`` names the restart of the run in its
    checkpoints, which a resume compares (:mod:`pibb_tl.optim`).
    ``theta_init`` is where the restart begins (default ``task.theta_init``).
    A solved result is refined with ``tight_costs()`` (:func:`_refine`).
    """
    first = _first_fidelity(task, settings, backend)
    start = task.theta_init if theta_init is None else theta_init
    label = "" if first == "physics" else f" ({first})"
    phases = [_Phase(first, start, seed, "", settings.max_updates, label, settings.pibb, settings.converge_updates,
                     trained)]
    done: list = []
    while phases:
        phase = phases.pop(0)
        done.append(_run_phase(phase, task, settings, cost_fns[phase.fidelity], judges, index, restarts,
                               checkpoint_dir, progress, identity))
        _, result, theta, final, judged = done[-1]
        # the budget left, at least patience updates (a budget of 0 asks for no update at all)
        left = max(settings.max_updates - sum(r.updates for _, r, *_ in done),
                   min(settings.patience or 1, settings.max_updates))
        if phase.fidelity in _GOES_ON and judged["satisfied"] and not _solved(final) and left > 0:
            # the fidelities disagree: the next one goes on from this result
            fidelity, suffix, offset = _GOES_ON[phase.fidelity]
            phases.append(_Phase(fidelity, np.asarray(theta), seed + offset, suffix, left, f" ({fidelity})",
                                 settings.pibb, settings.converge_updates, trained))
    went_on = [f for f, *_ in done[1:]]  # the fidelities the restart went on in (before any tight smoothing)
    chosen = len(done) - 1
    if settings.tightening and tight_costs is not None and _solved(done[-1][3]):
        # in the cheapest fidelity that went as far as the physics' judgement of this result
        fidelity = next((f for f, *_ in reversed(done) if f != "physics"), "physics")
        done.append(_refine(task, settings, tight_costs(), judges, seed, index, restarts, checkpoint_dir,
                            progress, fidelity, identity, np.asarray(done[-1][2])))
        if _solved(done[-1][3]) and done[-1][3]["robustness"] > done[chosen][3]["robustness"]:
            chosen = len(done) - 1  # else the refinement did not help: the result before it stays the result
    return _summary(task, seed, done, chosen, first, went_on)


def _summary(task: Task, seed: int, done: list[tuple], chosen: int, first: str, went_on: list[str]) -> RestartSummary:
    """A restart's record from its phases ``done`` (in the order they ran), the result that of ``chosen``.

    The updates, rollouts and wall time are those of all phases, and so is
    the learning curve (each phase's mean costs after the last's).
    """
    fidelity, result, theta, final, _ = done[chosen]
    means = [m for _, r, *_ in done for m in r.history.mean]
    return RestartSummary(
        seed=seed, theta=np.asarray(theta), cost=float(final["cost"]),
        robustness=float(final["robustness"]), smooth_robustness=float(final["smooth_robustness"]),
        satisfied=bool(final["satisfied"]),
        **{**RunFigures.of(task, result, final["trajectory"]),
           "updates": sum(int(r.updates) for _, r, *_ in done),
           "rollouts": sum(int(r.rollouts) for _, r, *_ in done),
           "wall_time_s": sum(float(r.wall_time_s) for _, r, *_ in done),
           "first_satisfied_update": first_satisfied_update(task, means),
           "curve": [float(c) for _, r, *_ in done for c in r.history.mean_cost]},
        stop_reason=result.stop_reason,
        tracking={k: final[k] for k in TRACKING_KEYS if k in final},
        last_sample_costs=np.asarray(result.history.sample_costs[-1]) if len(result.history) else None,
        fidelity={"training": first, "went_on": went_on,
                  "first_result": {done[0][0]: float(done[0][4]["robustness"]),
                                   "physics": float(done[0][3]["robustness"])}},
    )


def _tight(task: Task, settings: TrainSettings) -> Task:
    """``task`` with its smoothing ``settings.tightening`` times tighter (``k1``, ``k2``)."""
    return task.replace(**{"smoothing.k1": task.k1 * settings.tightening, "smoothing.k2": task.k2 * settings.tightening})


class _Phase(NamedTuple):
    """One PI^BB run of a restart: the main run, the physics going on, or the tight smoothing."""

    fidelity: str
    theta_init: np.ndarray
    seed: int
    #: of its checkpoint (``restart-K{suffix}.npz``) and of its identity
    suffix: str
    budget: int
    #: shown on its progress bar after "restart K/N"
    label: str
    config: PIBBConfig
    converge_updates: int
    #: the task whose satisfaction arms the plateau rule; None: no plateau rule (the phase runs its budget)
    plateau_task: Task | None


def _run_phase(phase: _Phase, task: Task, settings: TrainSettings, cost_fn: CostFunction,
               judges: dict[str, Evaluator], index: int, restarts: int, checkpoint_dir: Path | None,
               progress: bool, identity: str | None) -> tuple:
    """Run ``phase`` on ``cost_fn`` and judge its result: ``(fidelity, result, theta, physics info, its own info)``.

    The theta is the phase's best (``keep_best``) or its final mean; the
    physics judges it, and for a kinematic phase the kinematic episode too.
    """
    # A task with a demonstration ([dmp] init) starts every restart from its fit.
    pibb = PIBB(task.n_params, seed=phase.seed, theta_init=phase.theta_init, config=phase.config)
    checkpoint = None
    if checkpoint_dir is not None:
        checkpoint_dir.mkdir(parents=True, exist_ok=True)
        checkpoint = checkpoint_dir / f"restart-{index}{phase.suffix}.npz"
    result = pibb.optimize(
        cost_fn,
        max_updates=phase.budget,
        max_rollouts=settings.max_rollouts,
        converge_updates=phase.converge_updates,
        checkpoint=checkpoint,
        progress=progress,
        callback=None if phase.plateau_task is None else plateau_rule(
            settings.patience, settings.min_improvement, phase.plateau_task),
        callback_reason="plateau",
        description=f"{task.name} restart {index + 1}/{restarts}{phase.label}",
        identity=None if identity is None else identity + phase.suffix,
    )
    theta = result.best_theta if settings.keep_best and result.best_theta is not None else result.theta
    final = judges["physics"](theta)
    return phase.fidelity, result, theta, final, final if phase.fidelity == "physics" else judges[phase.fidelity](theta)


def _refine(task: Task, settings: TrainSettings, cost_fns: dict[str, CostFunction], judges: dict[str, Evaluator],
            seed: int, index: int, restarts: int, checkpoint_dir: Path | None, progress: bool, fidelity: str,
            identity: str | None, theta: np.ndarray) -> tuple:
    """The last updates of a solved restart, on tight smoothing (:data:`DEFAULT_TIGHTENING`).

    ``patience`` updates from ``theta`` at the exploration floor
    (``lambda_init = lambda_min``: the restart has found its region), on the
    cost of the restart's task with ``k1``, ``k2`` tightened (``cost_fns``),
    in ``fidelity``; checkpointed as
    ``restart-K-tight.npz``. Returns the phase as :func:`_run_phase` does; the
    caller keeps its result only where the physics judges it solved and more
    robust.
    """
    config = dataclasses.replace(settings.pibb, lambda_init=settings.pibb.lambda_min)
    phase = _Phase(fidelity, theta, seed + 2, "-tight", settings.patience or 1, " (tight smoothing)", config, 1, None)
    return _run_phase(phase, task, settings, cost_fns[fidelity], judges, index, restarts, checkpoint_dir, progress,
                      identity)


def _solved(info: dict[str, Any]) -> bool:
    """A physics episode's verdict: satisfied, and for a task with objects solved."""
    return bool(info["satisfied"] and info.get("solved", True))
