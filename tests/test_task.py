"""Tasks: the built-in geometry, robustness/cost against closed forms, loader errors."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest

from pibb_tl.task import Task, TaskFileError, builtin_tasks, load_task

MINIMAL = {
    "name": "mini",
    "dimension": 2,
    "start": [0.0, 0.0],
    "goal": [1.0, 0.0],
    "duration": 1.0,
    "dt": 0.01,
    "formula": "F A & G !O",
    "regions": {"A": {"shape": "sphere", "center": [0.5, 0.2], "radius": 0.1}},
    "obstacles": {"O": {"shape": "sphere", "center": [0.5, -0.3], "radius": 0.1}},
}


def _with(**changes):
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in MINIMAL.items()}
    data.update(changes)
    return data


def test_builtin_tasks_are_listed_and_load():
    names = builtin_tasks()
    for expected in ("case1", "case2-prefer-a", "case2-prefer-b"):
        assert expected in names
    for name in names:
        task = load_task(name)
        assert task.name == name
        assert task.formula.names <= set(task.regions)


def test_case1_geometry_is_the_spec_geometry():
    task = load_task("case1")
    assert np.allclose(task.start, [0, 0]) and np.allclose(task.goal, [1, 1])
    assert task.n_steps == 101 and task.n_params == 20
    expected = {"A": ((0.25, 0.75), 0.10), "B": ((0.75, 0.30), 0.10),
                "O1": ((0.55, 0.60), 0.10), "O2": ((0.30, 0.30), 0.10)}
    for name, (centre, radius) in expected.items():
        spec = task.regions[name].to_dict()
        assert np.allclose(spec["center"], centre) and spec["radius"] == pytest.approx(radius)
    assert set(task.obstacles) == {"O1", "O2"}


def test_case2_variants_differ_only_in_weights():
    a, b = load_task("case2-prefer-a"), load_task("case2-prefer-b")
    assert "@2" in a.formula_text and "@2" in b.formula_text
    assert a.formula != b.formula
    assert {k: r.to_dict() for k, r in a.regions.items()} == {k: r.to_dict() for k, r in b.regions.items()}


def test_robustness_matches_closed_form_on_a_hand_trajectory():
    task = Task.from_dict(MINIMAL)
    t = np.linspace(0, 1, 101)
    Y = np.stack([t, 0.25 * np.sin(np.pi * t)], axis=1)   # bulges up through A
    dA = 0.1 - np.linalg.norm(Y - [0.5, 0.2], axis=1)
    dO = 0.1 - np.linalg.norm(Y - [0.5, -0.3], axis=1)
    expected = min(dA.max(), (-dO).min())                  # F A & G !O
    assert task.robustness(Y) == pytest.approx(expected, abs=1e-12)
    batch = np.stack([Y, Y[::-1]])
    assert np.allclose(task.robustness(batch), [expected, expected])


def test_cost_modes_follow_spec_section_5():
    t = np.linspace(0, 1, 101)
    Y = np.stack([t, 0.25 * np.sin(np.pi * t)], axis=1)
    satisfy = Task.from_dict(_with(cost={"mode": "satisfy"}))
    margin = Task.from_dict(_with(cost={"mode": "margin", "margin": 0.2}))
    rho_s = satisfy.robustness(Y, smooth=True)
    assert rho_s <= satisfy.robustness(Y) + 1e-12            # soundness
    extra = satisfy.path_cost(Y) + satisfy.goal_cost(Y)  # the default path and goal terms
    assert satisfy.cost(Y) == pytest.approx(max(0.0, -rho_s) + extra)
    assert margin.cost(Y) == pytest.approx(max(0.0, 0.2 - rho_s) + extra)
    assert margin.cost(Y) > 0  # rho~ <= radius 0.1 < margin 0.2


def test_default_cost_mode_is_margin_and_replace_switches_it():
    task = Task.from_dict(MINIMAL)
    assert task.cost_mode == "margin" and task.margin == pytest.approx(0.1)
    paper = task.replace(**{"cost.mode": "satisfy"})
    assert paper.cost_mode == "satisfy" and paper.formula == task.formula


def test_to_dict_round_trips():
    for name in builtin_tasks():
        task = load_task(name)
        again = Task.from_dict(task.to_dict())
        assert again.to_dict() == task.to_dict()


@pytest.mark.parametrize(
    "data, key, fragment",
    [
        (_with(colour="red"), "colour", "unknown key"),
        ({k: v for k, v in MINIMAL.items() if k != "goal"}, "goal", "missing"),
        (_with(start=[0.0, 0.0, 0.0]), "start", "list of 2 numbers"),
        (_with(dt=-0.01), "dt", "positive"),
        (_with(dt=0.03), "dt", "divide"),
        (_with(dimension=4), "dimension", "2 or 3"),
        (_with(regions={"A": {"shape": "sphere", "center": [0.5, 0.2], "radius": -1}}), "regions.A", "radius"),
        (_with(regions={"A": {"shape": "blob", "center": [0.5, 0.2], "radius": 1}}), "regions.A", "blob"),
        (_with(dmp={"basis": 10, "colour": 1}), "dmp.colour", "unknown key"),
        (_with(cost={"mode": "fast"}), "cost.mode", "satisfy"),
        (_with(pibb={"samples": 0}), "pibb.samples", "positive integer"),
    ],
)
def test_malformed_task_names_the_key(data, key, fragment):
    with pytest.raises(TaskFileError) as info:
        Task.from_dict(data, source="bad.toml")
    message = str(info.value)
    assert message.startswith(f"bad.toml: key '{key}"), message
    assert fragment in message


def test_formula_naming_an_undefined_region_is_reported_with_the_task_name():
    with pytest.raises(TaskFileError) as info:
        Task.from_dict(_with(formula="F C & G !O"), source="bad.toml")
    message = str(info.value)
    assert "key 'formula'" in message and "'C'" in message and "task mini" in message


def test_toml_files_and_their_errors(tmp_path):
    good = tmp_path / "good.toml"
    good.write_text(textwrap.dedent("""
        name = "good"
        dimension = 2
        start = [0.0, 0.0]
        goal = [1.0, 1.0]
        duration = 1.0
        dt = 0.01
        formula = "F A"
        [regions.A]
        shape = "box"
        center = [0.5, 0.5]
        half_size = [0.1, 0.2]
    """))
    assert load_task(good).name == "good"
    assert load_task(str(good)).regions["A"].to_dict()["shape"] == "box"

    broken = tmp_path / "broken.toml"
    broken.write_text("name = \n")
    with pytest.raises(TaskFileError, match="broken.toml: not valid TOML"):
        load_task(broken)
    with pytest.raises(TaskFileError, match="no task named 'case9'"):
        load_task("case9")


def test_wrong_trajectory_shape_is_a_clear_error():
    task = Task.from_dict(MINIMAL)
    with pytest.raises(ValueError, match=r"shape \(T, 2\)"):
        task.robustness(np.zeros((101, 3)))


def test_path_cost_is_weight_times_length():
    task = Task.from_dict(_with(cost={"mode": "margin", "margin": 0.1, "path_length": 0.5}))
    t = np.linspace(0, 1, 101)[:, None]
    Y = np.hstack([3 * t, 4 * t])                      # a straight 5 m path
    assert task.path_cost(Y) == pytest.approx(0.5 * 5.0)
    assert np.allclose(task.path_cost(np.stack([Y, 2 * Y])), [2.5, 5.0])
    assert task.cost(Y) == pytest.approx(max(0.0, 0.1 - task.robustness(Y, smooth=True)) + 2.5 + task.goal_cost(Y))
    with pytest.raises(TaskFileError, match="cost.path_length"):
        Task.from_dict(_with(cost={"path_length": -1.0}))


def test_environment_reward_terms_add_up():
    import gymnasium as gym

    import pibb_tl  # noqa: F401 - registers the environments

    env = gym.make("pibb_tl/PointDMP-v0", task="case1")
    env.reset(seed=0)
    theta = np.random.default_rng(0).normal(scale=30.0, size=20)
    _, reward, terminated, _, info = env.step(theta)
    assert terminated and reward == pytest.approx(-info["cost"])
    assert info["cost"] == pytest.approx(info["cost_robustness"] + info["cost_path"] + info["cost_goal"])
    task = load_task("case1")
    assert info["cost_path"] == pytest.approx(task.path_cost(info["trajectory"])) and info["cost_path"] > 0
    miss = np.linalg.norm(info["trajectory"][-1] - task.goal)
    assert info["cost_goal"] == pytest.approx(task.goal_weight * miss) and info["cost_goal"] > 0


def test_paper_method_uses_the_papers_cost():
    from pibb_tl.training import settings_for

    task = load_task("case1")
    assert task.path_weight > 0
    paper = settings_for(task, "paper")
    assert (paper.cost.mode, paper.cost.path_length, paper.cost.goal) == ("satisfy", 0.0, 0.0)


def test_a_formula_may_only_use_the_tasks_coordinates():
    with pytest.raises(TaskFileError, match="uses coordinate z but the task has dimension 2"):
        Task.from_dict(_with(formula="F A & G (z > 0)"))
