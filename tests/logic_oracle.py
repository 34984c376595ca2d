"""Brute-force robustness oracle, written straight from the closed forms.

One trajectory at a time, nested Python loops over start and end indices,
plain ``min``/``max`` or their smoothed versions from SPEC section 4. It shares
no code with the fast evaluator except the AST classes and the regions'
``signed_distance`` (tested on their own); it even has its own negation normal
form. Conventions it encodes (``docs/grammar.md``):

* predicate values are clipped to ``[-rho_max, rho_max]``;
* an empty min is ``rho_max``, an empty max ``-rho_max``;
* a one-element min/max is the element itself, smoothed or not;
* U: ``max_{t'} min({psi_t'} U {phi_t..phi_{t'-1}})`` (empty prefix: ``{psi_t', rho_max}``),
  R: ``min_{t'} max({b_t'} U {a_t..a_{t'-1}})`` (empty prefix: ``{b_t', -rho_max}``),
  T: ``max_{t'} min({psi_t', max(phi_t..phi_{t'-1})})``,
  D: ``min_{t'} max({b_t', min(a_t..a_{t'-1})})``;
* a time window ``[a, b]`` (seconds) keeps the candidates ``t'`` whose time
  offset ``(t' - t) dt`` lies in ``[a, b]`` (1e-9 s slack) and before the end
  of the trace; the prefixes still start at ``t``.
"""

from __future__ import annotations

import math

import numpy as np

from pibb_tl.logic.robustness import DEFAULT_RHO_MAX
from pibb_tl.logic.syntax import (
    Always, And, Atom, Bottom, Compare, Coord, Eventually, Implies, Not, Or, Release, Then, ThenDual, Top,
    Until,
)
from pibb_tl.logic import Interval


def oracle_nnf(f, neg=False):
    """Push negations to the predicates (independent of ``Formula.nnf``)."""
    if isinstance(f, Not):
        return oracle_nnf(f.arg, not neg)
    if isinstance(f, Top):
        return Bottom() if neg else f
    if isinstance(f, Bottom):
        return Top() if neg else f
    if isinstance(f, (Atom, Compare)):
        return Not(f) if neg else f
    if isinstance(f, (And, Or)):
        args = tuple(oracle_nnf(a, neg) for a in f.args)
        flip = {And: Or, Or: And}[type(f)] if neg else type(f)
        return flip(args, f.weights)
    if isinstance(f, Implies):
        if neg:
            return And((oracle_nnf(f.left), oracle_nnf(f.right, True)))
        return Or((oracle_nnf(f.left, True), oracle_nnf(f.right)))
    if isinstance(f, (Eventually, Always)):
        cls = {Eventually: Always, Always: Eventually}[type(f)] if neg else type(f)
        return cls(oracle_nnf(f.arg, neg), f.interval)
    pairs = {Until: Release, Release: Until, Then: ThenDual, ThenDual: Then}
    cls = pairs[type(f)] if neg else type(f)
    return cls(oracle_nnf(f.left, neg), oracle_nnf(f.right, neg), f.interval)


class Oracle:
    def __init__(self, regions=None, smooth=False, k1=50.0, k2=50.0, rho_max=DEFAULT_RHO_MAX, dt=None):
        self.regions = regions or {}
        self.smooth, self.k1, self.k2, self.rho = smooth, k1, k2, rho_max
        self.dt = dt

    def window(self, f, t, T):
        """Candidate indices ``t'`` of a temporal node at ``t``."""
        if f.interval is None:
            return range(t, T)
        a, b = f.interval.lo, f.interval.hi
        return [j for j in range(t, T) if a - 1e-9 <= (j - t) * self.dt <= b + 1e-9]

    # -- the two aggregators ----------------------------------------------------------
    def MIN(self, vals):
        vals = list(vals)
        if not vals:
            return self.rho
        if len(vals) == 1 or not self.smooth:
            return min(vals)
        m = min(vals)
        return m - math.log(sum(math.exp(-self.k1 * (v - m)) for v in vals)) / self.k1

    def MAX(self, vals):
        vals = list(vals)
        if not vals:
            return -self.rho
        if len(vals) == 1 or not self.smooth:
            return max(vals)
        m = max(vals)
        ws = [math.exp(self.k2 * (v - m)) for v in vals]
        return sum(w * v for w, v in zip(ws, vals)) / sum(ws)

    def clip(self, v):
        return min(max(v, -self.rho), self.rho)

    # -- the semantics --------------------------------------------------------------------
    def signal(self, f, Y):
        """Robustness at every start index of one trajectory ``Y`` (T, D), as a list."""
        if self.smooth:
            f = oracle_nnf(f)
        return self._sig(f, np.asarray(Y, dtype=float))

    def robustness(self, f, Y):
        return self.signal(f, Y)[0]

    def _pred(self, f, y):
        if isinstance(f, Atom):
            return -float(self.regions[f.name].signed_distance(y))
        if isinstance(f.term, Coord):
            q = y[f.term.axis]
        else:
            q = max(float(self.regions[f.term.name].signed_distance(y)), 0.0)
        return q - f.value if f.op in (">", ">=") else f.value - q

    def _sig(self, f, Y):
        T = len(Y)
        rng = range(T)
        if isinstance(f, Top):
            return [self.rho] * T
        if isinstance(f, Bottom):
            return [-self.rho] * T
        if isinstance(f, (Atom, Compare)):
            return [self.clip(self._pred(f, Y[t])) for t in rng]
        if isinstance(f, Not):
            return [-v for v in self._sig(f.arg, Y)]
        if isinstance(f, (And, Or)):
            xs = [self._sig(a, Y) for a in f.args]
            is_and = isinstance(f, And)
            out = []
            for t in rng:
                vals = [x[t] for x in xs]
                if f.weights is not None:
                    wb = [w / sum(f.weights) for w in f.weights]
                    if is_and:
                        vals = [(1 - b) * v if v > 0 else b * v for v, b in zip(vals, wb)]
                    else:
                        vals = [b * v if v > 0 else (1 - b) * v for v, b in zip(vals, wb)]
                out.append(self.MIN(vals) if is_and else self.MAX(vals))
            return out
        if isinstance(f, Implies):
            a, b = self._sig(f.left, Y), self._sig(f.right, Y)
            return [self.MAX([-a[t], b[t]]) for t in rng]
        if isinstance(f, Eventually):
            x = self._sig(f.arg, Y)
            return [self.MAX([x[j] for j in self.window(f, t, T)]) for t in rng]
        if isinstance(f, Always):
            x = self._sig(f.arg, Y)
            return [self.MIN([x[j] for j in self.window(f, t, T)]) for t in rng]
        a, b = self._sig(f.left, Y), self._sig(f.right, Y)
        out = []
        for t in rng:
            W = self.window(f, t, T)
            if isinstance(f, Until):
                terms = [self.MIN([b[j]] + (a[t:j] or [self.rho])) for j in W]
                out.append(self.MAX(terms))
            elif isinstance(f, Then):
                terms = [self.MIN([b[j], self.MAX(a[t:j])]) for j in W]
                out.append(self.MAX(terms))
            elif isinstance(f, Release):
                terms = [self.MAX([b[j]] + (a[t:j] or [-self.rho])) for j in W]
                out.append(self.MIN(terms))
            elif isinstance(f, ThenDual):
                terms = [self.MAX([b[j], self.MIN(a[t:j])]) for j in W]
                out.append(self.MIN(terms))
            else:  # pragma: no cover
                raise TypeError(f)
        return out


def gap_bound(f, T, k1, k2):
    """Sum over nodes of the largest single smoothing error (log n / k1 + (n - 1) / (e k2))."""
    n = max(T, 3) + 1
    local = math.log(n) / k1 + 2 * n / (math.e * k2)
    count = 0
    stack = [f.nnf()]
    while stack:
        node = stack.pop()
        count += 1
        stack.extend(node.children)
    return count * local


# ----------------------------------------------------------------------------- hypothesis strategies
from hypothesis import strategies as st  # noqa: E402

from pibb_tl.logic.syntax import Dist  # noqa: E402
from pibb_tl.regions import Box, Sphere  # noqa: E402

#: regions of the random formulas (2-D)
REGIONS = {
    "A": Sphere((0.3, 0.5), 0.3),
    "B": Sphere((0.8, 0.8), 0.25),
    "C": Box((0.5, 0.2), (0.3, 0.2)),
}


def leaves(names=("A", "B", "C")):
    terms = st.one_of(st.sampled_from([Coord(0), Coord(1)]), st.sampled_from(names).map(Dist))
    return st.one_of(
        st.just(Top()),
        st.just(Bottom()),
        st.sampled_from(names).map(Atom),
        st.builds(Compare, terms, st.sampled_from(["<", "<=", ">", ">="]),
                  st.floats(-1.0, 1.5, allow_nan=False).map(lambda v: round(v, 3))),
    )


def _nary(children):
    def with_weights(args):
        n = len(args)
        w = st.lists(st.floats(0.1, 5.0).map(lambda v: round(v, 2)), min_size=n, max_size=n).map(tuple)
        return st.tuples(st.just(tuple(args)), st.none() | w)
    return st.lists(children, min_size=2, max_size=3).flatmap(with_weights)


#: sampling period of the timed strategies: bounds are multiples of it (exact in binary)
DT = 0.25


def intervals(dt=DT, max_steps=6):
    """Windows ``[i dt, (i + j) dt]``: some inside a short trace, some running past its end."""
    return st.tuples(st.integers(0, max_steps), st.integers(0, max_steps)).map(
        lambda p: Interval(p[0] * dt, (p[0] + p[1]) * dt))


def formulas(names=("A", "B", "C"), max_leaves=7, timed=False):
    """Random formulas; with ``timed``, temporal operators get a window half of the time."""
    window = (st.none() | intervals()) if timed else st.none()

    def extend(children):
        pair = st.tuples(children, children, window)
        single = st.tuples(children, window)
        nary = _nary(children)
        return st.one_of(
            children.map(Not), single.map(lambda p: Eventually(*p)), single.map(lambda p: Always(*p)),
            pair.map(lambda p: Until(*p)), pair.map(lambda p: Then(*p)),
            pair.map(lambda p: Release(*p)), pair.map(lambda p: ThenDual(*p)),
            pair.map(lambda p: Implies(*p[:2])),
            nary.map(lambda a: And(*a)), nary.map(lambda a: Or(*a)),
        )
    return st.recursive(leaves(names), extend, max_leaves=max_leaves)


@st.composite
def traces(draw, max_T=7, max_M=3, low=-0.5, high=1.5):
    """A batch (M, T, 2) of random 2-D points, from a drawn seed (fast to shrink)."""
    M = draw(st.integers(1, max_M))
    T = draw(st.integers(1, max_T))
    seed = draw(st.integers(0, 2**32 - 1))
    return np.random.default_rng(seed).uniform(low, high, size=(M, T, 2))
