r"""The DMP's linear system: its basis, its exact discretisation, its response matrices.

:class:`pibb_tl.dmp.DMP` is a thin interface over what this module computes
once per DMP: the basis centres and widths in phase, and the exact
discretisation of the spring-damper with a first-order-hold input, which
gives the unforced trajectory ``Y0`` and the response matrix ``R`` of
``Y(theta) = Y0 + theta R`` (module docstring and Notes of
:class:`~pibb_tl.dmp.DMP`). :class:`DMPRollout` is what a rollout returns.
Nothing here checks user input: :mod:`pibb_tl.dmp` does, before.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["DMPRollout", "Response", "basis_layout", "build_response", "expm", "normalised_basis"]


def expm(a: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring with a Taylor series.

    Only used on small (4 x 4) matrices; avoids a SciPy dependency. The
    matrix is scaled to norm <= 0.5, where 20 Taylor terms are exact to
    machine precision, then squared back.

    Parameters
    ----------
    a : numpy.ndarray, shape (N, N)
        The matrix.

    Returns
    -------
    numpy.ndarray, shape (N, N)
        ``exp(a)``.
    """
    norm = float(np.linalg.norm(a, ord=np.inf))
    squarings = max(0, int(math.ceil(math.log2(norm / 0.5)))) if norm > 0.5 else 0
    scaled = a / (2.0**squarings)
    result = np.eye(a.shape[0])
    term = np.eye(a.shape[0])
    for k in range(1, 21):
        term = term @ scaled / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


def basis_layout(n_basis: int, duration: float, alpha_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Centres and variances of the basis functions, in phase.

    Parameters
    ----------
    n_basis : int
        Basis functions per dimension (``kappa``).
    duration : float
        Movement duration and time constant ``tau``, in seconds.
    alpha_s : float
        Phase decay rate.

    Returns
    -------
    centers, widths : numpy.ndarray, shape (n_basis,)
        ``c_i = exp(-alpha_s t_i / tau)`` for ``t_i`` evenly spaced over
        ``[0, duration]``, and ``sigma_i`` from the spacing of neighbouring
        centres (Notes of :class:`~pibb_tl.dmp.DMP`).
    """
    tau = duration
    if n_basis == 1:
        t_centres = np.zeros(1)
    else:
        t_centres = np.linspace(0.0, duration, n_basis)
    centers = np.exp(-alpha_s * t_centres / tau)
    if n_basis == 1:
        spacing = np.array([1.0 - math.exp(-alpha_s)])
    else:
        spacing = np.abs(np.diff(centers))
        spacing = np.append(spacing, spacing[-1])
    return centers, 0.5 * spacing**2


def normalised_basis(s: ArrayLike, centers: np.ndarray, widths: np.ndarray) -> np.ndarray:
    r"""Normalised, phase-gated basis ``psi_i(s) s / sum_l psi_l(s)``.

    Parameters
    ----------
    s : array_like, shape (N,)
        Phase values.
    centers, widths : numpy.ndarray, shape (n_basis,)
        The basis, from :func:`basis_layout`.

    Returns
    -------
    numpy.ndarray, shape (N, n_basis)
    """
    s_arr = np.atleast_1d(np.asarray(s, dtype=float))
    log_psi = -((s_arr[:, None] - centers[None, :]) ** 2) / (2.0 * widths[None, :])
    # Normalise in the log domain: far from every centre all psi underflow.
    log_psi -= log_psi.max(axis=1, keepdims=True)
    psi = np.exp(log_psi)
    return psi / psi.sum(axis=1, keepdims=True) * s_arr[:, None]


class DMPRollout(NamedTuple):
    """Trajectory of a DMP rollout.

    Attributes
    ----------
    positions : numpy.ndarray
        ``y`` in the units of start/goal (metres), shape ``(T, D)`` or ``(M, T, D)``.
    velocities : numpy.ndarray
        ``dy/dt = z / tau`` in units per second, same shape.
    accelerations : numpy.ndarray
        ``d2y/dt2 = (alpha_z (beta_z (g - y) - z) + f) / tau^2`` in units per
        second squared, same shape.
    """

    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray


class Response(NamedTuple):
    """What a DMP computes once: the unforced rollout and the response matrices.

    Attributes
    ----------
    y0, v0, a0 : numpy.ndarray, shape (T, D)
        Positions, velocities and accelerations of the unforced (``theta = 0``)
        rollout (read-only).
    r_pos, r_vel, r_acc : numpy.ndarray, shape (P, T * D)
        Their responses to ``theta``: ``Y = Y0 + theta R`` (read-only).
    gain : numpy.ndarray, shape (n_basis,)
        Per-basis gain: ones, or for ``"length"`` the inverse peak
        displacement of each unit response.
    """

    y0: np.ndarray
    v0: np.ndarray
    a0: np.ndarray
    r_pos: np.ndarray
    r_vel: np.ndarray
    r_acc: np.ndarray
    gain: np.ndarray


def build_response(
    start: np.ndarray,
    goal: np.ndarray,
    scale: np.ndarray,
    *,
    duration: float,
    dt: float,
    n_steps: int,
    substeps: int,
    alpha_z: float,
    beta_z: float,
    alpha_s: float,
    centers: np.ndarray,
    widths: np.ndarray,
    length: bool,
) -> Response:
    """Integrate the unforced system and each unit forcing exactly, once.

    Parameters
    ----------
    start, goal, scale : numpy.ndarray, shape (D,)
        Start, goal and forcing scale ``a`` of each dimension.
    duration, dt : float
        Duration (also ``tau``) and sample period, in seconds.
    n_steps : int
        Samples per trajectory ``T``.
    substeps : int
        Forcing-term samples per ``dt`` of the first-order hold.
    alpha_z, beta_z, alpha_s : float
        Gains and phase decay rate.
    centers, widths : numpy.ndarray, shape (n_basis,)
        The basis, from :func:`basis_layout`.
    length : bool
        Normalise each basis function by its peak displacement
        (``scaling="length"``).

    Returns
    -------
    Response
    """
    tau, az, bz = duration, alpha_z, beta_z
    dims, kappa = start.size, centers.size
    h = dt / substeps
    phi, g0, g1 = _hold_map(tau, az, bz, h)
    # Column layout: D unforced columns (x0 = (y0 - g, 0)), then kappa unit
    # forcing columns (x0 = 0, u = basis_i).
    fine_t = np.arange((n_steps - 1) * substeps + 1) * h
    u = np.zeros((fine_t.size, dims + kappa))
    u[:, dims:] = normalised_basis(np.exp(-alpha_s * fine_t / tau), centers, widths)
    x0 = np.zeros((2, dims + kappa))
    x0[0, :dims] = start - goal
    out_e, out_z = _integrate(x0, u, phi, g0, g1, n_steps, substeps)
    u_s = u[::substeps]
    out_v = out_z / tau
    out_a = (-az * bz * out_e - az * out_z + u_s) / tau**2
    # Per-basis gain: 1, or for "length" the inverse peak displacement of
    # the unit response, so that every weight is measured in metres.
    gain = np.ones(kappa)
    if length:
        gain = 1.0 / np.abs(out_e[:, dims:]).max(axis=0)
    out_e[:, dims:] *= gain
    out_v[:, dims:] *= gain
    out_a[:, dims:] *= gain
    result = Response(
        goal[None, :] + out_e[:, :dims],
        out_v[:, :dims].copy(),
        out_a[:, :dims].copy(),
        *_response_matrices((out_e, out_v, out_a), scale, dims, kappa),
        gain,
    )
    for arr in result[:6]:
        arr.setflags(write=False)
    return result


def _hold_map(tau: float, az: float, bz: float, h: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The exact map of the spring-damper over one substep ``h`` (s) with a first-order-hold input.

    Returns ``phi`` (2, 2), ``g0`` and ``g1`` (2,): ``x' = phi x + g0 u + g1 du``
    for the state ``x = (y - g, tau dy/dt)``, the input ``u`` and its change ``du``
    over the substep.
    """
    # Augmented system (x, u, du/dt): exp gives the exact first-order-hold map.
    aug = np.zeros((4, 4))
    aug[0, 1] = 1.0 / tau
    aug[1, 0] = -az * bz / tau
    aug[1, 1] = -az / tau
    aug[1, 2] = 1.0 / tau
    aug[2, 3] = 1.0
    e = expm(aug * h)
    return e[:2, :2], e[:2, 2], e[:2, 3] / h


def _integrate(x: np.ndarray, u: np.ndarray, phi: np.ndarray, g0: np.ndarray, g1: np.ndarray,
               steps: int, sub: int) -> tuple[np.ndarray, np.ndarray]:
    """Step every column of the state ``x`` (2, C) through the substeps of ``u`` (N, C).

    Returns the position and scaled-velocity rows ``(steps, C)`` at every
    ``sub``-th substep, the samples of the trajectory.
    """
    out_e = np.empty((steps, x.shape[1]))
    out_z = np.empty((steps, x.shape[1]))
    out_e[0], out_z[0] = x[0], x[1]
    du = np.diff(u, axis=0)
    for n in range(u.shape[0] - 1):
        x = phi @ x + np.outer(g0, u[n]) + np.outer(g1, du[n])
        if (n + 1) % sub == 0:
            k = (n + 1) // sub
            out_e[k], out_z[k] = x[0], x[1]
    return out_e, out_z


def _response_matrices(outs: tuple[np.ndarray, ...], scale: np.ndarray, dims: int,
                       kappa: int) -> list[np.ndarray]:
    """The response matrices ``(P, T * D)`` of position, velocity and acceleration from the unit-forcing
    columns of ``outs`` (each ``(T, D + kappa)``), each dimension's weights scaled by its ``scale``."""
    steps = outs[0].shape[0]
    p = dims * kappa
    resp = np.zeros((3, p, steps, dims))
    for d in range(dims):
        rows = slice(d * kappa, (d + 1) * kappa)
        for r, out in enumerate(outs):
            resp[r, rows, :, d] = scale[d] * out[:, dims:].T
    return [np.ascontiguousarray(resp[r].reshape(p, steps * dims)) for r in range(3)]
