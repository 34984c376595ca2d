"""The base of every formula node: structure, rewriting, printing, evaluation entry points.

The node classes live in :mod:`pibb_tl.logic.syntax`; this module holds what
they share and what depends on no node class: the :class:`Formula` base (tree
walking and rewriting, negation normal form entry, operator precedence for
printing, the public evaluation methods and their cache), time windows
(:class:`Interval`) and the name rules of regions.

Evaluation is compiled by :mod:`pibb_tl.logic.robustness`, which imports the
tree modules and installs its compiler here (:func:`install_compiler`) when it
is imported; ``pibb_tl.logic`` imports it. The tree modules never import the
compiler, so the two form no import cycle.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Iterator, Mapping

import numpy as np

from pibb_tl.errors import PibbTlError

if TYPE_CHECKING:  # pragma: no cover
    from pibb_tl.regions import Region

__all__ = [
    "Formula", "Interval", "RESERVED_WORDS", "OPERATOR_LETTERS", "is_valid_name", "name_error",
    "install_compiler", "EVALUATOR_CACHE_SIZE", "MIN_WEIGHT", "MAX_WEIGHT", "check_weight",
]

#: words that can never name a region: the word operators, the constants, ``dist`` and the coordinates
RESERVED_WORDS = frozenset({"true", "false", "not", "and", "or", "dist", "x", "y", "z"})
#: operator letters; they may also name regions (case 2 has a region ``G``)
OPERATOR_LETTERS = frozenset({"F", "G", "U", "T", "R", "D"})
# ASCII only: a name must read the same in every editor and terminal (no look-alike letters).
_NAME_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")

ERR_NAME = ("{name!r} is not a valid region name (ASCII letters, digits and '_', not starting "
            "with a digit; not one of the reserved words {reserved})")
ERR_INTERVAL = "time window [{lo}, {hi}]: {why}"
ERR_BOUND_NUMBER = "bounds must be finite numbers of seconds"
ERR_BOUND_NEGATIVE = "bounds must be >= 0 (the window starts at or after the current time)"
ERR_BOUND_ORDER = "the start must not exceed the end"
ERR_EMPTY_WINDOW = ("time window {window} s holds no sample at dt = {dt} s "
                    "(samples lie at multiples of dt); widen it")
ERR_NO_COMPILER = "pibb_tl.logic.robustness is not imported; import pibb_tl.logic"

#: compiled evaluators kept per formula (one per distinct set of evaluation settings)
EVALUATOR_CACHE_SIZE = 16
#: |q - round(q)| below this (relative) makes a bound/dt ratio q that integer (3 / 0.01 = 299.99..)
_STEP_TOLERANCE = 1e-9
_MAX_STEPS = 2.0**62

#: Weights must lie in [MIN_WEIGHT, MAX_WEIGHT]. The aggregation scales operands by
#: ``wb_i = w_i / sum w`` and ``1 - wb_i``; within these bounds (a ratio of at most 1e12)
#: neither rounds to 0 for any operand count a formula can have, so a weight never turns
#: a robustness into 0 (``@1e308`` did: the sum overflowed) and the sign stays that of
#: the unweighted formula.
MIN_WEIGHT = 1e-6
MAX_WEIGHT = 1e6
ERR_WEIGHT = (f"weight must be a positive number between {MIN_WEIGHT:g} and {MAX_WEIGHT:g}; "
              "got {value!r}")


def is_valid_name(name: Any) -> bool:
    """Whether ``name`` can name a region in a formula (ASCII identifier, not reserved)."""
    return isinstance(name, str) and bool(_NAME_RE.match(name)) and name not in RESERVED_WORDS


def name_error(name: Any) -> str:
    """The message for a name that :func:`is_valid_name` refuses."""
    return ERR_NAME.format(name=name, reserved=", ".join(sorted(RESERVED_WORDS)))


def check_weight(value: Any) -> float:
    """``value`` as a float weight.

    Raises
    ------
    PibbTlError
        When ``value`` is not a number in ``[MIN_WEIGHT, MAX_WEIGHT]``.
    """
    try:
        w = float(value)
    except (TypeError, ValueError):
        raise PibbTlError(ERR_WEIGHT.format(value=value)) from None
    if isinstance(value, bool) or not (MIN_WEIGHT <= w <= MAX_WEIGHT):  # NaN fails both
        raise PibbTlError(ERR_WEIGHT.format(value=value))
    return w


def fmt_number(value: float) -> str:
    """Shortest text that reads back to the same float; integers without ``.0``."""
    if value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    return repr(value)


# Printing precedence, low to high; an operand printed below its slot gets parentheses.
P_IMPLIES, P_OR, P_AND, P_BINARY, P_UNARY, P_ATOM = range(6)

_compiler: Callable[..., Callable[[Any], Any]] | None = None


def install_compiler(compile_formula: Callable[..., Callable[[Any], Any]]) -> None:
    """Make ``compile_formula`` the evaluator of every :class:`Formula` (called by ``robustness``)."""
    global _compiler
    _compiler = compile_formula


@dataclass(frozen=True)
class Interval:
    """A closed time window ``[lo, hi]`` in seconds, relative to the current time.

    ``F[lo,hi] a`` looks at the samples whose time lies in ``[t + lo, t + hi]``
    (``docs/grammar.md``). Both bounds are finite and ``0 <= lo <= hi``.
    """

    lo: float
    hi: float

    def __post_init__(self) -> None:
        bounds = []
        for value in (self.lo, self.hi):
            try:
                v = float(value)
            except (TypeError, ValueError):
                v = math.nan
            if isinstance(value, bool) or not math.isfinite(v):
                raise PibbTlError(ERR_INTERVAL.format(lo=self.lo, hi=self.hi, why=ERR_BOUND_NUMBER))
            bounds.append(v + 0.0)  # -0.0 prints as 0
        lo, hi = bounds
        if lo < 0:
            raise PibbTlError(ERR_INTERVAL.format(lo=self.lo, hi=self.hi, why=ERR_BOUND_NEGATIVE))
        if lo > hi:
            raise PibbTlError(ERR_INTERVAL.format(lo=self.lo, hi=self.hi, why=ERR_BOUND_ORDER))
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)

    def __str__(self) -> str:
        return f"[{fmt_number(self.lo)},{fmt_number(self.hi)}]"

    def steps(self, dt: float) -> tuple[int, int]:
        """Sample offsets ``(first, last)`` of the window for sampling period ``dt``.

        The samples ``t + j`` with ``lo <= j * dt <= hi``; a ratio within
        ``1e-9`` (relative) of an integer counts as that integer, so
        ``3 / 0.01`` is 300 steps.

        Parameters
        ----------
        dt : float
            Sampling period (s).

        Returns
        -------
        tuple of int
            ``(first, last)``, ``first <= last``.

        Raises
        ------
        PibbTlError
            When no sample lies in the window.
        """
        # Beyond 2^62 samples every window outlasts any trace; the cap keeps the integers finite.
        first, last = _ceil_steps(min(self.lo / dt, _MAX_STEPS)), _floor_steps(min(self.hi / dt, _MAX_STEPS))
        if first > last:
            raise PibbTlError(ERR_EMPTY_WINDOW.format(window=self, dt=dt))
        return first, last


def _near_integer(q: float) -> int | None:
    r = round(q)
    return int(r) if abs(q - r) <= _STEP_TOLERANCE * max(1.0, abs(q)) else None


def _ceil_steps(q: float) -> int:
    r = _near_integer(q)
    return r if r is not None else int(math.ceil(q))


def _floor_steps(q: float) -> int:
    r = _near_integer(q)
    return r if r is not None else int(math.floor(q))


class Formula:
    """Base class of every wTLTL formula node.

    A formula is an immutable tree (frozen dataclasses): equal trees compare
    equal and hash alike, and ``str(f)`` parses back to ``f``. Evaluation is
    reached through :meth:`robustness`, :meth:`signal` and :meth:`compile`;
    the first two reuse a compiled evaluator (see :meth:`robustness`).
    """

    __slots__ = ()
    _prec = P_ATOM

    # -- structure -------------------------------------------------------------
    @property
    def children(self) -> tuple["Formula", ...]:
        """Direct sub-formulas, left to right."""
        return ()

    def _rebuild(self, children: tuple["Formula", ...]) -> "Formula":
        """This node with ``children`` in place of its own (same operator, weights, window)."""
        return self

    def walk(self) -> Iterator["Formula"]:
        """Every node of the tree, in pre-order (the node, then its children left to right).

        Examples
        --------
        >>> from pibb_tl.logic import parse
        >>> [str(g) for g in parse("F A & !B").walk()]
        ['F A & !B', 'F A', 'A', '!B', 'B']
        """
        stack: list[Formula] = [self]
        while stack:
            node = stack.pop()
            yield node
            stack.extend(reversed(node.children))

    def replace(self, fn: Callable[["Formula"], "Formula | None"]) -> "Formula":
        """The formula with sub-formulas rewritten by ``fn``, top-down.

        Parameters
        ----------
        fn : callable
            ``fn(g)`` returns the formula to put in place of ``g``, or None to
            keep ``g`` and rewrite inside it. A replacement is used as it is
            (``fn`` is not applied inside it again).

        Returns
        -------
        Formula
            Nodes whose children did not change are kept (the result is
            ``self`` when nothing changed).

        Raises
        ------
        TypeError
            When ``fn`` returns something other than a Formula or None.

        Examples
        --------
        >>> from pibb_tl.logic import parse, Atom
        >>> str(parse("F A & G !A").replace(lambda g: Atom("B") if g == Atom("A") else None))
        'F B & G !B'
        """
        new = fn(self)
        if new is not None:
            if not isinstance(new, Formula):
                raise TypeError(f"replace: fn must return a Formula or None; got {new!r}")
            return new
        children = self.children
        if not children:
            return self
        rewritten = tuple(c.replace(fn) for c in children)
        if all(a is b for a, b in zip(rewritten, children)):
            return self
        return self._rebuild(rewritten)

    @property
    def names(self) -> frozenset[str]:
        """Region names used by named and ``dist`` predicates."""
        return frozenset(n for node in self.walk() if (n := node._region_name()) is not None)

    @property
    def axes(self) -> frozenset[int]:
        """Coordinate columns read by comparison predicates."""
        return frozenset(a for node in self.walk() if (a := node._axis()) is not None)

    @property
    def timed(self) -> bool:
        """Whether some operator has a time window (evaluation then needs ``dt``)."""
        return any(getattr(node, "interval", None) is not None for node in self.walk())

    def _region_name(self) -> str | None:
        return None

    def _axis(self) -> int | None:
        return None

    # -- negation normal form ----------------------------------------------------
    def nnf(self) -> "Formula":
        """Equivalent formula with ``!`` only directly above predicates.

        Uses the exact dualities of SPEC section 4, so the exact robustness is
        unchanged (to rounding): ``!F a = G !a``, ``!G a = F !a`` (same
        window), ``!and_w(a..) = or_w(!a..)`` (same weights), ``!or_w = and_w !``,
        ``!(a U b) = !a R !b``, ``!(a T b) = !a D !b`` (and back, same window),
        ``a => b = !a | b``, ``!(a => b) = a & !b``, ``!true = false``.
        """
        return self._nnf(False)

    def _nnf(self, negate: bool) -> "Formula":
        raise NotImplementedError

    # -- printing ------------------------------------------------------------------
    def __str__(self) -> str:
        return self._text()

    def _text(self) -> str:
        raise NotImplementedError

    def _operand(self, child: "Formula", prec: int) -> str:
        # Parentheses where precedence needs them, and for readability where it does not:
        # comparisons under F/G/U (``F (x > 0)``), binary temporal operators under & | =>.
        if (child._prec < prec or (child._is_comparison() and prec >= P_BINARY)
                or (child._prec == P_BINARY and self._prec < P_BINARY)):
            return f"({child._text()})"
        return child._text()

    def _is_comparison(self) -> bool:
        return False

    # -- pickling: the evaluator cache holds generated code, which does not pickle ---------
    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state.pop("_evaluators", None)
        return state

    # -- evaluation ------------------------------------------------------------------
    def robustness(
        self,
        Y: Any,
        *,
        smooth: bool = False,
        k1: float | None = None,
        k2: float | None = None,
        regions: Mapping[str, "Region"] | None = None,
        rho_max: float | None = None,
        dt: float | None = None,
    ) -> float | np.ndarray:
        """Robustness at ``t = 0`` of trajectories ``Y``.

        Parameters
        ----------
        Y : array_like, shape (T, D) or (M, T, D)
            Trajectories sampled every ``dt`` seconds; columns 0, 1, 2 are ``x, y, z``.
        smooth : bool
            Smoothed robustness (SPEC section 4, on the NNF) instead of exact.
        k1, k2 : float, optional
            Soft-min / soft-max sharpness; default ``DEFAULT_K1``, ``DEFAULT_K2``.
        regions : mapping, optional
            Region name -> region with ``signed_distance``; needed for named
            and ``dist`` predicates.
        rho_max : float, optional
            Stand-in for infinity: robustness of ``true`` and of an empty min;
            default ``DEFAULT_RHO_MAX`` (1e3).
        dt : float, optional
            Sampling period of ``Y`` in seconds. Required when the formula has
            time windows (``F[0,3] A``: seconds); ignored otherwise.

        Returns
        -------
        float or ndarray of shape (M,)

        Notes
        -----
        The compiled evaluator is kept on the formula (a formula is immutable),
        one per distinct ``(smooth, k1, k2, rho_max, dt)`` and set of regions,
        at most ``EVALUATOR_CACHE_SIZE``. The regions are keyed by the
        objects the formula names, not by the mapping: a mapping changed
        between calls is looked up afresh, and an evaluator is reused only for
        the same region objects (or, for hashable regions, equal ones: the
        library's regions are frozen values). A region must not change shape
        while in use, as for any hashed value (``docs/grammar.md``, "Cache").
        """
        return self._evaluator(False, smooth, k1, k2, regions, rho_max, dt)(Y)

    def signal(self, Y: Any, **settings: Any) -> np.ndarray:
        """Robustness at every start index: shape (T,) or (M, T).

        ``Y`` and the keyword arguments (``smooth``, ``k1``, ``k2``,
        ``regions``, ``rho_max``, ``dt``) are those of :meth:`robustness`,
        whose evaluator cache this shares.
        """
        return self._evaluator(True, **settings)(Y)

    def compile(self, **settings: Any) -> Callable[[np.ndarray], np.ndarray]:
        """A fast evaluator ``Y (M, T, D) -> (M,)`` (or ``(M, T)`` with ``signal=True``).

        :func:`pibb_tl.logic.compile_formula` bound to this formula, with its
        keyword arguments (``regions``, ``smooth``, ``k1``, ``k2``,
        ``rho_max``, ``signal``, ``dt``). Regions, smoothing, ``rho_max`` and
        ``dt`` are bound once; each region's signed distance is computed once
        per call however often the formula names it. A ``(T, D)`` input gives
        a float (or ``(T,)``). Always compiles afresh.
        """
        if _compiler is None:  # pragma: no cover - pibb_tl.logic always installs it
            raise RuntimeError(ERR_NO_COMPILER)
        return _compiler(self, **settings)

    def _evaluator(self, signal: bool, smooth: bool = False, k1: Any = None, k2: Any = None,
                   regions: Mapping[str, Any] | None = None, rho_max: Any = None,
                   dt: Any = None) -> Callable[[Any], Any]:
        """The cached evaluator for these settings (compiled on a miss)."""
        d = self.__dict__
        cache = d.get("_evaluators")
        if cache is None:
            cache = d["_evaluators"] = {}
            d["_sorted_names"] = tuple(sorted(self.names))
        settings = (signal, smooth, k1, k2, rho_max, dt)
        try:
            # The region objects the formula names, by identity: an entry holds them (and its
            # evaluator captured them), so their ids cannot be reused while the entry lives.
            objs = tuple(regions[n] for n in d["_sorted_names"]) if regions else ()
            key = (settings, tuple(map(id, objs)))
            hit = cache.get(key)
        except (KeyError, TypeError):
            hit = key = None  # a missing region (the compiler says which) or unhashable settings
        if hit is not None:
            return hit[1]
        if key is not None:
            try:  # equal hashable regions, e.g. a mapping rebuilt from the same frozen regions
                hit = cache.get((settings, objs))
            except TypeError:
                pass
        if hit is None:
            hit = (objs if key is not None else (), self.compile(
                regions=regions, smooth=smooth, k1=k1, k2=k2, rho_max=rho_max, signal=signal, dt=dt))
            if key is None:
                return hit[1]
            try:
                cache[(settings, objs)] = hit
            except TypeError:
                pass
        # This entry holds these very objects, whatever entry the evaluator came from.
        cache[key] = hit if hit[0] is objs else (objs, hit[1])
        while len(cache) > 2 * EVALUATOR_CACHE_SIZE:
            del cache[next(iter(cache))]  # the oldest entry (dicts keep insertion order)
        return hit[1]
