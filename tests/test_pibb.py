"""Tests of pibb_tl.optim: hand-computed updates, boundcovar, determinism, checkpoints."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from pibb_tl.optim import (
    PIBB, CheckpointError, PIBBConfig, PIBBHistory, PIBBResult, boundcovar, pibb_update, pibb_weights,
)

TARGET = np.array([0.8, -0.4, 0.3, 1.2])


def quadratic(X: np.ndarray) -> np.ndarray:
    return np.sum((X - TARGET) ** 2, axis=1)


def hinge(X: np.ndarray) -> np.ndarray:
    return np.maximum(0.0, np.linalg.norm(X - TARGET, axis=1) - 0.1)


# ---------------------------------------------------------------- hand-computed
def test_weights_two_samples_by_hand() -> None:
    w = pibb_weights([0.0, 1.0], 10.0)
    e = math.exp(-10.0)
    np.testing.assert_allclose(w, [1.0 / (1.0 + e), e / (1.0 + e)], rtol=1e-15)


def test_update_two_samples_by_hand() -> None:
    e = math.exp(-10.0)
    mean, cov, w, eig = pibb_update([0.0], [[1.0], [3.0]], [0.0, 1.0], eliteness=10.0, lambda_min=0.05)
    np.testing.assert_allclose(mean, [(1.0 + 3.0 * e) / (1.0 + e)], rtol=1e-14)
    np.testing.assert_allclose(cov, [[(1.0 + 9.0 * e) / (1.0 + e)]], rtol=1e-14)
    np.testing.assert_allclose(eig, [(1.0 + 9.0 * e) / (1.0 + e)], rtol=1e-14)


# With h = 2 ln 2 and costs (2, 4, 3) the normalised costs are (0, 1, 1/2),
# so the weights are (1, 1/4, 1/2) / 1.75 = (4, 1, 2) / 7.
H = 2.0 * math.log(2.0)
THETAS = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, -1.0]])
COSTS = np.array([2.0, 4.0, 3.0])


def test_weights_three_samples_by_hand() -> None:
    np.testing.assert_allclose(pibb_weights(COSTS, H), [4 / 7, 1 / 7, 2 / 7], rtol=1e-14)


@pytest.mark.parametrize("shift", [0.0, 1.0, -2.5])
def test_update_three_samples_by_hand_uses_old_mean(shift: float) -> None:
    old = np.array([shift, shift])
    mean, cov, _, eig = pibb_update(old, THETAS + shift, COSTS, eliteness=H, lambda_min=0.05)
    np.testing.assert_allclose(mean, np.array([2 / 7, -1 / 7]) + shift, rtol=1e-14, atol=1e-15)
    # sum_m P_m (theta_m - old)(theta_m - old)^T, computed by hand:
    np.testing.assert_allclose(cov, [[6 / 7, 2 / 7], [2 / 7, 3 / 7]], rtol=1e-13)
    np.testing.assert_allclose(eig, [2 / 7, 1.0], rtol=1e-13)


def test_update_three_samples_with_upper_bound_by_hand() -> None:
    _, cov, _, eig = pibb_update([0.0, 0.0], THETAS, COSTS, eliteness=H, lambda_min=0.05, lambda_max=0.5)
    # Eigenvalue 1 (eigenvector (2, 1)/sqrt 5) clipped to 0.5: subtract 0.5 v v^T.
    vvt = np.array([[4.0, 2.0], [2.0, 1.0]]) / 5.0
    np.testing.assert_allclose(cov, np.array([[6 / 7, 2 / 7], [2 / 7, 3 / 7]]) - 0.5 * vvt, rtol=1e-13)
    np.testing.assert_allclose(eig, [2 / 7, 0.5], rtol=1e-13)
    _, cov_lo, _, eig_lo = pibb_update([0.0, 0.0], THETAS, COSTS, eliteness=H, lambda_min=0.5)
    np.testing.assert_allclose(eig_lo, [0.5, 1.0], rtol=1e-13)


def test_tell_applies_update_and_records_history() -> None:
    opt = PIBB(2, lambda_init=0.1, lambda_min=0.05, samples=3, eliteness=H, seed=0)
    new = opt.tell(THETAS, COSTS, mean_cost=0.25)
    np.testing.assert_allclose(new, [2 / 7, -1 / 7], rtol=1e-14)
    np.testing.assert_allclose(opt.covariance, [[6 / 7, 2 / 7], [2 / 7, 3 / 7]], rtol=1e-13)
    assert opt.updates == 1 and opt.rollouts == 4
    h = opt.history
    assert len(h) == 1
    np.testing.assert_array_equal(h.sample_costs[0], COSTS)
    assert h.mean_cost == [0.25] and h.best_cost == [0.25] and h.rollouts == [4]
    np.testing.assert_allclose(opt.best_theta, [2 / 7, -1 / 7])


@pytest.mark.parametrize("costs", [[1.0, 1.0, 1.0], [0.0, 0.0, 0.0]])
def test_uniform_weights_when_costs_equal(costs: list[float]) -> None:
    np.testing.assert_array_equal(pibb_weights(costs, 10.0), [1 / 3, 1 / 3, 1 / 3])
    mean, cov, _, _ = pibb_update([0.0, 0.0], THETAS, costs, eliteness=10.0, lambda_min=0.05)
    np.testing.assert_allclose(mean, [0.0, 0.0], atol=1e-16)
    np.testing.assert_allclose(cov, THETAS.T @ THETAS / 3.0)


def test_zero_eliteness_gives_uniform_weights() -> None:
    np.testing.assert_allclose(pibb_weights(COSTS, 0.0), [1 / 3] * 3)


def test_weights_scale_invariant() -> None:
    np.testing.assert_allclose(pibb_weights(COSTS, 10.0), pibb_weights(1e6 * COSTS + 7.0, 10.0), rtol=1e-12)


# ----------------------------------------------------------------- boundcovar
@st.composite
def symmetric_matrices(draw: st.DrawFn) -> np.ndarray:
    n = draw(st.integers(1, 6))
    a = draw(arrays(np.float64, (n, n), elements=st.floats(-10, 10, allow_nan=False)))
    return a + a.T


@settings(max_examples=150, deadline=None)
@given(
    symmetric_matrices(),
    st.floats(1e-3, 1.0),
    st.one_of(st.none(), st.floats(0.0, 20.0)),
)
def test_boundcovar_properties(sigma: np.ndarray, lmin: float, extra: float | None) -> None:
    lmax = None if extra is None else lmin + extra
    out = boundcovar(sigma, lmin, lmax)
    np.testing.assert_array_equal(out, out.T)
    eig = np.linalg.eigvalsh(out)
    scale = max(1.0, np.abs(sigma).max())
    assert eig.min() >= lmin - 1e-12 * scale
    if lmax is not None:
        assert eig.max() <= lmax + 1e-12 * scale
    np.linalg.cholesky(out)  # positive definite
    # Eigenvectors preserved: S v = l v  =>  out v = clip(l) v.
    vals, vecs = np.linalg.eigh(sigma)
    clipped = np.clip(vals, lmin, np.inf if lmax is None else lmax)
    np.testing.assert_allclose(out @ vecs, vecs * clipped, atol=1e-9 * scale)


def test_boundcovar_symmetrises_and_keeps_valid_matrix() -> None:
    s = np.array([[2.0, 0.5], [0.3, 1.0]])
    out = boundcovar(s, 0.01)
    np.testing.assert_allclose(out, 0.5 * (s + s.T), atol=1e-15)


@pytest.mark.parametrize(
    ("sigma", "lmin", "lmax", "match"),
    [
        (np.eye(2), 0.0, None, "lambda_min"),
        (np.eye(2), -1.0, None, "lambda_min"),
        (np.eye(2), 0.5, 0.1, "lambda_max"),
        (np.ones((2, 3)), 0.1, None, "square"),
        (np.array([[np.nan, 0], [0, 1.0]]), 0.1, None, "finite"),
    ],
)
def test_boundcovar_validation(sigma: np.ndarray, lmin: float, lmax: float | None, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        boundcovar(sigma, lmin, lmax)


# ------------------------------------------------------------ optimiser runs
def test_converges_on_hinge_quadratic() -> None:
    res = PIBB(4, seed=3).optimize(hinge, max_updates=300, progress=False)
    assert isinstance(res, PIBBResult)
    assert res.converged and res.cost == 0.0 and res.stop_reason == "converged"
    assert np.linalg.norm(res.theta - TARGET) <= 0.1
    assert res.rollouts == res.updates * 21 == res.history.rollouts[-1]
    assert res.wall_time_s > 0
    assert res.best_cost == 0.0


def test_converge_updates_needs_consecutive_updates() -> None:
    r1 = PIBB(4, seed=3).optimize(hinge, max_updates=300, progress=False, converge_updates=1)
    r3 = PIBB(4, seed=3).optimize(hinge, max_updates=300, progress=False, converge_updates=3)
    assert r3.converged and r3.updates >= r1.updates + 2
    assert all(c <= 0.0 for c in r3.history.mean_cost[-3:])


def test_determinism_same_seed() -> None:
    a = PIBB(4, seed=11).optimize(quadratic, max_updates=15, progress=False)
    b = PIBB(4, seed=11).optimize(quadratic, max_updates=15, progress=False)
    c = PIBB(4, seed=12).optimize(quadratic, max_updates=15, progress=False)
    np.testing.assert_array_equal(a.theta, b.theta)
    assert_history_equal(a.history, b.history)
    assert not np.array_equal(a.theta, c.theta)


def test_ask_is_seeded_and_has_covariance() -> None:
    x = PIBB(3, lambda_init=0.2, samples=4000, seed=5).ask()
    y = PIBB(3, lambda_init=0.2, samples=4000, seed=5).ask()
    np.testing.assert_array_equal(x, y)
    assert x.shape == (4000, 3)
    np.testing.assert_allclose(np.cov(x.T), 0.2 * np.eye(3), atol=0.02)


def test_theta_init_is_start_mean() -> None:
    opt = PIBB(2, theta_init=[1.0, 2.0], samples=5)
    np.testing.assert_array_equal(opt.mean, [1.0, 2.0])
    assert opt.ask().shape == (5, 2)


def test_max_rollouts_budget() -> None:
    res = PIBB(4, seed=0).optimize(quadratic, max_updates=100, max_rollouts=50, progress=False)
    assert res.updates == 2 and res.rollouts == 42 and res.stop_reason == "max_rollouts"
    assert not res.converged


def test_max_updates_budget_and_zero_updates() -> None:
    res = PIBB(4, seed=0).optimize(quadratic, max_updates=3, progress=False)
    assert res.updates == 3 and res.stop_reason == "max_updates"
    assert len(res.history) == 3
    assert res.history.as_arrays()["sample_costs"].shape == (3, 20)
    empty = PIBB(4).optimize(quadratic, max_updates=0, progress=False)
    assert empty.updates == 0 and math.isnan(empty.cost)


def test_history_contents() -> None:
    res = PIBB(4, seed=2).optimize(quadratic, max_updates=6, progress=False)
    h = res.history.as_arrays()
    assert h["mean"].shape == (6, 4) and h["eigenvalues"].shape == (6, 4)
    np.testing.assert_array_equal(h["mean"][-1], res.theta)
    assert (h["eigenvalues"] >= 0.05 - 1e-12).all()
    np.testing.assert_allclose(h["mean_cost"], quadratic(h["mean"]))
    running = np.minimum.accumulate(np.minimum(h["mean_cost"], h["sample_costs"].min(axis=1)))
    np.testing.assert_array_equal(h["best_cost"], running)
    np.testing.assert_array_equal(h["rollouts"], 21 * np.arange(1, 7))


def test_callback_can_stop() -> None:
    seen: list[int] = []

    def cb(opt: PIBB) -> bool:
        seen.append(opt.updates)
        return opt.updates == 4

    res = PIBB(4).optimize(quadratic, max_updates=50, progress=False, callback=cb)
    assert seen == [1, 2, 3, 4] and res.updates == 4 and res.stop_reason == "callback"


def test_progress_bar_on_stderr(capsys: pytest.CaptureFixture[str]) -> None:
    PIBB(4).optimize(quadratic, max_updates=3, progress=True)
    err = capsys.readouterr().err
    assert "PI^BB" in err and "best=" in err and "mean=" in err
    PIBB(4).optimize(quadratic, max_updates=3, progress=False)
    captured = capsys.readouterr()
    assert captured.err == "" and captured.out == ""


def test_ask_tell_loop_with_set_mean_cost() -> None:
    opt = PIBB(4, seed=1)
    for _ in range(3):
        x = opt.ask()
        opt.tell(x, quadratic(x))
        assert math.isnan(opt.history.mean_cost[-1])
        opt.set_mean_cost(float(quadratic(opt.mean[None])[0]))
    ref = PIBB(4, seed=1).optimize(quadratic, max_updates=3, progress=False)
    np.testing.assert_array_equal(opt.mean, ref.theta)
    assert_history_equal(opt.history, ref.history)


# --------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_params": 0}, "n_params"),
        ({"lambda_init": 0.0}, "lambda_init"),
        ({"lambda_min": -1.0}, "lambda_min"),
        ({"lambda_max": 0.01}, "lambda_max"),
        ({"samples": 0}, "samples"),
        ({"eliteness": -1.0}, "eliteness"),
        ({"seed": -3}, "seed"),
        ({"theta_init": [0.0, 1.0]}, "theta_init"),
        ({"theta_init": [0.0, np.nan, 0.0, 0.0]}, "theta_init"),
    ],
)
def test_constructor_validation(kwargs: dict, match: str) -> None:
    args = {"n_params": 4, **kwargs}
    n = args.pop("n_params")
    with pytest.raises(ValueError, match=match):
        PIBB(n, **args)


def test_cost_fn_wrong_shape_names_update() -> None:
    with pytest.raises(ValueError, match=r"update 1.*expected \(20,\)"):
        PIBB(4).optimize(lambda X: np.zeros((X.shape[0], 1)), progress=False)


def test_cost_fn_nan_names_update() -> None:
    calls = {"n": 0}

    def cost(X: np.ndarray) -> np.ndarray:
        calls["n"] += 1
        out = quadratic(X)
        if calls["n"] == 5:  # samples of update 3
            out[7] = np.nan
        return out

    with pytest.raises(ValueError, match=r"non-finite costs at update 3.*\[7\]"):
        PIBB(4).optimize(cost, progress=False)


def test_tell_validation() -> None:
    opt = PIBB(2, samples=3)
    with pytest.raises(ValueError, match=r"update 1.*\(3,\)"):
        opt.tell(THETAS, [1.0, 2.0])
    with pytest.raises(ValueError, match="finite"):
        opt.tell(THETAS, [1.0, np.inf, 2.0])
    with pytest.raises(ValueError, match=r"\(M, 2\)"):
        opt.tell(np.zeros((3, 5)), COSTS)
    with pytest.raises(RuntimeError):
        opt.set_mean_cost(1.0)
    assert opt.updates == 0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"max_updates": -1}, "max_updates"),
        ({"converge_updates": 0}, "converge_updates"),
        ({"checkpoint_every": 0}, "checkpoint_every"),
        ({"max_rollouts": -5}, "max_rollouts"),
        ({"tol": float("nan")}, "tol"),
    ],
)
def test_optimize_argument_validation(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        PIBB(4).optimize(quadratic, progress=False, **kwargs)


# -------------------------------------------------------------- checkpoints
def assert_history_equal(a: PIBBHistory, b: PIBBHistory) -> None:
    assert len(a) == len(b)
    for name in ("mean", "eigenvalues", "sample_costs"):
        for x, y in zip(getattr(a, name), getattr(b, name)):
            assert np.array_equal(x, y), name
    assert np.array_equal(a.mean_cost, b.mean_cost, equal_nan=True)
    assert np.array_equal(a.best_cost, b.best_cost)
    assert a.rollouts == b.rollouts


RUN = {"max_updates": 12, "tol": -1.0, "progress": False}  # tol < 0: never converges, runs all 12


def reference_run() -> PIBBResult:
    return PIBB(4, samples=6, seed=7).optimize(quadratic, **RUN)


def test_save_load_roundtrip(tmp_path: Path) -> None:
    opt = PIBB(4, samples=6, lambda_max=3.0, eliteness=5.0, seed=9)
    opt.optimize(quadratic, max_updates=4, progress=False)
    path = tmp_path / "ck.npz"
    opt.save(path)
    back = PIBB.load(path)
    assert back.hyperparameters() == opt.hyperparameters()
    np.testing.assert_array_equal(back.mean, opt.mean)
    np.testing.assert_array_equal(back.covariance, opt.covariance)
    assert back.updates == 4 and back.rollouts == opt.rollouts and back.best_cost == opt.best_cost
    assert_history_equal(back.history, opt.history)
    np.testing.assert_array_equal(back.ask(), opt.ask())  # RNG state restored
    with np.load(path, allow_pickle=False) as data:  # no pickled objects inside
        assert "meta" in data.files
    assert sorted(os.listdir(tmp_path)) == ["ck.npz"]  # no temporary left behind


def test_load_rejects_foreign_file(tmp_path: Path) -> None:
    path = tmp_path / "x.npz"
    np.savez(path, a=np.zeros(3))
    with pytest.raises(ValueError, match="not a PI\\^BB checkpoint"):
        PIBB.load(path)


def test_resume_rejects_mismatched_settings(tmp_path: Path) -> None:
    path = tmp_path / "ck.npz"
    PIBB(4, samples=6, seed=7).optimize(quadratic, max_updates=2, checkpoint=path, progress=False)
    with pytest.raises(ValueError, match="samples=6.*samples=20"):
        PIBB(4, seed=7).optimize(quadratic, max_updates=4, checkpoint=path, progress=False)
    with pytest.raises(ValueError, match="seed"):
        PIBB(4, samples=6, seed=8).optimize(quadratic, max_updates=4, checkpoint=path, progress=False)


def test_checkpoint_written_periodically_and_at_end(tmp_path: Path) -> None:
    path = tmp_path / "ck.npz"
    seen: list[int] = []

    def cb(opt: PIBB) -> None:
        seen.append(PIBB.load(path).updates if path.exists() else 0)

    res = PIBB(4, samples=6, seed=7).optimize(quadratic, checkpoint=path, checkpoint_every=5, callback=cb, **RUN)
    assert seen == [0, 0, 0, 0, 5, 5, 5, 5, 5, 10, 10, 10]
    assert PIBB.load(path).updates == 12
    # A finished checkpoint resumes to the same result without new evaluations.
    again = PIBB(4, samples=6, seed=7).optimize(lambda X: pytest.fail("no evaluation expected"), checkpoint=path, **RUN)
    np.testing.assert_array_equal(again.theta, res.theta)
    assert again.updates == 12


class Boom(Exception):
    pass


@pytest.mark.parametrize("fail_at_call", [1, 2, 9, 14, 23])
@pytest.mark.parametrize("exc", [Boom, KeyboardInterrupt])
def test_interrupted_run_resumes_exactly(tmp_path: Path, fail_at_call: int, exc: type[BaseException]) -> None:
    """cost_fn raising mid-run saves the last completed update; resuming ends identically."""
    ref = reference_run()
    path = tmp_path / "ck.npz"
    calls = {"n": 0}

    def flaky(X: np.ndarray) -> np.ndarray:
        calls["n"] += 1
        if calls["n"] == fail_at_call:
            raise exc("simulated kill")
        return quadratic(X)

    with pytest.raises(exc):
        PIBB(4, samples=6, seed=7).optimize(flaky, checkpoint=path, checkpoint_every=5, **RUN)
    # Two cost calls per update: call k belongs to update ceil(k / 2).
    assert PIBB.load(path).updates == (fail_at_call - 1) // 2
    res = PIBB(4, samples=6, seed=7).optimize(quadratic, checkpoint=path, checkpoint_every=5, **RUN)
    assert np.array_equal(res.theta, ref.theta)
    assert res.updates == ref.updates and res.rollouts == ref.rollouts
    assert_history_equal(res.history, ref.history)


KILL_SCRIPT = """
import os, signal, sys
import numpy as np
from pibb_tl.optim import PIBB
TARGET = np.array([0.8, -0.4, 0.3, 1.2])
calls = 0
def cost(X):
    global calls
    calls += 1
    if calls == int(sys.argv[2]):
        os.kill(os.getpid(), signal.SIGKILL)  # no cleanup, no exception handler runs
    return np.sum((X - TARGET) ** 2, axis=1)
PIBB(4, samples=6, seed=7).optimize(cost, max_updates=12, tol=-1.0, progress=False,
                                    checkpoint=sys.argv[1], checkpoint_every=3)
"""


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs POSIX SIGKILL")
def test_hard_killed_process_resumes_exactly(tmp_path: Path) -> None:
    """A process SIGKILLed mid-update resumes from the last periodic checkpoint."""
    script = tmp_path / "run.py"
    script.write_text(textwrap.dedent(KILL_SCRIPT))
    path = tmp_path / "ck.npz"
    proc = subprocess.run([sys.executable, str(script), str(path), "16"], capture_output=True, timeout=60)
    assert proc.returncode == -signal.SIGKILL, proc.stderr.decode()
    # Call 16 is in update 8; the last periodic checkpoint holds update 6.
    assert PIBB.load(path).updates == 6
    res = PIBB(4, samples=6, seed=7).optimize(quadratic, checkpoint=path, checkpoint_every=3, **RUN)
    ref = reference_run()
    assert np.array_equal(res.theta, ref.theta)
    assert_history_equal(res.history, ref.history)
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


# ------------------------------------------------- finished runs, identities
def stop_at(n: int):
    return lambda opt: opt.updates >= n  # reads only the optimiser's state


def test_a_finished_checkpoint_is_returned_not_extended(tmp_path: Path) -> None:
    path = tmp_path / "ck.npz"
    first = PIBB(4, samples=6, seed=7).optimize(quadratic, checkpoint=path, callback=stop_at(4),
                                                callback_reason="plateau", **RUN)
    assert first.updates == 4 and first.stop_reason == "plateau"
    again = PIBB(4, samples=6, seed=7).optimize(lambda X: pytest.fail("no evaluation expected"),
                                                checkpoint=path, callback=stop_at(4), **RUN)
    assert again.updates == 4 and again.stop_reason == "plateau"
    np.testing.assert_array_equal(again.theta, first.theta)
    assert again.wall_time_s == first.wall_time_s  # stored, not measured again
    # under other stopping rules a finished run is refused, not extended
    with pytest.raises(ValueError, match="finished run .*never extended"):
        PIBB(4, samples=6, seed=7).optimize(quadratic, checkpoint=path, max_updates=20, tol=-1.0, progress=False)


def test_a_callback_interrupted_where_it_stops_resumes_to_stop_there(tmp_path: Path) -> None:
    """The checkpoint of update 4 is written before the callback sees update 4: a resume asks it again."""
    path = tmp_path / "ck.npz"

    def interrupted(opt: PIBB) -> bool:
        if opt.updates == 4:
            raise KeyboardInterrupt
        return False

    with pytest.raises(KeyboardInterrupt):
        PIBB(4, samples=6, seed=7).optimize(quadratic, checkpoint=path, checkpoint_every=1, callback=interrupted, **RUN)
    assert PIBB.load(path).updates == 4
    res = PIBB(4, samples=6, seed=7).optimize(quadratic, checkpoint=path, checkpoint_every=1, callback=stop_at(4), **RUN)
    ref = PIBB(4, samples=6, seed=7).optimize(quadratic, callback=stop_at(4), **RUN)
    assert res.updates == ref.updates == 4 and res.stop_reason == "callback"
    assert_history_equal(res.history, ref.history)


def test_checkpoints_carry_the_run_identity(tmp_path: Path) -> None:
    path = tmp_path / "ck.npz"
    calls = {"n": 0}

    def killed_in_update_4(X: np.ndarray) -> np.ndarray:
        calls["n"] += 1
        if calls["n"] == 7:
            raise Boom
        return quadratic(X)

    with pytest.raises(Boom):
        PIBB(4, samples=6, seed=7).optimize(killed_in_update_4, checkpoint=path, max_updates=6, identity="run-a",
                                            progress=False)
    assert PIBB.load(path).identity == "run-a" and PIBB.load(path).updates == 3
    for other in ("run-b", None):
        with pytest.raises(CheckpointError, match="belongs to another run"):
            PIBB(4, samples=6, seed=7).optimize(quadratic, checkpoint=path, max_updates=6, identity=other,
                                                progress=False)
    res = PIBB(4, samples=6, seed=7).optimize(quadratic, checkpoint=path, max_updates=6, identity="run-a",
                                              progress=False)
    ref = PIBB(4, samples=6, seed=7).optimize(quadratic, max_updates=6, progress=False)
    assert_history_equal(res.history, ref.history)


def test_version_1_checkpoints_still_load(tmp_path: Path) -> None:
    import json

    path = tmp_path / "ck.npz"
    opt = PIBB(4, samples=6, seed=7)
    opt.optimize(quadratic, max_updates=3, progress=False)
    opt.save(path)
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(str(arrays["meta"]))
    meta["version"] = 1
    del meta["identity"], meta["stop"]
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(path, **arrays)
    back = PIBB.load(path)
    assert back.updates == 3 and back.identity is None and back.stop_reason == ""
    np.testing.assert_array_equal(back.ask(), opt.ask())


@pytest.mark.parametrize("damage", [b"", b"PK\x03\x04 truncated", b"\x93NUMPY"])
def test_unreadable_checkpoint_is_one_line_naming_the_file(tmp_path: Path, damage: bytes) -> None:
    path = tmp_path / "ck.npz"
    path.write_bytes(damage)
    with pytest.raises(CheckpointError, match=r"ck\.npz") as info:
        PIBB.load(path)
    assert "\n" not in str(info.value)


def test_config_is_the_one_way_to_set_hyperparameters() -> None:
    cfg = PIBBConfig.from_mapping({"samples": 6, "lambda_max": 2.0, "max_updates": 9})  # unknown keys ignored
    assert cfg == PIBBConfig(samples=6, lambda_max=2.0)
    a = PIBB(4, config=cfg, seed=3).optimize(quadratic, max_updates=5, progress=False)
    b = PIBB(4, samples=6, lambda_max=2.0, seed=3).optimize(quadratic, max_updates=5, progress=False)
    assert_history_equal(a.history, b.history)
    with pytest.raises(ValueError, match="either config or"):
        PIBB(4, config=cfg, samples=6)
    with pytest.raises(ValueError, match="lambda_max"):
        PIBBConfig(lambda_min=0.5, lambda_max=0.1)


# --- exploration that grows again when the search stalls (stall_updates) --------------


def _told(pibb: PIBB, mean_costs: list[float]) -> None:
    """``len(mean_costs)`` updates of a sphere cost, each mean's cost then set to the given value."""
    for c in mean_costs:
        thetas = pibb.ask()
        pibb.tell(thetas, np.sum(thetas**2, axis=1))
        pibb.set_mean_cost(c)


@pytest.mark.parametrize("stall", [3, 4])
def test_the_exploration_is_drawn_from_lambda_init_again_each_stall_updates_without_a_better_mean(stall):
    # the best mean is update 3 (the first of the equal 3s): a stall of `stall` updates is reached at
    # histories of 3 + stall, 3 + 2 stall, ... updates, and only there is Sigma set back to lambda_init I
    lam = 0.04
    costs = [5.0, 4.0, 3.0] + [3.0] * 12
    for n in range(4, len(costs) + 1):
        pibb = PIBB(3, lambda_init=lam, lambda_min=1e-6, stall_updates=stall, seed=1)
        _told(pibb, costs[:n])
        before = pibb.covariance
        pibb.ask()
        reset = (n - 3) % stall == 0
        assert np.array_equal(pibb.covariance, lam * np.eye(3)) == reset, n
        assert np.array_equal(pibb.covariance, before) != reset, n  # the covariance update had shrunk it


def test_without_stall_updates_the_covariance_is_the_updates_own():
    pibb = PIBB(3, lambda_init=0.04, lambda_min=1e-6, seed=1)
    _told(pibb, [5.0, 4.0, 3.0] + [3.0] * 12)
    before = pibb.covariance
    pibb.ask()
    assert np.array_equal(pibb.covariance, before)


def test_a_run_with_stall_updates_resumes_exactly(tmp_path: Path) -> None:
    settings = dict(lambda_init=0.3, lambda_min=1e-4, stall_updates=3, samples=6, seed=7)
    flat = lambda X: np.maximum(np.sum(X**2, axis=1), 0.5)  # noqa: E731 - stalls at once
    ref = PIBB(4, **settings).optimize(flat, max_updates=20, progress=False)
    path = tmp_path / "ck.npz"
    calls = {"n": 0}

    def killed_at_update_9(X: np.ndarray) -> np.ndarray:
        calls["n"] += 1
        if calls["n"] == 17:  # a sample batch and a mean a update: the samples of update 9
            raise Boom("simulated kill")
        return flat(X)

    with pytest.raises(Boom):
        PIBB(4, **settings).optimize(killed_at_update_9, max_updates=20, checkpoint=path, checkpoint_every=1,
                                     progress=False)
    assert PIBB.load(path).updates == 8
    with pytest.raises(ValueError, match="stall_updates"):
        PIBB(4, **{**settings, "stall_updates": 4}).optimize(flat, max_updates=20, checkpoint=path, progress=False)
    again = PIBB(4, **settings).optimize(flat, max_updates=20, checkpoint=path, progress=False)
    np.testing.assert_array_equal(again.theta, ref.theta)
    np.testing.assert_array_equal(np.asarray(again.history.mean), np.asarray(ref.history.mean))


def test_stall_updates_must_be_a_positive_integer():
    with pytest.raises(ValueError, match="stall_updates"):
        PIBBConfig(stall_updates=0)
