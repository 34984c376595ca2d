"""Exact and smoothed robustness of wTLTL formulas, vectorised over a batch.

:func:`compile_formula` turns a formula into a flat list of numpy steps (a
"tape") evaluated for a whole batch ``Y (M, T, D)`` at once. Each node is asked
either for its whole signal ``(M, T)`` or only for its value at ``t = 0``
``(M,)``; boolean nodes pass the request down, temporal nodes ask their
operands for signals. So a top-level ``(A T B) & (!B U A) & G !O`` costs O(T),
and only a temporal operator nested under another one pays for its signal
(O(T) exact; O(T^2) smoothed U/T/R/D, still vectorised). Identical sub-formulas
and each region's signed distance are computed once per call.

Conventions (SPEC sections 3 and 4; ``docs/grammar.md``):

* predicate values are clipped to ``[-rho_max, rho_max]``: ``rho_max`` stands
  for infinity, so it must bound every value. This makes the SPEC's linear
  recursions agree exactly with the closed forms (``min(psi, rho_max) = psi``).
* smoothed robustness is evaluated on ``formula.nnf()``, which makes it a
  lower bound of the exact robustness (SPEC thm. 2).
"""

from __future__ import annotations

import math
from functools import partial
from typing import Any, Callable, Mapping

import numpy as np

from . import _exact, _smooth
from ..regions import Box, Cylinder, Sphere
from .syntax import (
    Always, And, Atom, Bottom, Compare, Coord, Eventually, Formula, Implies, Not, Or,
    Release, Then, ThenDual, Top, Until,
)

__all__ = ["DEFAULT_K1", "DEFAULT_K2", "DEFAULT_RHO_MAX", "compile_formula", "evaluate"]

#: soft-min sharpness; measured on case 1, see docs/grammar.md
DEFAULT_K1 = 75.0
#: soft-max sharpness; measured on case 1, see docs/grammar.md
DEFAULT_K2 = 75.0
DEFAULT_RHO_MAX = 1e3
#: largest accepted k or rho_max; keeps every masked product far from overflow
MAX_PARAMETER = 1e12

ERR_PARAM = "{name} must be a positive finite number (at most 1e12); got {value!r}"
ERR_NO_REGIONS = ("the formula uses region(s) {names} but no regions were given; "
                  "pass regions={{name: Region}} (or use task.robustness)")
ERR_MISSING_REGION = "the formula uses region {name!r}, which is not among the given regions ({given})"
ERR_NOT_REGION = "regions[{name!r}] has no signed_distance(P) method; got {value!r}"
ERR_NOT_ARRAY = "Y must be an array of numbers of shape (T, D) or (M, T, D); got {value}"
ERR_NDIM = "Y must have shape (T, D) or (M, T, D); got shape {shape}"
ERR_EMPTY = "Y must have at least one time step, one trajectory and one coordinate; got shape {shape}"
ERR_NAN = "Y contains NaN or infinite values ({count} entries); robustness is undefined there"
ERR_COLUMN = "the predicate {pred!r} reads coordinate {coord} (column {axis}) but Y has only D={D} columns"
ERR_REGION_DIM = "region {name!r} is {dim}-D but Y has D={D} columns"
ERR_FORMULA = "expected a Formula; got {value!r}"

_Step = tuple[Callable[..., np.ndarray], tuple[int, ...]]

# The clip ufunc itself: one call for both bounds, without np.clip's Python wrapper.
_uclip = getattr(getattr(getattr(np, "_core", None), "umath", None), "clip", None) or getattr(
    getattr(getattr(np, "core", None), "umath", None), "clip", None)
_LEAVES = (Top, Bottom, Atom, Compare)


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


class _Env:
    """Per-call state handed to every step: the trajectories and the leaf clipping."""

    __slots__ = ("Y", "clip")

    def __init__(self, Y: np.ndarray, clip: Callable[[np.ndarray], np.ndarray]) -> None:
        self.Y = Y
        self.clip = clip


def _identity(x: np.ndarray) -> np.ndarray:
    return x


def _parameter(value: Any, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(ERR_PARAM.format(name=name, value=value)) from None
    if not (math.isfinite(v) and 0.0 < v <= MAX_PARAMETER):
        raise ValueError(ERR_PARAM.format(name=name, value=value))
    return v


class _Compiler:
    """Builds the tape; ``node(f, sig)`` returns the register holding ``f``'s signal or t=0 value."""

    def __init__(self, regions: Mapping[str, Any], smooth: bool, k1: float, k2: float, rho_max: float) -> None:
        self.regions = regions
        self.smooth = smooth
        self.k1, self.k2, self.rho_max = k1, k2, rho_max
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

        def block(env: _Env) -> np.ndarray:
            return _sphere_distances(env.Y, spheres)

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
        if self.smooth and not sig and (isinstance(f, Always) or (isinstance(f, And) and f.weights is None)):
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
        if isinstance(f, (Eventually, Always)):
            return (Always if isinstance(f, Eventually) else Eventually)(flipped[0])
        pair = {Until: Release, Release: Until, Then: ThenDual, ThenDual: Then}[type(f)]
        return pair(*flipped)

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
        elif not sig and isinstance(f, Always):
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

    def unary_kernel(self, f: Formula, sig: bool) -> Callable[..., np.ndarray]:
        is_f = isinstance(f, Eventually)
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
        if self.smooth:
            fn = partial(getattr(_smooth, name), k1=self.k1, k2=self.k2, rho_max=self.rho_max, full=sig)
            return lambda env, a, b: fn(a, b)
        fn = getattr(_exact, f"{name}_{'sig' if sig else 'v0'}")
        rho_max = self.rho_max
        if not sig:
            scratch = _exact.Scratch()  # per step: the prefix buffer, reused while the batch shape stays
            return lambda env, a, b: fn(a, b, rho_max, scratch)
        return lambda env, a, b: fn(a, b, rho_max)


#: largest block (elements) of sphere distances computed in one go; larger blocks leave the cache
_SPHERE_BLOCK = 8192


def _sphere_distances(P: np.ndarray, spheres: list[Sphere]) -> np.ndarray:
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


def _check_regions(formula: Formula, regions: Mapping[str, Any] | None) -> Mapping[str, Any]:
    names = formula.names
    if not names:
        return regions or {}
    if not regions:
        raise ValueError(ERR_NO_REGIONS.format(names=", ".join(sorted(names))))
    for name in sorted(names):
        if name not in regions:
            raise ValueError(ERR_MISSING_REGION.format(name=name, given=", ".join(sorted(regions)) or "none"))
        if not callable(getattr(regions[name], "signed_distance", None)):
            raise ValueError(ERR_NOT_REGION.format(name=name, value=regions[name]))
    return regions


def _straight_line(steps: list[_Step]) -> Callable[[_Env], np.ndarray]:
    """The tape as one generated function ``r0 = s0(env); r1 = s1(env, r0); ...; return rN``.

    Generated straight-line code costs ~0.1 us a step against ~0.45 us for an
    interpreting loop: a tenth of the whole evaluation for case 1.
    """
    lines = ["def run(env):"]
    for i, (_, args) in enumerate(steps):
        lines.append(f"    r{i} = s{i}(env{''.join(f', r{a}' for a in args)})")
    lines.append(f"    return r{len(steps) - 1}")
    namespace = {f"s{i}": fn for i, (fn, _) in enumerate(steps)}
    exec("\n".join(lines), namespace)  # noqa: S102 - our own text, names only
    return namespace["run"]


def _batch(Y: Any, room: float) -> tuple[np.ndarray, bool, bool]:
    """``Y`` as a float (M, T, D) array, whether it was one (T, D) trajectory, and whether
    every point has norm at most ``room`` (then no predicate value needs clipping)."""
    try:
        Y = np.asarray(Y, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(ERR_NOT_ARRAY.format(value=exc)) from None
    single = Y.ndim == 2
    if single:
        Y = Y[None]
    elif Y.ndim != 3:
        raise ValueError(ERR_NDIM.format(shape=Y.shape))
    if 0 in Y.shape:
        raise ValueError(ERR_EMPTY.format(shape=Y.shape[1:] if single else Y.shape))
    if Y.flags.c_contiguous:
        # One BLAS call: NaN and inf propagate into the sum of squares, and every point's norm
        # is at most the whole batch's, sqrt(sum y^2). Overflow (|y| > 1e154) falls through.
        flat = Y.reshape(-1)
        ss = float(np.dot(flat, flat))
        if room >= 0.0 and ss <= room * room:
            return Y, single, True
        if math.isfinite(ss) and room < 0.0:
            return Y, single, False  # clipping on anyway (unbounded regions): only finiteness matters
    # NaN and inf propagate into max/min: one check for both, no |Y| temporary
    hi, lo = float(Y.max()), float(Y.min())
    if not (math.isfinite(hi) and math.isfinite(lo)):
        raise ValueError(ERR_NAN.format(count=int(np.size(Y) - np.isfinite(Y).sum())))
    return Y, single, math.sqrt(Y.shape[2]) * max(hi, -lo) <= room


def compile_formula(
    formula: Formula,
    *,
    regions: Mapping[str, Any] | None = None,
    smooth: bool = False,
    k1: float | None = None,
    k2: float | None = None,
    rho_max: float = DEFAULT_RHO_MAX,
    signal: bool = False,
) -> Callable[[np.ndarray], Any]:
    """Compile ``formula`` into a batch evaluator.

    Parameters
    ----------
    formula : Formula
    regions : mapping, optional
        Name -> region (``signed_distance(P)``), for named and ``dist`` predicates.
    smooth : bool
        Smoothed robustness on ``formula.nnf()`` (SPEC section 4).
    k1, k2 : float, optional
        Soft-min and soft-max sharpness (default ``DEFAULT_K1``, ``DEFAULT_K2``).
    rho_max : float
        Robustness of ``true`` and of an empty min; bound of every value.
    signal : bool
        Return the whole signal ``(M, T)`` instead of the value at ``t = 0``.

    Returns
    -------
    callable
        ``evaluate(Y)``: ``Y (M, T, D) -> (M,)`` (``(M, T)`` with ``signal``);
        a single ``(T, D)`` trajectory gives a float (``(T,)``).

    Raises
    ------
    ValueError
        Bad parameters or missing regions (now), bad ``Y`` (at call time).
    """
    if not isinstance(formula, Formula):
        raise TypeError(ERR_FORMULA.format(value=formula))
    rho = _parameter(rho_max, "rho_max")
    k1v = _parameter(DEFAULT_K1 if k1 is None else k1, "k1")
    k2v = _parameter(DEFAULT_K2 if k2 is None else k2, "k2")
    bound = _check_regions(formula, regions)
    tree = formula.nnf() if smooth else formula
    comp = _Compiler(bound, bool(smooth), k1v, k2v, rho)
    out = comp.node(tree, signal)
    if not smooth:
        # Exact min/max/negation commute with the symmetric clip to [-rho_max, rho_max] (bitwise:
        # they only select and negate values, and the constants +-rho_max are inside), so unweighted
        # exact formulas clip once, here, instead of at every predicate.
        out = comp.emit(("clip", out), lambda env, x: env.clip(x), (out,))
    run = _straight_line(comp.steps[: out + 1])
    columns = sorted(comp.columns.items())
    region_dims = sorted(comp.region_dims.items())

    rho, reach, planes = comp.rho_max, comp.reach, comp.planes

    if _uclip is not None:
        lo, hi = np.array(-rho), np.array(rho)  # 0-d arrays: no scalar conversion per call

        def clip(x: np.ndarray) -> np.ndarray:
            return _uclip(x, lo, hi)
    else:  # pragma: no cover - numpy without the clip ufunc
        def clip(x: np.ndarray) -> np.ndarray:
            return np.minimum(np.maximum(x, -rho), rho)

    # |predicate value| <= |y| + reach: no clipping while every point's norm is <= rho - reach
    room = rho - reach if math.isfinite(reach) else -1.0

    def evaluate(Y: Any) -> Any:
        Y, single, inside = _batch(Y, room)
        D = Y.shape[2]
        for axis, pred in columns:
            if axis >= D:
                raise ValueError(ERR_COLUMN.format(pred=pred, coord="xyz"[axis], axis=axis, D=D))
        for name, dim in region_dims:
            if dim and dim != D:
                raise ValueError(ERR_REGION_DIM.format(name=name, dim=dim, D=D))
        if planes:
            # Coordinate planes made contiguous once: every x/y/z slice is then a contiguous array.
            Y = np.ascontiguousarray(Y.transpose(2, 0, 1)).transpose(1, 2, 0)
        env = _Env(Y, _identity if inside else clip)
        result = run(env)
        if single:
            return result[0] if signal else float(result[0])
        return result

    return evaluate


def evaluate(
    formula: Formula,
    Y: Any,
    *,
    signal: bool = False,
    smooth: bool = False,
    k1: float | None = None,
    k2: float | None = None,
    regions: Mapping[str, Any] | None = None,
    rho_max: float = DEFAULT_RHO_MAX,
) -> Any:
    """One-off evaluation: ``compile_formula(...)(Y)``."""
    return compile_formula(formula, regions=regions, smooth=smooth, k1=k1, k2=k2, rho_max=rho_max, signal=signal)(Y)
