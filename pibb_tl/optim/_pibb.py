"""PI^BB's ask/tell state, :class:`PIBB` (SPEC section 6).

The update maths and the settings are :mod:`pibb_tl.optim`; the loop
around the state (budget, stopping, checkpoints, progress, callback) is
:func:`pibb_tl.optim.drive`, shared with the CMA-ES baseline; the checkpoint
file is :mod:`pibb_tl.optim`. All their public names are importable from
here too.

The optimiser sees the problem only through a batch cost function
``(M, P) -> (M,)``. After each update the mean's cost is evaluated (one extra
rollout, counted) for the learning curve and the convergence test. A run
killed at any point resumes from its last checkpoint and, with the same seed,
ends exactly where an uninterrupted run ends; a checkpoint that records a stop
reason is finished and is never extended.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from pibb_tl import validate as _validate
from pibb_tl.optim import _checkpoint as _checkpoint
from pibb_tl.optim._checkpoint import CheckpointError
from pibb_tl.optim._driver import CostFunction, PIBBHistory, PIBBResult, StopRules, drive, trailing_below
from pibb_tl.optim._update import PIBBConfig, pibb_update

__all__ = [
    "PIBB",
]

ERR_THETA_INIT = "theta_init must have shape ({n},) and be finite; got shape {shape}"
ERR_THETAS = "thetas at update {update} must have shape (M, {n}) with finite entries; got shape {shape}"
ERR_THETAS_FINITE = "thetas at update {update} contain NaN or inf"
ERR_COSTS_SHAPE = "cost at update {update} must have shape ({m},), one cost per sample; got shape {shape}"
ERR_COSTS_FINITE = "cost at update {update} must be finite; got NaN or inf for samples {rows}"
ERR_MEAN_COST = "mean_cost at update {update} must be a finite number; got {value!r}"
ERR_CONFIG_AND_KWARGS = "give either config or the hyperparameters {names}, not both"
ERR_NO_UPDATE = "set_mean_cost needs a completed update (tell) first"


class _Unset:
    def __repr__(self) -> str:
        return "<default>"


_UNSET: Any = _Unset()


# ------------------------------------------------------------------ the PIBB
class PIBB:
    r"""PI^BB optimiser: the ask/tell state, with budget, convergence and checkpoints in :meth:`optimize`.

    Parameters
    ----------
    n_params : int
        Length ``P`` of the parameter vector.
    theta_init : array_like, shape (P,), optional
        Initial mean; default zeros.
    config : PIBBConfig, optional
        The hyperparameters. Instead of it, the keywords below may be given
        one by one (not both).
    lambda_init, lambda_min, lambda_max, samples, eliteness, stall_updates
        As in :class:`PIBBConfig` (defaults 0.05, 0.05, None, 20, 10, None).
    seed : int, optional
        Seed of ``numpy.random.Generator(PCG64(seed))``; ``None`` draws fresh
        entropy and records it in :attr:`seed` so the run can be repeated.

    Examples
    --------
    >>> target = np.array([1.0, -2.0])
    >>> opt = PIBB(2, seed=0)
    >>> res = opt.optimize(lambda X: np.maximum(0, np.linalg.norm(X - target, axis=1) - 0.1),
    ...                    max_updates=200, progress=False)
    >>> res.converged
    True
    """

    def __init__(
        self,
        n_params: int,
        *,
        theta_init: ArrayLike | None = None,
        config: PIBBConfig | None = None,
        lambda_init: float = _UNSET,
        lambda_min: float = _UNSET,
        lambda_max: float | None = _UNSET,
        samples: int = _UNSET,
        eliteness: float = _UNSET,
        stall_updates: int | None = _UNSET,
        seed: int | None = 0,
    ) -> None:
        _validate.integer(n_params, "n_params", minimum=1)
        given = {k: v for k, v in (("lambda_init", lambda_init), ("lambda_min", lambda_min),
                                   ("lambda_max", lambda_max), ("samples", samples),
                                   ("eliteness", eliteness), ("stall_updates", stall_updates)) if v is not _UNSET}
        if config is not None and given:
            raise ValueError(ERR_CONFIG_AND_KWARGS.format(names=", ".join(given)))
        self._config = config if config is not None else PIBBConfig(**given)
        self._n = int(n_params)
        if theta_init is None:
            init = np.zeros(self._n)
        else:
            init = np.asarray(theta_init, dtype=float)
            if init.shape != (self._n,) or not np.isfinite(init).all():
                raise ValueError(ERR_THETA_INIT.format(n=self._n, shape=np.shape(theta_init)))
            init = init.copy()
        if seed is None:
            seed = int(np.random.SeedSequence().entropy)
        else:
            _validate.integer(seed, "seed", minimum=0)

        self._theta_init = init
        self._seed = int(seed)
        self._rng = np.random.Generator(np.random.PCG64(self._seed))
        self._mean = init.copy()
        self._cov = self._config.lambda_init * np.eye(self._n)
        self._chol: np.ndarray | None = None
        self._updates = 0
        self._rollouts = 0
        self.wall_time_s = 0.0
        self._best_cost = math.inf
        self._best_theta = init.copy()
        self._history = PIBBHistory()
        #: Why the run stopped ("" while it may go on); restored from a checkpoint.
        self.stop_reason = ""
        self._stop_rules: dict[str, Any] | None = None
        self._identity: str | None = None

    # ------------------------------------------------------------ properties
    # Read-only views; arrays are copies, the history is the live object (do not modify it).
    n_params = property(lambda self: self._n, doc="Length ``P`` of the parameter vector.")
    config = property(lambda self: self._config, doc="The hyperparameters (:class:`PIBBConfig`).")
    mean = property(lambda self: self._mean.copy(), doc="Current mean ``theta``, shape ``(P,)`` (copy).")
    covariance = property(lambda self: self._cov.copy(), doc="Current covariance ``Sigma``, ``(P, P)`` (copy).")
    samples = property(lambda self: self._config.samples, doc="Samples per update ``M``.")
    eliteness = property(lambda self: self._config.eliteness, doc="``h`` of :func:`pibb_weights`.")
    lambda_init = property(lambda self: self._config.lambda_init, doc="Initial covariance scale.")
    lambda_min = property(lambda self: self._config.lambda_min, doc="Lower eigenvalue bound.")
    lambda_max = property(lambda self: self._config.lambda_max, doc="Upper eigenvalue bound or None.")
    theta_init = property(lambda self: self._theta_init.copy(), doc="Initial mean (copy).")
    seed = property(lambda self: self._seed, doc="Seed of the generator.")
    updates = property(lambda self: self._updates, doc="Completed updates.")
    rollouts = property(lambda self: self._rollouts, doc="Cost evaluations so far (samples and means).")
    best_cost = property(lambda self: self._best_cost, doc="Lowest cost seen (a sample or a mean).")
    best_theta = property(lambda self: self._best_theta.copy(), doc="Parameters of :attr:`best_cost` (copy).")
    history = property(lambda self: self._history, doc="The per-update history (live object).")
    identity = property(lambda self: self._identity, doc="The run identity its checkpoints carry, or None.")

    def hyperparameters(self) -> dict[str, object]:
        """Constructor arguments (``theta_init`` as a list)."""
        return {"n_params": self._n, "theta_init": self._theta_init.tolist(), **self._config.to_dict(),
                "seed": self._seed}

    # --------------------------------------------------------------- ask/tell
    def ask(self) -> np.ndarray:
        """Draw ``M`` samples ``theta_m ~ N(theta, Sigma)``.

        Where the search has stalled (:attr:`PIBBConfig.stall_updates`),
        ``Sigma`` is first set back to ``lambda_init * I``.

        Returns
        -------
        numpy.ndarray, shape (M, P)
        """
        if self._stalled():
            self._cov, self._chol = self._config.lambda_init * np.eye(self._n), None
        if self._chol is None:
            self._chol = np.linalg.cholesky(self._cov)
        eps = self._rng.standard_normal((self._config.samples, self._n))
        return self._mean + eps @ self._chol.T

    def _stalled(self) -> bool:
        """Whether the exploration grows back now (:attr:`PIBBConfig.stall_updates`).

        True when the best mean cost of the history was reached a positive
        multiple of ``stall_updates`` updates ago. It reads only the history,
        so a resumed run draws from the covariance an uninterrupted one does.
        """
        stall = self._config.stall_updates
        costs = np.asarray(self._history.mean_cost, dtype=float)
        if stall is None or costs.size <= stall or np.isnan(costs).all():
            return False
        since = costs.size - 1 - int(np.nanargmin(costs))  # updates since the best mean (the first of equals)
        return since > 0 and since % stall == 0

    def _check_thetas(self, thetas: ArrayLike, update: int) -> np.ndarray:
        arr = np.asarray(thetas, dtype=float)
        if arr.ndim != 2 or arr.shape[1] != self._n or arr.shape[0] < 1:
            raise ValueError(ERR_THETAS.format(update=update, n=self._n, shape=arr.shape))
        if not np.isfinite(arr).all():
            raise ValueError(ERR_THETAS_FINITE.format(update=update))
        return arr

    def tell(self, thetas: ArrayLike, costs: ArrayLike, mean_cost: float | None = None) -> np.ndarray:
        """Update mean and covariance from evaluated samples.

        Parameters
        ----------
        thetas : array_like, shape (M, P)
            The samples (usually from :meth:`ask`).
        costs : array_like, shape (M,)
            Their finite costs.
        mean_cost : float, optional
            Cost of the UPDATED mean, if the caller knows it (e.g. computed with
            :func:`pibb_update` beforehand); counted as one rollout. Otherwise
            the history records NaN; :meth:`set_mean_cost` can fill it in.

        Returns
        -------
        numpy.ndarray, shape (P,)
            The new mean.

        Raises
        ------
        ValueError
            Wrong shapes or non-finite values (the message names the update).
        """
        update = self._updates + 1
        th = self._check_thetas(thetas, update)
        j = _check_costs(costs, th.shape[0], update)
        mc = math.nan
        if mean_cost is not None:
            mc = float(mean_cost)
            if not math.isfinite(mc):
                raise ValueError(ERR_MEAN_COST.format(update=update, value=mean_cost))
        cfg = self._config
        new_mean, new_cov, _, eig = pibb_update(
            self._mean, th, j, eliteness=cfg.eliteness, lambda_min=cfg.lambda_min, lambda_max=cfg.lambda_max
        )
        self._mean, self._cov, self._chol = new_mean, new_cov, None
        self._updates = update
        self._rollouts += th.shape[0] + (0 if mean_cost is None else 1)
        best = int(np.argmin(j))
        if j[best] < self._best_cost:
            self._best_cost, self._best_theta = float(j[best]), th[best].copy()
        if mc < self._best_cost:
            self._best_cost, self._best_theta = mc, new_mean.copy()
        h = self._history
        h.mean.append(new_mean.copy())
        h.eigenvalues.append(eig.copy())
        h.sample_costs.append(j.copy())
        h.mean_cost.append(mc)
        h.best_cost.append(self._best_cost)
        h.rollouts.append(self._rollouts)
        return new_mean.copy()

    def set_mean_cost(self, cost: float) -> None:
        """Record the cost of the current mean for the last update (one rollout)."""
        if self._updates == 0:
            raise RuntimeError(ERR_NO_UPDATE)
        c = float(cost)
        if not math.isfinite(c):
            raise ValueError(ERR_MEAN_COST.format(update=self._updates, value=cost))
        self._rollouts += 1
        if c < self._best_cost:
            self._best_cost, self._best_theta = c, self._mean.copy()
        h = self._history
        h.mean_cost[-1] = c
        h.best_cost[-1] = self._best_cost
        h.rollouts[-1] = self._rollouts

    def own_stop(self) -> str:
        """PI^BB has no stopping rule of its own (the driver's rules decide)."""
        return ""

    def snapshot(self) -> tuple:
        """The state before an update, for :meth:`restore` (the history by its length)."""
        return (self._mean, self._cov, self._chol, self._updates, self._rollouts, self._best_cost,
                self._best_theta, self._rng.bit_generator.state, len(self._history))

    def restore(self, snapshot: tuple) -> None:
        """Undo everything since :meth:`snapshot` (the update's random draws included)."""
        (self._mean, self._cov, self._chol, self._updates, self._rollouts, self._best_cost,
         self._best_theta, rng_state, length) = snapshot
        self._rng.bit_generator.state = rng_state
        self._history.truncate(length)

    # -------------------------------------------------------------- optimise
    def converged(self, *, tol: float = 0.0, converge_updates: int = 1) -> bool:
        """Whether the mean's cost was ``<= tol`` for the last ``converge_updates`` updates."""
        return trailing_below(self._history.mean_cost, tol) >= converge_updates

    def optimize(
        self,
        cost_fn: CostFunction,
        *,
        max_updates: int = 100,
        max_rollouts: int | None = None,
        converge_updates: int = 1,
        tol: float = 0.0,
        checkpoint: str | os.PathLike[str] | None = None,
        checkpoint_every: int = 5,
        progress: bool = True,
        callback: Callable[[PIBB], bool | None] | None = None,
        description: str = "PI^BB update",
        identity: str | None = None,
        callback_reason: str = "callback",
    ) -> PIBBResult:
        """Run PI^BB until converged or out of budget (:func:`pibb_tl.optim.drive`).

        Parameters
        ----------
        cost_fn : callable
            ``(M, P) -> (M,)`` finite costs: the optimiser's only view of the
            problem. Called once per update with the ``M`` samples and once
            with the updated mean, shape ``(1, P)``.
        max_updates, max_rollouts, converge_updates, tol
            The stopping rules (:class:`pibb_tl.optim.StopRules`): total
            updates and cost evaluations (counting restored ones) and the
            convergence test, ``converge_updates`` mean costs ``<= tol`` in a row.
        checkpoint : path, optional
            Checkpoint file (:mod:`pibb_tl.optim`). If it exists, the run
            resumes from it: settings and ``identity`` must match; a finished
            one (it records a stop) must have stopped under the same rules and
            is returned without a single evaluation. Written every
            ``checkpoint_every`` updates, at the end with the stop reason, and
            after an exception (``KeyboardInterrupt`` included) with the last
            completed update.
        checkpoint_every : int, default 5
        progress : bool, default True
            Show a tqdm bar on stderr (update, best cost, mean cost).
        callback : callable, optional
            ``callback(pibb)`` after every update; a true value stops. It
            should read only the optimiser's state, so that a resumed run
            stops where an uninterrupted one does: a resumed unfinished state
            is shown to it again before the first new update.
        description : str, default "PI^BB update"
            Label of the progress bar.
        identity : str, optional
            The run the checkpoint belongs to; a checkpoint with another (or
            none, when one is given) is refused.
        callback_reason : str, default "callback"
            The stop reason recorded when ``callback`` stops the run.

        Returns
        -------
        PIBBResult

        Raises
        ------
        ValueError
            Bad arguments, or ``cost_fn`` returning a wrong shape or non-finite
            costs (:class:`pibb_tl.optim.CostFunctionError`, naming the update).
        CheckpointError
            An unreadable checkpoint, or one of another run or other settings.
        """
        rules = StopRules(max_updates, max_rollouts, converge_updates, tol)
        _validate.integer(checkpoint_every, "checkpoint_every", minimum=1)
        ckpt = None if checkpoint is None else Path(checkpoint)
        resumed = ckpt is not None and (ckpt.exists() or ckpt.is_symlink())
        if resumed:
            self._resume(_checkpoint.read(ckpt), ckpt, identity, rules)
        self._identity = identity
        self._stop_rules = rules.to_dict()
        reason = drive(
            self, cost_fn, rules, save=None if ckpt is None else (lambda _: self.save(ckpt)),
            checkpoint_every=checkpoint_every, progress=progress, callback=callback,
            callback_reason=callback_reason, description=description, unit="upd", step="update",
            resumed=resumed,
        )
        return self.result(tol=rules.tol, converge_updates=rules.converge_updates, stop_reason=reason)

    def result(self, *, tol: float = 0.0, converge_updates: int = 1, stop_reason: str = "") -> PIBBResult:
        """The current state as a :class:`PIBBResult` (history copied)."""
        cost = self._history.mean_cost[-1] if len(self._history) else math.nan
        return PIBBResult(
            theta=self._mean.copy(),
            cost=float(cost),
            updates=self._updates,
            rollouts=self._rollouts,
            converged=self.converged(tol=tol, converge_updates=converge_updates),
            wall_time_s=self.wall_time_s,
            history=self._history.copy(),
            best_theta=self._best_theta.copy(),
            best_cost=self._best_cost,
            stop_reason=stop_reason or self.stop_reason,
        )

    # ------------------------------------------------------------ checkpoints
    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the full state to ``path`` atomically (:func:`pibb_tl.optim.write`)."""
        hp = self.hyperparameters()
        del hp["theta_init"]
        _checkpoint.write(path, _checkpoint.PIBBState(
            hyperparameters=hp, theta_init=self._theta_init, mean=self._mean, covariance=self._cov,
            rng_state=self._rng.bit_generator.state, updates=self._updates, rollouts=self._rollouts,
            wall_time_s=self.wall_time_s, best_theta=self._best_theta, best_cost=self._best_cost,
            history=self._history, stop_reason=self.stop_reason,
            stop_rules=self._stop_rules if self.stop_reason else None, identity=self._identity,
        ))

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> PIBB:
        """Restore a :class:`PIBB` written by :meth:`save`.

        Raises
        ------
        CheckpointError
            The file is unreadable, not a PI^BB checkpoint, of another format
            version, or damaged.
        """
        return cls._from_state(_checkpoint.read(path), Path(path))

    @classmethod
    def _from_state(cls, state: _checkpoint.PIBBState, path: Path) -> PIBB:
        hp = state.hyperparameters
        try:
            obj = cls(int(hp["n_params"]), theta_init=state.theta_init, config=PIBBConfig.from_mapping(hp),
                      seed=int(hp["seed"]))
            chol = np.linalg.cholesky(state.covariance)
        except (ValueError, TypeError, np.linalg.LinAlgError) as exc:
            raise CheckpointError(f"{path} is a damaged PI^BB checkpoint ({exc})", path) from None
        obj._mean, obj._cov, obj._chol = state.mean, state.covariance, chol
        obj._updates, obj._rollouts = state.updates, state.rollouts
        obj.wall_time_s = state.wall_time_s
        obj._rng.bit_generator.state = state.rng_state
        obj._best_theta, obj._best_cost = state.best_theta, state.best_cost
        obj._history = state.history
        obj.stop_reason, obj._stop_rules, obj._identity = state.stop_reason, state.stop_rules, state.identity
        return obj

    def _resume(self, state: _checkpoint.PIBBState, path: Path, identity: str | None, rules: StopRules) -> None:
        other = PIBB._from_state(state, path)
        _checkpoint.check_resumable(state, path, hyperparameters=self.hyperparameters(),
                                    found=other.hyperparameters(), identity=identity, rules=rules.to_dict())
        self.__dict__.update(other.__dict__)

    def __repr__(self) -> str:
        cfg = self._config
        return (
            f"PIBB(n_params={self._n}, samples={cfg.samples}, eliteness={cfg.eliteness}, "
            f"lambda_init={cfg.lambda_init}, lambda_min={cfg.lambda_min}, lambda_max={cfg.lambda_max}, "
            f"seed={self._seed}, updates={self._updates}, rollouts={self._rollouts})"
        )


def _check_costs(costs: ArrayLike, m: int, update: int) -> np.ndarray:
    arr = np.asarray(costs, dtype=float)
    if arr.shape != (m,):
        raise ValueError(ERR_COSTS_SHAPE.format(update=update, m=m, shape=arr.shape))
    bad = ~np.isfinite(arr)
    if bad.any():
        raise ValueError(ERR_COSTS_FINITE.format(update=update, rows=np.flatnonzero(bad).tolist()))
    return arr
