"""The optimisation loop shared by PI^BB and the CMA-ES baseline.

An optimiser plugs in through a small ask/tell adapter (:class:`AskTell`):
``ask()`` draws a batch, ``tell(thetas, costs)`` commits the update and returns
the new mean, ``set_mean_cost(c)`` records the mean's cost. :func:`drive` owns
everything around that: the budget, the stopping rules, checkpoints, the
progress bar, the callback and the wall clock.

Exact resume is built into the loop's order. After each update: a periodic
checkpoint, then the stop decision (the callback, then the rules of
:class:`StopRules`, then the optimiser's own). The final state is saved with
its stop reason, and a state that carries one is finished: :func:`drive`
returns it untouched. A state saved without a reason may not have been shown
to the callback yet, so a resumed run asks the callback about it first. An
exception (``KeyboardInterrupt`` included) in the middle of an update rolls
the optimiser back to the last completed update before the emergency save, so
a resumed run replays the interrupted update.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from pibb_tl import validate as _validate
from pibb_tl.errors import PibbTlError

__all__ = [
    "AskTell", "CostFunction", "CostFunctionError", "PIBBHistory", "PIBBResult", "StopRules",
    "drive", "evaluate_costs", "trailing_below",
]

CostFunction = Callable[[np.ndarray], ArrayLike]

ERR_COST_FN = "cost_fn returned {what} at {step} {update}: {detail}"


class CostFunctionError(PibbTlError):
    """The cost function returned something other than one finite cost per sample.

    Raised with the update it happened in. For a task it usually means the
    task's cost overflows (huge weights): bad input, not a bug.
    """



def evaluate_costs(cost_fn: CostFunction, thetas: np.ndarray, update: int, *, step: str = "update") -> np.ndarray:
    """``cost_fn(thetas)`` as a float array, or a :class:`CostFunctionError` naming ``step`` and ``update``.

    A cost function that returns the wrong shape or NaN/inf is reported where
    it happened, not deep in numpy.
    """
    out = cost_fn(thetas)
    try:
        arr = np.asarray(out, dtype=float)
    except (TypeError, ValueError) as exc:
        raise CostFunctionError(
            ERR_COST_FN.format(what=type(out).__name__, step=step, update=update, detail=exc)) from None
    m, n = thetas.shape
    if arr.shape != (m,):
        raise CostFunctionError(ERR_COST_FN.format(
            what=f"shape {arr.shape}", step=step, update=update,
            detail=f"expected ({m},), one cost per row of the ({m}, {n}) input"))
    bad = ~np.isfinite(arr)
    if bad.any():
        raise CostFunctionError(ERR_COST_FN.format(
            what="non-finite costs", step=step, update=update,
            detail=f"NaN or inf for rows {np.flatnonzero(bad).tolist()}"))
    return arr


def trailing_below(values: list[float], tol: float) -> int:
    """How many of the last ``values`` in a row are ``<= tol`` (NaN breaks the streak)."""
    count = 0
    for v in reversed(values):
        if not v <= tol:
            break
        count += 1
    return count


@dataclass
class PIBBHistory:
    """Per-update record of an optimisation run (one entry per update).

    Attributes
    ----------
    mean : list of numpy.ndarray, each (P,)
        Mean ``theta`` after the update.
    eigenvalues : list of numpy.ndarray, each (P,)
        Eigenvalues (ascending) of the covariance after the update.
    sample_costs : list of numpy.ndarray, each (M,)
        Costs of the samples drawn in the update.
    mean_cost : list of float
        Cost of the mean after the update (NaN if not evaluated).
    best_cost : list of float
        Lowest cost seen so far (samples and means).
    rollouts : list of int
        Cumulative rollouts (cost evaluations) after the update.
    """

    mean: list[np.ndarray] = field(default_factory=list)
    eigenvalues: list[np.ndarray] = field(default_factory=list)
    sample_costs: list[np.ndarray] = field(default_factory=list)
    mean_cost: list[float] = field(default_factory=list)
    best_cost: list[float] = field(default_factory=list)
    rollouts: list[int] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.mean_cost)

    def as_arrays(self) -> dict[str, np.ndarray]:
        """The history as arrays: ``mean (U, P)``, ``eigenvalues (U, P)``,
        ``sample_costs (U, M)`` (needs a constant M), ``mean_cost (U,)``,
        ``best_cost (U,)``, ``rollouts (U,)``."""
        p = self.mean[0].size if self.mean else 0
        return {
            "mean": np.array(self.mean).reshape(len(self), p),
            "eigenvalues": np.array(self.eigenvalues).reshape(len(self), p),
            "sample_costs": np.array(self.sample_costs),
            "mean_cost": np.array(self.mean_cost, dtype=float),
            "best_cost": np.array(self.best_cost, dtype=float),
            "rollouts": np.array(self.rollouts, dtype=np.int64),
        }

    def copy(self) -> PIBBHistory:
        return PIBBHistory(
            [m.copy() for m in self.mean],
            [e.copy() for e in self.eigenvalues],
            [c.copy() for c in self.sample_costs],
            list(self.mean_cost),
            list(self.best_cost),
            list(self.rollouts),
        )

    def truncate(self, length: int) -> None:
        """Drop every entry after the first ``length`` (a rollback)."""
        for name in ("mean", "eigenvalues", "sample_costs", "mean_cost", "best_cost", "rollouts"):
            del getattr(self, name)[length:]


@dataclass
class PIBBResult:
    """Outcome of :meth:`pibb_tl.optim.PIBB.optimize` (and of ``optimize_cmaes``).

    Attributes
    ----------
    theta : numpy.ndarray, shape (P,)
        Final mean parameters.
    cost : float
        Cost of ``theta`` (NaN if no update was made).
    updates : int
        Updates (generations) made, including resumed ones.
    rollouts : int
        Cost evaluations, the mean evaluations included.
    converged : bool
        The mean's cost was <= tol for ``converge_updates`` consecutive updates.
    wall_time_s : float
        Wall-clock time in seconds spent in the optimisation loop (summed
        over resumed sessions).
    history : PIBBHistory
    best_theta : numpy.ndarray, shape (P,)
        Parameters with the lowest cost seen (a sample or a mean).
    best_cost : float
    stop_reason : str
        ``"converged"``, ``"max_updates"``, ``"max_rollouts"``, ``"callback"``
        (or the name the caller gave its callback, e.g. ``"plateau"``) or an
        optimiser-specific reason.
    """

    theta: np.ndarray
    cost: float
    updates: int
    rollouts: int
    converged: bool
    wall_time_s: float
    history: PIBBHistory
    best_theta: np.ndarray | None = None
    best_cost: float = math.inf
    stop_reason: str = ""


@dataclass(frozen=True)
class StopRules:
    """The budget and the convergence test of a run.

    Attributes
    ----------
    max_updates : int
        Total updates, counting those restored from a checkpoint.
    max_rollouts : int or None
        Total cost evaluations; an update (``samples + 1`` evaluations) is
        only started if it fits.
    converge_updates : int
        Consecutive updates whose mean cost is ``<= tol`` needed to stop.
    tol : float
        Convergence threshold on the mean's cost.
    """

    max_updates: int = 100
    max_rollouts: int | None = None
    converge_updates: int = 1
    tol: float = 0.0

    def __post_init__(self) -> None:
        _validate.integer(self.max_updates, "max_updates", minimum=0)
        _validate.integer(self.converge_updates, "converge_updates", minimum=1)
        if self.max_rollouts is not None:
            _validate.integer(self.max_rollouts, "max_rollouts", minimum=0)
        object.__setattr__(self, "tol", _validate.number(self.tol, "tol", finite=False))

    def converged(self, history: PIBBHistory) -> bool:
        return trailing_below(history.mean_cost, self.tol) >= self.converge_updates

    def reason(self, opt: AskTell) -> str:
        """Why ``opt`` must stop now under these rules, or ``""``."""
        if self.converged(opt.history):
            return "converged"
        if opt.updates >= self.max_updates:
            return "max_updates"
        if self.max_rollouts is not None and opt.rollouts + opt.samples + 1 > self.max_rollouts:
            return "max_rollouts"
        return ""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


class AskTell(Protocol):
    """What :func:`drive` needs from an optimiser.

    ``stop_reason`` is ``""`` while the run may go on; :func:`drive` sets it
    when the run stops, and a state restored with a non-empty one is finished.
    ``snapshot()``/``restore()`` are only called when a checkpoint is written.
    """

    samples: int
    updates: int
    rollouts: int
    best_cost: float
    history: PIBBHistory
    wall_time_s: float
    stop_reason: str

    def ask(self) -> np.ndarray: ...
    def tell(self, thetas: np.ndarray, costs: np.ndarray) -> np.ndarray: ...
    def set_mean_cost(self, cost: float) -> None: ...
    def own_stop(self) -> str: ...
    def snapshot(self) -> Any: ...
    def restore(self, snapshot: Any) -> None: ...


def drive(
    opt: AskTell,
    cost_fn: CostFunction,
    rules: StopRules,
    *,
    save: Callable[[AskTell], None] | None = None,
    checkpoint_every: int = 5,
    progress: bool = True,
    callback: Callable[[AskTell], bool | None] | None = None,
    callback_reason: str = "callback",
    description: str = "update",
    unit: str = "upd",
    step: str = "update",
    resumed: bool = False,
) -> str:
    """Run ``opt`` on ``cost_fn`` until a rule stops it; returns the stop reason.

    Parameters
    ----------
    opt : AskTell
        The optimiser, possibly restored from a checkpoint. A finished one
        (non-empty ``stop_reason``) is returned untouched.
    cost_fn : callable
        ``(M, P) -> (M,)`` finite costs; called once per update with the
        samples and once with the new mean ``(1, P)``.
    rules : StopRules
    save : callable, optional
        ``save(opt)`` writes a checkpoint: every ``checkpoint_every`` (int)
        updates (before the callback sees the update), at the end with the
        stop reason, and after an exception, rolled back to the last
        completed update.
    progress : bool
        tqdm bar on stderr (update, best cost, mean cost).
    callback : callable, optional
        ``callback(opt)`` after every update; a true value stops the run with
        reason ``callback_reason`` (str).
    description, unit : str
        The progress bar's label and unit.
    step : str
        What an update is called in error messages ("update", "generation").
    resumed : bool
        ``opt`` was restored from an unfinished checkpoint: the callback is
        asked about its state before the first new update.

    Returns
    -------
    str
        The stop reason, also left in ``opt.stop_reason``.
    """
    _validate.integer(checkpoint_every, "checkpoint_every", minimum=1)
    if opt.stop_reason:
        return opt.stop_reason
    bar = _progress_bar(opt, rules, description, unit, progress)
    clock = _Clock(opt)
    # A checkpoint is written before the callback sees its update, so the
    # callback is asked again about a resumed state (it reads only that state).
    reason = _stop_reason(opt, rules, callback if resumed and opt.updates > 0 else None, callback_reason)
    snapshot: Any = None
    try:
        while not reason:
            snapshot = opt.snapshot() if save is not None else None
            mean_cost = _update(opt, cost_fn, step)
            snapshot = None
            clock.stamp()
            bar.update(1)
            bar.set_postfix(best=f"{opt.best_cost:.4g}", mean=f"{mean_cost:.4g}", refresh=False)
            if save is not None and opt.updates % checkpoint_every == 0:
                save(opt)
            reason = _stop_reason(opt, rules, callback, callback_reason)
    except BaseException:
        _save_interrupted(opt, snapshot, clock, save)
        raise
    finally:
        bar.close()
    # The reason is saved with the final state: a finished state is never extended.
    clock.stamp()
    opt.stop_reason = reason
    if save is not None:
        save(opt)
    return reason


def _update(opt: AskTell, cost_fn: CostFunction, step: str) -> float:
    """One update of ``opt``: its samples' costs told, its new mean's cost measured and returned."""
    update = opt.updates + 1
    thetas = opt.ask()
    mean = opt.tell(thetas, evaluate_costs(cost_fn, thetas, update, step=step))
    mean_cost = float(evaluate_costs(cost_fn, mean[None, :], update, step=step)[0])
    opt.set_mean_cost(mean_cost)
    return mean_cost


def _stop_reason(opt: AskTell, rules: StopRules, callback: Callable[[AskTell], bool | None] | None,
                 callback_reason: str) -> str:
    """Why ``opt`` stops now ("" to go on): the callback first, then the rules, then the optimiser's own."""
    if callback is not None and callback(opt):
        return callback_reason
    return rules.reason(opt) or opt.own_stop()


def _progress_bar(opt: AskTell, rules: StopRules, description: str, unit: str, progress: bool):
    """The tqdm bar of a run on stderr (disabled without ``progress``), started at ``opt``'s update."""
    from tqdm import tqdm  # not tqdm.auto: it imports asyncio (~50 ms)

    return tqdm(total=rules.max_updates, initial=min(opt.updates, rules.max_updates), desc=description,
                unit=unit, file=sys.stderr, disable=not progress, dynamic_ncols=True)


class _Clock:
    """``opt.wall_time_s``: the time of its earlier sessions (a resume's) plus this one's."""

    def __init__(self, opt: AskTell) -> None:
        self.opt, self.start, self.before = opt, time.perf_counter(), opt.wall_time_s

    def stamp(self) -> None:
        self.opt.wall_time_s = self.before + (time.perf_counter() - self.start)


def _save_interrupted(opt: AskTell, snapshot: Any, clock: _Clock, save: Callable[[AskTell], None] | None) -> None:
    """After an exception: ``opt`` rolled back to its last completed update, checkpointed."""
    if snapshot is not None:
        # Undo the half-done update (its random draws included), so the
        # saved state is the last completed update and a resume replays it.
        opt.restore(snapshot)
    clock.stamp()
    if save is not None:
        save(opt)
