"""Time-bounded operators F[a,b], G[a,b], U[a,b], T[a,b] (and R, D): syntax, semantics, kernels."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from logic_oracle import DT, REGIONS, Oracle, formulas, gap_bound, oracle_nnf, traces
from pibb_tl.errors import PibbTlError
from pibb_tl.logic.parser import FormulaSyntaxError, parse
from pibb_tl.logic import Interval, _windows
from pibb_tl.logic._smooth import smax, smin
from pibb_tl.logic.routes import routes
from pibb_tl.logic.syntax import Always, Atom, Eventually, Not, Release, ThenDual, Until

SETTINGS = settings(max_examples=150, deadline=None)
ks = st.floats(5.0, 50.0)
timed = formulas(timed=True)
# long enough that most windows fit, short enough that many run past the end
timed_traces = traces(max_T=12)


def close(a, b, tol=1e-9):
    np.testing.assert_allclose(a, b, rtol=tol, atol=tol)


# ----------------------------------------------------------------------------- syntax
@pytest.mark.parametrize(
    "text, tree",
    [
        ("F[0,3] A", Eventually(Atom("A"), Interval(0, 3))),
        ("G [0.5, 2] !A", Always(Not(Atom("A")), Interval(0.5, 2))),
        ("A U[1,2] B", Until(Atom("A"), Atom("B"), Interval(1, 2))),
        ("A R[0,1e-2] B", Release(Atom("A"), Atom("B"), Interval(0, 0.01))),
        ("A D[2,2] B", ThenDual(Atom("A"), Atom("B"), Interval(2, 2))),
        ("F[0,1] G", Eventually(Atom("G"), Interval(0, 1))),  # G is a region here, as untimed
        ("F G[0,1] A", Eventually(Always(Atom("A"), Interval(0, 1)))),
        ("G U[0,1] A", Until(Atom("G"), Atom("A"), Interval(0, 1))),
    ],
)
def test_parse_timed(text, tree):
    assert parse(text) == tree
    assert parse(str(tree)) == tree
    assert tree.timed and not parse("F A").timed


@SETTINGS
@given(formulas(names=("A", "B", "G", "F", "U", "T", "R", "D", "O_1"), max_leaves=10, timed=True))
def test_str_parse_round_trip_with_windows(f):
    assert parse(str(f)) == f
    assert parse(str(f.nnf())) == f.nnf()


def test_huge_windows_and_bounds():
    Y = np.zeros((2, 5, 2))
    assert parse("F[0,1e300] (x > -1)").robustness(Y, dt=1e-10).tolist() == [1.0, 1.0]
    assert parse("F[1e300,1e308] (x > -1)").robustness(Y, dt=1e-10).tolist() == [-1e3, -1e3]
    assert parse("G[1e300,1e308] (x > -1)").robustness(Y, dt=1e-10, smooth=True).tolist() == [1e3, 1e3]


@pytest.mark.parametrize(
    "text, message, column",
    [
        ("F[3,1] A", "the start must not exceed the end", 3),
        ("F[-1,1] A", "bounds must be >= 0", 3),
        ("F[0,1e999] A", "bounds must be finite", 5),
        ("F[0 1] A", "expected ','", 5),
        ("F[0,1 A", "expected ']' to close the window [a,b] opened at column 2", 7),
        ("F[a,1] A", "expected a time bound", 3),
        ("A U[0,x] B", "expected a time bound", 7),
    ],
)
def test_window_errors(text, message, column):
    with pytest.raises(FormulaSyntaxError) as info:
        parse(text)
    assert message in info.value.message
    assert info.value.column == column


def test_interval_validation_and_steps():
    for bad in [(-1, 2), (2, 1), (0, math.inf), (0, math.nan), ("a", 1), (True, 2)]:
        with pytest.raises(PibbTlError):
            Interval(*bad)
    with pytest.raises(PibbTlError, match="interval must be an Interval or a pair"):
        Eventually(Atom("A"), 3)
    assert Eventually(Atom("A"), (0, 3)).interval == Interval(0.0, 3.0)
    # a bound within 1e-9 (relative) of a multiple of dt is that multiple: 3 / 0.01 = 299.99..
    assert Interval(0, 3).steps(0.01) == (0, 300)
    assert Interval(0.07, 0.29).steps(0.01) == (7, 29)
    # otherwise the samples inside the closed window
    assert Interval(0.005, 0.025).steps(0.01) == (1, 2)
    with pytest.raises(PibbTlError, match=r"time window \[0.001,0.009\] s holds no sample at dt = 0.01"):
        Interval(0.001, 0.009).steps(0.01)


def test_timed_evaluation_needs_dt():
    f = parse("F[0,1] (x > 0)")
    with pytest.raises(PibbTlError, match=r"F\[0,1\] \(x > 0\) has a time window in seconds: pass dt="):
        f.robustness(np.zeros((4, 2)))
    for bad in (0.0, -1.0, math.nan, "a", True):
        with pytest.raises(PibbTlError, match="dt must be a positive finite number"):
            f.robustness(np.zeros((4, 2)), dt=bad)
    assert parse("F (x > 0)").robustness(np.zeros((4, 2)), dt=None) == 0.0  # untimed: dt not needed


def test_routes_treat_a_window_like_F():
    found = [str(r.formula) for r in routes(parse("F[0,3] (A @1 | B @2) & G !O"))]
    assert found == ["F[0,3] B & G !O", "F[0,3] A & G !O"]


# ----------------------------------------------------------------------------- semantics by hand
def test_finite_trace_semantics_by_hand():
    # x = 0, 1, 2, 3, 4 at dt = 0.5; predicate values (x > 1.5) = x - 1.5
    Y = np.column_stack([np.arange(5.0), np.zeros(5)])
    rho = 1e3
    sig = lambda text: parse(text).signal(Y, dt=0.5).tolist()  # noqa: E731
    # window [0.5, 1] s = samples t+1..t+2, cut at the end; empty -> -rho_max (F) / rho_max (G)
    assert sig("F[0.5,1] (x > 1.5)") == pytest.approx([0.5, 1.5, 2.5, 2.5, -rho])
    assert sig("G[0.5,1] (x > 1.5)") == pytest.approx([-0.5, 0.5, 1.5, 2.5, rho])
    # U: psi = x - 2.5 inside the window, phi = x > -0.5 (always true) before it
    assert sig("(x > -0.5) U[1,2] (x > 2.5)") == pytest.approx([0.5, 1.5, 1.5, -rho, -rho])
    # T: phi (x < 0.5) at some sample from t strictly before psi (x > 1.5) in [t+1, t+2]
    assert sig("(x < 0.5) T[0.5,1] (x > 1.5)") == pytest.approx([0.5, -0.5, -1.5, -2.5, -rho])
    # the duals, exactly
    assert sig("!(x > 1.5) R[0.5,1] !(x > 2.5)") == pytest.approx([-v for v in sig("(x > 1.5) U[0.5,1] (x > 2.5)")])


# ----------------------------------------------------------------------------- against the oracle
@SETTINGS
@given(timed, timed_traces)
def test_exact_matches_oracle(f, Y):
    oracle = Oracle(REGIONS, dt=DT)
    want = np.array([oracle.signal(f, y) for y in Y])
    close(f.signal(Y, regions=REGIONS, dt=DT), want)
    close(f.robustness(Y, regions=REGIONS, dt=DT), want[:, 0])


@SETTINGS
@given(timed, timed_traces, ks, ks)
def test_smooth_matches_oracle(f, Y, k1, k2):
    oracle = Oracle(REGIONS, smooth=True, k1=k1, k2=k2, dt=DT)
    want = np.array([oracle.signal(f, y) for y in Y])
    close(f.signal(Y, regions=REGIONS, smooth=True, k1=k1, k2=k2, dt=DT), want)
    close(f.robustness(Y, regions=REGIONS, smooth=True, k1=k1, k2=k2, dt=DT), want[:, 0])


@SETTINGS
@given(timed, timed_traces)
def test_nnf_is_exact_with_windows(f, Y):
    g = f.nnf()
    assert g == oracle_nnf(f)
    close(g.signal(Y, regions=REGIONS, dt=DT), f.signal(Y, regions=REGIONS, dt=DT), 1e-12)


@SETTINGS
@given(timed, timed_traces, ks, ks)
def test_smooth_is_sound(f, Y, k1, k2):
    exact = f.signal(Y, regions=REGIONS, dt=DT)
    smooth = f.signal(Y, regions=REGIONS, smooth=True, k1=k1, k2=k2, dt=DT)
    assert np.all(smooth <= exact + 1e-9)


@SETTINGS
@given(timed, timed_traces)
def test_smoothing_gap_vanishes(f, Y):
    exact = f.robustness(Y, regions=REGIONS, dt=DT)
    for k in (10.0, 1e3):
        gap = exact - f.robustness(Y, regions=REGIONS, smooth=True, k1=k, k2=k, dt=DT)
        assert np.all(gap >= -1e-9)
        assert np.all(gap <= gap_bound(f, Y.shape[1], k, k) + 1e-9)


@settings(max_examples=60, deadline=None)
@given(formulas(max_leaves=6, timed=True), traces(max_T=12, low=-1500.0, high=1500.0),
       st.sampled_from([1.0, 100.0, 1e3]))
def test_large_values_and_k_stay_finite_and_sound(f, Y, k):
    smooth = f.signal(Y, regions=REGIONS, smooth=True, k1=k, k2=k, dt=DT)
    assert np.all(np.isfinite(smooth))
    assert np.all(smooth <= f.signal(Y, regions=REGIONS, dt=DT) + 1e-6)


@SETTINGS
@given(timed, timed_traces)
def test_compiled_batch_equals_per_trace(f, Y):
    for smooth in (False, True):
        ev = f.compile(regions=REGIONS, smooth=smooth, dt=DT)
        close(ev(Y), [ev(y) for y in Y], 1e-12)


def test_smooth_converges_on_a_timed_task_formula():
    f = parse("(F[0,0.5] A) & G[0.25,1] !B & (!B U[0,1] C)")
    Y = np.random.default_rng(1).uniform(-0.5, 1.5, (10, 40, 2))
    exact = f.robustness(Y, regions=REGIONS, dt=0.05)
    gaps = [np.max(exact - f.robustness(Y, regions=REGIONS, smooth=True, k1=k, k2=k, dt=0.05))
            for k in (10, 100, 1000)]
    assert 0 <= gaps[2] < gaps[1] < gaps[0]
    assert gaps[2] < 0.02 * gaps[0] + 1e-6


# ----------------------------------------------------------------------------- kernels vs a direct windowed reference
def _direct(x, w, reduce):
    """``reduce(x[s:s+w])`` for every start, one window at a time (cut at the end)."""
    T = x.shape[1]
    return np.stack([reduce(x[:, s:min(s + w, T)]) for s in range(T)], axis=1)


@pytest.mark.parametrize("T", [1, 2, 7, 30, 101])
@pytest.mark.parametrize("w", [1, 2, 3, 8, 29, 30, 31, 200])
def test_sliding_min_max(T, w):
    x = np.random.default_rng(T * 1000 + w).normal(size=(3, T))
    assert np.array_equal(_windows.slide(np.fmax, x, w), _direct(x, w, lambda v: v.max(axis=1)))
    assert np.array_equal(_windows.slide(np.fmin, x, w), _direct(x, w, lambda v: v.min(axis=1)))


@pytest.mark.parametrize("T", [1, 2, 7, 30])
@pytest.mark.parametrize("w", [1, 2, 3, 8, 30, 45])
def test_pair_aggregate_of_then(T, w):
    a, b = np.random.default_rng(T * 100 + w).normal(size=(2, 3, T))

    def brute(s):
        e = min(s + w, T)
        out = np.full(3, -np.inf)
        for p in range(s, e):
            for q in range(p + 1, e):
                out = np.maximum(out, np.minimum(a[:, p], b[:, q]))
        return out
    want = np.stack([brute(s) for s in range(T)], axis=1)
    assert np.array_equal(_windows._pairs(a, b, w), want)


@pytest.mark.parametrize("T", [1, 5, 40, 101])
@pytest.mark.parametrize("w", [1, 2, 7, 40, 150])
@pytest.mark.parametrize("scale, k", [(1.0, 75.0), (1.0, 1.0), (1e3, 1e3), (0.01, 1e-3)])
def test_soft_sliding_windows(T, w, scale, k):
    # (1e3, 1e3) makes blocks span more than e^640: the log-space path
    x = np.random.default_rng(T + w).normal(size=(4, T)) * scale
    got_max, got_min = _windows.soft_slide(x, w, k, "max"), _windows.soft_slide(x, w, k, "min")
    want_max = _direct(x, w, lambda v: smax(v, k, axis=1))
    want_min = _direct(x, w, lambda v: smin(v, k, axis=1))
    tol = 1e-9 * max(1.0, scale)
    close(got_max, want_max, tol)
    close(got_min, want_min, tol)
    # sound: a soft max/min never exceeds the exact one
    assert np.all(got_max <= _windows.slide(np.fmax, x, w) + tol)
    assert np.all(got_min <= _windows.slide(np.fmin, x, w) + tol)


def test_soft_slide_takes_both_paths():
    x = np.random.default_rng(0).normal(size=(2, 50))
    calls = []
    original = _windows._soft_log
    _windows._soft_log = lambda *a: calls.append(1) or original(*a)
    try:
        _windows.soft_slide(x, 8, 10.0, "max")
        assert not calls  # small k * range: linear space
        _windows.soft_slide(x * 1e3, 8, 10.0, "max")
        assert calls  # k * range beyond e^640: log space
    finally:
        _windows._soft_log = original


@pytest.mark.parametrize("text", ["(x > 0.2) U[0.1,0.4] (y > 0.5)", "(x > 0.2) T[0,0.3] (y > 0.5)",
                                  "(x > 0.2) R[0.2,0.2] (y > 0.5)", "(x > 0.2) D[0.1,5] (y > 0.5)"])
@pytest.mark.parametrize("T", [1, 3, 30])
def test_timed_binary_signals_on_long_traces(text, T):
    f = parse(text)
    Y = np.random.default_rng(T).uniform(-0.5, 1.5, (3, T, 2))
    for smooth in (False, True):
        oracle = Oracle(smooth=smooth, k1=30.0, k2=30.0, dt=0.1)
        want = np.array([oracle.signal(f, y) for y in Y])
        close(f.signal(Y, smooth=smooth, k1=30.0, k2=30.0, dt=0.1), want)
        close(f.robustness(Y, smooth=smooth, k1=30.0, k2=30.0, dt=0.1), want[:, 0])


# ----------------------------------------------------------------------------- tasks and diagnosis
def _first_visit(task, Y, name):
    inside = np.flatnonzero(task.regions[name].signed_distance(Y) < 0)
    return inside[0] * task.dt if inside.size else math.inf


def test_timed_builtin_task_uses_its_dt():
    import pibb_tl

    task = pibb_tl.load_task("case1-timed")
    assert task.formula.timed and "case1-timed" in pibb_tl.builtin_tasks()
    import tomllib
    from pathlib import Path

    text = (Path(pibb_tl.__file__).parent / "tasks" / "case1-timed.toml").read_text()
    assert not {"pibb", "smoothing", "cost"} & set(tomllib.loads(text))  # no tuning per task
    # a path that visits A, then B only at t = 0.8 s: untimed case 1 holds, the deadline does not
    t = np.arange(task.n_steps) * task.dt
    knots = np.array([[0.0, 0.0], [0.25, 0.75], [0.25, 0.75], [0.75, 0.30], [0.75, 0.30], [1.0, 1.0]])
    late = np.column_stack([np.interp(t, [0, 0.2, 0.3, 0.8, 0.9, 1.0], knots[:, i]) for i in range(2)])
    early = np.column_stack([np.interp(t, [0, 0.15, 0.2, 0.4, 0.5, 1.0], knots[:, i]) for i in range(2)])
    untimed = parse("(A T B) & (!B U A)")
    timed = parse("(A T[0,0.5] B) & (!B U A)")
    assert untimed.robustness(late, regions=task.regions) > 0 > timed.robustness(late, regions=task.regions, dt=task.dt)
    assert timed.robustness(early, regions=task.regions, dt=task.dt) > 0
    assert task.robustness(late) < 0 and task.robustness(late, smooth=True) < 0


def test_diagnosis_binds_inside_the_window():
    import pibb_tl
    from pibb_tl.diagnosis import binding_point

    task = pibb_tl.load_task("case1-timed")
    Y = np.column_stack([np.linspace(0, 1, task.n_steps)] * 2)  # the diagonal: closest to B at t = 0.53 s
    f = parse("F[0,0.3] B")
    leaf, t = binding_point(f.nnf(), Y, task.regions, dt=task.dt)
    assert leaf == parse("B") and t == 30  # the best sample inside [0, 0.3] s is its last one
    findings = pibb_tl.diagnosis.diagnose(task, Y)
    assert findings and all(np.isfinite(fd.robustness) for fd in findings)


@pytest.mark.parametrize("seed", [0, pytest.param(1, marks=pytest.mark.slow), pytest.param(2, marks=pytest.mark.slow)])
def test_train_case1_timed_meets_the_deadline(seed, tmp_path):
    """``pibb-tl train case1-timed`` with the defaults: satisfied, and B is reached by 0.5 s (a few s a seed)."""
    import pibb_tl

    result = pibb_tl.train("case1-timed", seed=seed, out_dir=tmp_path, progress=False)
    assert result.satisfied
    Y = result.trajectory
    assert _first_visit(result.task, Y, "A") < _first_visit(result.task, Y, "B") <= 0.5 + 1e-9
