"""The evaluator cache behind Formula.robustness / signal: same values as a fresh compile, always."""

from __future__ import annotations

import copy
import itertools
import pickle

import numpy as np
import pytest

from logic_oracle import REGIONS
from pibb_tl.logic.parser import parse
from pibb_tl.logic._formula import EVALUATOR_CACHE_SIZE
from pibb_tl.regions import Box, Sphere

FORMULAS = ["(A T B) & (!B U A) & G (!C & !A)", "F[0,0.5] A & G[0.25,1] (x > -1) & (B U[0,0.75] C)",
            "G (x > 0) & F (y < 1)"]


def _fresh(f, Y, signal, **kw):
    return f.compile(signal=signal, **kw)(Y)


@pytest.mark.parametrize("text", FORMULAS)
def test_every_call_signature_equals_a_fresh_compile(text):
    f = parse(text)
    rng = np.random.default_rng(0)
    batch, single = rng.uniform(-0.5, 1.5, (4, 30, 2)), rng.uniform(-0.5, 1.5, (30, 2))
    options = {
        "smooth": [False, True],
        "k1": [None, 20.0],
        "k2": [None, 40.0],
        "rho_max": [None, 5.0],
        "dt": [0.05, 0.25] if f.timed else [None, 0.1],
    }
    regions = REGIONS if f.names else None
    for _ in range(2):  # the second round is served by the cache
        for values in itertools.product(*options.values()):
            kw = dict(zip(options, values), regions=regions)
            for Y in (batch, single):
                r, s = f.robustness(Y, **kw), f.signal(Y, **kw)
                assert np.array_equal(r, _fresh(f, Y, False, **kw)) and type(r) is type(_fresh(f, Y, False, **kw))
                assert np.array_equal(s, _fresh(f, Y, True, **kw))
    assert len(f.__dict__["_evaluators"]) <= 2 * EVALUATOR_CACHE_SIZE


def test_a_mutated_regions_mapping_is_never_served_stale():
    f = parse("F A & G !B")
    Y = np.random.default_rng(1).uniform(0, 1, (3, 20, 2))
    regions = {"A": Sphere((0.2, 0.2), 0.1), "B": Sphere((0.8, 0.8), 0.1)}
    first = f.robustness(Y, regions=regions)
    regions["A"] = Sphere((0.5, 0.5), 0.3)  # same mapping object, another region
    assert np.array_equal(f.robustness(Y, regions=regions), _fresh(f, Y, False, regions=regions))
    assert not np.array_equal(f.robustness(Y, regions=regions), first)
    regions["A"] = Box((0.5, 0.5), (0.1, 0.2))
    assert np.array_equal(f.signal(Y, regions=regions), _fresh(f, Y, True, regions=regions))


def test_temporary_regions_of_different_shapes_are_never_confused():
    # New region objects every call (their ids may be reused once freed): each call is right.
    f = parse("F A")
    Y = np.random.default_rng(2).uniform(0, 1, (2, 10, 2))
    for i in range(50):
        radius = 0.05 + 0.01 * i
        got = f.robustness(Y, regions={"A": Sphere((0.5, 0.5), radius)})
        assert np.array_equal(got, _fresh(f, Y, False, regions={"A": Sphere((0.5, 0.5), radius)}))


def test_equal_regions_reuse_the_evaluator():
    f = parse("F A & G !B")
    Y = np.zeros((5, 2))
    f.robustness(Y, regions=dict(REGIONS))
    size = len(f.__dict__["_evaluators"])
    ev = f._evaluator(False, False, None, None, dict(REGIONS), None, None)
    rebuilt = {name: copy.deepcopy(region) for name, region in REGIONS.items()}  # equal, not identical
    assert f._evaluator(False, False, None, None, rebuilt, None, None) is ev
    assert len(f.__dict__["_evaluators"]) == size + 1  # one more identity key, no new compile


class Unhashable:
    """A user's region without a hash: evaluated without the cache, correctly."""

    __hash__ = None
    dimension = 2

    def __init__(self, center):
        self.center = np.asarray(center, dtype=float)

    def signed_distance(self, P):
        return np.linalg.norm(P - self.center, axis=-1) - 0.1


def test_unhashable_regions_and_settings():
    f = parse("F A")
    Y = np.random.default_rng(3).uniform(0, 1, (2, 10, 2))
    region = Unhashable((0.5, 0.5))
    assert np.array_equal(f.robustness(Y, regions={"A": region}), _fresh(f, Y, False, regions={"A": region}))
    region.center = np.array([0.1, 0.9])  # its signed_distance is called at every evaluation
    assert np.array_equal(f.robustness(Y, regions={"A": region}), _fresh(f, Y, False, regions={"A": region}))
    g = parse("F (x > 0)")
    assert g.robustness(Y, smooth=True, k1=np.array(30.0)) == pytest.approx(g.robustness(Y, smooth=True, k1=30.0))


def test_errors_are_raised_through_the_cache_as_without_it():
    f = parse("F A")
    with pytest.raises(ValueError, match="not among the given regions"):
        f.robustness(np.zeros((3, 2)), regions={"B": Sphere((0, 0), 1)})
    with pytest.raises(ValueError, match="positive finite"):
        f.robustness(np.zeros((3, 2)), regions=REGIONS, smooth=True, k1=float("nan"))


def test_cache_is_bounded_and_not_pickled():
    f = parse("F (x > 0) & G (y < 1)")
    Y = np.zeros((2, 5, 2))
    for k in np.linspace(1, 100, 3 * EVALUATOR_CACHE_SIZE):
        f.robustness(Y, smooth=True, k1=float(k))
    assert len(f.__dict__["_evaluators"]) <= 2 * EVALUATOR_CACHE_SIZE
    g = pickle.loads(pickle.dumps(f))
    assert g == f and "_evaluators" not in g.__dict__
    assert copy.deepcopy(f) == f
    assert np.array_equal(g.robustness(Y), f.robustness(Y))
