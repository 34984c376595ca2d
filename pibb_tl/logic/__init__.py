"""wTLTL: formula syntax, parser, exact and smoothed robustness (SPEC sections 2-4).

>>> from pibb_tl.logic import parse
>>> phi = parse("G (x > 0) & F[0,3] (y < 1)")
>>> str(phi)
'G (x > 0) & F[0,3] (y < 1)'

Modules: ``syntax`` (the tree; its base ``_formula``), ``parser`` (text ->
tree), ``robustness`` (the public evaluator; ``_compiler`` builds it from the
kernels in ``_exact``, ``_smooth`` and ``_windows``), ``routes``. Importing
``robustness`` installs the evaluator behind ``Formula.robustness``; the tree
modules never import it.
"""

from pibb_tl.logic.parser import FormulaSyntaxError, parse
from pibb_tl.logic.robustness import DEFAULT_K1, DEFAULT_K2, DEFAULT_RHO_MAX, compile_formula
from pibb_tl.logic._formula import MAX_WEIGHT, MIN_WEIGHT, Formula, Interval, is_valid_name
from pibb_tl.logic.syntax import (
    Always, And, Atom, Bottom, Compare, Coord, Dist, Eventually, Implies, Not, Or, Release, Then, ThenDual,
    Top, Until,
)

__all__ = [
    "parse", "FormulaSyntaxError", "Formula", "DEFAULT_K1", "DEFAULT_K2", "DEFAULT_RHO_MAX",
    "compile_formula", "is_valid_name", "Interval", "MIN_WEIGHT", "MAX_WEIGHT",
    "Top", "Bottom", "Atom", "Coord", "Dist", "Compare", "Not", "And", "Or", "Implies",
    "Eventually", "Always", "Until", "Then", "Release", "ThenDual",
]
