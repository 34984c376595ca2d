"""Training: settings resolution, determinism, resuming, the reliable default's routes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pibb_tl.task import load_task
from pibb_tl.training import plateau_rule, regions_visited, settings_for, train


def test_settings_resolution_order():
    task = load_task("case1")
    reliable = settings_for(task)
    assert (reliable.cost.mode, reliable.restarts, reliable.cost.margin) == ("margin", 4, pytest.approx(0.1))
    paper = settings_for(task, "paper")
    assert (paper.cost.mode, paper.restarts, paper.patience) == ("satisfy", 1, None)
    # the exploration is 5% of the task's extent (1 m for case 1) per weight, in metres
    assert reliable.pibb.lambda_init == reliable.pibb.lambda_min == pytest.approx(0.05**2)
    assert (paper.pibb.lambda_init, paper.pibb.lambda_min) == (0.05, 0.05)
    # a task file's [pibb] table sits between the defaults and the overrides
    tuned = task.replace(**{"pibb.max_updates": 11, "pibb.lambda_init": 0.5})
    assert (settings_for(tuned).max_updates, settings_for(tuned).pibb.lambda_init) == (11, 0.5)
    assert settings_for(tuned, max_updates=7, restarts=None).max_updates == 7
    with pytest.raises(ValueError, match="unknown training setting 'colour'"):
        settings_for(task, colour=1)
    with pytest.raises(ValueError, match="unknown training method"):
        settings_for(task, "fast")


def test_regions_visited_in_order_of_first_entry():
    task = load_task("case1")
    a, b = task.regions["A"].to_dict()["center"], task.regions["B"].to_dict()["center"]
    Y = np.array([[0.0, 0.0], b, [0.5, 0.5], a, b, [1.0, 1.0]])
    assert regions_visited(task, Y) == ["B", "A"]
    assert regions_visited(task, Y[[0, 3, 2, 1, 5]]) == ["A", "B"]
    assert regions_visited(task, np.zeros((5, 2))) == []


def test_plateau_rule_reads_only_the_history():
    class Fake:
        class history:
            mean_cost = [5.0, 4.0, 3.0, 3.0, 3.0]

    assert plateau_rule(None, 1e-4) is None
    assert plateau_rule(2, 1e-4)(Fake) is True        # no gain in the last 2 updates
    assert plateau_rule(3, 1e-4)(Fake) is False       # 4.0 -> 3.0 within the last 3


def test_paper_method_solves_case1_and_is_deterministic():
    first = train("case1", method="paper", seed=3, progress=False)
    again = train("case1", method="paper", seed=3, progress=False)
    assert first.satisfied and first.robustness > 0
    assert first.route[:2] == ["A", "B"]
    assert np.array_equal(first.theta, again.theta)
    assert first.updates == again.updates


def test_resuming_from_checkpoints_ends_where_the_run_ended(tmp_path):
    first = train("case1", seed=1, out_dir=tmp_path, progress=False, restarts=2, max_updates=40, all_restarts=True)
    # each restart and its refinement on tight smoothing (both solved)
    names = sorted(p.name for p in (tmp_path / "checkpoints").glob("restart-*.npz"))
    assert names == ["restart-0-tight.npz", "restart-0.npz", "restart-1-tight.npz", "restart-1.npz"]
    resumed = train("case1", seed=1, out_dir=tmp_path, progress=False, restarts=2, max_updates=40, all_restarts=True)
    assert np.array_equal(first.theta, resumed.theta)
    assert first.updates == resumed.updates


@pytest.mark.parametrize("variant, preferred", [("case2-prefer-a", "A"), ("case2-prefer-b", "B")])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_reliable_default_follows_the_larger_weight(variant, preferred, seed):
    # The CI-sized variant of the 20-seed measurement in docs/reproduction.
    result = train(variant, seed=seed, progress=False)
    assert result.satisfied, result.summary()
    assert result.route[0] == preferred, result.route
    assert result.route[-1] == "G"


def test_an_output_folder_refuses_another_runs_checkpoints(tmp_path):
    from pibb_tl.training import RunMismatchError

    train("case1", method="paper", seed=0, out_dir=tmp_path, progress=False, max_updates=5)
    with pytest.raises(RunMismatchError, match=r"task.cost differs: .*satisfy"):
        train("case1", seed=0, out_dir=tmp_path, progress=False, max_updates=5)
    with pytest.raises(RunMismatchError, match="settings.seed differs"):
        train("case1", method="paper", seed=1, out_dir=tmp_path, progress=False, max_updates=5)


def test_a_3d_task_trains_end_to_end():
    import gymnasium as gym

    from pibb_tl.task import Task

    task = Task.from_dict({
        "name": "reach-3d", "dimension": 3, "start": [0.0, 0.0, 0.0], "goal": [1.0, 1.0, 1.0],
        "duration": 1.0, "dt": 0.01, "formula": "F A & G !O & G (z > -0.05)",
        "regions": {"A": {"shape": "sphere", "center": [0.2, 0.6, 0.7], "radius": 0.1}},
        "obstacles": {"O": {"shape": "box", "center": [0.5, 0.5, 0.5], "half_size": [0.1, 0.1, 0.1]}},
    })
    result = train(task, seed=0, progress=False, restarts=1, max_updates=400)
    assert result.satisfied and result.route == ["A"]
    assert result.trajectory.shape == (101, 3)
    env = gym.make("pibb_tl/PointDMP-v0", task=task)
    env.reset(seed=0)
    _, reward, _, _, info = env.step(result.theta)
    assert info["satisfied"] and info["robustness"] == pytest.approx(result.robustness)
    assert reward == pytest.approx(-info["cost"])


def test_extra_restarts_run_only_while_nothing_is_satisfied():
    # a budget too small to satisfy case 1: the planned restart and all 4 extra ones run
    starved = train("case1", seed=2, progress=False, restarts=1, max_updates=5)
    assert not starved.satisfied and len(starved.restarts) == 1 + 4
    assert len({r.seed for r in starved.restarts}) == 5
    # a satisfied planned restart: no extra one
    fed = train("case1", seed=2, progress=False, restarts=1)
    assert fed.satisfied and len(fed.restarts) == 1
    assert train("case1", seed=2, progress=False, restarts=1, max_updates=5, extra_restarts=0).restarts[0].updates == 5


def test_a_satisfied_route_skips_its_remaining_restarts():
    """The default stops at the first satisfying restart of the most preferred route;
    ``all_restarts`` runs all four (two per route of case 2, the less preferred route
    still skipped) and returns the most robust, never less robust than the first."""
    first = train("case2-prefer-b", seed=3, progress=False)
    every = train("case2-prefer-b", seed=3, progress=False, all_restarts=True)
    assert first.satisfied and first.route[0] == "B" and len(first.restarts) == 1
    assert first.settings.all_restarts is False and every.settings.all_restarts is True
    # restart 0 is the same run in both (same seed, same route)
    np.testing.assert_array_equal(every.restarts[0].theta, first.restarts[0].theta)
    assert len(every.restarts) == 2 and all(r.branch == every.restarts[0].branch for r in every.restarts)
    assert every.satisfied and every.smooth_robustness >= first.smooth_robustness
    assert every.updates > first.updates
    # a restart that fails leaves its route open: the next one of the same route runs
    starved = train("case2-prefer-b", seed=3, progress=False, max_updates=1, extra_restarts=0)
    assert not starved.satisfied and len(starved.restarts) == 4


def test_cli_all_restarts(tmp_path):
    from pibb_tl.cli import main
    import json

    assert main(["train", "case2-prefer-b", "--seed", "3", "--out", str(tmp_path / "a"), "--quiet",
                 "--all-restarts"]) == 0
    summary = json.loads((tmp_path / "a" / "result.json").read_text())
    assert summary["settings"]["all_restarts"] is True and len(summary["restarts"]) == 2


#: A point task no path satisfies (in A and in B, 0.6 m apart, at the same time).
IMPOSSIBLE = Path(__file__).resolve().parents[1] / "benchmarks" / "fail_fast" / "impossible-point.toml"


def test_a_run_that_cannot_succeed_ends_within_its_budget_and_names_the_binding_parts(tmp_path):
    # in A and in B, 0.6 m apart, at the same time: no path satisfies it
    from pibb_tl.training import DEFAULT_EXTRA_RESTARTS, DEFAULT_MAX_UPDATES, DEFAULT_RESTARTS, save_result

    result = train(str(IMPOSSIBLE), seed=0, progress=False)
    assert not result.satisfied
    assert result.updates <= (DEFAULT_RESTARTS + DEFAULT_EXTRA_RESTARTS) * DEFAULT_MAX_UPDATES
    messages = [f.message for f in result.findings]
    # both holds bind, each short of its region by its distance from the other (0.6 m apart, 0.1 m radii)
    assert any(m.startswith("G[0.4,0.6] A: closest approach to A") for m in messages), messages
    assert any(m.startswith("G[0.4,0.6] B: closest approach to B") for m in messages), messages
    assert result.robustness < -0.1
    import json

    saved = json.loads(save_result(result, tmp_path / "run")["result"].read_text())
    assert saved["diagnosis"] == messages
