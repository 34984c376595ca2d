"""Tests of pibb_tl.dmp: closed-form oracle, RK4 reference, shapes, validation."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from pibb_tl.dmp import DMP, DMPRollout, ImmobileDimensionWarning


def closed_form(t: np.ndarray, y0: float, g: float, alpha_z: float, tau: float) -> np.ndarray:
    w = alpha_z / (2.0 * tau)
    return g + (y0 - g) * (1.0 + w * t) * np.exp(-w * t)


def rk4_reference(dmp: DMP, theta: np.ndarray, steps_per_dt: int = 200) -> tuple[np.ndarray, np.ndarray]:
    """Integrate the continuous DMP ODE with fine RK4 (vectorised over D)."""
    tau, az, bz = dmp.tau, dmp.alpha_z, dmp.beta_z
    g, y0, a = dmp.goal, dmp.start, dmp.amplitude
    th = theta.reshape(dmp.dimension, dmp.n_basis)

    def f(t: float) -> np.ndarray:
        return (dmp.basis(dmp.phase(np.array([t])))[0] @ th.T) * a

    def rhs(t: float, y: np.ndarray, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return z / tau, (az * (bz * (g - y) - z) + f(t)) / tau

    h = dmp.dt / steps_per_dt
    y, z = y0.copy(), np.zeros_like(y0)
    ys, zs = [y.copy()], [z.copy()]
    t = 0.0
    for _ in range(dmp.n_steps - 1):
        for _ in range(steps_per_dt):
            k1y, k1z = rhs(t, y, z)
            k2y, k2z = rhs(t + h / 2, y + h / 2 * k1y, z + h / 2 * k1z)
            k3y, k3z = rhs(t + h / 2, y + h / 2 * k2y, z + h / 2 * k2z)
            k4y, k4z = rhs(t + h, y + h * k3y, z + h * k3z)
            y = y + h / 6 * (k1y + 2 * k2y + 2 * k3y + k4y)
            z = z + h / 6 * (k1z + 2 * k2z + 2 * k3z + k4z)
            t += h
        ys.append(y.copy())
        zs.append(z.copy())
    return np.array(ys), np.array(zs) / tau


def test_theta_zero_matches_closed_form() -> None:
    dmp = DMP([0.0, 0.3], [1.0, -0.5], duration=1.0, dt=0.01)
    Y = dmp.positions(np.zeros(dmp.n_params))
    t = dmp.times
    for d, (y0, g) in enumerate([(0.0, 1.0), (0.3, -0.5)]):
        np.testing.assert_allclose(Y[:, d], closed_form(t, y0, g, 25.0, 1.0), atol=1e-12, rtol=0)


def test_theta_zero_closed_form_other_duration_and_gain() -> None:
    dmp = DMP([0.2], [-0.4], duration=2.5, dt=0.005, alpha_z=40.0)
    Y = dmp.positions(np.zeros(dmp.n_params))
    np.testing.assert_allclose(Y[:, 0], closed_form(dmp.times, 0.2, -0.4, 40.0, 2.5), atol=1e-12, rtol=0)
    r = dmp.rollout(np.zeros(dmp.n_params))
    # Closed-form velocity: dy/dt = (y0 - g) (-w^2 t) e^{-w t}.
    w = 40.0 / 5.0
    v = (0.2 + 0.4) * (-(w**2) * dmp.times) * np.exp(-w * dmp.times)
    np.testing.assert_allclose(r.velocities[:, 0], v, atol=1e-10, rtol=0)


def test_forced_rollout_matches_fine_rk4() -> None:
    dmp = DMP([0.0, 0.0], [1.0, 1.0], dt=0.01)
    theta = np.random.default_rng(1).normal(0.0, 30.0, dmp.n_params)
    Y_ref, V_ref = rk4_reference(dmp, theta, steps_per_dt=40)
    r = dmp.rollout(theta)
    scale = np.abs(Y_ref - dmp.positions(np.zeros(dmp.n_params))).max()
    assert scale > 0.05  # the forcing does move the trajectory
    np.testing.assert_allclose(r.positions, Y_ref, atol=1e-6 * max(1.0, scale), rtol=0)
    np.testing.assert_allclose(r.velocities, V_ref, atol=1e-5, rtol=0)


def test_acceleration_consistent_with_velocity() -> None:
    dmp = DMP([0.0, 0.0], [1.0, 1.0], dt=0.001)
    theta = np.random.default_rng(2).normal(0.0, 20.0, dmp.n_params)
    r = dmp.rollout(theta)
    acc_fd = np.gradient(r.velocities, dmp.dt, axis=0)
    np.testing.assert_allclose(r.accelerations[1:-1], acc_fd[1:-1], atol=1e-2 * np.abs(r.accelerations).max())


def test_shapes_batch_and_single_agree() -> None:
    dmp = DMP([0.0, 0.0, 0.0], [1.0, 2.0, 3.0], n_basis=7)
    assert dmp.n_params == 21 and dmp.n_steps == 101 and dmp.times.shape == (101,)
    assert dmp.times[0] == 0.0 and dmp.times[-1] == 1.0
    thetas = np.random.default_rng(3).normal(size=(5, 21))
    batch = dmp.rollout(thetas)
    assert isinstance(batch, DMPRollout)
    assert batch.positions.shape == batch.velocities.shape == batch.accelerations.shape == (5, 101, 3)
    for m in range(5):
        single = dmp.rollout(thetas[m])
        assert single.positions.shape == (101, 3)
        np.testing.assert_allclose(single.positions, batch.positions[m], atol=1e-12)
        np.testing.assert_allclose(single.accelerations, batch.accelerations[m], atol=1e-9)
    np.testing.assert_array_equal(dmp.positions(thetas), batch.positions)


def test_dimension_major_theta() -> None:
    dmp = DMP([0.0, 0.0], [1.0, 1.0])
    theta = np.zeros(20)
    theta[:10] = 50.0  # drives dimension 0 only
    Y, Y0 = dmp.positions(theta), dmp.positions(np.zeros(20))
    assert np.abs(Y[:, 0] - Y0[:, 0]).max() > 0.05
    np.testing.assert_array_equal(Y[:, 1], Y0[:, 1])


def test_response_is_linear() -> None:
    dmp = DMP([0.0, 0.0], [1.0, 0.5])
    rng = np.random.default_rng(4)
    a, b = rng.normal(size=20), rng.normal(size=20)
    Y0 = dmp.positions(np.zeros(20))
    lhs = dmp.positions(2.0 * a + b) - Y0
    rhs = 2.0 * (dmp.positions(a) - Y0) + (dmp.positions(b) - Y0)
    np.testing.assert_allclose(lhs, rhs, atol=1e-12)


def test_starts_at_start_ends_near_goal() -> None:
    dmp = DMP([0.1, -0.2], [1.0, 1.0])
    r = dmp.rollout(np.random.default_rng(5).normal(0, 10, (3, 20)))
    np.testing.assert_allclose(r.positions[:, 0], np.broadcast_to([0.1, -0.2], (3, 2)))
    np.testing.assert_allclose(r.velocities[:, 0], 0.0)
    assert np.abs(r.positions[:, -1] - [1.0, 1.0]).max() < 0.01


def test_basis_layout() -> None:
    dmp = DMP([0.0], [1.0], n_basis=5)
    t_c = np.linspace(0, 1, 5)
    np.testing.assert_allclose(dmp.centers, np.exp(-dmp.alpha_s * t_c))
    np.testing.assert_allclose(dmp.phase(1.0), 0.01)
    spacing = np.abs(np.diff(dmp.centers))
    np.testing.assert_allclose(dmp.widths, 0.5 * np.append(spacing, spacing[-1]) ** 2)
    b = dmp.basis(dmp.phase(dmp.times))
    np.testing.assert_allclose(b.sum(axis=1), dmp.phase(dmp.times))
    # Each basis function peaks near its own centre time.
    peaks = dmp.times[np.argmax(b / b.sum(axis=1, keepdims=True), axis=0)]
    np.testing.assert_allclose(np.sort(peaks), peaks)


def test_single_basis_function() -> None:
    dmp = DMP([0.0], [1.0], n_basis=1)
    assert dmp.n_params == 1
    assert dmp.positions(np.array([10.0])).shape == (101, 1)


def test_immobile_dimension_warns() -> None:
    with pytest.warns(ImmobileDimensionWarning, match=r"dimension\(s\) \[1\]"):
        dmp = DMP([0.0, 0.5], [1.0, 0.5])
    theta = np.zeros(20)
    theta[10:] = 100.0
    np.testing.assert_allclose(dmp.positions(theta)[:, 1], 0.5)
    assert issubclass(ImmobileDimensionWarning, UserWarning)


def test_other_scalings_move_immobile_dimension() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        amp = DMP([0.0, 0.5], [1.0, 0.5], scaling="amplitude", amplitude=[1.0, 0.3])
        none = DMP([0.0, 0.5], [1.0, 0.5], scaling="none")
    theta = np.zeros(20)
    theta[10:] = 100.0
    dy_amp = amp.positions(theta)[:, 1] - 0.5
    dy_none = none.positions(theta)[:, 1] - 0.5
    assert np.abs(dy_none).max() > 0.05
    np.testing.assert_allclose(dy_amp, 0.3 * dy_none, atol=1e-12)
    np.testing.assert_allclose(amp.amplitude, [1.0, 0.3])
    np.testing.assert_allclose(DMP([0.0], [2.0], scaling="amplitude", amplitude=4.0).amplitude, [4.0])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"start": [0.0, 0.0], "goal": [1.0]}, "same shape"),
        ({"start": [], "goal": []}, "non-empty"),
        ({"start": [[0.0]], "goal": [[1.0]]}, "1-D"),
        ({"start": [np.nan], "goal": [1.0]}, "start must be finite"),
        ({"dt": 0.0}, "dt must be a positive"),
        ({"dt": -0.1}, "dt must be a positive"),
        ({"duration": 0.005}, "larger than dt"),
        ({"duration": 1.0, "dt": 0.03}, "integer multiple"),
        ({"n_basis": 0}, "n_basis"),
        ({"n_basis": 2.5}, "n_basis"),
        ({"alpha_z": -1.0}, "alpha_z"),
        ({"beta_z": 0.0}, "beta_z"),
        ({"alpha_s": float("inf")}, "alpha_s"),
        ({"scaling": "foo"}, "scaling must be one of"),
        ({"scaling": "amplitude"}, "needs amplitude"),
        ({"scaling": "amplitude", "amplitude": [1.0, 2.0, 3.0]}, "amplitude must be a scalar or have shape"),
        ({"amplitude": [1.0, 1.0]}, "only used with scaling='amplitude'"),
        ({"substeps": 0}, "substeps"),
    ],
)
def test_constructor_validation(kwargs: dict, match: str) -> None:
    args = {"start": [0.0, 0.0], "goal": [1.0, 1.0], **kwargs}
    with pytest.raises(ValueError, match=match):
        DMP(**args)


def test_duration_from_decimal_dt_is_accepted() -> None:
    dmp = DMP([0.0], [1.0], duration=0.3, dt=0.1)
    assert dmp.n_steps == 4


@pytest.mark.parametrize("theta", [np.zeros(19), np.zeros((3, 21)), np.zeros((2, 2, 20)), np.zeros(())])
def test_theta_shape_errors(theta: np.ndarray) -> None:
    dmp = DMP([0.0, 0.0], [1.0, 1.0])
    with pytest.raises(ValueError, match=r"theta must have shape \(20,\) or \(M, 20\)"):
        dmp.rollout(theta)
    with pytest.raises(ValueError, match=r"\(20,\)"):
        dmp.positions(theta)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_theta_non_finite_errors(bad: float) -> None:
    dmp = DMP([0.0, 0.0], [1.0, 1.0])
    theta = np.zeros((4, 20))
    theta[2, 5] = bad
    with pytest.raises(ValueError, match=r"finite.*rows \[2\]"):
        dmp.positions(theta)
    with pytest.raises(ValueError, match="finite"):
        dmp.rollout(theta[2])


def test_forcing_matches_basis() -> None:
    dmp = DMP([0.0, 0.0], [2.0, 1.0])
    theta = np.random.default_rng(6).normal(size=20)
    f = dmp.forcing(theta)
    b = dmp.basis(dmp.phase(dmp.times))
    np.testing.assert_allclose(f[:, 0], 2.0 * b @ theta[:10])
    np.testing.assert_allclose(f[:, 1], 1.0 * b @ theta[10:])


def test_response_is_read_only() -> None:
    dmp = DMP([0.0], [1.0])
    with pytest.raises(ValueError):
        dmp.response[0, 0] = 1.0
    assert dmp.response.shape == (10, 101)
