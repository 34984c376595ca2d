r"""The PI^BB update (SPEC section 6) and its settings, :class:`PIBBConfig`.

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

Pure functions: :class:`pibb_tl.optim.PIBB` holds the state they update.

References
----------
.. [1] Stulp, F., Sigaud, O. (2012). Path Integral Policy Improvement with
   Covariance Matrix Adaptation. ICML 2012.
.. [2] Stulp, F., Sigaud, O. (2013). Robot Skill Learning: From Reinforcement
   Learning to Evolution Strategies. Paladyn 4(1), 49-61.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from pibb_tl import validate as _validate

__all__ = ["PIBBConfig", "boundcovar", "pibb_weights", "pibb_update"]

ERR_LAMBDA_MAX = "lambda_max must be None or >= lambda_min ({lmin}); got {value!r}"
ERR_SIGMA_SHAPE = "Sigma must be a square 2-D matrix; got shape {shape}"
ERR_SIGMA_FINITE = "Sigma must be finite (no NaN or inf)"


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
    lmin = _validate.number(lambda_min, "lambda_min", positive=True)
    if lambda_max is None:
        return lmin, None
    lmax = _validate.number(lambda_max, "lambda_max", finite=False)  # inf: no upper bound
    if lmax < lmin:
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


# ------------------------------------------------------------- the settings
@dataclasses.dataclass(frozen=True)
class PIBBConfig:
    """PI^BB's hyperparameters: one frozen, validated object.

    A task (through :func:`pibb_tl.training.settings_for`), the command line
    and the reproduction all build it the same way,
    ``PIBBConfig.from_mapping(...)``, and hand it to ``PIBB(n, config=...)``.

    Attributes
    ----------
    lambda_init : float
        Initial covariance ``lambda_init * I`` (> 0).
    lambda_min : float
        Lower eigenvalue bound of the covariance (> 0).
    lambda_max : float or None
        Upper eigenvalue bound, ``>= lambda_min``; ``None`` = unbounded.
    samples : int
        Samples per update ``M`` (>= 1).
    eliteness : float
        ``h >= 0``, see :func:`pibb_weights`.
    stall_updates : int or None
        Exploration that grows again when the search stalls: once the mean's
        cost has not improved on its best for ``stall_updates`` updates (and
        again every ``stall_updates`` updates while that lasts), the next
        samples are drawn from ``lambda_init * I`` again
        (:meth:`pibb_tl.optim.PIBB.ask`). With ``lambda_min < lambda_init``
        the covariance update shrinks the exploration where the elite samples
        agree; this lets it grow back where they no longer find anything
        better. ``None`` (the paper's PI^BB): never.
    """

    lambda_init: float = 0.05
    lambda_min: float = 0.05
    lambda_max: float | None = None
    samples: int = 20
    eliteness: float = 10.0
    stall_updates: int | None = None

    def __post_init__(self) -> None:
        li = _validate.number(self.lambda_init, "lambda_init", positive=True)
        lmin, lmax = _check_lambdas(self.lambda_min, self.lambda_max)
        _validate.integer(self.samples, "samples", minimum=1)
        h = _validate.number(self.eliteness, "eliteness", minimum=0.0)
        stall = None if self.stall_updates is None else int(
            _validate.integer(self.stall_updates, "stall_updates", minimum=1))
        for name, value in (("lambda_init", li), ("lambda_min", lmin), ("lambda_max", lmax),
                            ("samples", int(self.samples)), ("eliteness", h), ("stall_updates", stall)):
            object.__setattr__(self, name, value)

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The hyperparameters' names, in order."""
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any] | Any) -> PIBBConfig:
        """The config from the keys of ``values`` that name a hyperparameter (others are ignored).

        ``values`` is a mapping (a task's ``[pibb]`` table) or an object with
        these attributes; missing ones keep their defaults.
        """
        if not isinstance(values, Mapping):
            values = {k: getattr(values, k) for k in cls.names() if hasattr(values, k)}
        return cls(**{k: values[k] for k in cls.names() if k in values})

    def to_dict(self) -> dict[str, Any]:
        """The hyperparameters by name (the keyword arguments of :class:`pibb_tl.optim.PIBB`)."""
        return dataclasses.asdict(self)
