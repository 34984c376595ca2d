"""The compiler behind :func:`pibb_tl.logic.compile_formula`: a formula -> a tape of numpy steps.

Each node is asked either for its whole signal ``(M, T)`` or only for its
value at ``t = 0`` ``(M,)``; boolean nodes pass the request down, temporal
nodes ask their operands for signals. So a top-level ``(A T B) & (!B U A) &
G !O`` costs O(T), and only a temporal operator nested under another one pays
for its signal. Identical sub-formulas and each region's signed distance are
computed once per call (every step is keyed by what it computes). The kernels
are in ``_exact``, ``_smooth`` and ``_windows`` (time windows).
"""

from __future__ import annotations

import math
from functools import partial
from typing import Any, Callable, Mapping

import numpy as np

from pibb_tl.logic import _exact, _smooth, _windows
from pibb_tl.errors import PibbTlError
from pibb_tl.regions import Box, Cylinder, Sphere
from pibb_tl.logic.syntax import (
    Always, And, Atom, Bottom, Compare, Coord, Eventually, Implies, Not, Or, Release, Then, ThenDual, Top,
    Until,
)
from pibb_tl.logic._formula import Formula

__all__ = ["Compiler", "Env", "sphere_distances"]

ERR_FORMULA = "expected a Formula; got {value!r}"
ERR_NEEDS_DT = ("{node} has a time window in seconds: pass dt=, the sampling period of Y "
                "in seconds (a task passes its own dt)")

_Step = tuple[Callable[..., np.ndarray], tuple[int, ...]]
_LEAVES = (Top, Bottom, Atom, Compare)


def _untimed_always(f: Formula) -> bool:
    return isinstance(f, Always) and f.interval is None


def _region_reach(region: Any) -> float:
    """``K`` with ``|sd(y)| <= |y| + K`` for every point ``y`` (inf for an unknown shape).

    Outside, ``sd(y) <= |y - c| <= |y| + |c|`` (the centre is inside); inside,
    ``-sd(y) <= R``, the distance from the centre to the farthest surface point.
    """
    if isinstance(region, Sphere):
        R = region.radius
    elif isinstance(region, Box):
        R = math.hypot(*region.half_size)
    elif isinstance(region, Cylinder):
        R = math.hypot(region.radius, region.half_height or 0.0)
    else:
        return math.inf
    return math.hypot(*region.center) + R


class Env:
    """Per-call state handed to every step: the trajectories and the leaf clipping."""

    __slots__ = ("Y", "clip")

    def __init__(self, Y: np.ndarray, clip: Callable[[np.ndarray], np.ndarray]) -> None:
        self.Y = Y
        self.clip = clip


class Compiler:
    """Builds the tape; ``node(f, sig)`` returns the register holding ``f``'s signal or t=0 value."""

    def __init__(self, regions: Mapping[str, Any], smooth: bool, k1: float, k2: float, rho_max: float,
                 dt: float | None) -> None:
        self.regions = regions
        self.smooth = smooth
        self.k1, self.k2, self.rho_max = k1, k2, rho_max
        self.dt = dt
        self.steps: list[_Step] = []
        self.index: dict[tuple, int] = {}
        self.region_dims: dict[str, int] = {}
        self.columns: dict[int, str] = {}  # axis -> a predicate reading it, for the error message
        self.spheres: list[Sphere] = []
        self.planes = False  # whether the steps want Y as contiguous coordinate planes
        # |predicate value| <= sqrt(D) max|Y| + reach; below rho_max no clipping is needed
        self.reach = 0.0

    def emit(self, key: tuple, fn: Callable[..., np.ndarray], args: tuple[int, ...] = ()) -> int:
        if key not in self.index:
            self.steps.append((fn, args))
            self.index[key] = len(self.steps) - 1
        return self.index[key]

    # -- leaves --------------------------------------------------------------------
    def signed_distance(self, name: str) -> int:
        region = self.regions[name]
        self.region_dims[name] = int(getattr(region, "dimension", 0) or 0)
        self.reach = max(self.reach, _region_reach(region))
        if ("sd", name) in self.index:
            return self.index[("sd", name)]
        if type(region) is Sphere:
            # All spheres of the formula share one (K, M, T) distance computation.
            self.planes = True
            block = self.sphere_block()
            i = self.spheres.index(region) if region in self.spheres else len(self.spheres)
            if i == len(self.spheres):
                self.spheres.append(region)
            return self.emit(("sd", name), lambda env, S, _i=i: S[_i], (block,))
        if isinstance(region, (Box, Cylinder)):
            self.planes = True  # their per-coordinate arithmetic wants contiguous planes
        return self.emit(("sd", name), lambda env, _r=region: _r.signed_distance(env.Y))

    def sphere_block(self) -> int:
        """Register of the stacked sphere distances; the spheres list is filled during compilation."""
        spheres = self.spheres

        def block(env: Env) -> np.ndarray:
            return sphere_distances(env.Y, spheres)

        return self.emit(("spheres",), block)

    def leaf(self, f: Formula, negate: bool) -> int:
        """Predicate signal, or its negation fused in (one numpy op less for ``!O``)."""
        key = ("sig", Not(f) if negate else f)
        if isinstance(f, (Top, Bottom)):
            value = self.rho_max if isinstance(f, Top) != negate else -self.rho_max
            return self.emit(key, lambda env: np.full(env.Y.shape[:2], value))
        if isinstance(f, Atom):
            sd = self.signed_distance(f.name)
            if negate:
                if not self.smooth:
                    return sd  # exact: clipped once at the root (see compile_formula)
                return self.emit(key, lambda env, d: env.clip(d), (sd,))
            # clip(-d) = -clip(d): one negation when !A is on the tape anyway (or is sd itself)
            return self.emit(key, lambda env, x: -x, (self.leaf(f, True),))
        assert isinstance(f, Compare)
        sign = 1.0 if f.op in (">", ">=") else -1.0  # robustness = sign * (term - value)
        sign = -sign if negate else sign
        c = f.value
        self.reach = max(self.reach, abs(c))
        if isinstance(f.term, Coord):
            axis = f.term.axis
            self.columns.setdefault(axis, str(f))
            self.planes = True
            if not self.smooth:
                if sign > 0:
                    return self.emit(key, lambda env: env.Y[:, :, axis] - c)
                return self.emit(key, lambda env: c - env.Y[:, :, axis])
            if sign > 0:
                return self.emit(key, lambda env: env.clip(env.Y[:, :, axis] - c))
            return self.emit(key, lambda env: env.clip(c - env.Y[:, :, axis]))
        sd = self.signed_distance(f.term.name)
        self.reach = max(self.reach, abs(c) + _region_reach(self.regions[f.term.name]))
        if not self.smooth:
            return self.emit(key, lambda env, d: sign * (np.maximum(d, 0.0) - c), (sd,))
        return self.emit(key, lambda env, d: env.clip(sign * (np.maximum(d, 0.0) - c)), (sd,))

    # -- nodes ---------------------------------------------------------------------
    def node(self, f: Formula, sig: bool) -> int:
        key = ("sig" if sig else "v0", f)
        if key in self.index:
            return self.index[key]
        leaf = f.arg if isinstance(f, Not) and isinstance(f.arg, _LEAVES) else f
        if isinstance(leaf, _LEAVES):
            r = self.leaf(leaf, leaf is not f)
            return r if sig else self.emit(key, lambda env, x: x[:, 0], (r,))
        if isinstance(f, Not):
            return self.emit(key, lambda env, x: -x, (self.node(f.arg, sig),))
        if self.smooth and not sig and (_untimed_always(f) or (isinstance(f, And) and f.weights is None)):
            terms: list[int] = []
            self.smin_terms(f, False, terms)
            k1 = self.k1
            return self.emit(key, lambda env, *xs: _smooth.smin_flat(xs, k1), tuple(terms))
        if not self.smooth:
            dual = self.dual(f, sig)
            if dual is not None:
                return self.emit(key, lambda env, x: -x, (self.node(dual, sig),))
        if isinstance(f, (And, Or)):
            return self.nary(f, key, sig)
        if isinstance(f, Implies):
            args = (self.node(f.left, sig), self.node(f.right, sig))
            return self.emit(key, lambda env, a, b: np.maximum(-a, b), args)
        if isinstance(f, (Eventually, Always)):
            return self.emit(key, self.unary_kernel(f, sig), (self.node(f.arg, True),))
        if isinstance(f, (Until, Then, Release, ThenDual)):
            args = (self.node(f.left, True), self.node(f.right, True))
            return self.emit(key, self.binary_kernel(f, sig), args)
        raise TypeError(ERR_FORMULA.format(value=f))

    # -- exact polarity: compute -f by the dual operator when that saves negations ------------
    def _cost(self, f: Formula, sig: bool) -> int:
        """Full-size negations needed for ``f``'s register beyond what is already on the tape."""
        if ("sig" if sig else "v0", f) in self.index:
            return 0
        if isinstance(f, Atom):
            return 1  # -sd
        if isinstance(f, Not) and isinstance(f.arg, _LEAVES):
            return 0 if isinstance(f.arg, Atom) else 1
        return 1 if isinstance(f, Not) else 0

    def _negcost(self, f: Formula, sig: bool) -> int | None:
        """The same for ``-f`` read off a free register (an atom's distance, a negation's operand)."""
        if isinstance(f, Atom):
            return 0  # sd itself
        if isinstance(f, Not):
            return self._cost(f.arg, sig)
        return None

    def dual(self, f: Formula, sig: bool) -> Formula | None:
        """``g`` with ``f = -g`` exactly (F/G, U/R, T/D, and/or swapped, operands negated), if cheaper.

        Exact min/max commute with negation, so ``-g`` is bitwise ``f``; the dual
        saves the negation of atoms (``-sd``) at the price of one negation of the
        result (an ``(M,)`` vector when only ``t = 0`` is asked for).
        """
        if isinstance(f, (Eventually, Always)):
            args, extra = (f.arg,), int(sig)
        elif isinstance(f, (Until, Then, Release, ThenDual)):
            args, extra = (f.left, f.right), int(sig)
        elif isinstance(f, (And, Or)) and sig:
            args, extra = f.args, 1
        else:
            return None
        neg = [self._negcost(a, True if not isinstance(f, (And, Or)) else sig) for a in args]
        if any(c is None for c in neg):
            return None
        asig = True if not isinstance(f, (And, Or)) else sig
        if sum(neg) + extra >= sum(self._cost(a, asig) for a in args):
            return None
        flipped = [a.arg if isinstance(a, Not) else Not(a) for a in args]
        if isinstance(f, (And, Or)):
            return (Or if isinstance(f, And) else And)(tuple(flipped), f.weights)
        return f.dual(*flipped)  # F <-> G, U <-> R, T <-> D, same window

    def smin_terms(self, f: Formula, sig: bool, terms: list[int]) -> None:
        """Registers whose values all enter one soft-min, for ``f`` at t = 0 (``sig=False``).

        Log-sum-exp is associative: ``smin(a, smin(b, c)) = smin(a, b, c)`` and
        ``G`` at ``t = 0`` is the soft-min over all samples, so a tree of
        unweighted ``&`` and top-level ``G`` is one soft-min over the
        concatenation of its operands ((M,) values and (M, T) signals).
        """
        if isinstance(f, And) and f.weights is None:
            for a in f.args:
                self.smin_terms(a, sig, terms)
        elif not sig and _untimed_always(f):
            self.smin_terms(f.arg, True, terms)
        else:
            terms.append(self.node(f, sig))

    def nary(self, f: And | Or, key: tuple, sig: bool) -> int:
        args = tuple(self.node(a, sig) for a in f.args)
        wb = f.normalized_weights
        is_and = isinstance(f, And)
        if not self.smooth:
            agg = _exact.and_ if is_and else _exact.or_
            if wb is None:
                return self.emit(key, lambda env, *xs: agg(xs, None), args)
            # a_i / o_i scale, so they do not commute with the clip: clip their operands
            return self.emit(key, lambda env, *xs: agg([env.clip(x) for x in xs], wb), args)
        k = self.k1 if is_and else self.k2
        soft = _smooth.smin if is_and else _smooth.smax
        if wb is None:
            return self.emit(key, lambda env, *xs: soft(np.stack(xs), k), args)
        weigh = _exact.weigh_and if is_and else _exact.weigh_or
        # Weighted under smoothing: a_i / o_i elementwise (exact, monotone), then smin / smax.
        return self.emit(key, lambda env, *xs: soft(weigh(list(xs), wb), k), args)

    def window(self, f: Formula) -> tuple[int, int]:
        """The window of ``f`` in samples."""
        if self.dt is None:
            raise PibbTlError(ERR_NEEDS_DT.format(node=f))
        return f.interval.steps(self.dt)

    def unary_kernel(self, f: Formula, sig: bool) -> Callable[..., np.ndarray]:
        is_f = isinstance(f, Eventually)
        if f.interval is not None:
            lo, hi = self.window(f)
            rho, k = self.rho_max, self.k2 if is_f else self.k1
            name = ("eventually" if is_f else "always") + ("_sig" if sig else "_v0")
            if self.smooth:
                soft = getattr(_windows, "soft_" + name)
                return lambda env, x: soft(x, lo, hi, k, rho)
            hard = getattr(_windows, name)
            return lambda env, x: hard(x, lo, hi, rho)
        if self.smooth:
            k = self.k2 if is_f else self.k1
            fn = {(True, True): _smooth.eventually_sig, (True, False): _smooth.eventually_v0,
                  (False, True): _smooth.always_sig, (False, False): _smooth.always_v0}[is_f, sig]
            return lambda env, x: fn(x, k)
        fn = {(True, True): _exact.eventually_sig, (True, False): _exact.eventually_v0,
              (False, True): _exact.always_sig, (False, False): _exact.always_v0}[is_f, sig]
        return lambda env, x: fn(x)

    def binary_kernel(self, f: Formula, sig: bool) -> Callable[..., np.ndarray]:
        name = {Until: "until", Then: "then", Release: "release", ThenDual: "thendual"}[type(f)]
        window = {} if f.interval is None else dict(zip(("lo", "hi"), self.window(f)))
        rho_max = self.rho_max
        if self.smooth:
            fn = partial(getattr(_smooth, name), k1=self.k1, k2=self.k2, rho_max=rho_max, full=sig, **window)
            return lambda env, a, b: fn(a, b)
        if not sig:
            fn = partial(getattr(_exact, f"{name}_v0"), **window)
            scratch = _exact.Scratch()  # per step: the prefix buffer, reused while the batch shape stays
            return lambda env, a, b: fn(a, b, rho_max, scratch)
        if window:
            lo, hi = window["lo"], window["hi"]
            timed = _windows.until_sig if isinstance(f, (Until, Release)) else _windows.then_sig
            if isinstance(f, (Until, Then)):
                return lambda env, a, b: timed(a, b, lo, hi, rho_max)
            # R = -U(-a, -b), D = -T(-a, -b), exactly
            return lambda env, a, b: -timed(-a, -b, lo, hi, rho_max)
        fn = getattr(_exact, f"{name}_sig")
        return lambda env, a, b: fn(a, b, rho_max)


#: largest block (elements) of sphere distances computed in one go; larger blocks leave the cache
_SPHERE_BLOCK = 8192


def sphere_distances(P: np.ndarray, spheres: list[Sphere]) -> np.ndarray:
    """``|p - c_k| - r_k`` for every sphere: (M, T, D) planes -> (K, M, T).

    The same operations in the same order as ``Sphere.signed_distance`` (per
    coordinate ``(p_i - c_i)^2``, summed, ``sqrt``, minus the radius), so the
    values are bitwise those of the regions. The squares, sums and roots run on
    blocks of several spheres at once (fewer numpy calls); blocks stay small
    enough for the cache.
    """
    K, (M, T, D) = len(spheres), P.shape
    out = np.empty((K, M, T))
    tmp = np.empty((min(K, max(1, _SPHERE_BLOCK // (M * T))), M, T))
    g = len(tmp)
    for k0 in range(0, K, g):
        group = spheres[k0:k0 + g]
        total = out[k0:k0 + len(group)]
        part = tmp[:len(group)]
        for i in range(D):
            dst = total if i == 0 else part
            x = P[:, :, i]
            for k, sphere in enumerate(group):
                np.subtract(x, sphere.center[i], out=dst[k])
            np.multiply(dst, dst, out=dst)
            if i:
                total += part
        np.sqrt(total, out=total)
        for k, sphere in enumerate(group):
            total[k] -= sphere.radius
    return out


