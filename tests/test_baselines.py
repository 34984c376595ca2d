"""Tests of pibb_tl.optim: conventional cost by hand, CMA-ES runs."""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np
import pytest

from pibb_tl.optim import conventional_cost, optimize_cmaes
from pibb_tl.optim import PIBBResult


@dataclass(frozen=True)
class Circle:
    center: tuple[float, float]
    radius: float

    def signed_distance(self, P: np.ndarray) -> np.ndarray:
        return np.linalg.norm(np.asarray(P) - np.asarray(self.center), axis=-1) - self.radius


Y1 = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
OBSTACLE = Circle((1.0, 0.0), 0.5)
FAR_TARGET = Circle((2.0, 1.0), 0.25)
START_TARGET = Circle((0.0, 0.0), 0.1)


def test_conventional_cost_by_hand() -> None:
    # Obstacle: sd = (0.5, -0.5, 0.5) -> J_O = -0.5 * 0.1 = -0.05, -c1 J_O = 0.03.
    # Far target: closest approach |(2,0)-(2,1)| - 0.25 = 0.75, c2 * 0.75 = 0.375.
    # Start target: entered at t = 0, contributes 0.
    cost = conventional_cost(Y1, [OBSTACLE], [FAR_TARGET, START_TARGET], dt=0.1)
    assert isinstance(cost, float)
    assert cost == pytest.approx(0.03 + 0.375, abs=1e-15)


def test_conventional_cost_weights_and_terms() -> None:
    assert conventional_cost(Y1, [OBSTACLE], [], dt=0.1, c1=1.0) == pytest.approx(0.05)
    assert conventional_cost(Y1, [], [FAR_TARGET], dt=0.1, c2=2.0) == pytest.approx(1.5)
    assert conventional_cost(Y1, [], [], dt=0.1) == 0.0
    # Two obstacles add; the penetration is integrated over every sample inside.
    deep = Circle((1.0, 0.0), 1.5)  # sd = (-0.5, -1.5, -0.5)
    assert conventional_cost(Y1, [OBSTACLE, deep], [], dt=0.1, c1=1.0) == pytest.approx(0.05 + 0.25)


def test_conventional_cost_batch_matches_single() -> None:
    Y2 = Y1 + np.array([0.0, 2.0])  # clear of the obstacle
    batch = conventional_cost(np.stack([Y1, Y2]), [OBSTACLE], [FAR_TARGET], dt=0.1)
    assert batch.shape == (2,)
    assert batch[0] == pytest.approx(conventional_cost(Y1, [OBSTACLE], [FAR_TARGET], dt=0.1))
    # Y2 = (0,2),(1,2),(2,2): no penetration; nearest to (2,1) is (2,2): 1 - 0.25.
    assert batch[1] == pytest.approx(0.5 * 0.75)


def test_conventional_cost_accepts_mapping() -> None:
    a = conventional_cost(Y1, {"O": OBSTACLE}, {"A": FAR_TARGET}, dt=0.1)
    b = conventional_cost(Y1, [OBSTACLE], [FAR_TARGET], dt=0.1)
    assert a == b


def test_conventional_cost_zero_when_task_done() -> None:
    cost = conventional_cost(Y1, [Circle((5.0, 5.0), 1.0)], [START_TARGET, Circle((2.0, 0.0), 0.1)], dt=0.01)
    assert cost == 0.0


@pytest.mark.parametrize(
    ("Y", "dt", "match"),
    [
        (np.zeros(3), 0.1, "shape"),
        (np.zeros((1, 2, 3, 2)), 0.1, "shape"),
        (np.full((3, 2), np.nan), 0.1, "finite"),
        (Y1, 0.0, "dt"),
    ],
)
def test_conventional_cost_validation(Y: np.ndarray, dt: float, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        conventional_cost(Y, [OBSTACLE], [FAR_TARGET], dt=dt)


def test_conventional_cost_bad_region_shape() -> None:
    class Bad:
        def signed_distance(self, P: np.ndarray) -> np.ndarray:
            return np.zeros(4)

    with pytest.raises(ValueError, match="obstacle 0: signed_distance returned shape"):
        conventional_cost(Y1, [Bad()], [], dt=0.1)


# -------------------------------------------------------------------- CMA-ES
TARGET = np.array([0.8, -0.4, 0.3, 1.2])


def hinge(X: np.ndarray) -> np.ndarray:
    return np.maximum(0.0, np.linalg.norm(X - TARGET, axis=1) - 0.1)


def test_cmaes_converges() -> None:
    pytest.importorskip("cma")
    res = optimize_cmaes(hinge, 4, max_updates=200, seed=0, progress=False)
    assert isinstance(res, PIBBResult)
    assert res.converged and res.cost == 0.0 and res.stop_reason == "converged"
    assert np.linalg.norm(res.theta - TARGET) <= 0.1
    assert res.rollouts == 21 * res.updates == res.history.rollouts[-1]
    h = res.history.as_arrays()
    assert h["mean"].shape == (res.updates, 4) and h["sample_costs"].shape == (res.updates, 20)
    assert (h["eigenvalues"] > 0).all()
    np.testing.assert_allclose(h["mean_cost"], hinge(h["mean"]))


def test_cmaes_deterministic_and_isolated_from_global_rng() -> None:
    pytest.importorskip("cma")

    def noisy_user_cost(X: np.ndarray) -> np.ndarray:
        np.random.random(5)  # a cost function that touches the global RNG
        return np.sum((X - TARGET) ** 2, axis=1)

    np.random.seed(123)
    outer = np.random.get_state()
    a = optimize_cmaes(noisy_user_cost, 4, max_updates=8, seed=3, progress=False)
    after_a = np.random.get_state()
    np.random.seed(999)
    b = optimize_cmaes(lambda X: np.sum((X - TARGET) ** 2, axis=1), 4, max_updates=8, seed=3, progress=False)
    c = optimize_cmaes(noisy_user_cost, 4, max_updates=8, seed=4, progress=False)
    np.testing.assert_array_equal(a.theta, b.theta)
    for x, y in zip(a.history.sample_costs, b.history.sample_costs):
        np.testing.assert_array_equal(x, y)
    assert a.history.mean_cost == b.history.mean_cost
    assert not np.array_equal(a.theta, c.theta)
    # Only the cost function's own draws advanced the caller's global state.
    np.random.set_state(outer)
    for _ in range(2 * 8):
        np.random.random(5)
    assert np.array_equal(np.random.get_state()[1], after_a[1])


def test_cmaes_budgets_and_sigma0() -> None:
    pytest.importorskip("cma")
    f = lambda X: np.sum(X**2, axis=1) + 1.0  # noqa: E731  (never converges with tol 0)
    res = optimize_cmaes(f, 3, max_updates=100, max_rollouts=50, popsize=10, progress=False)
    assert res.updates == 4 and res.rollouts == 44 and res.stop_reason == "max_rollouts"
    res = optimize_cmaes(f, 3, max_updates=2, progress=False)
    assert res.updates == 2 and res.stop_reason == "max_updates" and not res.converged
    res = optimize_cmaes(f, 3, max_updates=0, progress=False, sigma0=0.3)
    assert res.updates == 0 and math.isnan(res.cost)


def test_cmaes_validation_and_cost_errors() -> None:
    pytest.importorskip("cma")
    with pytest.raises(ValueError, match="popsize"):
        optimize_cmaes(hinge, 4, popsize=1, progress=False)
    with pytest.raises(ValueError, match="sigma0"):
        optimize_cmaes(hinge, 4, sigma0=0.0, progress=False)
    with pytest.raises(ValueError, match="theta_init"):
        optimize_cmaes(hinge, 4, theta_init=np.zeros(3), progress=False)
    with pytest.raises(ValueError, match=r"generation 1.*expected \(20,\)"):
        optimize_cmaes(lambda X: np.zeros(3), 4, progress=False)
    with pytest.raises(ValueError, match="non-finite costs at generation 1"):
        optimize_cmaes(lambda X: np.full(X.shape[0], np.nan), 4, progress=False)


def test_cmaes_callback_and_progress(capsys: pytest.CaptureFixture[str]) -> None:
    pytest.importorskip("cma")
    res = optimize_cmaes(lambda X: np.sum(X**2, axis=1) + 1.0, 3, max_updates=50,
                         callback=lambda h: len(h) == 3, progress=True)
    assert res.updates == 3 and res.stop_reason == "callback"
    assert "CMA-ES" in capsys.readouterr().err


def test_cmaes_missing_dependency_message(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "cma", None)  # makes `import cma` raise ImportError
    with pytest.raises(ImportError, match=r"pip install pibb-tl\[cmaes\]"):
        optimize_cmaes(hinge, 4, progress=False)
