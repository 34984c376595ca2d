"""Fast evaluator vs the brute-force oracle, and the properties of SPEC sections 3-4."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from logic_oracle import REGIONS, Oracle, formulas, gap_bound, oracle_nnf, traces
from pibb_tl.logic.robustness import DEFAULT_K1, DEFAULT_K2
from pibb_tl.logic.parser import parse
from pibb_tl.logic.syntax import And, Compare, Coord, Not, Or, Top
from pibb_tl.regions import Sphere

SETTINGS = settings(max_examples=150, deadline=None)
ks = st.floats(5.0, 50.0)


def close(a, b, tol=1e-9):
    np.testing.assert_allclose(a, b, rtol=tol, atol=tol)


# ----------------------------------------------------------------------------- oracle agreement
@SETTINGS
@given(formulas(), traces())
def test_exact_matches_oracle(f, Y):
    oracle = Oracle(REGIONS)
    want = np.array([oracle.signal(f, y) for y in Y])
    close(f.signal(Y, regions=REGIONS), want)
    close(f.robustness(Y, regions=REGIONS), want[:, 0])


@SETTINGS
@given(formulas(), traces(), ks, ks)
def test_smooth_matches_oracle(f, Y, k1, k2):
    oracle = Oracle(REGIONS, smooth=True, k1=k1, k2=k2)
    want = np.array([oracle.signal(f, y) for y in Y])
    close(f.signal(Y, regions=REGIONS, smooth=True, k1=k1, k2=k2), want)
    close(f.robustness(Y, regions=REGIONS, smooth=True, k1=k1, k2=k2), want[:, 0])


@SETTINGS
@given(formulas(), traces(), ks, ks)
def test_compiled_batch_equals_per_trace(f, Y, k1, k2):
    for smooth in (False, True):
        ev = f.compile(regions=REGIONS, smooth=smooth, k1=k1, k2=k2)
        batch = ev(Y)
        assert batch.shape == (len(Y),)
        singles = [ev(y) for y in Y]
        assert all(isinstance(s, float) for s in singles)
        close(batch, singles, 1e-12)


# ----------------------------------------------------------------------------- NNF
@SETTINGS
@given(formulas(), traces())
def test_nnf_is_exact(f, Y):
    g = f.nnf()
    close(g.signal(Y, regions=REGIONS), f.signal(Y, regions=REGIONS), 1e-12)
    assert g == oracle_nnf(f)
    stack = [g]
    while stack:  # negation only directly above predicates
        node = stack.pop()
        if isinstance(node, Not):
            assert not node.arg.children and not isinstance(node.arg, Top)
        stack.extend(node.children)


# ----------------------------------------------------------------------------- soundness and convergence
@SETTINGS
@given(formulas(), traces(), ks, ks)
def test_smooth_is_sound(f, Y, k1, k2):
    exact = f.signal(Y, regions=REGIONS)
    smooth = f.signal(Y, regions=REGIONS, smooth=True, k1=k1, k2=k2)
    assert np.all(smooth <= exact + 1e-9)


@SETTINGS
@given(formulas(), traces())
def test_smoothing_gap_vanishes(f, Y):
    T = Y.shape[1]
    exact = f.robustness(Y, regions=REGIONS)
    for k in (10.0, 1e3):
        gap = exact - f.robustness(Y, regions=REGIONS, smooth=True, k1=k, k2=k)
        assert np.all(gap >= -1e-9)
        assert np.all(gap <= gap_bound(f, T, k, k) + 1e-9)


def test_gap_shrinks_on_case1():
    f = parse("(A T B) & (!B U A) & G (!O1 & !O2)")
    regions = {"A": Sphere((0.25, 0.75), 0.1), "B": Sphere((0.75, 0.30), 0.1),
               "O1": Sphere((0.55, 0.60), 0.1), "O2": Sphere((0.30, 0.30), 0.1)}
    Y = np.random.default_rng(1).uniform(0, 1, (20, 101, 2))
    exact = f.robustness(Y, regions=regions)
    gaps = [np.max(exact - f.robustness(Y, regions=regions, smooth=True, k1=k, k2=k)) for k in (10, 100, 1000)]
    assert 0 <= gaps[2] < gaps[1] < gaps[0]
    assert gaps[2] < 0.01 * gaps[0] + 1e-6


# ----------------------------------------------------------------------------- weights
@SETTINGS
@given(st.lists(formulas(max_leaves=4), min_size=2, max_size=3), traces(),
       st.lists(st.floats(0.01, 100.0), min_size=3, max_size=3))
def test_weighted_sign_equals_unweighted(fs, Y, w):
    args, weights = tuple(fs), tuple(w[: len(fs)])
    for cls in (And, Or):
        plain = cls(args).signal(Y, regions=REGIONS)
        weighted = cls(args, weights).signal(Y, regions=REGIONS)
        assert np.array_equal(np.sign(plain), np.sign(weighted))


def test_weights_prefer_the_heavier_alternative():
    # F A @2 | F B @1: with equal negative distances the heavier branch weighs less negatively.
    f = parse("F (x > 1) @2 | F (y > 1) @1")
    Y = np.array([[[0.5, 0.5]]])
    assert f.robustness(Y)[0] == pytest.approx(-0.5 * 1 / 3)
    g = parse("F (x > 1) @1 | F (y > 1) @2")
    Y2 = np.array([[[0.7, 0.5]]])  # x is closer (-0.3 * 2/3) but y weighs more (-0.5 * 1/3)
    assert g.robustness(Y2)[0] == pytest.approx(-0.5 / 3)


# ----------------------------------------------------------------------------- known values
def test_until_and_then_by_hand():
    Y = np.array([[0.0, 0.0], [0.6, 0.0], [0.7, 0.9], [0.2, 0.2]])
    f = parse("!(x > 0.5) U (y > 0.5)")
    # psi = y - 0.5 = [-.5, -.5, .4, -.3]; phi = 0.5 - x = [.5, -.1, -.2, .3]
    assert f.signal(Y).tolist() == pytest.approx([-0.1, -0.1, 0.4, -0.3])
    g = parse("(x > 0.5) T (y > 0.5)")  # phi = x - .5 = [-.5, .1, .2, -.3]
    assert g.signal(Y).tolist() == pytest.approx([0.1, 0.1, -0.3, -1e3])
    h = parse("G (x > 0) & F (y < 1)")
    assert h.robustness(Y) == pytest.approx(0.0)


def test_true_false_and_rho_max():
    Y = np.zeros((5, 2))
    assert parse("true").robustness(Y) == 1e3
    assert parse("false").robustness(Y, rho_max=7.0) == -7.0
    assert parse("F true").robustness(Y, smooth=True) == pytest.approx(1e3)
    assert parse("x > -5000").robustness(Y) == 1e3  # predicates are clipped to rho_max


def test_single_sample_trace():
    Y = np.array([[0.2, 0.7]])
    for text, want in [("F (x > 0)", 0.2), ("G (y < 1)", 0.3), ("(x > 0) U (y > 0)", 0.7),
                       ("(x > 0) T (y > 0)", -1e3), ("(x > 0) R (y > 0)", 0.7), ("(x > 0) D (y > 0)", 1e3)]:
        f = parse(text)
        assert f.robustness(Y) == pytest.approx(want)
        assert f.robustness(Y, smooth=True) == pytest.approx(want, abs=1e-9)


def test_defaults():
    assert DEFAULT_K1 > 0 and DEFAULT_K2 > 0
    f = parse("F (x > 0.5) & G (y < 2)")
    Y = np.random.default_rng(0).uniform(0, 1, (3, 20, 2))
    close(f.robustness(Y, smooth=True), f.robustness(Y, smooth=True, k1=DEFAULT_K1, k2=DEFAULT_K2))


# ----------------------------------------------------------------------------- numerical stability
@settings(max_examples=100, deadline=None)
@given(formulas(max_leaves=6), traces(max_T=10, low=-1500.0, high=1500.0), st.sampled_from([1.0, 100.0, 1e3]))
def test_large_values_and_k_stay_finite(f, Y, k):
    smooth = f.signal(Y, regions=REGIONS, smooth=True, k1=k, k2=k)
    exact = f.signal(Y, regions=REGIONS)
    assert np.all(np.isfinite(smooth))
    assert np.all(smooth <= exact + 1e-6)


def test_long_trace_with_big_k_stays_finite():
    f = parse("F (x > 0) & (!(x > 0.5) U (y > 0.5)) & ((x > 0.2) T (y > 0.1)) & G (x < 900)")
    Y = np.random.default_rng(0).uniform(-1e3, 1e3, (4, 500, 2))
    for k in (1e-3, 1.0, 1e3):
        r = f.robustness(Y, smooth=True, k1=k, k2=k)
        assert np.all(np.isfinite(r))
    nested = parse("G ((x > 0) U (y > 0)) & F ((x > 0) T (y > 0))")
    assert np.all(np.isfinite(nested.signal(Y[:, :60], smooth=True, k1=1e3, k2=1e3)))


# ----------------------------------------------------------------------------- clear errors
@pytest.mark.parametrize(
    "Y, message",
    [
        (np.full((3, 2), np.nan), "NaN"),
        (np.zeros(3), "shape"),
        (np.zeros((1, 2, 3, 2)), "shape"),
        (np.zeros((0, 2)), "at least one"),
        ([["a", "b"]], "array of numbers"),
    ],
)
def test_bad_trajectories(Y, message):
    with pytest.raises(ValueError, match=message):
        parse("F (x > 0)").robustness(Y)


def test_coordinate_beyond_columns():
    with pytest.raises(ValueError, match=r"'z > 0.1' reads coordinate z \(column 2\) but Y has only D=2"):
        parse("F (z > 0.1)").robustness(np.zeros((4, 2)))


def test_named_predicate_needs_regions():
    f = parse("F A & G !O")
    with pytest.raises(ValueError, match="uses region.*A, O.*no regions were given"):
        f.robustness(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="region 'O', which is not among the given regions"):
        f.robustness(np.zeros((4, 2)), regions={"A": Sphere((0, 0), 1)})
    with pytest.raises(ValueError, match="region 'A' is 3-D but Y has D=2"):
        f.robustness(np.zeros((4, 2)), regions={"A": Sphere((0, 0, 0), 1), "O": Sphere((0, 0), 1)})


@pytest.mark.parametrize("kw", [{"k1": 0}, {"k2": -1}, {"k1": float("nan")}, {"rho_max": float("inf")}, {"k1": "a"}])
def test_bad_parameters(kw):
    with pytest.raises(ValueError, match="positive finite"):
        parse("F (x > 0)").compile(smooth=True, **kw)


def test_signal_shapes():
    f = parse("x > 0")
    assert f.signal(np.zeros((4, 2))).shape == (4,)
    assert f.signal(np.zeros((3, 4, 2))).shape == (3, 4)
    assert f.robustness(np.zeros((3, 4, 2))).shape == (3,)
    assert isinstance(f.robustness(np.zeros((4, 2))), float)


def test_compare_and_dist_predicates():
    regions = {"A": Sphere((0.0, 0.0), 0.5)}
    Y = np.array([[1.0, 0.0], [0.2, 0.0]])
    assert parse("dist(A) < 0.05").signal(Y, regions=regions).tolist() == pytest.approx([-0.45, 0.05])
    assert parse("A").signal(Y, regions=regions).tolist() == pytest.approx([-0.5, 0.3])
    assert parse("x >= 0.5").signal(Y).tolist() == pytest.approx([0.5, -0.3])
    assert parse("y <= 1").signal(Y).tolist() == pytest.approx([1.0, 1.0])
    assert Compare(Coord(0), "<", 1).value == 1.0
    assert Or((parse("A"), parse("x > 3")), (1, 3)).weights == (1.0, 3.0)
