"""Smoothed robustness kernels (SPEC section 4) on signals of shape (M, T).

.. math::

    \\mathrm{smin}_{k}(a) = -\\tfrac1k \\log \\sum_i e^{-k a_i} \\le \\min a, \\qquad
    \\mathrm{smax}_{k}(a) = \\frac{\\sum_i a_i e^{k a_i}}{\\sum_i e^{k a_i}} \\le \\max a

Stability: reductions shift by the exact min/max, so the largest weight is 1.
Running (prefix/suffix) sums shift each window by its max and use ``cumsum``
in linear space, which keeps full relative precision as long as the first
term of every window does not underflow (checked). Otherwise they fall back to
log space (``np.logaddexp.accumulate``, ~6x slower), with the soft-max mean
split by sign: ``exp(LP - L) - exp(LN - L)``, ``L = log sum e^{kx}``,
``LP/LN = log sum x^+/- e^{kx}``.

Until/then/release/dual-of-then use their closed forms over windows: an array
``(M, S, T)`` whose row ``s`` is the window starting at ``s``. ``full=False``
evaluates only ``s = 0`` (O(T)); ``full=True`` every start (O(T^2), the signal
of a nested operator). Entries before a row's start are masked with
``_NEG``, a finite "log 0", so masked arithmetic never makes ``inf - inf``.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

_NEG = -1e200
_TINY = 1e-300
#: exp(-640) ~ 1e-278: a running sum at least this large keeps full relative precision
_SAFE = -640.0


@lru_cache(maxsize=64)
def _upper(T: int) -> np.ndarray:
    """``mask[s, j] = j >= s``: the entries inside the window starting at ``s``."""
    m = np.triu(np.ones((T, T), dtype=bool))
    m.flags.writeable = False
    return m


@lru_cache(maxsize=64)
def _diag(T: int) -> np.ndarray:
    m = np.eye(T, dtype=bool)
    m.flags.writeable = False
    return m


# ----------------------------------------------------------------------------- reductions
def smin(X: np.ndarray, k: float, axis: int = 0) -> np.ndarray:
    """``-(1/k) log sum exp(-k X)`` along ``axis``, shifted by the min (one element: itself)."""
    m = X.min(axis=axis, keepdims=True)
    s = np.exp(-k * (X - m)).sum(axis=axis)
    return np.squeeze(m, axis=axis) - np.log(s) / k


def smin_flat(xs: tuple[np.ndarray, ...], k: float) -> np.ndarray:
    """One soft-min per trajectory over all entries of ``xs`` ((M,) values and (M, T) signals)."""
    X = np.concatenate([x if x.ndim == 2 else x[:, None] for x in xs], axis=1) if len(xs) > 1 else xs[0]
    if X.ndim == 1:
        return X
    m = X.min(axis=1)
    Z = np.subtract(X, m[:, None])
    Z *= -k
    np.exp(Z, out=Z)
    return m - np.log(Z.sum(axis=1)) / k


def smax(X: np.ndarray, k: float, axis: int = 0) -> np.ndarray:
    """Softmax-weighted mean along ``axis``, shifted by the max (one element: itself)."""
    m = X.max(axis=axis, keepdims=True)
    w = np.exp(k * (X - m))
    return (w * X).sum(axis=axis) / w.sum(axis=axis)


def _smin2(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    """``smin_k({a, b})`` elementwise: ``min(a, b) - log1p(exp(-k |a - b|)) / k``.

    Same value as ``-logaddexp(-k a, -k b) / k``, but several times faster than
    ``np.logaddexp`` on unequal inputs.
    """
    return np.minimum(a, b) - np.log1p(np.exp(-k * np.abs(a - b))) / k


def _masked(v: np.ndarray, full: bool, fill: float) -> np.ndarray:
    return np.where(_upper(v.shape[-1]), v, fill) if full else v


def _smax_last(v: np.ndarray, k: float, full: bool) -> np.ndarray:
    return smax(_masked(v, full, _NEG), k, axis=-1)


def _smin_last(v: np.ndarray, k: float, full: bool) -> np.ndarray:
    return smin(_masked(v, full, -_NEG), k, axis=-1)


# ----------------------------------------------------------------------------- windows
def _win(z: np.ndarray, full: bool) -> np.ndarray:
    """(M, T) -> (M, S, T): row ``s`` is ``z`` with the entries before ``s`` masked."""
    return np.where(_upper(z.shape[1]), z[:, None, :], _NEG) if full else z[:, None, :]


def _row_max(z: np.ndarray, full: bool) -> np.ndarray:
    """Max of each window, shape (M, S, 1): the suffix max for ``full``, else the row max."""
    c = np.fmax.accumulate(z[:, ::-1], axis=1)[:, ::-1] if full else z.max(axis=1, keepdims=True)
    return c[:, :, None]


def _fast(z: np.ndarray, c: np.ndarray, full: bool) -> bool:
    # Every running sum includes its window's first term exp(z_s - c_s); if no first term
    # underflows, every sum keeps full relative precision in linear space.
    first = z if full else z[:, :1]
    return bool((first - c[..., 0]).min() >= _SAFE)


def _lse(z: np.ndarray, full: bool) -> np.ndarray:
    """Running ``log sum exp(z_s..z_j)`` at ``[s, j]``, shape (M, S, T)."""
    c = _row_max(z, full)
    if _fast(z, c, full):
        s = np.cumsum(np.exp(_win(z, full) - c), axis=-1)
        return np.log(np.maximum(s, _TINY)) + c
    return np.logaddexp.accumulate(_win(z, full), axis=-1)


def _softmean(x: np.ndarray, k: float, full: bool) -> tuple[np.ndarray, np.ndarray]:
    """Running soft-max mean of ``x_s..x_j`` and its log-weight ``log sum e^{k x}``, each (M, S, T)."""
    c = _row_max(x, full)
    if _fast(k * x, k * c, full):
        X = _win(x, full)
        w = np.exp(k * (X - c))
        den = np.maximum(np.cumsum(w, axis=-1), _TINY)
        return np.cumsum(w * X, axis=-1) / den, np.log(den) + k * c
    # Log space with the sign split: L = log sum e^{kx}, LP/LN = log sum x^+/- e^{kx}.
    kx = k * x
    L = np.logaddexp.accumulate(_win(kx, full), axis=-1)
    LP = np.logaddexp.accumulate(_win(np.log(np.maximum(x, _TINY)) + kx, full), axis=-1)
    LN = np.logaddexp.accumulate(_win(np.log(np.maximum(-x, _TINY)) + kx, full), axis=-1)
    return np.exp(LP - L) - np.exp(LN - L), L


def _excl(C: np.ndarray, empty: float, full: bool) -> np.ndarray:
    """Exclusive windows: ``E[s, j] = C[s, j-1]`` for ``j > s``, ``E[s, s] = empty``."""
    E = np.empty_like(C)
    E[..., 0] = empty
    E[..., 1:] = C[..., :-1]
    if full:
        E = np.where(_diag(C.shape[-1]), empty, E)
    return E


def _out(r: np.ndarray, full: bool) -> np.ndarray:
    return r if full else r[:, 0]


def until(phi: np.ndarray, psi: np.ndarray, k1: float, k2: float, rho_max: float, full: bool) -> np.ndarray:
    """``smax_{t'>=t} smin({psi_t'} U {phi_t..phi_{t'-1}})``; the empty prefix contributes ``rho_max``."""
    E = _excl(_lse(-k1 * phi, full), -k1 * rho_max, full) / -k1  # smin(phi_t..phi_{t'-1})
    # smin({psi} U prefix) = -(1/k1) log(e^{-k1 psi} + e^{-k1 E}), i.e. smin of the two.
    v = _smin2(psi[:, None, :], E, k1)
    return _out(_smax_last(v, k2, full), full)


def then(phi: np.ndarray, psi: np.ndarray, k1: float, k2: float, rho_max: float, full: bool) -> np.ndarray:
    """``smax_{t'>=t} smin({psi_t', smax(phi_t..phi_{t'-1})})``; the empty smax is ``-rho_max``."""
    P = _excl(_softmean(phi, k2, full)[0], -rho_max, full)
    v = _smin2(psi[:, None, :], P, k1)
    return _out(_smax_last(v, k2, full), full)


def release(a: np.ndarray, b: np.ndarray, k1: float, k2: float, rho_max: float, full: bool) -> np.ndarray:
    """``smin_{t'>=t} smax({b_t'} U {a_t..a_{t'-1}})``; the empty prefix contributes ``-rho_max``."""
    mean, logw = _softmean(a, k2, full)
    mean = _excl(mean, -rho_max, full)
    logw = _excl(logw, -k2 * rho_max, full)
    # Merge the prefix (mean, log-weight) with the element b_t' (log-weight k2 b).
    kb = k2 * b[:, None, :]
    top = np.maximum(logw, kb)
    wp, wb = np.exp(logw - top), np.exp(kb - top)
    v = (mean * wp + b[:, None, :] * wb) / (wp + wb)
    return _out(_smin_last(v, k1, full), full)


def thendual(a: np.ndarray, b: np.ndarray, k1: float, k2: float, rho_max: float, full: bool) -> np.ndarray:
    """``smin_{t'>=t} smax({b_t', smin(a_t..a_{t'-1})})``; the empty smin is ``rho_max``."""
    Q = _excl(_lse(-k1 * a, full) / -k1, rho_max, full)
    B = np.broadcast_to(b[:, None, :], Q.shape)
    v = smax(np.stack([B, Q]), k2, axis=0)
    return _out(_smin_last(v, k1, full), full)


# ----------------------------------------------------------------------------- F and G
def eventually_sig(x: np.ndarray, k: float) -> np.ndarray:
    """``r_t = smax_k(x_t..x_{T-1})`` for every t, O(T): a running mean on the reversed signal."""
    r = _softmean(x[:, ::-1], k, False)[0][:, 0, ::-1].copy()
    r[:, -1] = x[:, -1]  # a one-element window is exactly its element
    return r


def always_sig(x: np.ndarray, k: float) -> np.ndarray:
    """``r_t = smin_k(x_t..x_{T-1})`` for every t, O(T)."""
    r = _lse(-k * x[:, ::-1], False)[:, 0, ::-1] / -k
    r[:, -1] = x[:, -1]
    return r


def eventually_v0(x: np.ndarray, k: float) -> np.ndarray:
    return smax(x, k, axis=1)


def always_v0(x: np.ndarray, k: float) -> np.ndarray:
    return smin(x, k, axis=1)
