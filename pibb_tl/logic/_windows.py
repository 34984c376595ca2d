"""Time-windowed kernels: ``F[a,b]``, ``G[a,b]``, ``U[a,b]``, ``T[a,b]`` on signals (M, T), in O(T).

A window ``[lo, hi]`` is given in samples (``Interval.steps``) and cut at the
end of the trace: the value at ``t`` ranges over ``t' in [t+lo, min(t+hi, T-1)]``;
where that is empty (``t + lo > T - 1``) the value is the empty max ``-rho_max``
(``F``, ``U``, ``T``) or the empty min ``rho_max`` (``G``, ``R``, ``D``).

Sliding windows use van Herk / Gil-Werman: cut the signal into blocks of the
window's width ``w``; a window then covers the end of one block and the start
of the next, so its value combines one suffix and one prefix aggregate, each a
numpy accumulate over the blocks. That is O(T) for any ``w`` and works for
every associative aggregate: max/min, log-sum-exp, and the pair aggregate of
``T``. ``U[lo,hi]`` reduces to the untimed until and sliding windows exactly:

* ``a U[0,c] b = min(F[0,c] b, a U b)`` (the best witness of the untimed until
  beyond the window is dominated by the largest ``b`` inside it, whose prefix
  of ``a`` is shorter);
* ``a U[lo,hi] b = min(G[0,lo-1] a, next^lo (a U[0,hi-lo] b))``;
* ``a T[lo,hi] b = max(min(F[0,lo-1] a, F[lo,hi] b), next^lo (a T[0,hi-lo] b))``.

Smoothed sliding windows (``F[a,b]``/``G[a,b]`` signals) use the same blocks
with running sums shifted by each block's max (linear space, full relative
precision while no term of a block underflows, which is checked), otherwise
log space (``np.logaddexp.accumulate``, the soft-max mean split by sign).
"""

from __future__ import annotations

import numpy as np

from pibb_tl.logic._exact import row_max, row_min
from pibb_tl.logic._smooth import smax, smin
from pibb_tl.logic._exact import then_sig as _then_untimed
from pibb_tl.logic._exact import until_sig as _until_untimed

#: e^-640 ~ 1e-278: a block whose every term is at least this (relative to its max) sums exactly
_SAFE = -640.0
#: the shift of a block that holds only padding: exp(-inf - _VOID) = 0, and it never wins a max
_VOID = -1e300


# ----------------------------------------------------------------------------- blocks
def _blocks(x: np.ndarray, w: int, fill: float) -> np.ndarray:
    """``x`` (M, T) padded with ``fill`` to whole blocks of ``w`` covering every window, (M, nb, w)."""
    M, T = x.shape
    nb = -(-(T + w - 1) // w)
    out = np.full((M, nb * w), fill)
    out[:, :T] = x
    return out.reshape(M, nb, w)


def _suffix(ufunc: np.ufunc, x: np.ndarray) -> np.ndarray:
    return ufunc.accumulate(x[..., ::-1], axis=-1)[..., ::-1]


def _split(pre: np.ndarray, suf: np.ndarray, w: int, T: int) -> tuple[np.ndarray, np.ndarray]:
    """Per window start ``s < T``: the suffix aggregate from ``s`` and the prefix one up to ``s + w - 1``."""
    M = pre.shape[0]
    return suf.reshape(M, -1)[:, :T], pre.reshape(M, -1)[:, w - 1:w - 1 + T]


def slide(ufunc: np.ufunc, x: np.ndarray, w: int) -> np.ndarray:
    """``y_s = ufunc.reduce(x[s:s+w])`` cut at the end (``np.fmax``/``np.fmin``), O(T)."""
    M, T = x.shape
    if w <= 1:
        return x
    if w >= T:
        return _suffix(ufunc, x)  # every window runs to the end of the trace
    b = _blocks(x, w, -np.inf if ufunc is np.fmax else np.inf)
    suf, pre = _split(ufunc.accumulate(b, axis=2), _suffix(ufunc, b), w, T)
    # at a block start both parts are the same whole block; the aggregate is idempotent
    return ufunc(suf, pre)


def shift(y: np.ndarray, lo: int, fill: float) -> np.ndarray:
    """``r_t = y_{t+lo}``, and ``fill`` where ``t + lo`` is past the end."""
    if lo == 0:
        return y
    r = np.full(y.shape, fill)
    if lo < y.shape[1]:
        r[:, :-lo] = y[:, lo:]
    return r


def _width(lo: int, hi: int, T: int) -> int:
    return min(hi, T - 1 + lo) - lo + 1  # a window longer than the trace is as long as the trace


# ----------------------------------------------------------------------------- exact
def eventually_sig(x: np.ndarray, lo: int, hi: int, rho_max: float) -> np.ndarray:
    """``F[lo,hi]``: ``max_{t' in [t+lo, t+hi]} x_t'`` at every ``t``."""
    return shift(slide(np.fmax, x, _width(lo, hi, x.shape[1])), lo, -rho_max)


def always_sig(x: np.ndarray, lo: int, hi: int, rho_max: float) -> np.ndarray:
    """``G[lo,hi]``: ``min_{t' in [t+lo, t+hi]} x_t'`` at every ``t``."""
    return shift(slide(np.fmin, x, _width(lo, hi, x.shape[1])), lo, rho_max)


def eventually_v0(x: np.ndarray, lo: int, hi: int, rho_max: float) -> np.ndarray:
    if lo >= x.shape[1]:
        return np.full(x.shape[0], -rho_max)
    return row_max(x[:, lo:hi + 1])


def always_v0(x: np.ndarray, lo: int, hi: int, rho_max: float) -> np.ndarray:
    if lo >= x.shape[1]:
        return np.full(x.shape[0], rho_max)
    return row_min(x[:, lo:hi + 1])


def until_sig(phi: np.ndarray, psi: np.ndarray, lo: int, hi: int, rho_max: float) -> np.ndarray:
    """``U[lo,hi]`` at every ``t`` (module docstring: three O(T) pieces)."""
    T = phi.shape[1]
    u0 = np.fmin(slide(np.fmax, psi, _width(lo, hi, T)), _until_untimed(phi, psi, rho_max))
    if lo == 0:
        return u0
    return np.fmin(slide(np.fmin, phi, lo), shift(u0, lo, -rho_max))


def then_sig(phi: np.ndarray, psi: np.ndarray, lo: int, hi: int, rho_max: float) -> np.ndarray:
    """``T[lo,hi]`` at every ``t``: the pair aggregate over ``[t+lo, t+hi]``, plus the head ``[t, t+lo)``."""
    T = phi.shape[1]
    w = _width(lo, hi, T)
    r = _then_untimed(phi, psi, rho_max) if w >= T else _pairs(phi, psi, w)
    if lo:
        head = np.fmin(slide(np.fmax, phi, lo), shift(slide(np.fmax, psi, w), lo, -np.inf))
        r = np.fmax(head, shift(r, lo, -np.inf))
    return np.fmax(r, -rho_max)  # no pair at all: the empty max


def _pairs(a: np.ndarray, b: np.ndarray, w: int) -> np.ndarray:
    """``q_s = max_{s <= p < q <= s+w-1} min(a_p, b_q)`` (cut at the end; -inf without a pair).

    Aggregate of a segment: ``(max a, max b, q)``; two segments combine as
    ``(max, max, max(q1, q2, min(max a_1, max b_2)))``.
    """
    M, T = a.shape
    if w <= 1:
        return np.full((M, T), -np.inf)
    A = _blocks(a, w, -np.inf)
    B = _blocks(b, w, -np.inf)
    # suffix of each block: q = suffix max of min(a_p, max b over (p, block end])
    later = np.full(B.shape, -np.inf)
    later[..., :-1] = _suffix(np.fmax, B)[..., 1:]
    sq = _suffix(np.fmax, np.fmin(A, later))
    # prefix of each block: q = prefix max of min(b_q, max a over [block start, q))
    earlier = np.full(A.shape, -np.inf)
    earlier[..., 1:] = np.fmax.accumulate(A, axis=2)[..., :-1]
    pq = np.fmax.accumulate(np.fmin(B, earlier), axis=2)
    sq, pq = _split(pq, sq, w, T)
    sa, pb = _split(np.fmax.accumulate(B, axis=2), _suffix(np.fmax, A), w, T)
    cross = np.fmin(sa, pb)
    cross[:, ::w] = -np.inf  # a window that starts a block is that block: no second part
    pq = pq.copy()
    pq[:, ::w] = -np.inf
    return np.fmax(np.fmax(sq, pq), cross)


# ----------------------------------------------------------------------------- smoothed
def soft_slide(x: np.ndarray, w: int, k: float, kind: str) -> np.ndarray:
    """Soft-max mean (``kind="max"``) or soft-min (``"min"``) of every window ``x[s:s+w]``, O(T)."""
    M, T = x.shape
    if w <= 1:
        return x
    z = k * x if kind == "max" else -k * x
    Z = _blocks(z, w, -np.inf)
    m = Z.max(axis=2, keepdims=True)
    m[m == -np.inf] = _VOID
    E = np.exp(Z - m)
    if E.reshape(M, -1)[:, :T].min() >= np.exp(_SAFE):
        return _soft_linear(x, Z, E, m, w, k, kind)
    return _soft_log(x, z, w, k, kind)


def _combine_shifts(m: np.ndarray, w: int, T: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Shift of each window (the larger block max) and the factors of its two parts."""
    M = m.shape[0]
    mb = np.broadcast_to(m, m.shape[:2] + (w,)).reshape(M, -1)
    m1, m2 = mb[:, :T], mb[:, w - 1:w - 1 + T]
    top = np.fmax(m1, m2)
    f2 = np.exp(m2 - top)
    f2[:, ::w] = 0.0  # a window that starts a block has no second part
    return top, np.exp(m1 - top), f2


def _soft_linear(x, Z, E, m, w, k, kind):
    M, T = x.shape
    top, f1, f2 = _combine_shifts(m, w, T)
    sd, pd = _split(np.cumsum(E, axis=2), _suffix(np.add, E), w, T)
    den = sd * f1 + pd * f2
    if kind == "min":
        return -(np.log(den) + top) / k
    XE = E * _blocks(x, w, 0.0)
    sn, pn = _split(np.cumsum(XE, axis=2), _suffix(np.add, XE), w, T)
    return (sn * f1 + pn * f2) / den


def _log_windows(z: np.ndarray, w: int) -> np.ndarray:
    """``log sum exp(z[s:s+w])`` of every window in log space (no underflow at any scale)."""
    T = z.shape[1]
    Z = _blocks(z, w, -np.inf)
    suf, pre = _split(np.logaddexp.accumulate(Z, axis=2), _suffix(np.logaddexp, Z), w, T)
    pre = pre.copy()
    pre[:, ::w] = -np.inf
    return np.logaddexp(suf, pre)


def _soft_log(x, z, w, k, kind):
    L = _log_windows(z, w)
    if kind == "min":
        return -L / k
    with np.errstate(divide="ignore"):
        LP = _log_windows(z + np.log(np.fmax(x, 0.0)), w)
        LN = _log_windows(z + np.log(np.fmax(-x, 0.0)), w)
    return np.exp(LP - L) - np.exp(LN - L)


def soft_eventually_sig(x: np.ndarray, lo: int, hi: int, k: float, rho_max: float) -> np.ndarray:
    return shift(soft_slide(x, _width(lo, hi, x.shape[1]), k, "max"), lo, -rho_max)


def soft_always_sig(x: np.ndarray, lo: int, hi: int, k: float, rho_max: float) -> np.ndarray:
    return shift(soft_slide(x, _width(lo, hi, x.shape[1]), k, "min"), lo, rho_max)


def soft_eventually_v0(x: np.ndarray, lo: int, hi: int, k: float, rho_max: float) -> np.ndarray:
    if lo >= x.shape[1]:
        return np.full(x.shape[0], -rho_max)
    return smax(x[:, lo:hi + 1], k, axis=1)


def soft_always_v0(x: np.ndarray, lo: int, hi: int, k: float, rho_max: float) -> np.ndarray:
    if lo >= x.shape[1]:
        return np.full(x.shape[0], rho_max)
    return smin(x[:, lo:hi + 1], k, axis=1)
