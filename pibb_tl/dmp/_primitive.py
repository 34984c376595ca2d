r"""Discrete dynamic movement primitives (DMPs), SPEC section 1.

A DMP is a critically damped spring-damper pulled from a start ``y0`` to a goal
``g`` and shaped by a learnable forcing term (Ijspeert et al. 2013, eq. 2.1-2.3;
paper eq. 1-3). Per dimension, with a phase ``s`` shared by all dimensions:

.. math::

    \tau \dot z &= \alpha_z (\beta_z (g - y) - z) + f(s) \\
    \tau \dot y &= z \\
    \tau \dot s &= -\alpha_s s, \qquad s(0) = 1 \\
    f(s) &= a \sum_i \theta_i \frac{\psi_i(s)\, s}{\sum_l \psi_l(s)}, \qquad
    \psi_i(s) = \exp\!\Big(-\frac{(s - c_i)^2}{2 \sigma_i}\Big)

where ``a`` is the forcing scale of the dimension: ``g - y0`` (the paper), a
user amplitude, or 1. Time is in seconds, positions in the units of ``start``
and ``goal`` (metres for the paper's cases).

**The length parameterization** (``scaling="length"``, the default of a task;
SPEC section 1, revision 2). The paper's ``a = g - y0`` gives ``theta`` no unit
(a unit weight moves the path by ``|g - y0|`` times a number that also differs
between early and late basis functions) and makes a dimension with
``start == goal`` immobile. With ``scaling="length"`` the forcing of basis
function ``i`` is instead divided by the peak of its own position response,

.. math::

    f(s) = \sum_i \frac{\theta_i}{p_i} \frac{\psi_i(s)\, s}{\sum_l \psi_l(s)},
    \qquad p_i = \max_t |y_i(t)|,

where ``y_i`` is the displacement that a unit, unscaled weight on basis
function ``i`` causes. So **theta_i = 1 moves the path by exactly one length
unit (1 m) at the peak of basis function i's displacement**, for every basis
function, every dimension, every start and goal. The response no longer
depends on ``g - y0``, so the same ``theta`` re-targets to a new start or goal
as the same displacement added to the new unforced (theta = 0) path, which is
still the closed-form critically damped spring.

For a fixed start and goal the system is linear in ``theta``, so the whole
trajectory is affine in ``theta``:

.. math::

    Y(\theta) = Y_0 + \theta R

with ``Y_0`` the unforced (``theta = 0``) trajectory and ``R`` a response
matrix of shape ``(P, T * D)``. Both are computed once in the constructor; a
rollout of ``M`` parameter vectors is then a single ``(M, P) @ (P, T*D)``
matrix product.

References
----------
.. [1] Ijspeert, A. J., Nakanishi, J., Hoffmann, H., Pastor, P., Schaal, S.
   (2013). Dynamical Movement Primitives: Learning Attractor Models for Motor
   Behaviors. Neural Computation 25(2), 328-373. doi:10.1162/NECO_a_00393
"""

from __future__ import annotations

import math
import operator
import warnings
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from pibb_tl import validate as _validate
from pibb_tl.dmp._inputs import checked_theta, endpoints, forcing_scale, resampled_demo
from pibb_tl.dmp._system import DMPRollout, basis_layout, build_response, normalised_basis
# pibb_tl.export integrates the DMP's spring past the end of a motion with it.

__all__ = [
    "DMP",
    "ImmobileDimensionWarning",
    "SCALINGS",
]

SCALINGS: tuple[str, ...] = ("g-y0", "amplitude", "none", "length")

# Phase value reached at t = duration when alpha_s is not given (SPEC section 1).
FINAL_PHASE: float = 0.01

# Forcing-term samples per output step for the first-order hold; the response
# is computed once, so accuracy is cheap (see DMP docstring).
DEFAULT_SUBSTEPS: int = 10

#: Largest accepted ``alpha_z`` and ``beta_z``. The response is exact for any
#: gain (matrix exponential); the bound keeps ``alpha_z * beta_z`` (1e12 at most)
#: and the scaled system matrix far from overflow.
MAX_GAIN: float = 1e6
#: Largest accepted ``alpha_s``: ``s(duration) = exp(-100) ~ 4e-44``. Beyond
#: about 700 the phase underflows to 0 and the late basis functions are undefined.
MAX_ALPHA_S: float = 100.0

# Below this |g - y0| the default scaling leaves a dimension without forcing.
_IMMOBILE_ATOL: float = 1e-12


class ImmobileDimensionWarning(UserWarning):
    """A DMP dimension cannot move: scaling ``"g-y0"`` with ``start == goal``."""


def _stored(attribute: str, doc: str, *, copy: bool = False) -> Any:
    """A read-only property returning ``self.<attribute>``, or a copy of it (an array the caller may change)."""
    get = operator.attrgetter(attribute)
    return property((lambda self: get(self).copy()) if copy else get, doc=doc)


class DMP:
    r"""Discrete dynamic movement primitive with a precomputed linear response.

    Parameters
    ----------
    start : array_like, shape (D,)
        Start position ``y0`` (metres for the paper's cases).
    goal : array_like, shape (D,)
        Goal position ``g``, same units.
    duration : float, default 1.0
        Movement duration in seconds; also the time constant ``tau``.
    dt : float, default 0.01
        Sampling period in seconds. ``duration`` must be an integer multiple
        of ``dt`` (to a relative ``1e-9``, the one rule the task loader applies
        too: :func:`pibb_tl.validate.steps`). The trajectory has
        ``T = round(duration / dt) + 1`` samples, ``t = 0, dt, ..., duration``.
    n_basis : int, default 10
        Basis functions per dimension (``kappa``).
    alpha_z : float, default 25.0
        Spring-damper gain, at most :data:`MAX_GAIN`.
    beta_z : float, optional
        Spring gain; default ``alpha_z / 4`` (critically damped); at most
        :data:`MAX_GAIN`.
    scaling : {"g-y0", "amplitude", "none", "length"}, default "g-y0"
        Forcing scale ``a`` per dimension: ``g - y0`` (Ijspeert et al. and
        the paper; a dimension with ``start == goal`` then cannot move and an
        :class:`ImmobileDimensionWarning` is issued), the user's
        ``amplitude``, 1, or ``"length"``: each basis function normalised so
        that a unit weight moves the path by one length unit at its peak
        (see the module docstring; the default of :class:`pibb_tl.Task`).
    amplitude : float or array_like, shape (D,), optional
        Per-dimension forcing scale, required by (and only allowed with)
        ``scaling="amplitude"``.
    alpha_s : float, optional
        Phase decay rate; default ``-ln(0.01)`` so that ``s(duration) = 0.01``;
        at most :data:`MAX_ALPHA_S`.
    substeps : int, default 10
        Forcing-term samples per ``dt`` used when computing the response
        (keyword-only; see Notes).

    Notes
    -----
    **Basis.** Centres are spaced evenly in time: with ``t_i`` evenly spaced
    over ``[0, duration]`` (``t_0 = 0`` alone when ``n_basis = 1``),
    ``c_i = exp(-alpha_s t_i / tau)``. Widths (variances) come from the
    spacing of neighbouring centres,

    .. math::

        \sigma_i = \tfrac12 (c_{i+1} - c_i)^2 \ (i < \kappa - 1), \qquad
        \sigma_{\kappa-1} = \sigma_{\kappa-2},

    i.e. ``psi_i = exp(-(s - c_i)^2 / (c_{i+1} - c_i)^2)``, the usual
    ``h_i = 1 / (c_{i+1} - c_i)^2`` choice; two neighbouring kernels cross at
    ``exp(-1/4) ~ 0.78`` of their peak. With one basis function,
    ``sigma_0 = (1 - s(duration))^2 / 2`` (irrelevant after normalisation).

    **Integration.** Per dimension the state ``x = (y - g, z)`` obeys the
    linear system ``dx/dt = A x + b f(t)``,
    ``A = [[0, 1], [-alpha_z beta_z, -alpha_z]] / tau``, ``b = (0, 1 / tau)``.
    It is discretised exactly (matrix exponential of the system augmented
    with the input and its slope), with the forcing term held first-order
    (piecewise linear) between ``substeps`` samples per ``dt``. The
    unforced part (``theta = 0``) is therefore exact up to rounding: it
    equals the closed form ``y(t) = g + (y0 - g)(1 + w t) e^{-w t}``,
    ``w = alpha_z / (2 tau)``, for the critically damped default. The forced
    part differs from the continuous solution by ``O((dt / substeps)^2)``.

    Velocities are ``z / tau``; accelerations are evaluated from the ODE at
    the samples. Forcing is zero-velocity at ``t = 0`` (``z(0) = 0``).

    References
    ----------
    .. [1] Ijspeert, A. J., Nakanishi, J., Hoffmann, H., Pastor, P., Schaal, S.
       (2013). Dynamical Movement Primitives: Learning Attractor Models for
       Motor Behaviors. Neural Computation 25(2), 328-373.

    Examples
    --------
    >>> dmp = DMP([0.0, 0.0], [1.0, 1.0])
    >>> dmp.n_params, dmp.n_steps
    (20, 101)
    >>> Y = dmp.positions(np.zeros((5, dmp.n_params)))
    >>> Y.shape
    (5, 101, 2)
    """

    def __init__(
        self,
        start: ArrayLike,
        goal: ArrayLike,
        duration: float = 1.0,
        dt: float = 0.01,
        n_basis: int = 10,
        alpha_z: float = 25.0,
        beta_z: float | None = None,
        scaling: str = "g-y0",
        amplitude: ArrayLike | None = None,
        alpha_s: float | None = None,
        *,
        substeps: int = DEFAULT_SUBSTEPS,
    ) -> None:
        start_arr, goal_arr = endpoints(start, goal)

        dt_f = _validate.number(dt, "dt", positive=True)
        duration_f = _validate.number(duration, "duration", positive=True)
        if duration_f <= dt_f:
            raise ValueError(f"duration must be larger than dt (both in seconds); got duration={duration!r}, dt={dt!r}")
        intervals = _validate.steps(duration_f, dt_f)
        _validate.integer(n_basis, "n_basis", minimum=1)
        _validate.integer(substeps, "substeps", minimum=1)
        alpha_z_f = _validate.number(alpha_z, "alpha_z", positive=True, maximum=MAX_GAIN)
        beta_z_f = alpha_z_f / 4.0 if beta_z is None else _validate.number(
            beta_z, "beta_z", positive=True, maximum=MAX_GAIN)
        alpha_s_f = -math.log(FINAL_PHASE) if alpha_s is None else _validate.number(
            alpha_s, "alpha_s", positive=True, maximum=MAX_ALPHA_S)

        if scaling not in SCALINGS:
            raise ValueError(f"scaling must be one of {SCALINGS}; got {scaling!r}")
        self._scale = forcing_scale(scaling, amplitude, start_arr, goal_arr)
        if scaling == "g-y0":
            immobile = np.flatnonzero(np.abs(self._scale) <= _IMMOBILE_ATOL)
            if immobile.size:
                warnings.warn(
                    f"dimension(s) {immobile.tolist()} of the DMP have start == goal; with scaling='g-y0' "
                    "the forcing term is multiplied by g - y0 = 0, so these dimensions cannot move whatever "
                    "theta is. Use scaling='amplitude' (with an amplitude per dimension) or scaling='none'.",
                    ImmobileDimensionWarning,
                    stacklevel=2,
                )

        self._start = start_arr
        self._goal = goal_arr
        self._duration = duration_f
        self._dt = dt_f
        self._n_basis = int(n_basis)
        self._alpha_z = alpha_z_f
        self._beta_z = beta_z_f
        self._alpha_s = alpha_s_f
        self._scaling = scaling
        self._substeps = int(substeps)
        self._n_steps = intervals + 1
        self._times = np.arange(self._n_steps) * dt_f
        self._times[-1] = duration_f
        self._centers, self._widths = basis_layout(self._n_basis, duration_f, alpha_s_f)

        response = build_response(
            start_arr, goal_arr, self._scale, duration=duration_f, dt=dt_f, n_steps=self._n_steps,
            substeps=self._substeps, alpha_z=alpha_z_f, beta_z=beta_z_f, alpha_s=alpha_s_f,
            centers=self._centers, widths=self._widths, length=scaling == "length",
        )
        self._y0, self._v0, self._a0, self._r_pos, self._r_vel, self._r_acc, self._gain = response
        self._y0_flat = self._y0.reshape(-1)
        self._v0_flat = self._v0.reshape(-1)
        self._a0_flat = self._a0.reshape(-1)

    # ------------------------------------------------------------------ basis
    def phase(self, t: ArrayLike) -> np.ndarray:
        """Phase ``s(t) = exp(-alpha_s t / tau)``.

        Parameters
        ----------
        t : array_like
            Times in seconds.

        Returns
        -------
        numpy.ndarray
            The phase, same shape as ``t``.
        """
        return np.exp(-self._alpha_s * np.asarray(t, dtype=float) / self._duration)

    def basis(self, s: ArrayLike) -> np.ndarray:
        r"""Normalised, phase-gated basis ``psi_i(s) s / sum_l psi_l(s)``.

        Parameters
        ----------
        s : array_like, shape (N,)
            Phase values.

        Returns
        -------
        numpy.ndarray, shape (N, n_basis)
            Multiply by ``a * theta_d`` to get the forcing term of dimension d.
        """
        return normalised_basis(s, self._centers, self._widths)

    # --------------------------------------------------------------- rollouts
    def _shape_out(self, flat: np.ndarray) -> np.ndarray:
        return flat.reshape(flat.shape[:-1] + (self._n_steps, self.dimension))

    def positions(self, theta: ArrayLike) -> np.ndarray:
        r"""Positions only (the fast path): ``Y0 + theta @ R``.

        Parameters
        ----------
        theta : array_like, shape (P,) or (M, P)
            Shape parameters, dimension-major: ``theta[d*kappa:(d+1)*kappa]``
            drives dimension ``d``.

        Returns
        -------
        numpy.ndarray, shape (T, D) or (M, T, D)
            Positions in the units of start/goal.

        Raises
        ------
        ValueError
            Wrong shape or non-finite entries.
        """
        arr = checked_theta(theta, self.dimension, self._n_basis)
        return self._shape_out(arr @ self._r_pos + self._y0_flat)

    def rollout(self, theta: ArrayLike) -> DMPRollout:
        """Positions, velocities and accelerations for one or a batch of ``theta``.

        Parameters
        ----------
        theta : array_like, shape (P,) or (M, P)
            Shape parameters, dimension-major.

        Returns
        -------
        DMPRollout
            Arrays of shape ``(T, D)`` for ``theta`` of shape ``(P,)``, else
            ``(M, T, D)``; metres, metres per second, metres per second squared
            (for start/goal in metres).

        Raises
        ------
        ValueError
            Wrong shape or non-finite entries.
        """
        arr = checked_theta(theta, self.dimension, self._n_basis)
        return DMPRollout(
            self._shape_out(arr @ self._r_pos + self._y0_flat),
            self._shape_out(arr @ self._r_vel + self._v0_flat),
            self._shape_out(arr @ self._r_acc + self._a0_flat),
        )

    def forcing(self, theta: ArrayLike) -> np.ndarray:
        """Forcing term ``f`` at the sample times.

        Parameters
        ----------
        theta : array_like, shape (P,) or (M, P)
            As in :meth:`rollout` (same checks, same ``ValueError``).

        Returns
        -------
        numpy.ndarray, shape (T, D) or (M, T, D)
            ``f`` of each dimension: the forcing in ``tau dz/dt``, in the units of start/goal.
        """
        arr = checked_theta(theta, self.dimension, self._n_basis)
        b = self.basis(self.phase(self._times))  # (T, kappa)
        th = arr.reshape(arr.shape[:-1] + (self.dimension, self._n_basis))
        return np.einsum("...dk,tk->...td", th, b * self._gain) * self._scale

    def fit(self, demo: ArrayLike, times: ArrayLike | None = None, *, ridge: float = 1e-8) -> np.ndarray:
        r"""Least-squares ``theta`` whose positions follow a demonstrated path.

        The positions are affine in ``theta`` (``Y = Y0 + theta R``), so the
        fit is the ridge-regularised linear least-squares problem

        .. math:: \min_\theta \|Y_0 + \theta R - Y_{demo}\|^2 + \mathrm{ridge}\, \|\theta\|^2 \cdot \|R\|_F^2 / P

        solved exactly. The demonstration is resampled (linear interpolation)
        to the DMP's sample times first. It need not start at ``start`` or end
        at ``goal``, but the unforced part is fixed, so a demo that does not
        will be matched only in the least-squares sense.

        Parameters
        ----------
        demo : array_like, shape (N, D)
            Demonstrated positions, in the units of start/goal.
        times : array_like, shape (N,), optional
            Their times in seconds, increasing; default: evenly spaced over
            ``[0, duration]``.
        ridge : float, default 1e-8
            Relative Tikhonov weight (dimensionless; 0 = plain least squares).

        Returns
        -------
        numpy.ndarray, shape (P,)

        Raises
        ------
        ValueError
            A demonstration of the wrong shape, with NaN/inf, bad times, or a
            negative ridge.
        """
        target = resampled_demo(demo, times, self._times, self.dimension)
        r = _validate.number(ridge, "ridge", minimum=0.0)
        rhs = (target - self._y0).reshape(-1)
        R = self._r_pos
        gram = R @ R.T
        gram[np.diag_indices_from(gram)] += r * np.trace(gram) / max(1, R.shape[0])
        return np.linalg.solve(gram, R @ rhs)

    # ------------------------------------------------------------- properties
    start = _stored("_start", "Start position ``y0``, shape ``(D,)`` (copy).", copy=True)
    goal = _stored("_goal", "Goal position ``g``, shape ``(D,)`` (copy).", copy=True)
    times = _stored("_times", "Sample times in seconds, shape ``(T,)``, from 0 to duration (copy).", copy=True)
    amplitude = _stored("_scale", "Effective forcing scale ``a`` per dimension, shape ``(D,)`` (copy).", copy=True)
    centers = _stored("_centers", "Basis centres ``c_i`` in phase, shape ``(n_basis,)`` (copy).", copy=True)
    widths = _stored("_widths", "Basis variances ``sigma_i`` in phase, shape ``(n_basis,)`` (copy).", copy=True)
    n_basis = _stored("_n_basis", "Basis functions per dimension ``kappa`` (int).")
    n_steps = _stored("_n_steps", "Samples per trajectory ``T = round(duration / dt) + 1`` (int).")
    duration = _stored("_duration", "Movement duration (and ``tau``) in seconds.")
    tau = _stored("_duration", "Time constant ``tau`` (= duration) in seconds.")
    dt = _stored("_dt", "Sampling period in seconds.")
    alpha_z = _stored("_alpha_z", "Spring-damper gain ``alpha_z``.")
    beta_z = _stored("_beta_z", "Spring gain ``beta_z`` (``alpha_z / 4`` unless given).")
    alpha_s = _stored("_alpha_s", "Phase decay rate ``alpha_s``.")
    scaling = _stored("_scaling", 'Forcing scaling: ``"g-y0"``, ``"amplitude"``, ``"none"`` or ``"length"``.')
    response = _stored("_r_pos", "Position response matrix ``R``, shape ``(P, T * D)`` (read-only).")

    @property
    def dimension(self) -> int:
        """Number of dimensions ``D``."""
        return int(self._start.size)

    @property
    def n_params(self) -> int:
        """Length of ``theta``: ``D * n_basis``."""
        return self.dimension * self._n_basis

    @property
    def unforced(self) -> DMPRollout:
        """The ``theta = 0`` rollout, arrays of shape ``(T, D)`` (read-only)."""
        return DMPRollout(self._y0, self._v0, self._a0)

    def __repr__(self) -> str:
        return (
            f"DMP(start={self._start.tolist()}, goal={self._goal.tolist()}, duration={self._duration}, "
            f"dt={self._dt}, n_basis={self._n_basis}, alpha_z={self._alpha_z}, beta_z={self._beta_z}, "
            f"scaling={self._scaling!r}, alpha_s={self._alpha_s})"
        )
