"""The paper reproduction: a CI-sized run of the real pipeline, and the full claims (slow)."""

from __future__ import annotations

import json

import pytest

from pibb_tl.reproduction import reproduce, run_experiments, summarise


def _row(rows, experiment, optimizer="PI^BB"):
    return next(r for r in rows if r["experiment"] == experiment and r["optimizer"] == optimizer)


def test_short_reproduction_writes_the_report(tmp_path):
    path = reproduce(2, tmp_path, progress=False)
    text = path.read_text()
    assert "| case1 wTLTL (paper) | PI^BB | 2/2 |" in text
    data = json.loads((tmp_path / "runs.json").read_text())
    assert len(data["runs"]) == 2 * 10  # 10 experiment/optimizer pairs
    for figure in ("case1_learning_curves.png", "case1_trajectories.png", "case2_prefer_b_reliable.png"):
        assert (tmp_path / figure).stat().st_size > 10_000
    rows = {(r["experiment"], r["optimizer"]): r for r in data["rows"]}
    # the reliable default follows the weights
    assert rows[("case2-prefer-a (reliable)", "PI^BB")]["route_A_first"] == 2
    assert rows[("case2-prefer-b (reliable)", "PI^BB")]["route_B_first"] == 2
    for run in data["runs"]:
        assert run["satisfied"] == (run["robustness"] > 0)


@pytest.mark.slow
def test_paper_claims_over_20_seeds():
    rows = summarise(run_experiments(range(20), progress=False))
    assert _row(rows, "case1 wTLTL (paper)")["satisfied"] >= 19
    assert _row(rows, "case2-prefer-a (reliable)")["route_A_first"] >= 19
    assert _row(rows, "case2-prefer-b (reliable)")["route_B_first"] >= 19
    assert _row(rows, "case2-prefer-a (reliable)")["satisfied"] == 20
    assert _row(rows, "case2-prefer-b (reliable)")["satisfied"] == 20


def test_direct_runs_keep_the_task_files_lambda_max():
    # The paper runs build PI^BB as training does: a [pibb] lambda_max is not dropped.
    import numpy as np

    from pibb_tl.optim import PIBB
    from pibb_tl.reproduction import _direct_run
    from pibb_tl.training import make_cost_function, paper_task

    task = paper_task("case1").replace(**{"pibb.lambda_min": 0.05, "pibb.lambda_max": 0.05})
    cost_fn = make_cost_function(task, backend="kinematic")
    run = _direct_run("bounded", "PI^BB", task, cost_fn, 0, 6)
    bounded = PIBB(task.n_params, seed=0, lambda_max=0.05).optimize(cost_fn, max_updates=6, progress=False)
    free = PIBB(task.n_params, seed=0).optimize(cost_fn, max_updates=6, progress=False)
    assert run.curve == bounded.history.mean_cost
    assert run.curve != free.history.mean_cost
    assert np.allclose(np.array(bounded.history.eigenvalues), 0.05)
