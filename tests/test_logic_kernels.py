"""The t = 0 kernels against the signal kernels and the oracle; reuse of a compiled evaluator."""

from __future__ import annotations

import numpy as np
import pytest

from logic_oracle import REGIONS, Oracle
from pibb_tl.logic import _exact, _smooth
from pibb_tl.logic.parser import parse

FORMULAS = [
    "(A T B) & (!B U A) & G (!A & !C)",
    "(F A @1 | F B @2) & F C & (!C U (A | B)) & G !B",
    "!(A U B) & !(B T C)",
    "(x > 0.2) U (y > 0.5) | (A T (y < 0.3))",
    "G ((x > 0) U A) & F (B T C)",
]


def _batch(M, T, seed, scale=1.0):
    return np.random.default_rng(seed).uniform(-0.5, 1.5, (M, T, 2)) * scale


@pytest.mark.parametrize("text", FORMULAS)
@pytest.mark.parametrize("smooth", [False, True])
def test_batch_sizes_one_after_another(text, smooth):
    f = parse(text)
    ev = f.compile(regions=REGIONS, smooth=smooth, k1=30.0, k2=30.0)
    oracle = Oracle(REGIONS, smooth=smooth, k1=30.0, k2=30.0)
    kept = []
    for M, T in [(3, 7), (5, 7), (1, 7), (3, 9), (3, 7), (2, 1)]:
        Y = _batch(M, T, seed=M * 100 + T)
        r = ev(Y)
        want = np.array([oracle.robustness(f, y) for y in Y])
        np.testing.assert_allclose(r, want, rtol=1e-9, atol=1e-9)
        kept.append((r, r.copy()))
    for r, copy in kept:  # no result is a buffer that a later call overwrote
        assert np.array_equal(r, copy)


@pytest.mark.parametrize("name", ["until", "then", "release", "thendual"])
@pytest.mark.parametrize("T", [1, 2, 5, 60])
def test_exact_v0_is_row_zero_of_the_signal(name, T):
    rng = np.random.default_rng(T)
    a, b = rng.normal(size=(2, 4, T))
    scratch = _exact.Scratch()
    sig = getattr(_exact, f"{name}_sig")(a, b, 1e3)
    for _ in range(2):
        assert np.array_equal(getattr(_exact, f"{name}_v0")(a, b, 1e3, scratch), sig[:, 0])
    assert np.array_equal(getattr(_exact, f"{name}_v0")(a[:2], b[:2], 1e3, scratch), sig[:2, 0])


@pytest.mark.parametrize("name", ["until", "then", "release", "thendual"])
@pytest.mark.parametrize("T", [1, 2, 5, 60])
@pytest.mark.parametrize("scale, k", [(1.0, 30.0), (1.0, 1e3), (1e3, 1.0), (1e3, 1e3), (0.01, 1e-3)])
def test_smooth_v0_is_row_zero_of_the_signal(name, T, scale, k):
    rng = np.random.default_rng(T)
    a, b = np.clip(rng.normal(size=(2, 4, T)) * scale, -1e3, 1e3)
    kernel = getattr(_smooth, name)
    full = kernel(a, b, k, k, 1e3, True)
    v0 = kernel(a, b, k, k, 1e3, False)
    assert np.all(np.isfinite(v0))
    np.testing.assert_allclose(v0, full[:, 0], rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("k", [1.0, 75.0, 1e3])
def test_smooth_reductions(k):
    x = np.random.default_rng(1).normal(size=(6, 40)) * 3
    np.testing.assert_allclose(_smooth.eventually_v0(x, k), _smooth.smax(x, k, axis=1), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(_smooth.always_v0(x, k), _smooth.smin(x, k, axis=1), rtol=1e-9, atol=1e-9)
    assert np.all(_smooth.eventually_v0(x, k) <= x.max(axis=1) + 1e-12)
    assert np.all(_smooth.always_v0(x, k) <= x.min(axis=1) + 1e-12)


def test_exact_clips_once_like_every_predicate():
    # values beyond rho_max: clipping at the root equals clipping each predicate (unweighted),
    # and weighted operators see clipped operands
    rho = 5.0
    Y = _batch(4, 12, seed=3, scale=20.0)
    for text in ["(x > 1) U (y < -2)", "!((x > 3) T (y > 1)) | G (x < 2)", "F (x > 1) @1 | G (y > 0) @3",
                 "(x > 1) @2 & (y < 0) @1"]:
        f = parse(text)
        oracle = Oracle(rho_max=rho)
        want = np.array([oracle.signal(f, y) for y in Y])
        np.testing.assert_allclose(f.signal(Y, rho_max=rho), want, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(f.robustness(Y, rho_max=rho), want[:, 0], rtol=1e-12, atol=1e-12)
