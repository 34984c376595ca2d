"""Smoothed robustness kernels (SPEC section 4) on signals of shape (M, T).

.. math::

    \\mathrm{smin}_{k}(a) = -\\tfrac1k \\log \\sum_i e^{-k a_i} \\le \\min a, \\qquad
    \\mathrm{smax}_{k}(a) = \\frac{\\sum_i a_i e^{k a_i}}{\\sum_i e^{k a_i}} \\le \\max a

Stability: reductions shift by the exact min/max, so the largest weight is 1.
Running (prefix) sums shift each window by its max and use ``cumsum`` in
linear space, which keeps full relative precision as long as the first term of
every window does not underflow (checked). Otherwise they fall back to log
space (``np.logaddexp.accumulate``, ~6x slower), with the soft-max mean split
by sign: ``exp(LP - L) - exp(LN - L)``, ``L = log sum e^{kx}``,
``LP/LN = log sum x^+/- e^{kx}``.

Until/then/release/dual-of-then use their closed forms over bands: an array
``(M, S, W)`` whose row ``s`` holds the samples ``s, s+1, .., s+W-1`` (the
prefix of every candidate ``t' = s + j``), ``W`` the window's last offset + 1
(the whole trace without a window). ``full=False`` evaluates only ``s = 0``
(O(W)); ``full=True`` every start (O(T W), the signal of a nested operator).
Entries past the end of the trace, and candidates outside the window, are
masked with ``_NEG``, a finite "log 0", so masked arithmetic never makes
``inf - inf``.
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from pibb_tl.logic._exact import row_max, row_min, row_sum

_NEG = -1e200
_TINY = 1e-300
#: exp(-640) ~ 1e-278: a running sum at least this large keeps full relative precision
_SAFE = -640.0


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
    return _smin_rows(X, k)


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


# ----------------------------------------------------------------------------- bands
def _band(z: np.ndarray, W: int, full: bool) -> np.ndarray:
    """(M, T) -> (M, S, W): row ``s`` is ``z[s:s+W]``, masked with ``_NEG`` past the end."""
    M, T = z.shape
    if not full:
        out = np.full((M, 1, W), _NEG)
        out[:, 0, :min(W, T)] = z[:, :W]
        return out
    padded = np.concatenate([z, np.full((M, W - 1), _NEG)], axis=1)
    return sliding_window_view(padded, W, axis=1)


def _lse(z: np.ndarray, W: int, full: bool) -> np.ndarray:
    """Running ``log sum exp(z_s..z_{s+j})`` at ``[s, j]``, shape (M, S, W)."""
    Z = _band(z, W, full)
    c = Z.max(axis=-1, keepdims=True)
    # Every running sum includes its row's first term exp(z_s - c_s); if none underflows,
    # every sum keeps full relative precision in linear space.
    if float((Z[..., 0] - c[..., 0]).min()) >= _SAFE:
        s = np.cumsum(np.exp(Z - c), axis=-1)
        return np.log(np.maximum(s, _TINY)) + c
    return np.logaddexp.accumulate(Z, axis=-1)


def _softmean(x: np.ndarray, k: float, W: int, full: bool) -> tuple[np.ndarray, np.ndarray]:
    """Running soft-max mean of ``x_s..x_{s+j}`` and its log-weight ``log sum e^{k x}``, each (M, S, W)."""
    X = _band(x, W, full)
    c = X.max(axis=-1, keepdims=True)
    if k * float((X[..., 0] - c[..., 0]).min()) >= _SAFE:
        w = np.exp(k * (X - c))
        den = np.maximum(np.cumsum(w, axis=-1), _TINY)
        return np.cumsum(w * X, axis=-1) / den, np.log(den) + k * c
    # Log space with the sign split: L = log sum e^{kx}, LP/LN = log sum x^+/- e^{kx}.
    kx = k * X
    L = np.logaddexp.accumulate(kx, axis=-1)
    LP = np.logaddexp.accumulate(np.log(np.maximum(X, _TINY)) + kx, axis=-1)
    LN = np.logaddexp.accumulate(np.log(np.maximum(-X, _TINY)) + kx, axis=-1)
    return np.exp(LP - L) - np.exp(LN - L), L


def _excl(C: np.ndarray, empty: float) -> np.ndarray:
    """Exclusive running values: ``E[s, j] = C[s, j-1]`` for ``j > 0``, ``E[s, 0] = empty``."""
    E = np.empty_like(C)
    E[..., 0] = empty
    E[..., 1:] = C[..., :-1]
    return E


def _outer(v: np.ndarray, k: float, lo: int, T: int, full: bool, is_max: bool, rho_max: float) -> np.ndarray:
    """smax (``is_max``) or smin over the candidates ``j in [lo, W)`` with ``s + j < T``, per row ``s``.

    A row without candidates (``s + lo > T - 1``) gets the empty max ``-rho_max`` (min ``rho_max``).
    """
    S, W = v.shape[1], v.shape[2]
    if lo >= W:  # the window starts after the trace ends, for every row
        return np.full(v.shape[:2] if full else v.shape[:1], -rho_max if is_max else rho_max)
    rows = np.arange(S)[:, None] if full else np.zeros((1, 1), dtype=int)
    valid = rows + np.arange(lo, W)[None, :] < T
    fill = _NEG if is_max else -_NEG
    masked = np.where(valid, v[..., lo:], fill)
    r = smax(masked, k, axis=-1) if is_max else smin(masked, k, axis=-1)
    empty = rows[:, 0] + lo > T - 1
    if empty.any():
        r = np.where(empty, -rho_max if is_max else rho_max, r)
    return r if full else r[:, 0]


def _extent(T: int, lo: int, hi: int | None) -> int:
    """Band width: the last candidate offset + 1, at most the trace's length."""
    return T if hi is None else min(hi + 1, T)


#: exponents are floored here before exp/log1p: an underflow to subnormals costs numpy's slow
#: path (10x); e^-100 next to a largest weight 1 changes a value by < T e^-100 |x| (and only
#: ever downwards: the weights stay convex, the soft-min's sum only grows)
_FLOOR = -100.0
#: floor for running sums, whose first term is only >= e^_SAFE (relative change <= T e^-60)
_FLOOR_SUM = _SAFE - 60.0


def _smax_rows(v: np.ndarray, k: float) -> np.ndarray:
    """``smax_k`` of each row of a C-contiguous (M, T) array, shifted by the row max."""
    m = row_max(v)
    w = np.subtract(v, m[:, None])
    w *= k
    np.fmax(w, _FLOOR, out=w)
    np.exp(w, out=w)
    den = row_sum(w)
    w *= v
    return row_sum(w) / den


def _smin_rows(x: np.ndarray, k: float) -> np.ndarray:
    """``smin_k`` of each row, shifted by the row min."""
    m = row_min(x)
    z = np.subtract(x, m[:, None])
    z *= -k
    np.fmax(z, _FLOOR, out=z)
    np.exp(z, out=z)
    return m - np.log(row_sum(z)) / k


def _smin2_log(a: np.ndarray, b: np.ndarray, k: float, out: np.ndarray) -> np.ndarray:
    """``-(1/k) logaddexp(a, b)`` elementwise into ``out`` (``a = -k x``, ``b`` a log-sum of
    ``e^{-k y}``): ``smin_k`` of ``x`` and the soft-min whose log-sum is ``b``."""
    hi = np.fmax(a, b)
    np.fmin(a, b, out=out)
    out -= hi  # -|a - b|
    np.fmax(out, _FLOOR, out=out)
    np.exp(out, out=out)
    np.log1p(out, out=out)
    out += hi
    out *= -1.0 / k
    return out


def _until_v0(phi: np.ndarray, psi: np.ndarray, k1: float, k2: float, rho_max: float, lo: int) -> np.ndarray | None:
    """``until`` at ``t = 0`` in linear space, or None where a running sum could underflow.

    ``phi``, ``psi`` end at the window's last candidate; ``lo`` is its first.

    ``e^{-k1 v_j} = e^{-k1 psi_j} + sum_{i<j} e^{-k1 phi_i}``: the soft-min of ``psi_j`` and the
    prefix is one log-add of ``-k1 psi_j`` and the prefix's log-sum ``b_j`` (``b_0 = log 0``,
    i.e. the empty prefix contributes nothing, as ``rho_max`` would up to ``e^{-k1 rho_max}``).
    """
    M, T = phi.shape
    head = phi[:, :-1]
    mn = row_min(head) if head.flags.c_contiguous else head.min(axis=1)
    if k1 * float((head[:, 0] - mn).max()) > -_SAFE:
        return None
    b = np.empty((M, T))
    z = b[:, 1:]
    np.subtract(head, mn[:, None], out=z)
    z *= -k1
    np.fmax(z, _FLOOR_SUM, out=z)
    np.exp(z, out=z)
    np.cumsum(z, axis=1, out=z)
    np.log(z, out=z)  # >= e^{-640}: no clamp needed on this path
    z -= (k1 * mn)[:, None]
    b[:, 0] = -k1 * rho_max
    a = psi * -k1
    v = _smin2_log(a, b, k1, out=b)
    return _smax_rows(v[:, lo:] if lo else v, k2)


def _then_v0(phi: np.ndarray, psi: np.ndarray, k1: float, k2: float, rho_max: float, lo: int) -> np.ndarray | None:
    """``then`` at ``t = 0``: running soft-max mean of ``phi`` shifted by one, soft-min with ``psi``, smax."""
    M, T = phi.shape
    head = phi[:, :-1]
    c = row_max(head) if head.flags.c_contiguous else head.max(axis=1)
    if k2 * float((head[:, 0] - c).min()) < _SAFE:
        return None
    P = np.empty((M, T))
    w = np.subtract(head, c[:, None])
    w *= k2
    np.fmax(w, _FLOOR_SUM, out=w)
    np.exp(w, out=w)
    num = np.multiply(w, head)
    np.cumsum(w, axis=1, out=w)
    np.cumsum(num, axis=1, out=num)
    np.divide(num, w, out=P[:, 1:])
    P[:, 0] = -rho_max
    # smin_k1(psi, P) = min - log1p(exp(-k1 |psi - P|)) / k1, in place
    least = np.fmin(psi, P)
    d = np.subtract(psi, P, out=P)
    np.abs(d, out=d)
    d *= -k1
    np.fmax(d, _FLOOR, out=d)
    np.exp(d, out=d)
    np.log1p(d, out=d)
    d *= -1.0 / k1
    d += least
    return _smax_rows(d[:, lo:] if lo else d, k2)


def _fast_v0(fast, phi: np.ndarray, psi: np.ndarray, k1: float, k2: float, rho_max: float,
             lo: int, hi: int | None) -> np.ndarray | None:
    """The linear-space ``t = 0`` path on the samples up to the window's end, if it applies."""
    W = _extent(phi.shape[1], lo, hi)
    if W < 2 or lo >= W:
        return None
    if W < phi.shape[1]:
        phi, psi = phi[:, :W], psi[:, :W]
    return fast(phi, psi, k1, k2, rho_max, lo)


def _witnessed(fast, prefix, phi: np.ndarray, psi: np.ndarray, k1: float, k2: float, rho_max: float,
               full: bool, lo: int, hi: int | None) -> np.ndarray:
    """``smax_{t' in t+[lo,hi]} smin(psi_t', prefix_{t,t'})``, the shape of U and T.

    ``prefix(W)`` is the smoothed aggregate of ``phi_t..phi_{t'-1}`` over the band of
    ``W`` offsets; ``fast`` is the operator's linear-space ``t = 0`` path.
    """
    if not full:
        r = _fast_v0(fast, phi, psi, k1, k2, rho_max, lo, hi)
        if r is not None:
            return r
    T = phi.shape[1]
    W = _extent(T, lo, hi)
    # smin({psi} U prefix) = -(1/k1) log(e^{-k1 psi} + e^{-k1 prefix}), i.e. smin of the two.
    v = _smin2(_band(psi, W, full), prefix(W), k1)
    return _outer(v, k2, lo, T, full, True, rho_max)


def until(phi: np.ndarray, psi: np.ndarray, k1: float, k2: float, rho_max: float, full: bool,
          lo: int = 0, hi: int | None = None) -> np.ndarray:
    """``smax_{t' in t+[lo,hi]} smin({psi_t'} U {phi_t..phi_{t'-1}})``; the empty prefix contributes ``rho_max``."""
    def prefix(W: int) -> np.ndarray:  # smin(phi_t..phi_{t'-1})
        return _excl(_lse(-k1 * phi, W, full), -k1 * rho_max) / -k1

    return _witnessed(_until_v0, prefix, phi, psi, k1, k2, rho_max, full, lo, hi)


def then(phi: np.ndarray, psi: np.ndarray, k1: float, k2: float, rho_max: float, full: bool,
         lo: int = 0, hi: int | None = None) -> np.ndarray:
    """``smax_{t' in t+[lo,hi]} smin({psi_t', smax(phi_t..phi_{t'-1})})``; the empty smax is ``-rho_max``."""
    def prefix(W: int) -> np.ndarray:  # smax(phi_t..phi_{t'-1})
        return _excl(_softmean(phi, k2, W, full)[0], -rho_max)

    return _witnessed(_then_v0, prefix, phi, psi, k1, k2, rho_max, full, lo, hi)


def release(a: np.ndarray, b: np.ndarray, k1: float, k2: float, rho_max: float, full: bool,
            lo: int = 0, hi: int | None = None) -> np.ndarray:
    """``smin_{t' in t+[lo,hi]} smax({b_t'} U {a_t..a_{t'-1}})``; the empty prefix contributes ``-rho_max``."""
    T = a.shape[1]
    W = _extent(T, lo, hi)
    mean, logw = _softmean(a, k2, W, full)
    mean = _excl(mean, -rho_max)
    logw = _excl(logw, -k2 * rho_max)
    # Merge the prefix (mean, log-weight) with the element b_t' (log-weight k2 b).
    B = _band(b, W, full)
    kb = k2 * B
    top = np.maximum(logw, kb)
    wp, wb = np.exp(logw - top), np.exp(kb - top)
    v = (mean * wp + B * wb) / (wp + wb)
    return _outer(v, k1, lo, T, full, False, rho_max)


def thendual(a: np.ndarray, b: np.ndarray, k1: float, k2: float, rho_max: float, full: bool,
             lo: int = 0, hi: int | None = None) -> np.ndarray:
    """``smin_{t' in t+[lo,hi]} smax({b_t', smin(a_t..a_{t'-1})})``; the empty smin is ``rho_max``."""
    T = a.shape[1]
    W = _extent(T, lo, hi)
    Q = _excl(_lse(-k1 * a, W, full) / -k1, rho_max)
    B = np.broadcast_to(_band(b, W, full), Q.shape)
    v = smax(np.stack([B, Q]), k2, axis=0)
    return _outer(v, k1, lo, T, full, False, rho_max)


# ----------------------------------------------------------------------------- F and G
def eventually_sig(x: np.ndarray, k: float) -> np.ndarray:
    """``r_t = smax_k(x_t..x_{T-1})`` for every t, O(T): a running mean on the reversed signal."""
    r = _softmean(x[:, ::-1], k, x.shape[1], False)[0][:, 0, ::-1].copy()
    r[:, -1] = x[:, -1]  # a one-element window is exactly its element
    return r


def always_sig(x: np.ndarray, k: float) -> np.ndarray:
    """``r_t = smin_k(x_t..x_{T-1})`` for every t, O(T)."""
    r = _lse(-k * x[:, ::-1], x.shape[1], False)[:, 0, ::-1] / -k
    r[:, -1] = x[:, -1]
    return r


def eventually_v0(x: np.ndarray, k: float) -> np.ndarray:
    return _smax_rows(x, k)


def always_v0(x: np.ndarray, k: float) -> np.ndarray:
    return _smin_rows(x, k)
