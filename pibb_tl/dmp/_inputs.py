"""What a DMP checks in its arguments: start and goal, the forcing scale, ``theta``, a demonstration.

:class:`pibb_tl.dmp.DMP` hands each argument that is more than one number
here (single numbers go through :mod:`pibb_tl.validate`); every check raises
a ``ValueError`` whose one line names the argument and what was given.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["checked_theta", "endpoints", "forcing_scale", "resampled_demo"]

ERR_NOT_FINITE = "{name} must be finite; got {value}"


def endpoints(start: ArrayLike, goal: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Start and goal as float vectors of one shape (a scalar is one dimension).

    Parameters
    ----------
    start, goal : array_like, shape (D,), or scalars
        The DMP's start and goal.

    Returns
    -------
    start, goal : numpy.ndarray, shape (D,)

    Raises
    ------
    ValueError
        An empty or multi-dimensional start, a goal of another shape, or a
        non-finite entry.
    """
    start_arr = np.asarray(start, dtype=float)
    if start_arr.ndim == 0:
        start_arr = start_arr.reshape(1)
    if start_arr.ndim != 1 or start_arr.size == 0:
        raise ValueError(
            "start must be a non-empty 1-D array of finite numbers (one entry per dimension); got shape "
            f"{np.shape(start)}"
        )
    goal_arr = np.asarray(goal, dtype=float)
    if goal_arr.ndim == 0 and start_arr.size == 1:
        goal_arr = goal_arr.reshape(1)
    if goal_arr.shape != start_arr.shape:
        raise ValueError(f"goal must have the same shape as start {start_arr.shape}; got shape {goal_arr.shape}")
    for name, arr in (("start", start_arr), ("goal", goal_arr)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(ERR_NOT_FINITE.format(name=name, value=arr.tolist()))
    return start_arr, goal_arr


def forcing_scale(scaling: str, amplitude: ArrayLike | None, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """The forcing scale ``a`` of each dimension, checked against ``scaling``.

    Parameters
    ----------
    scaling : {"g-y0", "amplitude", "none", "length"}
        The DMP's scaling (already checked to be one of these).
    amplitude : float or array_like, shape (D,), optional
        The user's amplitude; required by, and only allowed with,
        ``scaling="amplitude"``.
    start, goal : numpy.ndarray, shape (D,)
        The DMP's start and goal.

    Returns
    -------
    numpy.ndarray, shape (D,)
        ``goal - start``, the amplitude, or ones (``"none"`` and
        ``"length"``, whose per-basis gain is in the response instead).

    Raises
    ------
    ValueError
        A missing, misplaced, wrongly shaped or non-finite amplitude.
    """
    dims = start.size
    if scaling != "amplitude":
        if amplitude is not None:
            raise ValueError(f"amplitude is only used with scaling='amplitude'; got scaling={scaling!r}")
        return goal - start if scaling == "g-y0" else np.ones(dims)
    if amplitude is None:
        raise ValueError(f"scaling='amplitude' needs amplitude: one number or one per dimension ({dims} values)")
    amp = np.asarray(amplitude, dtype=float)
    if amp.ndim == 0:
        amp = np.full(dims, float(amp))
    if amp.shape != (dims,):
        raise ValueError(f"amplitude must be a scalar or have shape ({dims},); got shape {np.shape(amplitude)}")
    if not np.all(np.isfinite(amp)):
        raise ValueError(ERR_NOT_FINITE.format(name="amplitude", value=amp.tolist()))
    return amp.copy()


def checked_theta(theta: ArrayLike, dimension: int, n_basis: int) -> np.ndarray:
    """Parameters of a rollout as a float array, checked.

    Parameters
    ----------
    theta : array_like, shape (P,) or (M, P)
        Shape parameters, dimension-major, ``P = dimension * n_basis``.
    dimension, n_basis : int
        The DMP's ``D`` and ``kappa``.

    Returns
    -------
    numpy.ndarray, shape (P,) or (M, P)

    Raises
    ------
    ValueError
        Wrong shape or non-finite entries (the rows named).
    """
    n_params = dimension * n_basis
    arr = np.asarray(theta, dtype=float)
    if arr.ndim not in (1, 2) or arr.shape[-1] != n_params:
        raise ValueError(
            f"theta must have shape ({n_params},) or (M, {n_params}) (D={dimension} "
            f"dimensions x {n_basis} basis functions, dimension-major); got shape {np.shape(theta)}"
        )
    if not np.isfinite(arr).all():
        bad = np.flatnonzero(~np.isfinite(arr.reshape(-1, n_params)).all(axis=1))
        raise ValueError(
            "theta must be finite (no NaN or inf); got non-finite values in the samples at rows "
            f"{bad.tolist()}"
        )
    return arr


def resampled_demo(demo: ArrayLike, times: ArrayLike | None, sample_times: np.ndarray, dimension: int) -> np.ndarray:
    """A demonstration, checked, linearly interpolated at a DMP's sample times.

    Parameters
    ----------
    demo : array_like, shape (N, D)
        Demonstrated positions.
    times : array_like, shape (N,), optional
        Their times in seconds, increasing; default: evenly spaced from 0 to
        the last sample time (the DMP's duration).
    sample_times : numpy.ndarray, shape (T,)
        The DMP's sample times, from 0 to its duration.
    dimension : int
        The DMP's ``D``.

    Returns
    -------
    numpy.ndarray, shape (T, D)

    Raises
    ------
    ValueError
        A demonstration of the wrong shape or with NaN/inf, or bad times.
    """
    Y = np.asarray(demo, dtype=float)
    if Y.ndim != 2 or Y.shape[1] != dimension or Y.shape[0] < 2:
        raise ValueError(
            f"demonstration must have shape (N, {dimension}) with N >= 2 samples of the DMP's "
            f"{dimension} dimensions; got shape {np.shape(demo)}"
        )
    bad = np.flatnonzero(~np.isfinite(Y).all(axis=1))
    if bad.size:
        raise ValueError(f"demonstration must be finite (no NaN or inf); bad samples at rows {bad[:10].tolist()}")
    if times is None:
        t = np.linspace(0.0, sample_times[-1], Y.shape[0])
    else:
        t = np.asarray(times, dtype=float)
        if t.shape != (Y.shape[0],) or not np.isfinite(t).all() or np.any(np.diff(t) <= 0):
            raise ValueError(
                f"times must be {Y.shape[0]} increasing finite seconds, one per demonstration sample; got "
                f"{np.array2string(t, threshold=6)}"
            )
    return np.column_stack([np.interp(sample_times, t, Y[:, d]) for d in range(dimension)])
