"""The length parameterization and the defaults scaled to the task (pibb_tl.task)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pibb_tl.dmp import DMP
from pibb_tl.regions import Box, Cylinder, Sphere
from pibb_tl.task import task_scales
from pibb_tl.task import Task
from pibb_tl.training import settings_for


@pytest.mark.parametrize("start, goal", [((0.0, 0.0), (1.0, 1.0)), ((0.0, 0.0), (1.0, 0.0)),
                                         ((0.3, 0.2, 0.5), (0.3, 0.2, 0.5)), ((0.0, 0.0), (5.0, -3.0))])
@pytest.mark.parametrize("n_basis, duration", [(10, 1.0), (6, 4.0)])
def test_a_unit_weight_moves_the_path_by_one_metre_at_its_peak(start, goal, n_basis, duration):
    dmp = DMP(start, goal, duration=duration, dt=0.01, n_basis=n_basis, scaling="length")
    base = dmp.positions(np.zeros(dmp.n_params))
    moved = dmp.positions(np.eye(dmp.n_params)) - base        # (P, T, D): one basis function each
    peak = np.abs(moved).max(axis=(1, 2))
    assert np.allclose(peak, 1.0, atol=1e-12)                   # every basis function, late ones included
    # each weight moves only its own dimension: start == goal leaves no dimension immobile
    for d in range(dmp.dimension):
        rows = slice(d * n_basis, (d + 1) * n_basis)
        others = [e for e in range(dmp.dimension) if e != d]
        assert np.abs(moved[rows][:, :, others]).max(initial=0.0) == 0.0
    # theta = 0 is still the closed-form critically damped spring
    w = dmp.alpha_z / (2 * dmp.tau)
    t = dmp.times[:, None]
    closed = np.asarray(goal) + (np.asarray(start) - np.asarray(goal)) * (1 + w * t) * np.exp(-w * t)
    assert np.allclose(base, closed, atol=1e-12)


def test_the_same_theta_retargets_as_the_same_displacement():
    theta = np.random.default_rng(0).normal(0, 0.1, 20)
    a = DMP((0, 0), (1, 1), scaling="length")
    b = DMP((0.5, -2.0), (0.5, 3.0), scaling="length")
    da = a.positions(theta) - a.positions(np.zeros(20))
    db = b.positions(theta) - b.positions(np.zeros(20))
    assert np.allclose(da, db, atol=1e-12)


def test_fit_recovers_theta_of_a_dmp_path_and_rejects_bad_demos():
    dmp = DMP((0, 0, 0), (1, 0, 1), duration=2.0, scaling="length")
    theta = np.random.default_rng(1).normal(0, 0.2, dmp.n_params)
    demo = dmp.positions(theta)
    assert np.allclose(dmp.fit(demo, ridge=0.0), theta, atol=1e-6)
    with pytest.raises(ValueError, match="shape"):
        dmp.fit(demo[:, :2])
    with pytest.raises(ValueError, match="finite"):
        dmp.fit(np.where(np.arange(demo.shape[0])[:, None] == 3, np.nan, demo))
    with pytest.raises(ValueError, match="increasing"):
        dmp.fit(demo[:3], times=[0.0, 0.5, 0.5])


def test_scales_and_the_rules():
    regions = {"A": Sphere((0.25, 0.75, 0.0), 0.1), "O": Box((0.5, 0.5, 0.0), (0.2, 0.05, 0.05)),
               "C": Cylinder((0.9, 0.1, 0.3), 0.3, 0.04)}
    s = task_scales([(0.0, 0.0, 0.0), (1.0, 1.0, 0.0)], regions, ["A", "C"], 101)
    assert s.extent == pytest.approx(1.2)                      # x from 0 to 1.2 (C's radius)
    assert s.feature == pytest.approx(0.04)                    # C's half height, the smallest inradius
    assert s.smoothing == pytest.approx(1.6 * math.log(101) / 0.04)
    assert s.margin == pytest.approx(0.04)
    assert s.exploration_std == pytest.approx(0.06)
    # unnamed regions count for the extent, not for the feature size
    assert task_scales([(0, 0), (1, 0)], {"O": Sphere((0.5, 0.0), 0.01)}, [], 11).feature == pytest.approx(0.05)


BASE = {"name": "scaled", "dimension": 2, "start": [0.0, 0.0], "goal": [1.0, 0.0], "duration": 1.0,
        "dt": 0.01, "formula": "F A & G !O",
        "regions": {"A": {"shape": "sphere", "center": [0.5, 0.3], "radius": 0.1}},
        "obstacles": {"O": {"shape": "sphere", "center": [0.5, 0.0], "radius": 0.1}}}


def _scaled(factor: float) -> Task:
    def scale(v):
        return [factor * x for x in v]
    data = {**BASE, "start": scale(BASE["start"]), "goal": scale(BASE["goal"]),
            "regions": {"A": {"shape": "sphere", "center": scale([0.5, 0.3]), "radius": 0.1 * factor}},
            "obstacles": {"O": {"shape": "sphere", "center": scale([0.5, 0.0]), "radius": 0.1 * factor}}}
    return Task.from_dict(data)


def test_defaults_scale_with_the_task():
    small, large = _scaled(0.05), _scaled(5.0)
    ratio = 100.0
    assert large.margin / small.margin == pytest.approx(ratio)
    assert small.k1 / large.k1 == pytest.approx(ratio)
    assert settings_for(large).pibb.lambda_init / settings_for(small).pibb.lambda_init == pytest.approx(ratio**2)
    assert settings_for(large).min_improvement / settings_for(small).min_improvement == pytest.approx(ratio)
    # in the length parameterization the scaled problems are the same problem in other units
    theta = np.random.default_rng(2).normal(0, 0.03, small.n_params)
    Ys, Yl = small.dmp.positions(theta * 0.05), large.dmp.positions(theta * 5.0)
    assert np.allclose(Yl, Ys * ratio, atol=1e-9)
    assert large.robustness(Yl, smooth=True) == pytest.approx(ratio * small.robustness(Ys, smooth=True))


def test_a_task_file_may_still_override_each_default():
    task = Task.from_dict({**BASE, "smoothing": {"k1": 30.0, "k2": 40.0}, "cost": {"margin": 0.02},
                           "dmp": {"scaling": "g-y0"}})
    assert (task.k1, task.k2, task.margin, task.scaling) == (30.0, 40.0, 0.02, "g-y0")
    assert {"smoothing.k1", "smoothing.k2", "cost.margin", "dmp.scaling"} <= task.explicit
    # the paper method keeps what the file set, and picks the paper's values for the rest
    from pibb_tl.training import method_task
    paper = method_task(Task.from_dict(BASE), "paper")
    assert (paper.scaling, paper.k1) == ("g-y0", 75.0)
    assert method_task(task, "paper").k1 == 30.0
