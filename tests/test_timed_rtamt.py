"""Exact timed robustness against rtamt's discrete-time offline monitor: 200 random formulas.

rtamt (``pip install 'pibb-tl[bench]'``) implements STL's bounded ``eventually``,
``always`` and ``until`` with bounds in seconds of its sampling period. Our
``F[a,b]``, ``G[a,b]``, ``U[a,b]`` are compared directly; ``T``, which rtamt
lacks, is written as the disjunction over the window's offsets ``d`` of
``eventually[d,d](psi and once[dt,d](phi))`` (``phi`` at some sample of
``[t, t+d)``, ``psi`` at ``t+d``), ``R``/``D`` as the negated duals. rtamt gives
``-inf``/``+inf`` where a window is empty (past the end of the trace), we give
``-rho_max``/``rho_max``: values are compared after clipping to ``rho_max``.
"""

from __future__ import annotations

import random
import warnings

import numpy as np
import pytest

from pibb_tl.logic.robustness import DEFAULT_RHO_MAX
from pibb_tl.logic.syntax import (
    Always, And, Atom, Compare, Coord, Eventually, Implies, Not, Or, Release, Then, ThenDual, Until,
)
from pibb_tl.logic import Formula, Interval
from pibb_tl.regions import Box, Sphere

rtamt = pytest.importorskip("rtamt")

DT = 0.25
REGIONS = {"A": Sphere((0.3, 0.5), 0.3), "B": Box((0.5, 0.2), (0.3, 0.2))}
N_FORMULAS = 200


def random_formula(rng: random.Random, depth: int) -> Formula:
    """Unweighted (rtamt has no weights), no true/false, windows of 0..7 samples, some past the end."""
    if depth == 0 or rng.random() < 0.25:
        if rng.random() < 0.4:
            return Atom(rng.choice("AB"))
        return Compare(Coord(rng.randrange(2)), rng.choice(["<", ">="]), round(rng.uniform(-0.5, 1.5), 2))
    kind = rng.choice(["not", "and", "or", "implies", "F", "G", "U", "T", "R", "D"])
    sub = lambda: random_formula(rng, depth - 1)  # noqa: E731
    if kind == "not":
        return Not(sub())
    if kind in ("and", "or"):
        return (And if kind == "and" else Or)((sub(), sub()))
    if kind == "implies":
        return Implies(sub(), sub())
    lo = rng.randrange(4)
    window = None if rng.random() < 0.2 else Interval(lo * DT, (lo + rng.randrange(1 if kind in "TD" else 0, 5)) * DT)
    if kind in ("F", "G"):
        return (Eventually if kind == "F" else Always)(sub(), window)
    cls = {"U": Until, "T": Then, "R": Release, "D": ThenDual}[kind]
    return cls(sub(), sub(), window)


def _bounds(window: Interval | None) -> str:
    return "" if window is None else f"[{window.lo},{window.hi}]"


def to_rtamt(f: Formula) -> str:
    """The same function in rtamt's STL (regions are input signals ``a``, ``b``: minus the signed distance)."""
    if isinstance(f, Atom):
        return f"({f.name.lower()} >= 0)"
    if isinstance(f, Compare):
        return f"({'xy'[f.term.axis]} {f.op} {f.value})"
    if isinstance(f, Not):
        return f"(not {to_rtamt(f.arg)})"
    if isinstance(f, (And, Or)):
        op = " and " if isinstance(f, And) else " or "
        return "(" + op.join(to_rtamt(a) for a in f.args) + ")"
    if isinstance(f, Implies):
        return f"({to_rtamt(f.left)} -> {to_rtamt(f.right)})"
    if isinstance(f, (Eventually, Always)):
        return f"({'eventually' if isinstance(f, Eventually) else 'always'}{_bounds(f.interval)}{to_rtamt(f.arg)})"
    if isinstance(f, Release):
        return to_rtamt(Not(Until(Not(f.left), Not(f.right), f.interval)))
    if isinstance(f, ThenDual):
        return to_rtamt(Not(Then(Not(f.left), Not(f.right), f.interval)))
    a, b = to_rtamt(f.left), to_rtamt(f.right)
    if isinstance(f, Until):
        return f"({a} until{_bounds(f.interval)} {b})"
    assert isinstance(f, Then)
    if f.interval is None:
        return f"(eventually({a} and (not(next(not(eventually({b})))))))"
    first, last = f.interval.steps(DT)
    terms = [f"(eventually[{d * DT},{d * DT}]({b} and (once[{DT},{d * DT}]{a})))"
             for d in range(max(first, 1), last + 1)]
    return "(" + " or ".join(terms) + ")"


def rtamt_robustness(f: Formula, y: np.ndarray) -> float:
    spec = rtamt.StlDiscreteTimeSpecification()
    for name in ("x", "y", "a", "b"):
        spec.declare_var(name, "float")
    spec.set_sampling_period(DT, "s", 0.1)
    spec.spec = to_rtamt(f)
    spec.parse()
    data = {"time": [i * DT for i in range(len(y))], "x": y[:, 0].tolist(), "y": y[:, 1].tolist(),
            "a": (-REGIONS["A"].signed_distance(y)).tolist(), "b": (-REGIONS["B"].signed_distance(y)).tolist()}
    return float(np.clip(spec.evaluate(data)[0][1], -DEFAULT_RHO_MAX, DEFAULT_RHO_MAX))


def test_exact_timed_robustness_equals_rtamt():
    rng = random.Random(2024)
    data = np.random.default_rng(2024)
    warnings.simplefilter("ignore")
    worst, windows_past_end, inside = 0.0, 0, []
    for _ in range(N_FORMULAS):
        f = random_formula(rng, depth=3)
        while not f.timed:  # 200 formulas with at least one window each
            f = random_formula(rng, depth=3)
        Y = data.uniform(-0.5, 1.5, size=(2, rng.randint(2, 14), 2))  # rtamt needs 2 samples
        ours = f.robustness(Y, regions=REGIONS, dt=DT)
        for y, value in zip(Y, ours):
            theirs = rtamt_robustness(f, y)
            assert value == pytest.approx(theirs, abs=1e-9), (str(f), to_rtamt(f), y.tolist())
            worst = max(worst, abs(value - theirs))
            inside.append(abs(theirs) < DEFAULT_RHO_MAX)
        windows_past_end += any(getattr(g, "interval", None) is not None and g.interval.hi / DT >= Y.shape[1]
                                for g in f.walk())
    assert worst <= 1e-9
    assert np.mean(inside) > 0.8  # mostly real values, not the +-rho_max of empty windows
    assert windows_past_end >= 20  # the end-of-trace case is exercised, not only windows inside
