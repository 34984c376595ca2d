"""wTLTL abstract syntax: immutable formula trees, ``str()``, negation normal form.

Grammar (SPEC section 2, text form in ``docs/grammar.md``)::

    phi := true | false | p | !phi | and_w(phi..) | or_w(phi..) | phi => phi
         | F[I] phi | G[I] phi | phi U[I] phi | phi T[I] phi | phi R[I] phi | phi D[I] phi

``[I]`` is an optional time window ``[a,b]`` in seconds (:class:`Interval`);
without it an operator ranges over the rest of the trace. ``R`` (release) and
``D`` (dual of then) appear in negation normal form, SPEC section 4. Nodes are
frozen dataclasses: equal trees compare equal and hash alike, and ``str(f)``
parses back to ``f``. The shared base, :class:`Formula`, is in
:mod:`pibb_tl.logic._formula`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from pibb_tl.errors import PibbTlError
from pibb_tl.logic._formula import (
    P_AND, P_BINARY, P_IMPLIES, P_OR, P_UNARY, Formula, Interval, check_weight, fmt_number, is_valid_name,
    name_error,
)

__all__ = [
    "Top", "Bottom", "Atom", "Coord", "Dist", "Compare", "Not", "And", "Or",
    "Implies", "Eventually", "Always", "Until", "Then", "Release", "ThenDual",
]

COORDINATES = ("x", "y", "z")
COMPARISONS = ("<", "<=", ">", ">=")

ERR_AXIS = "coordinate axis must be 0, 1 or 2 (x, y, z); got {axis!r}"
ERR_OP = "comparison must be one of <, <=, >, >=; got {op!r}"
ERR_VALUE = "comparison threshold must be a finite number; got {value!r}"
ERR_ARITY = "{cls} needs at least 2 operands; got {n}"
ERR_OPERAND = "{cls} operands must be Formula objects; got {value!r}"
ERR_WEIGHTS_LEN = "{cls} has {n} operands but {w} weights"
ERR_TERM = "comparison term must be Coord or Dist; got {value!r}"


def _check_operand(node: Formula, value: Any) -> None:
    if not isinstance(value, Formula):
        raise PibbTlError(ERR_OPERAND.format(cls=type(node).__name__, value=value))


class _Operator(Formula):
    """A node with a printed symbol and a dual, both given in the class statement.

    ``class Until(_Temporal, symbol="U", dual="Release")``: the dual is named, not
    referenced, because it may be defined further down.
    """

    __slots__ = ()
    _symbol = ""
    _dual_name = ""

    def __init_subclass__(cls, *, symbol: str | None = None, dual: str | None = None, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if symbol is not None:
            cls._symbol = symbol
        if dual is not None:
            cls._dual_name = dual

    def _dual_class(self) -> type:
        """The class of the dual operator (true <-> false, And <-> Or, F <-> G, U <-> R, T <-> D)."""
        return globals()[self._dual_name]


# ----------------------------------------------------------------------------- leaves
class _Constant(_Operator):
    __slots__ = ()

    def _nnf(self, negate: bool) -> Formula:
        return self._dual_class()() if negate else self

    def _text(self) -> str:
        return self._symbol


@dataclass(frozen=True)
class Top(_Constant, symbol="true", dual="Bottom"):
    """``true``: robustness ``rho_max``."""


@dataclass(frozen=True)
class Bottom(_Constant, symbol="false", dual="Top"):
    """``false``: robustness ``-rho_max``."""


class _Predicate(Formula):
    __slots__ = ()

    def _nnf(self, negate: bool) -> Formula:
        return Not(self) if negate else self


@dataclass(frozen=True)
class Atom(_Predicate):
    """Named predicate "inside region ``name``": robustness ``-sd(y_t, region)``."""

    name: str

    def __post_init__(self) -> None:
        if not is_valid_name(self.name):
            raise PibbTlError(name_error(self.name))

    def _region_name(self) -> str | None:
        return self.name

    def _text(self) -> str:
        # A region named U, T, R or D must not be read as a binary operator after F/G.
        return f"({self.name})" if self.name in ("U", "T", "R", "D") else self.name


@dataclass(frozen=True)
class Coord:
    """Term: coordinate ``axis`` (0, 1, 2 = ``x, y, z``) of ``y_t``."""

    axis: int

    def __post_init__(self) -> None:
        if isinstance(self.axis, bool) or self.axis not in (0, 1, 2):
            raise PibbTlError(ERR_AXIS.format(axis=self.axis))

    def __str__(self) -> str:
        return COORDINATES[self.axis]


@dataclass(frozen=True)
class Dist:
    """Term: unsigned distance ``max(sd(y_t, region), 0)`` to region ``name`` (0 inside)."""

    name: str

    def __post_init__(self) -> None:
        if not is_valid_name(self.name):
            raise PibbTlError(name_error(self.name))

    def __str__(self) -> str:
        return f"dist({self.name})"


@dataclass(frozen=True)
class Compare(_Predicate):
    """Comparison predicate ``term op value``.

    Robustness ``value - term`` for ``<``/``<=`` and ``term - value`` for
    ``>``/``>=`` (strict and non-strict agree under robustness semantics).
    """

    term: Coord | Dist
    op: str
    value: float

    def __post_init__(self) -> None:
        if not isinstance(self.term, (Coord, Dist)):
            raise PibbTlError(ERR_TERM.format(value=self.term))
        if self.op not in COMPARISONS:
            raise PibbTlError(ERR_OP.format(op=self.op))
        try:
            value = float(self.value)
        except (TypeError, ValueError):
            raise PibbTlError(ERR_VALUE.format(value=self.value)) from None
        if not math.isfinite(value):
            raise PibbTlError(ERR_VALUE.format(value=self.value))
        object.__setattr__(self, "value", value)

    def _region_name(self) -> str | None:
        return self.term.name if isinstance(self.term, Dist) else None

    def _axis(self) -> int | None:
        return self.term.axis if isinstance(self.term, Coord) else None

    def _is_comparison(self) -> bool:
        return True

    def _text(self) -> str:
        return f"{self.term} {self.op} {fmt_number(self.value)}"


# ----------------------------------------------------------------------------- operators
@dataclass(frozen=True)
class Not(Formula):
    """``!arg``: robustness ``-arg``."""

    arg: Formula
    _prec = P_UNARY

    def __post_init__(self) -> None:
        _check_operand(self, self.arg)

    @property
    def children(self) -> tuple[Formula, ...]:
        return (self.arg,)

    def _rebuild(self, children: tuple[Formula, ...]) -> Formula:
        return Not(children[0])

    def _nnf(self, negate: bool) -> Formula:
        return self.arg._nnf(not negate)

    def _text(self) -> str:
        return "!" + self._operand(self.arg, P_UNARY)


# The shared bases below are frozen dataclasses holding the fields; each operator
# re-applies ``@dataclass(frozen=True)`` (inheriting the fields) so that its
# equality, hash, repr and frozenness are its own, as if written out in full.
@dataclass(frozen=True)
class _Nary(_Operator):
    """Shared code of ``And`` / ``Or``: operands and optional weights."""

    __slots__ = ()
    args: tuple[Formula, ...]
    weights: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        args = tuple(self.args)
        name = type(self).__name__
        if len(args) < 2:
            raise PibbTlError(ERR_ARITY.format(cls=name, n=len(args)))
        for a in args:
            _check_operand(self, a)
        object.__setattr__(self, "args", args)
        if self.weights is not None:
            weights = tuple(self.weights)
            if len(weights) != len(args):
                raise PibbTlError(ERR_WEIGHTS_LEN.format(cls=name, n=len(args), w=len(weights)))
            object.__setattr__(self, "weights", tuple(check_weight(w) for w in weights))

    @property
    def children(self) -> tuple[Formula, ...]:
        return self.args

    def _rebuild(self, children: tuple[Formula, ...]) -> Formula:
        return type(self)(children, self.weights)

    @property
    def normalized_weights(self) -> np.ndarray | None:
        """``wb_i = w_i / sum_j w_j``, or None when unweighted."""
        if self.weights is None:
            return None
        w = np.asarray(self.weights, dtype=float)
        return w / w.sum()

    def _nnf(self, negate: bool) -> Formula:
        # !and_w(a..) = or_w(!a..) with the same weights, and back
        args = tuple(a._nnf(negate) for a in self.args)
        return (self._dual_class() if negate else type(self))(args, self.weights)

    def _text(self) -> str:
        # Under weights an operand must bind tighter than '&', or '@' would attach inside it.
        prec = P_BINARY if self.weights is not None else self._prec + 1
        parts = [self._operand(a, prec) for a in self.args]
        if self.weights is not None:
            parts = [f"{p} @{fmt_number(w)}" for p, w in zip(parts, self.weights)]
        return f" {self._symbol} ".join(parts)


@dataclass(frozen=True)
class And(_Nary, symbol="&", dual="Or"):
    """``and_w(args)``: min (weighted: SPEC section 3 aggregation ``a_i``)."""

    _prec = P_AND


@dataclass(frozen=True)
class Or(_Nary, symbol="|", dual="And"):
    """``or_w(args)``: max (weighted: SPEC section 3 aggregation ``o_i``)."""

    _prec = P_OR


def _window(node: Formula) -> None:
    """Check and normalise a temporal node's ``interval`` (a pair of seconds is accepted)."""
    interval = node.interval  # type: ignore[attr-defined]
    if interval is None or isinstance(interval, Interval):
        return
    try:
        lo, hi = interval
    except (TypeError, ValueError):
        raise PibbTlError(f"{type(node).__name__} interval must be an Interval or a pair (lo, hi) "
                          f"of seconds; got {interval!r}") from None
    object.__setattr__(node, "interval", Interval(lo, hi))


def _window_text(node: Formula) -> str:
    """The window as printed after the operator's letter (empty for no window, and for ``=>``)."""
    interval = getattr(node, "interval", None)
    return "" if interval is None else str(interval)


@dataclass(frozen=True)
class _Binary(_Operator):
    __slots__ = ()
    left: Formula
    right: Formula
    _prec = P_BINARY

    def __post_init__(self) -> None:
        _check_operand(self, self.left)
        _check_operand(self, self.right)

    @property
    def children(self) -> tuple[Formula, ...]:
        return (self.left, self.right)

    def _rebuild(self, children: tuple[Formula, ...]) -> Formula:
        return type(self)(*children)

    def _text(self) -> str:
        # Right associative: ``a U b U c`` is ``a U (b U c)``.
        return (f"{self._operand(self.left, self._prec + 1)} {self._symbol}{_window_text(self)} "
                f"{self._operand(self.right, self._prec)}")


@dataclass(frozen=True)
class Implies(_Binary, symbol="=>"):
    """``left => right``: ``max(-left, right)``."""

    _prec = P_IMPLIES

    def _nnf(self, negate: bool) -> Formula:
        if negate:
            return And((self.left._nnf(False), self.right._nnf(True)))
        return Or((self.left._nnf(True), self.right._nnf(False)))


@dataclass(frozen=True)
class _Temporal(_Binary):
    """A binary temporal operator; its negation is its dual with both operands negated (same window)."""

    __slots__ = ()
    interval: Interval | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        _window(self)

    def _rebuild(self, children: tuple[Formula, ...]) -> Formula:
        return type(self)(children[0], children[1], self.interval)

    def dual(self, left: Formula, right: Formula) -> "_Temporal":
        """The dual operator (U <-> R, T <-> D) on ``left``, ``right``, with this window."""
        return self._dual_class()(left, right, self.interval)

    def _nnf(self, negate: bool) -> Formula:
        left, right = self.left._nnf(negate), self.right._nnf(negate)
        return self.dual(left, right) if negate else type(self)(left, right, self.interval)


@dataclass(frozen=True)
class Until(_Temporal, symbol="U", dual="Release"):
    """``left U[I] right``: ``max_{t' in t+I} min(right_t', min_{t<=t''<t'} left_t'')``.

    Without a window ``I`` is ``[0, inf)``; a window is cut at the end of the trace.
    """


@dataclass(frozen=True)
class Release(_Temporal, symbol="R", dual="Until"):
    """``left R[I] right``: ``min_{t' in t+I} max(right_t', max_{t<=t''<t'} left_t'')``; ``!(a U b) = !a R !b``."""


@dataclass(frozen=True)
class Then(_Temporal, symbol="T", dual="ThenDual"):
    """``left T[I] right``: ``max_{t' in t+I} min(right_t', max_{t<=t''<t'} left_t'')``.

    ``left`` holds at least once strictly before ``right`` holds (``right`` within the window).
    """


@dataclass(frozen=True)
class ThenDual(_Temporal, symbol="D", dual="Then"):
    """``left D[I] right``: ``min_{t' in t+I} max(right_t', min_{t<=t''<t'} left_t'')``; ``!(a T b) = !a D !b``."""


@dataclass(frozen=True)
class _Unary(_Operator):
    __slots__ = ()
    arg: Formula
    interval: Interval | None = None
    _prec = P_UNARY

    def __post_init__(self) -> None:
        _check_operand(self, self.arg)
        _window(self)

    @property
    def children(self) -> tuple[Formula, ...]:
        return (self.arg,)

    def _rebuild(self, children: tuple[Formula, ...]) -> Formula:
        return type(self)(children[0], self.interval)

    def dual(self, arg: Formula) -> "_Unary":
        """The dual operator (F <-> G) on ``arg``, with this window."""
        return self._dual_class()(arg, self.interval)

    def _nnf(self, negate: bool) -> Formula:
        arg = self.arg._nnf(negate)
        return self.dual(arg) if negate else type(self)(arg, self.interval)

    def _text(self) -> str:
        return f"{self._symbol}{_window_text(self)} {self._operand(self.arg, P_UNARY)}"


@dataclass(frozen=True)
class Eventually(_Unary, symbol="F", dual="Always"):
    """``F[I] arg``: ``max_{t' in t+I} arg_t'`` (``I = [0, inf)`` without a window)."""


@dataclass(frozen=True)
class Always(_Unary, symbol="G", dual="Eventually"):
    """``G[I] arg``: ``min_{t' in t+I} arg_t'`` (``I = [0, inf)`` without a window)."""
