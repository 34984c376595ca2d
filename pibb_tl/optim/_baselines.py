r"""Baselines: the conventional cost (Stulp 2012) and CMA-ES (pycma), SPEC section 7.

``conventional_cost`` is the hand-designed cost the paper compares the wTLTL
cost with (paper eq. 7):

.. math::

    \bar J = -c_1 J_O + c_2 J_G, \qquad
    J_O = \sum_t \sum_i \min(0, d_{O_i}(t))\, \Delta t, \qquad
    J_G = \sum_j \min_t \max(0, d_{G_j}(t))

with ``d`` the signed distance to a region's surface (negative inside): the
obstacle term integrates penetration depth over time (``J_O <= 0``), the
target term adds each target's closest approach (0 once it is entered). It
knows nothing of the order in which targets are visited.

``optimize_cmaes`` runs CMA-ES (Hansen 2001) from the optional ``cma``
package on the same batch cost function as :class:`pibb_tl.optim.PIBB` and
returns the same :class:`pibb_tl.optim.PIBBResult`. pycma receives
``seed + 1`` (it reads 0 as "use the clock"), and its draws come from a
private copy of numpy's global RNG (:class:`_IsolatedGlobalRNG`), so the
caller's ``np.random`` state is neither used nor changed. The result's
``history.eigenvalues`` are those of ``sigma^2 C``; its ``stop_reason`` is
``"converged"``, ``"max_updates"``, ``"max_rollouts"``, ``"callback"``, or
``"cma:<criteria>"`` when pycma stops by itself.

References
----------
.. [1] Stulp, F., Buchli, J., Ellmer, A., Mistry, M., Theodorou, E., Schaal, S.
   (2012). Model-free reinforcement learning of impedance control in
   stochastic environments. IEEE Trans. Autonomous Mental Development 4(4).
.. [2] Hansen, N., Ostermeier, A. (2001). Completely derandomized
   self-adaptation in evolution strategies. Evolutionary Computation 9(2).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, Callable, Iterable, Protocol

import numpy as np
from numpy.typing import ArrayLike

from pibb_tl import validate as _validate
from pibb_tl.optim._driver import PIBBHistory, PIBBResult, StopRules, drive

__all__ = ["conventional_cost", "optimize_cmaes", "SignedDistance"]

ERR_Y_SHAPE = "Y must have shape (T, D) or (M, T, D) with finite entries; got shape {shape}"
ERR_Y_FINITE = "Y must be finite (no NaN or inf)"
ERR_SD_SHAPE = "{kind} {index}: signed_distance returned shape {shape} for points of shape {points}; expected {expected}"
ERR_NO_CMA = "optimize_cmaes needs the optional dependency pycma: pip install pibb-tl[cmaes]"
ERR_X0 = "theta_init must have shape ({n},) and be finite; got shape {shape}"

# pycma treats seed 0 (and None) as "seed from the clock"; shift ours by one.
_CMA_SEED_OFFSET = 1


class SignedDistance(Protocol):
    """Anything with ``signed_distance(P)``: ``(..., D) -> (...)``, negative inside."""

    def signed_distance(self, P: np.ndarray) -> np.ndarray: ...


def _regions(regions: Iterable[SignedDistance] | Mapping[str, SignedDistance]) -> list[SignedDistance]:
    return list(regions.values()) if isinstance(regions, Mapping) else list(regions)


def _signed(region: SignedDistance, Y: np.ndarray, kind: str, index: int) -> np.ndarray:
    sd = np.asarray(region.signed_distance(Y), dtype=float)
    if sd.shape != Y.shape[:-1]:
        raise ValueError(
            ERR_SD_SHAPE.format(kind=kind, index=index, shape=sd.shape, points=Y.shape, expected=Y.shape[:-1])
        )
    return sd


def conventional_cost(
    Y: ArrayLike,
    obstacles: Iterable[SignedDistance] | Mapping[str, SignedDistance],
    targets: Iterable[SignedDistance] | Mapping[str, SignedDistance],
    dt: float,
    c1: float = 0.6,
    c2: float = 0.5,
) -> float | np.ndarray:
    r"""Conventional obstacle/target cost ``Jbar = -c1 J_O + c2 J_G`` (paper eq. 7).

    Parameters
    ----------
    Y : array_like, shape (T, D) or (M, T, D)
        Trajectories (metres).
    obstacles : sequence (or mapping) of regions
        Objects with ``signed_distance(P)``, negative inside.
    targets : sequence (or mapping) of regions
        Regions to visit, same protocol.
    dt : float
        Sampling period in seconds (weights the penetration integral).
    c1, c2 : float
        Weights of the obstacle and target terms (paper: 0.6, 0.5).

    Returns
    -------
    float or numpy.ndarray, shape (M,)
        Non-negative for non-negative ``c1, c2``; 0 iff no obstacle is
        penetrated and every target is reached. Units: metres times seconds
        (obstacle term) plus metres (target term).

    Raises
    ------
    ValueError
        Bad ``Y`` or ``dt``, or a region returning the wrong shape.
    """
    arr = np.asarray(Y, dtype=float)
    if arr.ndim not in (2, 3):
        raise ValueError(ERR_Y_SHAPE.format(shape=arr.shape))
    if not np.isfinite(arr).all():
        raise ValueError(ERR_Y_FINITE)
    dt_f = _validate.number(dt, "dt", positive=True)
    single = arr.ndim == 2
    batch = arr[None] if single else arr
    j_o = np.zeros(batch.shape[0])
    for i, obstacle in enumerate(_regions(obstacles)):
        j_o += np.minimum(0.0, _signed(obstacle, batch, "obstacle", i)).sum(axis=1) * dt_f
    j_g = np.zeros(batch.shape[0])
    for i, target in enumerate(_regions(targets)):
        j_g += np.maximum(0.0, _signed(target, batch, "target", i)).min(axis=1)
    cost = -float(c1) * j_o + float(c2) * j_g
    return float(cost[0]) if single else cost


class _IsolatedGlobalRNG:
    """Run pycma on its own copy of numpy's legacy global RNG.

    pycma draws from ``np.random`` (the global state). Swapping its state in
    and out around every pycma call keeps runs reproducible even when the
    cost function uses ``np.random`` too, and leaves the caller's global
    state untouched.
    """

    def __init__(self) -> None:
        self._state: Any = np.random.get_state()
        self._outer: Any = None

    def __enter__(self) -> None:
        self._outer = np.random.get_state()
        np.random.set_state(self._state)

    def __exit__(self, *exc: object) -> None:
        self._state = np.random.get_state()
        np.random.set_state(self._outer)



def optimize_cmaes(
    cost_fn: Callable[[np.ndarray], ArrayLike],
    n_params: int,
    *,
    theta_init: ArrayLike | None = None,
    sigma0: float = math.sqrt(0.05),
    popsize: int = 20,
    max_updates: int = 100,
    max_rollouts: int | None = None,
    seed: int = 0,
    tol: float = 0.0,
    converge_updates: int = 1,
    progress: bool = True,
    callback: Callable[[PIBBHistory], bool | None] | None = None,
    options: Mapping[str, Any] | None = None,
) -> PIBBResult:
    r"""Minimise a batch cost with CMA-ES (pycma), PI^BB-compatible interface.

    Parameters
    ----------
    cost_fn : callable
        ``(M, P) -> (M,)`` finite costs. Called once per generation with the
        ``popsize`` samples and once with the distribution mean ``(1, P)``
        (for the learning curve and the convergence test, as in PI^BB).
    n_params : int
        Length ``P`` of ``theta``.
    theta_init : array_like, shape (P,), optional
        Initial mean; default zeros.
    sigma0 : float, default sqrt(0.05)
        Initial step size; ``sigma0**2 * I`` is PI^BB's initial covariance
        ``lambda_init * I`` with ``lambda_init = 0.05``.
    popsize : int, default 20
        Samples per generation (PI^BB's ``M``).
    max_updates, max_rollouts, tol, converge_updates
        The budgets and the convergence test of :meth:`pibb_tl.optim.PIBB.optimize`,
        in generations (of ``popsize + 1`` cost evaluations each).
    seed : int, default 0
        Seed (the module docstring says how pycma gets it).
    progress : bool, default True
        tqdm bar on stderr (generation, best cost, mean cost).
    callback : callable, optional
        ``callback(history)`` after every generation; ``True`` stops.
    options : mapping, optional
        Extra pycma options (e.g. ``{"tolfun": 0}``); ours take precedence for
        ``popsize``, ``seed`` and verbosity.

    Returns
    -------
    PIBBResult
        As PI^BB's (the module docstring has CMA-ES's stop reasons).

    Raises
    ------
    ImportError
        pycma is not installed (``pip install pibb-tl[cmaes]``).
    ValueError
        Bad arguments, or ``cost_fn`` returning a wrong shape or non-finite
        costs (the message names the generation).
    """
    try:
        import cma
    except ImportError as exc:
        raise ImportError(ERR_NO_CMA) from exc
    s0, tol_f, x0 = _checked_arguments(n_params, popsize, max_updates, max_rollouts, converge_updates, seed,
                                       sigma0, tol, theta_init)
    rules = StopRules(max_updates, max_rollouts, converge_updates, tol_f)
    opts: dict[str, Any] = dict(options or {})
    opts.update(
        popsize=int(popsize), seed=int(seed) + _CMA_SEED_OFFSET, verbose=-9, verb_disp=0, verb_log=0
    )
    opt = _CMAESAskTell(cma, x0, s0, opts)
    reason = drive(
        opt, cost_fn, rules, progress=progress,
        callback=None if callback is None else (lambda o: callback(o.history)),
        description="CMA-ES generation", unit="gen", step="generation",
    )
    return _result(opt, rules, reason)


def _result(opt: _CMAESAskTell, rules: StopRules, reason: str) -> PIBBResult:
    """What a finished CMA-ES run returns: its mean, its figures and its history."""
    history = opt.history
    return PIBBResult(
        theta=opt.mean,
        cost=history.mean_cost[-1] if history.mean_cost else math.nan,
        updates=opt.updates,
        rollouts=opt.rollouts,
        converged=rules.converged(history),
        wall_time_s=opt.wall_time_s,
        history=history,
        best_theta=opt.best_theta,
        best_cost=opt.best_cost,
        stop_reason=reason,
    )


def _checked_arguments(n_params: int, popsize: int, max_updates: int, max_rollouts: int | None,
                       converge_updates: int, seed: int, sigma0: float, tol: float,
                       theta_init: ArrayLike | None) -> tuple[float, float, np.ndarray]:
    """:func:`optimize_cmaes`'s arguments checked: the step size, the tolerance and the initial mean."""
    for name, value, low in (("n_params", n_params, 1), ("popsize", popsize, 2), ("max_updates", max_updates, 0),
                             ("converge_updates", converge_updates, 1), ("seed", seed, 0)):
        _validate.integer(value, name, minimum=low)
    if max_rollouts is not None:
        _validate.integer(max_rollouts, "max_rollouts", minimum=0)
    s0 = _validate.number(sigma0, "sigma0", positive=True)
    tol_f = _validate.number(tol, "tol", finite=False)
    x0 = np.zeros(n_params) if theta_init is None else np.asarray(theta_init, dtype=float)
    if x0.shape != (n_params,) or not np.isfinite(x0).all():
        raise ValueError(ERR_X0.format(n=n_params, shape=np.shape(theta_init)))
    return s0, tol_f, x0


class _CMAESAskTell:
    """pycma's ``CMAEvolutionStrategy`` as the driver's ask/tell adapter (:class:`pibb_tl.optim.AskTell`).

    Every pycma call runs on its private copy of numpy's global RNG
    (:class:`_IsolatedGlobalRNG`). No checkpoints, so no snapshot.
    """

    def __init__(self, cma: Any, x0: np.ndarray, sigma0: float, opts: dict[str, Any]) -> None:
        self._rng = _IsolatedGlobalRNG()
        with self._rng:
            self._es = cma.CMAEvolutionStrategy(x0.copy(), sigma0, opts)
        self.samples = int(opts["popsize"])
        self.updates = 0
        self.rollouts = 0
        self.best_cost = math.inf
        self.best_theta = x0.copy()
        self.mean = x0.copy()
        self.history = PIBBHistory()
        self.wall_time_s = 0.0
        self.stop_reason = ""

    def ask(self) -> np.ndarray:
        with self._rng:
            return np.array(self._es.ask(), dtype=float)

    def tell(self, thetas: np.ndarray, costs: np.ndarray) -> np.ndarray:
        es = self._es
        with self._rng:
            es.tell(list(thetas), costs.tolist())
        self.mean = np.array(es.mean, dtype=float)
        self.updates += 1
        self.rollouts += thetas.shape[0]
        i = int(np.argmin(costs))
        if costs[i] < self.best_cost:
            self.best_cost, self.best_theta = float(costs[i]), thetas[i].copy()
        h = self.history
        h.mean.append(self.mean.copy())
        h.eigenvalues.append(es.sigma**2 * np.linalg.eigvalsh(np.asarray(es.sm.covariance_matrix)))
        h.sample_costs.append(costs)
        h.mean_cost.append(math.nan)
        h.best_cost.append(self.best_cost)
        h.rollouts.append(self.rollouts)
        return self.mean.copy()

    def set_mean_cost(self, cost: float) -> None:
        self.rollouts += 1
        if cost < self.best_cost:
            self.best_cost, self.best_theta = cost, self.mean.copy()
        h = self.history
        h.mean_cost[-1], h.best_cost[-1], h.rollouts[-1] = cost, self.best_cost, self.rollouts

    def own_stop(self) -> str:
        with self._rng:
            stop = self._es.stop()
        return "cma:" + ",".join(sorted(stop)) if stop else ""

    def snapshot(self) -> None:
        raise NotImplementedError("optimize_cmaes writes no checkpoints")

    def restore(self, snapshot: None) -> None:
        raise NotImplementedError("optimize_cmaes writes no checkpoints")
