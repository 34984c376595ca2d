"""Exact and smoothed robustness of wTLTL formulas, vectorised over a batch.

:func:`compile_formula` turns a formula into a flat list of numpy steps (a
"tape", built by :mod:`pibb_tl.logic._compiler`) evaluated for a whole batch
``Y (M, T, D)`` at once. A top-level ``(A T B) & (!B U A) & G !O`` costs O(T),
and only a temporal operator nested under another one pays for its signal
(O(T) exact, windows included; O(T W) smoothed U/T/R/D with a window of W
samples, O(T^2) without, still vectorised). Importing this module installs
:func:`compile_formula` as the evaluator of every ``Formula``
(``Formula.robustness``, ``signal``, ``compile``).

Conventions (SPEC sections 3 and 4; ``docs/grammar.md``):

* predicate values are clipped to ``[-rho_max, rho_max]``: ``rho_max`` stands
  for infinity, so it must bound every value. This makes the SPEC's linear
  recursions agree exactly with the closed forms (``min(psi, rho_max) = psi``).
* smoothed robustness is evaluated on ``formula.nnf()``, which makes it a
  lower bound of the exact robustness (SPEC thm. 2).
"""

from __future__ import annotations

import math
from typing import Any, Callable, Mapping

import numpy as np

from pibb_tl.errors import PibbTlError
from pibb_tl.logic._compiler import ERR_FORMULA, Compiler, Env
from pibb_tl.logic._formula import Formula, install_compiler

__all__ = ["DEFAULT_K1", "DEFAULT_K2", "DEFAULT_RHO_MAX", "compile_formula", "evaluate"]

#: soft-min sharpness; measured on case 1, see docs/grammar.md
DEFAULT_K1 = 75.0
#: soft-max sharpness; measured on case 1, see docs/grammar.md
DEFAULT_K2 = 75.0
#: the stand-in for infinity: robustness of ``true`` and of an empty min, bound of every value
DEFAULT_RHO_MAX = 1e3
#: largest accepted k or rho_max; keeps every masked product far from overflow
MAX_PARAMETER = 1e12

ERR_PARAM = "{name} must be a positive finite number (at most 1e12); got {value!r}"
ERR_DT = "dt must be a positive finite number of seconds; got {value!r}"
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

# The clip ufunc itself: one call for both bounds, without np.clip's Python wrapper.
_uclip = getattr(getattr(getattr(np, "_core", None), "umath", None), "clip", None) or getattr(
    getattr(getattr(np, "core", None), "umath", None), "clip", None)


def _identity(x: np.ndarray) -> np.ndarray:
    return x


def _parameter(value: Any, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise PibbTlError(ERR_PARAM.format(name=name, value=value)) from None
    if isinstance(value, bool) or not (math.isfinite(v) and 0.0 < v <= MAX_PARAMETER):
        raise PibbTlError(ERR_PARAM.format(name=name, value=value))
    return v


def _check_regions(formula: Formula, regions: Mapping[str, Any] | None) -> Mapping[str, Any]:
    names = formula.names
    if not names:
        return regions or {}
    if not regions:
        raise PibbTlError(ERR_NO_REGIONS.format(names=", ".join(sorted(names))))
    for name in sorted(names):
        if name not in regions:
            raise PibbTlError(ERR_MISSING_REGION.format(name=name, given=", ".join(sorted(regions)) or "none"))
        if not callable(getattr(regions[name], "signed_distance", None)):
            raise PibbTlError(ERR_NOT_REGION.format(name=name, value=regions[name]))
    return regions


def _straight_line(steps: list[tuple[Callable[..., np.ndarray], tuple[int, ...]]]) -> Callable[[Env], np.ndarray]:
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


#: largest batch whose norm check is one BLAS dot: OpenBLAS runs a longer dot on threads, and on
#: a busy machine a threaded call can take milliseconds (measured: 5 ms for 20000 entries, 3 us
#: unthreaded); above this, numpy's own max/min (no threads, about 2x the unthreaded dot)
_DOT_MAX = 8192


def _batch(Y: Any, room: float) -> tuple[np.ndarray, bool, bool]:
    """``Y`` as a float (M, T, D) array, whether it was one (T, D) trajectory, and whether
    every point has norm at most ``room`` (then no predicate value needs clipping)."""
    try:
        Y = np.asarray(Y, dtype=float)
    except (TypeError, ValueError) as exc:
        raise PibbTlError(ERR_NOT_ARRAY.format(value=exc)) from None
    single = Y.ndim == 2
    if single:
        Y = Y[None]
    elif Y.ndim != 3:
        raise PibbTlError(ERR_NDIM.format(shape=Y.shape))
    if 0 in Y.shape:
        raise PibbTlError(ERR_EMPTY.format(shape=Y.shape[1:] if single else Y.shape))
    if Y.flags.c_contiguous and Y.size <= _DOT_MAX:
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
        raise PibbTlError(ERR_NAN.format(count=int(np.size(Y) - np.isfinite(Y).sum())))
    return Y, single, math.sqrt(Y.shape[2]) * max(hi, -lo) <= room


def compile_formula(
    formula: Formula,
    *,
    regions: Mapping[str, Any] | None = None,
    smooth: bool = False,
    k1: float | None = None,
    k2: float | None = None,
    rho_max: float | None = None,
    signal: bool = False,
    dt: float | None = None,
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
    rho_max : float, optional
        Robustness of ``true`` and of an empty min; bound of every value
        (default ``DEFAULT_RHO_MAX``).
    signal : bool
        Return the whole signal ``(M, T)`` instead of the value at ``t = 0``.
    dt : float, optional
        Sampling period of ``Y`` in seconds; required when the formula has
        time windows (there is no default: a wrong one would silently
        rescale every window), ignored otherwise.

    Returns
    -------
    callable
        ``evaluate(Y)``: ``Y (M, T, D) -> (M,)`` (``(M, T)`` with ``signal``);
        a single ``(T, D)`` trajectory gives a float (``(T,)``).

    Raises
    ------
    PibbTlError
        Bad parameters, missing regions or ``dt``, a window without samples
        (now); bad ``Y`` (at call time). A ``ValueError``.
    """
    if not isinstance(formula, Formula):
        raise TypeError(ERR_FORMULA.format(value=formula))
    rho = _parameter(DEFAULT_RHO_MAX if rho_max is None else rho_max, "rho_max")
    k1v = _parameter(DEFAULT_K1 if k1 is None else k1, "k1")
    k2v = _parameter(DEFAULT_K2 if k2 is None else k2, "k2")
    dt = _sampling_period(dt)
    bound = _check_regions(formula, regions)
    tree = formula.nnf() if smooth else formula
    comp = Compiler(bound, bool(smooth), k1v, k2v, rho, dt)
    out = comp.node(tree, signal)
    if not smooth:
        # Exact min/max/negation commute with the symmetric clip to [-rho_max, rho_max] (bitwise:
        # they only select and negate values, and the constants +-rho_max are inside), so unweighted
        # exact formulas clip once, here, instead of at every predicate.
        out = comp.emit(("clip", out), lambda env, x: env.clip(x), (out,))
    return _evaluator(comp, _straight_line(comp.steps[: out + 1]), signal)


def _sampling_period(dt: Any) -> float | None:
    """``dt`` (s) as a float, checked: finite and positive; None stays None."""
    if dt is None:
        return None
    try:
        dtv = float(dt)
    except (TypeError, ValueError):
        raise PibbTlError(ERR_DT.format(value=dt)) from None
    if isinstance(dt, bool) or not (math.isfinite(dtv) and dtv > 0.0):
        raise PibbTlError(ERR_DT.format(value=dt))
    return dtv


def _clipper(rho: float) -> Callable[[np.ndarray], np.ndarray]:
    """The clip of a value to ``[-rho, rho]``."""
    if _uclip is not None:
        lo, hi = np.array(-rho), np.array(rho)  # 0-d arrays: no scalar conversion per call

        def clip(x: np.ndarray) -> np.ndarray:
            return _uclip(x, lo, hi)
    else:  # pragma: no cover - numpy without the clip ufunc
        def clip(x: np.ndarray) -> np.ndarray:
            return np.minimum(np.maximum(x, -rho), rho)
    return clip


def _evaluator(comp: Compiler, run: Callable[[Env], Any], signal: bool) -> Callable[[np.ndarray], Any]:
    """The batch evaluator of a compiled tape ``run``: checks ``Y`` against what the tape reads, runs it."""
    columns = sorted(comp.columns.items())
    region_dims = sorted(comp.region_dims.items())
    rho, reach, planes = comp.rho_max, comp.reach, comp.planes
    clip = _clipper(rho)
    # |predicate value| <= |y| + reach: no clipping while every point's norm is <= rho - reach
    room = rho - reach if math.isfinite(reach) else -1.0

    def evaluate(Y: Any) -> Any:
        Y, single, inside = _batch(Y, room)
        D = Y.shape[2]
        for axis, pred in columns:
            if axis >= D:
                raise PibbTlError(ERR_COLUMN.format(pred=pred, coord="xyz"[axis], axis=axis, D=D))
        for name, dim in region_dims:
            if dim and dim != D:
                raise PibbTlError(ERR_REGION_DIM.format(name=name, dim=dim, D=D))
        if planes:
            # Coordinate planes made contiguous once: every x/y/z slice is then a contiguous array.
            Y = np.ascontiguousarray(Y.transpose(2, 0, 1)).transpose(1, 2, 0)
        env = Env(Y, _identity if inside else clip)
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
    rho_max: float | None = None,
    dt: float | None = None,
) -> Any:
    """One-off evaluation: ``compile_formula(...)(Y)``, compiled afresh (``Formula.robustness`` caches)."""
    return compile_formula(formula, regions=regions, smooth=smooth, k1=k1, k2=k2, rho_max=rho_max,
                           signal=signal, dt=dt)(Y)


install_compiler(compile_formula)
