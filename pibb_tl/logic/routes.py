r"""Routes of a formula: the alternatives its disjunctions leave open.

A disjunction at the top of a task's formula is a choice of route: "visit A or
B", "reach G through the left gate, the middle one or the right one". A
weighted disjunction also states a preference between them. PI^BB alone
commits to whichever alternative its first updates happen to find, so
training (``pibb_tl.training``) trains restarts towards each route and then
picks the preferred route among those that were satisfied.

A **route** is the formula with every route-deciding disjunction replaced by
one of its operands. The route-deciding disjunctions are those reached from
the root through ``&``, ``|`` and ``F`` alone (the propositional skeleton at
``t = 0``), nested ones included; ``F (a | b)`` counts as ``F a | F b``, which
it equals exactly, weighted or not (every ``o_i`` of SPEC section 3 is
increasing, so it commutes with the max over time). A time window changes
none of this: ``F[0,3] (a | b)`` is ``F[0,3] a | F[0,3] b``, a choice of route. A disjunction under
``G``, ``U`` or another operator is a choice made at every instant, not a
route, and stays as it is.

Since a route only strengthens the formula (each replaced ``|`` sits at
positive polarity), a trajectory that satisfies a route satisfies the
formula.

Each route carries a **preference**: the normalised weights
``w_i / sum_j w_j`` of the operands it chose, in pre-order (equal weights for
an unweighted ``|``). Routes compare lexicographically by preference: the
first choice decides, a nested one breaks ties.
"""

from __future__ import annotations

from itertools import product
from typing import NamedTuple

from pibb_tl.logic.syntax import And, Eventually, Or
from pibb_tl.logic._formula import Formula

__all__ = ["Route", "routes", "MAX_ROUTES"]

#: At most this many routes are trained (the most preferred ones); the
#: number of restarts of a training run is at least the number of routes.
MAX_ROUTES = 8


class Route(NamedTuple):
    """One alternative of a formula.

    Routes compare by ``preference``, lexicographically: the first choice
    decides, a nested one breaks ties (:func:`routes` ranks them so).

    Attributes
    ----------
    formula : Formula
        The formula with each route-deciding ``|`` replaced by the chosen operand.
    preference : tuple of float
        Normalised weights of the chosen operands, in pre-order.
    """

    formula: Formula
    preference: tuple[float, ...]


def _choices(f: Formula) -> list[Route]:
    if isinstance(f, Eventually) and isinstance(f.arg, Or):
        return _choices(Or(tuple(Eventually(a, f.interval) for a in f.arg.args), f.arg.weights))
    if isinstance(f, Or):
        n = len(f.args)
        weights = f.weights or (1.0,) * n
        total = float(sum(weights))
        return [
            Route(sub.formula, (w / total, *sub.preference))
            for arg, w in zip(f.args, weights)
            for sub in _choices(arg)
        ]
    if isinstance(f, And):
        out = []
        for combo in product(*(_choices(a) for a in f.args)):
            formula = And(tuple(r.formula for r in combo), f.weights)
            out.append(Route(formula, tuple(p for r in combo for p in r.preference)))
        return out
    return [Route(f, ())]


def routes(formula: Formula, limit: int = MAX_ROUTES) -> list[Route]:
    """The routes of ``formula``, most preferred first, at most ``limit``.

    Returns ``[Route(formula, ())]`` when the formula has no route-deciding
    disjunction. Routes with equal preference keep their pre-order.

    Examples
    --------
    >>> from pibb_tl.logic import parse
    >>> [str(r.formula) for r in routes(parse("(F A @1 | F B @3) & G !O"))]
    ['F B & G !O', 'F A & G !O']
    """
    found = _choices(formula)
    if len(found) == 1:
        return [Route(formula, ())]
    ranked = sorted(range(len(found)), key=lambda i: tuple(-p for p in found[i].preference))
    return [found[i] for i in ranked[:limit]]
