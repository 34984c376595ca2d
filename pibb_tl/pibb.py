r"""PI^BB: policy improvement with black-box optimisation (SPEC section 6).

The paper's algorithm 1 (Stulp and Sigaud 2012, as adapted by Wang et al.):

.. math::

    \theta_m &\sim \mathcal N(\theta, \Sigma), \quad m = 1..M, \qquad
    J_m = \mathrm{cost}(\theta_m) \\
    P_m &= \frac{\exp(-h (J_m - J_{min}) / (J_{max} - J_{min}))}
                {\sum_l \exp(-h (J_l - J_{min}) / (J_{max} - J_{min}))}
          \quad (\text{uniform if } J_{max} = J_{min}) \\
    \Sigma' &= \mathrm{boundcovar}\Big(\sum_m P_m (\theta_m - \theta)(\theta_m - \theta)^T,
               \lambda_{min}, \lambda_{max}\Big) \quad (\text{old } \theta) \\
    \theta' &= \sum_m P_m \theta_m

The optimiser sees the problem only through a batch cost function
``(M, P) -> (M,)``. After each update the mean's cost is evaluated (one extra
rollout, counted) for the learning curve and the convergence test.

Checkpoints are ``.npz`` files (arrays plus one JSON string, no pickle) written
atomically; a run killed at any point resumes from the last checkpoint and,
with the same seed, ends exactly where an uninterrupted run ends.

References
----------
.. [1] Stulp, F., Sigaud, O. (2012). Path Integral Policy Improvement with
   Covariance Matrix Adaptation. ICML 2012.
.. [2] Stulp, F., Sigaud, O. (2013). Robot Skill Learning: From Reinforcement
   Learning to Evolution Strategies. Paladyn 4(1), 49-61.
"""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["PIBB", "PIBBHistory", "PIBBResult", "boundcovar", "pibb_weights", "pibb_update", "CostFunction"]

CostFunction = Callable[[np.ndarray], ArrayLike]

CHECKPOINT_FORMAT = "pibb-tl/pibb-checkpoint"
CHECKPOINT_VERSION = 1

ERR_N_PARAMS = "n_params must be a positive integer; got {value!r}"
ERR_POSITIVE = "{name} must be a positive finite number; got {value!r}"
ERR_NONNEGATIVE = "{name} must be a non-negative finite number; got {value!r}"
ERR_LAMBDA_MAX = "lambda_max must be None or >= lambda_min ({lmin}); got {value!r}"
ERR_SAMPLES = "samples must be a positive integer; got {value!r}"
ERR_SEED = "seed must be a non-negative integer or None; got {value!r}"
ERR_THETA_INIT = "theta_init must have shape ({n},) and be finite; got shape {shape}"
ERR_SIGMA_SHAPE = "Sigma must be a square 2-D matrix; got shape {shape}"
ERR_SIGMA_FINITE = "Sigma must be finite (no NaN or inf)"
ERR_THETAS = "thetas at update {update} must have shape (M, {n}) with finite entries; got shape {shape}"
ERR_THETAS_FINITE = "thetas at update {update} contain NaN or inf"
ERR_COSTS_SHAPE = "cost at update {update} must have shape ({m},), one cost per sample; got shape {shape}"
ERR_COSTS_FINITE = "cost at update {update} must be finite; got NaN or inf for samples {rows}"
ERR_MEAN_COST = "mean_cost at update {update} must be a finite number; got {value!r}"
ERR_COST_FN = "cost_fn returned {what} at {step} {update}: {detail}"
ERR_OPT_INT = "{name} must be an integer >= {low}; got {value!r}"
ERR_TOL = "tol must be a number (not NaN); got {value!r}"
ERR_NOT_CHECKPOINT = "{path} is not a PI^BB checkpoint (missing {key!r})"
ERR_CHECKPOINT_VERSION = "{path} has checkpoint version {found}; this pibb-tl reads version {expected}"
ERR_CHECKPOINT_MISMATCH = (
    "checkpoint {path} was written with {name}={found!r}, but this PIBB has {name}={expected!r}; "
    "use matching settings or delete the checkpoint to start afresh"
)
ERR_NO_UPDATE = "set_mean_cost needs a completed update (tell) first"


# ----------------------------------------------------------------- the maths
def _boundcovar_eig(
    sigma: np.ndarray, lambda_min: float, lambda_max: float | None
) -> tuple[np.ndarray, np.ndarray]:
    sym = 0.5 * (sigma + sigma.T)
    eigvals, eigvecs = np.linalg.eigh(sym)
    clipped = np.clip(eigvals, lambda_min, np.inf if lambda_max is None else lambda_max)
    out = (eigvecs * clipped) @ eigvecs.T
    return 0.5 * (out + out.T), clipped


def _check_lambdas(lambda_min: float, lambda_max: float | None) -> tuple[float, float | None]:
    lmin = float(lambda_min)
    if not math.isfinite(lmin) or lmin <= 0.0:
        raise ValueError(ERR_POSITIVE.format(name="lambda_min", value=lambda_min))
    if lambda_max is None:
        return lmin, None
    lmax = float(lambda_max)
    if math.isnan(lmax) or lmax < lmin:
        raise ValueError(ERR_LAMBDA_MAX.format(lmin=lmin, value=lambda_max))
    return lmin, lmax


def boundcovar(sigma: ArrayLike, lambda_min: float, lambda_max: float | None = None) -> np.ndarray:
    r"""Clip the eigenvalues of a covariance matrix to ``[lambda_min, lambda_max]``.

    The matrix is symmetrised, ``S = (Sigma + Sigma^T) / 2 = V diag(l) V^T``
    (``numpy.linalg.eigh``), and rebuilt as ``V diag(clip(l)) V^T``, symmetrised
    again against rounding. Eigenvectors are kept.

    Parameters
    ----------
    sigma : array_like, shape (P, P)
        Covariance estimate (parameter units squared).
    lambda_min : float
        Lower eigenvalue bound, > 0, so the result is positive definite.
    lambda_max : float, optional
        Upper bound, ``>= lambda_min``; ``None`` means no upper bound.

    Returns
    -------
    numpy.ndarray, shape (P, P)
        Symmetric positive-definite matrix with eigenvalues in the bounds.

    Raises
    ------
    ValueError
        Non-square or non-finite ``sigma``, or invalid bounds.
    """
    arr = np.asarray(sigma, dtype=float)
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1]:
        raise ValueError(ERR_SIGMA_SHAPE.format(shape=arr.shape))
    if not np.isfinite(arr).all():
        raise ValueError(ERR_SIGMA_FINITE)
    lmin, lmax = _check_lambdas(lambda_min, lambda_max)
    return _boundcovar_eig(arr, lmin, lmax)[0]


def pibb_weights(costs: ArrayLike, eliteness: float) -> np.ndarray:
    r"""Sample weights ``P_m = softmax(-h (J_m - J_min) / (J_max - J_min))``.

    Parameters
    ----------
    costs : array_like, shape (M,)
        Finite sample costs.
    eliteness : float
        ``h >= 0``; larger values concentrate the weight on the best samples.

    Returns
    -------
    numpy.ndarray, shape (M,)
        Non-negative weights summing to 1; uniform when all costs are equal.
    """
    j = np.asarray(costs, dtype=float)
    jmin, jmax = float(j.min()), float(j.max())
    if jmax == jmin:
        return np.full(j.shape, 1.0 / j.size)
    # The exponent lies in [-h, 0]: no overflow, and the best sample has e^0.
    e = np.exp(-float(eliteness) * (j - jmin) / (jmax - jmin))
    return e / e.sum()


def pibb_update(
    mean: ArrayLike,
    thetas: ArrayLike,
    costs: ArrayLike,
    *,
    eliteness: float = 10.0,
    lambda_min: float = 0.05,
    lambda_max: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One PI^BB update (pure function; no validation beyond shapes).

    Parameters
    ----------
    mean : array_like, shape (P,)
        Current (old) mean ``theta``.
    thetas : array_like, shape (M, P)
        Samples.
    costs : array_like, shape (M,)
        Their costs.
    eliteness, lambda_min, lambda_max
        As in :class:`PIBB`.

    Returns
    -------
    new_mean : numpy.ndarray, shape (P,)
    new_covariance : numpy.ndarray, shape (P, P)
        Bounded covariance, built around the OLD mean.
    weights : numpy.ndarray, shape (M,)
    eigenvalues : numpy.ndarray, shape (P,)
        Eigenvalues of ``new_covariance``, ascending.
    """
    th = np.asarray(thetas, dtype=float)
    mu = np.asarray(mean, dtype=float)
    w = pibb_weights(costs, eliteness)
    dev = th - mu
    cov = (dev * w[:, None]).T @ dev
    new_cov, eig = _boundcovar_eig(cov, lambda_min, lambda_max)
    return w @ th, new_cov, w, eig


def evaluate_costs(cost_fn: CostFunction, thetas: np.ndarray, update: int, *, step: str = "update") -> np.ndarray:
    """``cost_fn(thetas)`` as a float array, or a ValueError naming the ``step`` and ``update``.

    Shared by PI^BB and the CMA-ES baseline: a cost function that returns the
    wrong shape or NaN/inf is reported where it happened, not deep in numpy.
    """
    out = cost_fn(thetas)
    try:
        arr = np.asarray(out, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(ERR_COST_FN.format(what=type(out).__name__, step=step, update=update, detail=exc)) from None
    m, n = thetas.shape
    if arr.shape != (m,):
        raise ValueError(ERR_COST_FN.format(
            what=f"shape {arr.shape}", step=step, update=update,
            detail=f"expected ({m},), one cost per row of the ({m}, {n}) input"))
    bad = ~np.isfinite(arr)
    if bad.any():
        raise ValueError(ERR_COST_FN.format(
            what="non-finite costs", step=step, update=update,
            detail=f"NaN or inf for rows {np.flatnonzero(bad).tolist()}"))
    return arr


# ------------------------------------------------------------- data classes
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


@dataclass
class PIBBResult:
    """Outcome of :meth:`PIBB.optimize` (and of ``optimize_cmaes``).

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
        or an optimiser-specific reason.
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


def _is_int(value: object) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def _check_costs(costs: ArrayLike, m: int, update: int) -> np.ndarray:
    arr = np.asarray(costs, dtype=float)
    if arr.shape != (m,):
        raise ValueError(ERR_COSTS_SHAPE.format(update=update, m=m, shape=arr.shape))
    bad = ~np.isfinite(arr)
    if bad.any():
        raise ValueError(ERR_COSTS_FINITE.format(update=update, rows=np.flatnonzero(bad).tolist()))
    return arr


def _trailing_below(values: list[float], tol: float) -> int:
    count = 0
    for v in reversed(values):
        if not v <= tol:  # NaN (unevaluated) breaks the streak
            break
        count += 1
    return count


# ------------------------------------------------------------------ the PIBB
class PIBB:
    r"""PI^BB optimiser with ask/tell interface, budget, convergence and checkpoints.

    Parameters
    ----------
    n_params : int
        Length ``P`` of the parameter vector.
    theta_init : array_like, shape (P,), optional
        Initial mean; default zeros.
    lambda_init : float, default 0.05
        Initial covariance ``lambda_init * I``.
    lambda_min : float, default 0.05
        Lower eigenvalue bound of the covariance (``> 0``).
    lambda_max : float, optional
        Upper eigenvalue bound; ``None`` = unbounded.
    samples : int, default 20
        Samples per update ``M``.
    eliteness : float, default 10
        ``h``, see :func:`pibb_weights`.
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
        lambda_init: float = 0.05,
        lambda_min: float = 0.05,
        lambda_max: float | None = None,
        samples: int = 20,
        eliteness: float = 10.0,
        seed: int | None = 0,
    ) -> None:
        if not _is_int(n_params) or n_params < 1:
            raise ValueError(ERR_N_PARAMS.format(value=n_params))
        self._n = int(n_params)
        if theta_init is None:
            init = np.zeros(self._n)
        else:
            init = np.asarray(theta_init, dtype=float)
            if init.shape != (self._n,) or not np.isfinite(init).all():
                raise ValueError(ERR_THETA_INIT.format(n=self._n, shape=np.shape(theta_init)))
            init = init.copy()
        li = float(lambda_init)
        if not math.isfinite(li) or li <= 0.0:
            raise ValueError(ERR_POSITIVE.format(name="lambda_init", value=lambda_init))
        self._lambda_min, self._lambda_max = _check_lambdas(lambda_min, lambda_max)
        if not _is_int(samples) or samples < 1:
            raise ValueError(ERR_SAMPLES.format(value=samples))
        h = float(eliteness)
        if not math.isfinite(h) or h < 0.0:
            raise ValueError(ERR_NONNEGATIVE.format(name="eliteness", value=eliteness))
        if seed is None:
            seed = int(np.random.SeedSequence().entropy)
        elif not _is_int(seed) or seed < 0:
            raise ValueError(ERR_SEED.format(value=seed))

        self._theta_init = init
        self._lambda_init = li
        self._samples = int(samples)
        self._eliteness = h
        self._seed = int(seed)
        self._rng = np.random.Generator(np.random.PCG64(self._seed))
        self._mean = init.copy()
        self._cov = li * np.eye(self._n)
        self._chol: np.ndarray | None = None
        self._updates = 0
        self._rollouts = 0
        self._wall_time_s = 0.0
        self._best_cost = math.inf
        self._best_theta = init.copy()
        self._history = PIBBHistory()

    # ------------------------------------------------------------ properties
    @property
    def n_params(self) -> int:
        return self._n

    @property
    def mean(self) -> np.ndarray:
        """Current mean ``theta``, shape ``(P,)`` (copy)."""
        return self._mean.copy()

    @property
    def covariance(self) -> np.ndarray:
        """Current covariance ``Sigma``, shape ``(P, P)`` (copy)."""
        return self._cov.copy()

    @property
    def samples(self) -> int:
        return self._samples

    @property
    def eliteness(self) -> float:
        return self._eliteness

    @property
    def lambda_init(self) -> float:
        return self._lambda_init

    @property
    def lambda_min(self) -> float:
        return self._lambda_min

    @property
    def lambda_max(self) -> float | None:
        return self._lambda_max

    @property
    def theta_init(self) -> np.ndarray:
        return self._theta_init.copy()

    @property
    def seed(self) -> int:
        return self._seed

    @property
    def updates(self) -> int:
        """Completed updates."""
        return self._updates

    @property
    def rollouts(self) -> int:
        """Cost evaluations so far (samples and mean evaluations)."""
        return self._rollouts

    @property
    def best_cost(self) -> float:
        return self._best_cost

    @property
    def best_theta(self) -> np.ndarray:
        return self._best_theta.copy()

    @property
    def history(self) -> PIBBHistory:
        """The per-update history (live object; do not modify)."""
        return self._history

    @property
    def wall_time_s(self) -> float:
        return self._wall_time_s

    def hyperparameters(self) -> dict[str, object]:
        """Constructor arguments (``theta_init`` as a list)."""
        return {
            "n_params": self._n,
            "theta_init": self._theta_init.tolist(),
            "lambda_init": self._lambda_init,
            "lambda_min": self._lambda_min,
            "lambda_max": self._lambda_max,
            "samples": self._samples,
            "eliteness": self._eliteness,
            "seed": self._seed,
        }

    # --------------------------------------------------------------- ask/tell
    def ask(self) -> np.ndarray:
        """Draw ``M`` samples ``theta_m ~ N(theta, Sigma)``.

        Returns
        -------
        numpy.ndarray, shape (M, P)
        """
        if self._chol is None:
            self._chol = np.linalg.cholesky(self._cov)
        eps = self._rng.standard_normal((self._samples, self._n))
        return self._mean + eps @ self._chol.T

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
        new_mean, new_cov, _, eig = pibb_update(
            self._mean, th, j, eliteness=self._eliteness, lambda_min=self._lambda_min, lambda_max=self._lambda_max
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

    # -------------------------------------------------------------- optimise
    def converged(self, *, tol: float = 0.0, converge_updates: int = 1) -> bool:
        """Whether the mean's cost was ``<= tol`` for the last ``converge_updates`` updates."""
        return _trailing_below(self._history.mean_cost, tol) >= converge_updates

    def _evaluate(self, cost_fn: CostFunction, thetas: np.ndarray, update: int) -> np.ndarray:
        return evaluate_costs(cost_fn, thetas, update)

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
    ) -> PIBBResult:
        """Run PI^BB until converged or out of budget.

        Parameters
        ----------
        cost_fn : callable
            ``(M, P) -> (M,)`` finite costs: the optimiser's only view of the
            problem. Called once per update with the ``M`` samples and once
            with the updated mean, shape ``(1, P)``.
        max_updates : int, default 100
            Total updates, counting those restored from a checkpoint.
        max_rollouts : int, optional
            Total cost evaluations; an update (``M + 1`` evaluations) is only
            started if it fits.
        converge_updates : int, default 1
            Consecutive updates whose mean cost is ``<= tol`` needed to stop.
        tol : float, default 0.0
            Convergence threshold on the mean's cost.
        checkpoint : path, optional
            Checkpoint file. If it exists, the run resumes from it (its
            settings must match this optimiser's). It is written every
            ``checkpoint_every`` updates, at the end, and, if ``cost_fn`` or
            ``callback`` raises (``KeyboardInterrupt`` included), with the
            last completed update before the exception propagates.
        checkpoint_every : int, default 5
        progress : bool, default True
            Show a tqdm bar on stderr (update, best cost, mean cost).
        callback : callable, optional
            ``callback(pibb)`` after every update; returning ``True`` stops.
        description : str, default "PI^BB update"
            Label of the progress bar.

        Returns
        -------
        PIBBResult

        Raises
        ------
        ValueError
            Bad arguments, a mismatching checkpoint, or ``cost_fn`` returning
            a wrong shape or non-finite costs (the message names the update).
        """
        for name, value, low in (
            ("max_updates", max_updates, 0),
            ("converge_updates", converge_updates, 1),
            ("checkpoint_every", checkpoint_every, 1),
        ):
            if not _is_int(value) or value < low:
                raise ValueError(ERR_OPT_INT.format(name=name, low=low, value=value))
        if max_rollouts is not None and (not _is_int(max_rollouts) or max_rollouts < 0):
            raise ValueError(ERR_OPT_INT.format(name="max_rollouts", low=0, value=max_rollouts))
        tol_f = float(tol)
        if math.isnan(tol_f):
            raise ValueError(ERR_TOL.format(value=tol))

        ckpt = None if checkpoint is None else Path(checkpoint)
        if ckpt is not None and ckpt.exists():
            self._restore(PIBB.load(ckpt), ckpt)

        from tqdm import tqdm  # not tqdm.auto: it imports asyncio (~50 ms)

        bar = tqdm(
            total=max_updates,
            initial=min(self._updates, max_updates),
            desc=description,
            unit="upd",
            file=sys.stderr,
            disable=not progress,
            dynamic_ncols=True,
        )
        t_start = time.perf_counter()
        wall_before = self._wall_time_s
        reason = ""
        rollback_state: dict | None = None
        try:
            while True:
                if self.converged(tol=tol_f, converge_updates=converge_updates):
                    reason = "converged"
                    break
                if self._updates >= max_updates:
                    reason = "max_updates"
                    break
                if max_rollouts is not None and self._rollouts + self._samples + 1 > max_rollouts:
                    reason = "max_rollouts"
                    break
                update = self._updates + 1
                rollback_state = self._rng.bit_generator.state
                thetas = self.ask()
                costs = self._evaluate(cost_fn, thetas, update)
                # The new mean alone (tell() does the full update with the
                # covariance); the same expression as in pibb_update, so equal.
                new_mean = pibb_weights(costs, self._eliteness) @ thetas
                mean_cost = float(self._evaluate(cost_fn, new_mean[None, :], update)[0])
                self.tell(thetas, costs, mean_cost=mean_cost)
                rollback_state = None
                self._wall_time_s = wall_before + (time.perf_counter() - t_start)
                bar.update(1)
                bar.set_postfix(best=f"{self._best_cost:.4g}", mean=f"{mean_cost:.4g}", refresh=False)
                if ckpt is not None and self._updates % checkpoint_every == 0:
                    self.save(ckpt)
                if callback is not None and callback(self):
                    reason = "callback"
                    break
        except BaseException:
            # Undo the half-done update's random draws, so the saved state is
            # exactly the last completed update and a resume replays it.
            if rollback_state is not None:
                self._rng.bit_generator.state = rollback_state
            self._wall_time_s = wall_before + (time.perf_counter() - t_start)
            if ckpt is not None:
                self.save(ckpt)
            raise
        finally:
            bar.close()
        self._wall_time_s = wall_before + (time.perf_counter() - t_start)
        if ckpt is not None:
            self.save(ckpt)
        return self.result(tol=tol_f, converge_updates=converge_updates, stop_reason=reason)

    def result(self, *, tol: float = 0.0, converge_updates: int = 1, stop_reason: str = "") -> PIBBResult:
        """The current state as a :class:`PIBBResult` (history copied)."""
        cost = self._history.mean_cost[-1] if len(self._history) else math.nan
        return PIBBResult(
            theta=self._mean.copy(),
            cost=float(cost),
            updates=self._updates,
            rollouts=self._rollouts,
            converged=self.converged(tol=tol, converge_updates=converge_updates),
            wall_time_s=self._wall_time_s,
            history=self._history.copy(),
            best_theta=self._best_theta.copy(),
            best_cost=self._best_cost,
            stop_reason=stop_reason,
        )

    # ------------------------------------------------------------ checkpoints
    def save(self, path: str | os.PathLike[str]) -> None:
        """Write the full state to ``path`` atomically (``.npz``, no pickle).

        Holds mean, covariance, the RNG ``bit_generator`` state, update and
        rollout counts, best-so-far, history and hyper-parameters. The file is
        written to a temporary file in the same directory and moved into place
        with ``os.replace``, so a crash never leaves a truncated checkpoint.
        """
        target = Path(path)
        h = self._history
        counts = np.array([c.size for c in h.sample_costs], dtype=np.int64)
        flat_costs = np.concatenate(h.sample_costs) if h.sample_costs else np.zeros(0)
        meta = {
            "format": CHECKPOINT_FORMAT,
            "version": CHECKPOINT_VERSION,
            "hyperparameters": {k: v for k, v in self.hyperparameters().items() if k != "theta_init"},
            "updates": self._updates,
            "rollouts": self._rollouts,
            "wall_time_s": self._wall_time_s,
            "rng_state": self._rng.bit_generator.state,
        }
        arrays = {
            "meta": np.array(json.dumps(meta)),
            "theta_init": self._theta_init,
            "mean": self._mean,
            "covariance": self._cov,
            "best_theta": self._best_theta,
            "best_cost": np.array(self._best_cost),
            "history_mean": np.array(h.mean).reshape(len(h), self._n),
            "history_eigenvalues": np.array(h.eigenvalues).reshape(len(h), self._n),
            "history_sample_costs": flat_costs,
            "history_sample_counts": counts,
            "history_mean_cost": np.array(h.mean_cost, dtype=float),
            "history_best_cost": np.array(h.best_cost, dtype=float),
            "history_rollouts": np.array(h.rollouts, dtype=np.int64),
        }
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                np.savez(fh, **arrays)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, target)
        except BaseException:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
            raise

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> PIBB:
        """Restore a :class:`PIBB` written by :meth:`save`.

        Raises
        ------
        ValueError
            The file is not a PI^BB checkpoint or has another format version.
        """
        with np.load(path, allow_pickle=False) as data:
            if "meta" not in data.files:
                raise ValueError(ERR_NOT_CHECKPOINT.format(path=path, key="meta"))
            meta = json.loads(str(data["meta"]))
            if meta.get("format") != CHECKPOINT_FORMAT:
                raise ValueError(ERR_NOT_CHECKPOINT.format(path=path, key="format"))
            if meta.get("version") != CHECKPOINT_VERSION:
                raise ValueError(
                    ERR_CHECKPOINT_VERSION.format(path=path, found=meta.get("version"), expected=CHECKPOINT_VERSION)
                )
            arrays = {k: data[k] for k in data.files if k != "meta"}
        hp = meta["hyperparameters"]
        obj = cls(
            int(hp["n_params"]),
            theta_init=arrays["theta_init"],
            lambda_init=hp["lambda_init"],
            lambda_min=hp["lambda_min"],
            lambda_max=hp["lambda_max"],
            samples=int(hp["samples"]),
            eliteness=hp["eliteness"],
            seed=int(hp["seed"]),
        )
        obj._mean = arrays["mean"].astype(float)
        obj._cov = arrays["covariance"].astype(float)
        obj._chol = None
        obj._updates = int(meta["updates"])
        obj._rollouts = int(meta["rollouts"])
        obj._wall_time_s = float(meta["wall_time_s"])
        obj._rng.bit_generator.state = meta["rng_state"]
        obj._best_theta = arrays["best_theta"].astype(float)
        obj._best_cost = float(arrays["best_cost"])
        splits = np.cumsum(arrays["history_sample_counts"])[:-1]
        obj._history = PIBBHistory(
            mean=list(arrays["history_mean"]),
            eigenvalues=list(arrays["history_eigenvalues"]),
            sample_costs=list(np.split(arrays["history_sample_costs"], splits)) if arrays["history_sample_counts"].size else [],
            mean_cost=[float(v) for v in arrays["history_mean_cost"]],
            best_cost=[float(v) for v in arrays["history_best_cost"]],
            rollouts=[int(v) for v in arrays["history_rollouts"]],
        )
        return obj

    def _restore(self, other: PIBB, path: Path) -> None:
        mine, theirs = self.hyperparameters(), other.hyperparameters()
        for name in ("n_params", "samples", "eliteness", "lambda_init", "lambda_min", "lambda_max", "seed", "theta_init"):
            if mine[name] != theirs[name]:
                raise ValueError(
                    ERR_CHECKPOINT_MISMATCH.format(path=path, name=name, found=theirs[name], expected=mine[name])
                )
        self.__dict__.update(other.__dict__)

    def __repr__(self) -> str:
        return (
            f"PIBB(n_params={self._n}, samples={self._samples}, eliteness={self._eliteness}, "
            f"lambda_init={self._lambda_init}, lambda_min={self._lambda_min}, lambda_max={self._lambda_max}, "
            f"seed={self._seed}, updates={self._updates}, rollouts={self._rollouts})"
        )
