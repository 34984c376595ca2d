"""wTLTL abstract syntax: immutable formula trees, ``str()``, negation normal form.

Grammar (SPEC section 2, text form in ``docs/grammar.md``)::

    phi := true | false | p | !phi | and_w(phi..) | or_w(phi..) | phi => phi
         | F phi | G phi | phi U phi | phi T phi | phi R phi | phi D phi

``R`` (release) and ``D`` (dual of then) appear in negation normal form,
SPEC section 4. Nodes are frozen dataclasses: equal trees compare equal and
hash alike, and ``str(f)`` parses back to ``f``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Mapping

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from ..regions import Region

__all__ = [
    "Formula", "Top", "Bottom", "Atom", "Coord", "Dist", "Compare", "Not", "And", "Or",
    "Implies", "Eventually", "Always", "Until", "Then", "Release", "ThenDual",
    "RESERVED_WORDS", "OPERATOR_LETTERS", "is_valid_name",
]

#: words that can never name a region
RESERVED_WORDS = frozenset({"true", "false", "not", "and", "or", "dist", "x", "y", "z"})
#: operator letters; they may also name regions (case 2 has a region ``G``)
OPERATOR_LETTERS = frozenset({"F", "G", "U", "T", "R", "D"})
COORDINATES = ("x", "y", "z")
COMPARISONS = ("<", "<=", ">", ">=")
_NAME_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")

ERR_NAME = "{name!r} is not a valid region name (letters, digits, '_'; not one of {reserved})"
ERR_AXIS = "coordinate axis must be 0, 1 or 2 (x, y, z); got {axis!r}"
ERR_OP = "comparison must be one of <, <=, >, >=; got {op!r}"
ERR_VALUE = "comparison threshold must be a finite number; got {value!r}"
ERR_ARITY = "{cls} needs at least 2 operands; got {n}"
ERR_OPERAND = "{cls} operands must be Formula objects; got {value!r}"
ERR_WEIGHTS_LEN = "{cls} has {n} operands but {w} weights"
ERR_WEIGHT = "weight must be a positive number; got {value!r}"


def is_valid_name(name: str) -> bool:
    """Whether ``name`` can name a region in a formula."""
    return isinstance(name, str) and bool(_NAME_RE.match(name)) and name not in RESERVED_WORDS


def _fmt_number(value: float) -> str:
    # Shortest text that reads back to the same float; integers without ".0".
    if value.is_integer() and abs(value) < 1e15:
        return str(int(value))
    return repr(value)


# Printing precedence, low to high; an operand printed below its slot gets parentheses.
_P_IMPLIES, _P_OR, _P_AND, _P_BINARY, _P_UNARY, _P_ATOM = range(6)


class Formula:
    """Base class of every wTLTL formula node.

    Evaluation (see :mod:`pibb_tl.logic.robustness`) is reached through
    :meth:`robustness`, :meth:`signal` and :meth:`compile`.
    """

    __slots__ = ()
    _prec = _P_ATOM

    # -- structure -------------------------------------------------------------
    @property
    def children(self) -> tuple["Formula", ...]:
        """Direct sub-formulas, left to right."""
        return ()

    @property
    def names(self) -> frozenset[str]:
        """Region names used by named and ``dist`` predicates."""
        out: set[str] = set()
        stack: list[Formula] = [self]
        while stack:
            node = stack.pop()
            if isinstance(node, Atom):
                out.add(node.name)
            elif isinstance(node, Compare) and isinstance(node.term, Dist):
                out.add(node.term.name)
            stack.extend(node.children)
        return frozenset(out)

    @property
    def axes(self) -> frozenset[int]:
        """Coordinate columns read by comparison predicates."""
        out: set[int] = set()
        stack: list[Formula] = [self]
        while stack:
            node = stack.pop()
            if isinstance(node, Compare) and isinstance(node.term, Coord):
                out.add(node.term.axis)
            stack.extend(node.children)
        return frozenset(out)

    # -- negation normal form ----------------------------------------------------
    def nnf(self) -> "Formula":
        """Equivalent formula with ``!`` only directly above predicates.

        Uses the exact dualities of SPEC section 4, so the exact robustness is
        unchanged (to rounding): ``!F a = G !a``, ``!G a = F !a``,
        ``!and_w(a..) = or_w(!a..)`` (same weights), ``!or_w = and_w !``,
        ``!(a U b) = !a R !b``, ``!(a T b) = !a D !b`` (and back),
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
        if (child._prec < prec or (isinstance(child, Compare) and prec >= _P_BINARY)
                or (child._prec == _P_BINARY and self._prec < _P_BINARY)):
            return f"({child._text()})"
        return child._text()

    # -- evaluation (implemented in robustness.py) ----------------------------------
    def robustness(
        self,
        Y: Any,
        *,
        smooth: bool = False,
        k1: float | None = None,
        k2: float | None = None,
        regions: Mapping[str, "Region"] | None = None,
        rho_max: float = 1e3,
    ) -> float | np.ndarray:
        """Robustness at ``t = 0`` of trajectories ``Y``.

        Parameters
        ----------
        Y : array_like, shape (T, D) or (M, T, D)
            Trajectories; columns 0, 1, 2 are ``x, y, z``.
        smooth : bool
            Smoothed robustness (SPEC section 4, on the NNF) instead of exact.
        k1, k2 : float, optional
            Soft-min / soft-max sharpness; default ``DEFAULT_K1``, ``DEFAULT_K2``.
        regions : mapping, optional
            Region name -> region with ``signed_distance``; needed for named
            and ``dist`` predicates.
        rho_max : float
            Stand-in for infinity: robustness of ``true`` and of an empty min.

        Returns
        -------
        float or ndarray of shape (M,)
        """
        from .robustness import evaluate

        return evaluate(self, Y, signal=False, smooth=smooth, k1=k1, k2=k2, regions=regions, rho_max=rho_max)

    def signal(
        self,
        Y: Any,
        *,
        smooth: bool = False,
        k1: float | None = None,
        k2: float | None = None,
        regions: Mapping[str, "Region"] | None = None,
        rho_max: float = 1e3,
    ) -> np.ndarray:
        """Robustness at every start index: shape (T,) or (M, T). Parameters as :meth:`robustness`."""
        from .robustness import evaluate

        return evaluate(self, Y, signal=True, smooth=smooth, k1=k1, k2=k2, regions=regions, rho_max=rho_max)

    def compile(
        self,
        *,
        regions: Mapping[str, "Region"] | None = None,
        smooth: bool = False,
        k1: float | None = None,
        k2: float | None = None,
        rho_max: float = 1e3,
        signal: bool = False,
    ) -> Callable[[np.ndarray], np.ndarray]:
        """A fast evaluator ``Y (M, T, D) -> (M,)`` (or ``(M, T)`` with ``signal=True``).

        Regions, smoothing and ``rho_max`` are bound once; each region's signed
        distance is computed once per call however often the formula names it.
        A ``(T, D)`` input gives a float (or ``(T,)``).
        """
        from .robustness import compile_formula

        return compile_formula(self, regions=regions, smooth=smooth, k1=k1, k2=k2, rho_max=rho_max, signal=signal)


# ----------------------------------------------------------------------------- leaves
@dataclass(frozen=True)
class Top(Formula):
    """``true``: robustness ``rho_max``."""

    def _nnf(self, negate: bool) -> Formula:
        return Bottom() if negate else self

    def _text(self) -> str:
        return "true"


@dataclass(frozen=True)
class Bottom(Formula):
    """``false``: robustness ``-rho_max``."""

    def _nnf(self, negate: bool) -> Formula:
        return Top() if negate else self

    def _text(self) -> str:
        return "false"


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
            raise ValueError(ERR_NAME.format(name=self.name, reserved=", ".join(sorted(RESERVED_WORDS))))

    def _text(self) -> str:
        # A region named U, T, R or D must not be read as a binary operator after F/G.
        return f"({self.name})" if self.name in ("U", "T", "R", "D") else self.name


@dataclass(frozen=True)
class Coord:
    """Term: coordinate ``axis`` (0, 1, 2 = ``x, y, z``) of ``y_t``."""

    axis: int

    def __post_init__(self) -> None:
        if isinstance(self.axis, bool) or self.axis not in (0, 1, 2):
            raise ValueError(ERR_AXIS.format(axis=self.axis))

    def __str__(self) -> str:
        return COORDINATES[self.axis]


@dataclass(frozen=True)
class Dist:
    """Term: unsigned distance ``max(sd(y_t, region), 0)`` to region ``name`` (0 inside)."""

    name: str

    def __post_init__(self) -> None:
        if not is_valid_name(self.name):
            raise ValueError(ERR_NAME.format(name=self.name, reserved=", ".join(sorted(RESERVED_WORDS))))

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
            raise ValueError(f"comparison term must be Coord or Dist; got {self.term!r}")
        if self.op not in COMPARISONS:
            raise ValueError(ERR_OP.format(op=self.op))
        try:
            value = float(self.value)
        except (TypeError, ValueError):
            raise ValueError(ERR_VALUE.format(value=self.value)) from None
        if not math.isfinite(value):
            raise ValueError(ERR_VALUE.format(value=self.value))
        object.__setattr__(self, "value", value)

    def _text(self) -> str:
        return f"{self.term} {self.op} {_fmt_number(self.value)}"


# ----------------------------------------------------------------------------- operators
@dataclass(frozen=True)
class Not(Formula):
    """``!arg``: robustness ``-arg``."""

    arg: Formula
    _prec = _P_UNARY

    def __post_init__(self) -> None:
        _check_operand(self, self.arg)

    @property
    def children(self) -> tuple[Formula, ...]:
        return (self.arg,)

    def _nnf(self, negate: bool) -> Formula:
        return self.arg._nnf(not negate)

    def _text(self) -> str:
        return "!" + self._operand(self.arg, _P_UNARY)


def _check_operand(node: Formula, value: Any) -> None:
    if not isinstance(value, Formula):
        raise ValueError(ERR_OPERAND.format(cls=type(node).__name__, value=value))


class _Nary(Formula):
    """Shared code of ``And`` / ``Or``: operands and optional weights."""

    __slots__ = ()
    args: tuple[Formula, ...]
    weights: tuple[float, ...] | None
    _symbol = ""

    def __post_init__(self) -> None:
        args = tuple(self.args)
        name = type(self).__name__
        if len(args) < 2:
            raise ValueError(ERR_ARITY.format(cls=name, n=len(args)))
        for a in args:
            _check_operand(self, a)
        object.__setattr__(self, "args", args)
        if self.weights is not None:
            weights = tuple(self.weights)
            if len(weights) != len(args):
                raise ValueError(ERR_WEIGHTS_LEN.format(cls=name, n=len(args), w=len(weights)))
            checked = []
            for w in weights:
                try:
                    wf = float(w)
                except (TypeError, ValueError):
                    raise ValueError(ERR_WEIGHT.format(value=w)) from None
                if isinstance(w, bool) or not math.isfinite(wf) or wf <= 0.0:
                    raise ValueError(ERR_WEIGHT.format(value=w))
                checked.append(wf)
            object.__setattr__(self, "weights", tuple(checked))

    @property
    def children(self) -> tuple[Formula, ...]:
        return self.args

    @property
    def normalized_weights(self) -> np.ndarray | None:
        """``wb_i = w_i / sum_j w_j``, or None when unweighted."""
        if self.weights is None:
            return None
        w = np.asarray(self.weights, dtype=float)
        return w / w.sum()

    def _text(self) -> str:
        # Under weights an operand must bind tighter than '&', or '@' would attach inside it.
        prec = _P_BINARY if self.weights is not None else self._prec + 1
        parts = [self._operand(a, prec) for a in self.args]
        if self.weights is not None:
            parts = [f"{p} @{_fmt_number(w)}" for p, w in zip(parts, self.weights)]
        return f" {self._symbol} ".join(parts)


@dataclass(frozen=True)
class And(_Nary):
    """``and_w(args)``: min (weighted: SPEC section 3 aggregation ``a_i``)."""

    args: tuple[Formula, ...]
    weights: tuple[float, ...] | None = None
    _prec = _P_AND
    _symbol = "&"

    def _nnf(self, negate: bool) -> Formula:
        args = tuple(a._nnf(negate) for a in self.args)
        return Or(args, self.weights) if negate else And(args, self.weights)


@dataclass(frozen=True)
class Or(_Nary):
    """``or_w(args)``: max (weighted: SPEC section 3 aggregation ``o_i``)."""

    args: tuple[Formula, ...]
    weights: tuple[float, ...] | None = None
    _prec = _P_OR
    _symbol = "|"

    def _nnf(self, negate: bool) -> Formula:
        args = tuple(a._nnf(negate) for a in self.args)
        return And(args, self.weights) if negate else Or(args, self.weights)


class _Binary(Formula):
    __slots__ = ()
    left: Formula
    right: Formula
    _symbol = ""
    _prec = _P_BINARY

    def __post_init__(self) -> None:
        _check_operand(self, self.left)
        _check_operand(self, self.right)

    @property
    def children(self) -> tuple[Formula, ...]:
        return (self.left, self.right)

    def _text(self) -> str:
        # Right associative: ``a U b U c`` is ``a U (b U c)``.
        return f"{self._operand(self.left, self._prec + 1)} {self._symbol} {self._operand(self.right, self._prec)}"


@dataclass(frozen=True)
class Implies(_Binary):
    """``left => right``: ``max(-left, right)``."""

    left: Formula
    right: Formula
    _symbol = "=>"
    _prec = _P_IMPLIES

    def _nnf(self, negate: bool) -> Formula:
        if negate:
            return And((self.left._nnf(False), self.right._nnf(True)))
        return Or((self.left._nnf(True), self.right._nnf(False)))


class _Temporal(_Binary):
    """A binary temporal operator; its negation is its dual with both operands negated."""

    __slots__ = ()
    _dual_name = ""

    def _nnf(self, negate: bool) -> Formula:
        cls = globals()[self._dual_name] if negate else type(self)
        return cls(self.left._nnf(negate), self.right._nnf(negate))


@dataclass(frozen=True)
class Until(_Temporal):
    """``left U right``: ``max_{t'>=t} min(right_t', min_{t<=t''<t'} left_t'')``."""

    left: Formula
    right: Formula
    _symbol = "U"
    _dual_name = "Release"


@dataclass(frozen=True)
class Release(_Temporal):
    """``left R right``: ``min_{t'>=t} max(right_t', max_{t<=t''<t'} left_t'')``; ``!(a U b) = !a R !b``."""

    left: Formula
    right: Formula
    _symbol = "R"
    _dual_name = "Until"


@dataclass(frozen=True)
class Then(_Temporal):
    """``left T right``: ``max_{t'>=t} min(right_t', max_{t<=t''<t'} left_t'')``.

    ``left`` holds at least once strictly before ``right`` holds.
    """

    left: Formula
    right: Formula
    _symbol = "T"
    _dual_name = "ThenDual"


@dataclass(frozen=True)
class ThenDual(_Temporal):
    """``left D right``: ``min_{t'>=t} max(right_t', min_{t<=t''<t'} left_t'')``; ``!(a T b) = !a D !b``."""

    left: Formula
    right: Formula
    _symbol = "D"
    _dual_name = "Then"


class _Unary(Formula):
    __slots__ = ()
    arg: Formula
    _symbol = ""
    _prec = _P_UNARY

    def __post_init__(self) -> None:
        _check_operand(self, self.arg)

    @property
    def children(self) -> tuple[Formula, ...]:
        return (self.arg,)

    def _text(self) -> str:
        return f"{self._symbol} {self._operand(self.arg, _P_UNARY)}"


@dataclass(frozen=True)
class Eventually(_Unary):
    """``F arg``: ``max_{t'>=t} arg_t'``."""

    arg: Formula
    _symbol = "F"

    def _nnf(self, negate: bool) -> Formula:
        return (Always if negate else Eventually)(self.arg._nnf(negate))


@dataclass(frozen=True)
class Always(_Unary):
    """``G arg``: ``min_{t'>=t} arg_t'``."""

    arg: Formula
    _symbol = "G"

    def _nnf(self, negate: bool) -> Formula:
        return (Eventually if negate else Always)(self.arg._nnf(negate))
