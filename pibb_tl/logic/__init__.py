"""wTLTL: formula syntax, parser, exact and smoothed robustness (SPEC sections 2-4).

>>> from pibb_tl.logic import parse
>>> phi = parse("G (x > 0) & F (y < 1)")
>>> str(phi)
'G (x > 0) & F (y < 1)'
"""

from .parser import FormulaSyntaxError, parse
from .robustness import DEFAULT_K1, DEFAULT_K2, DEFAULT_RHO_MAX, compile_formula
from .syntax import (
    Always, And, Atom, Bottom, Compare, Coord, Dist, Eventually, Formula, Implies, Not, Or,
    Release, Then, ThenDual, Top, Until, is_valid_name,
)

__all__ = [
    "parse", "FormulaSyntaxError", "Formula", "DEFAULT_K1", "DEFAULT_K2", "DEFAULT_RHO_MAX",
    "compile_formula", "is_valid_name",
    "Top", "Bottom", "Atom", "Coord", "Dist", "Compare", "Not", "And", "Or", "Implies",
    "Eventually", "Always", "Until", "Then", "Release", "ThenDual",
]
