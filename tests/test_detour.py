"""The start round the obstacles of the extra restarts (pibb_tl/training/_detour.py)."""

from __future__ import annotations

import numpy as np
import pytest

from pibb_tl.task import load_task
from pibb_tl.training import train
from pibb_tl.task import detour_path, detour_theta
from pibb_tl.task._detour import _shortest

#: Two racks across a 2 m bay, the way through at alternate ends (above W1, below W2).
MAZE = """
name = "two-rack-maze"
dimension = 2
start = [0.2, 0.4]
goal = [3.8, 1.6]
duration = 4.0
dt = 0.02
formula = "F G & G (!W1 & !W2) & G (y > 0.05 & y < 1.95)"

[regions.G]
shape = "sphere"
center = [3.8, 1.6]
radius = 0.2

[obstacles.W1]
shape = "box"
center = [1.3, 0.8]
half_size = [0.1, 0.8]

[obstacles.W2]
shape = "box"
center = [2.6, 1.2]
half_size = [0.1, 0.8]
"""


@pytest.fixture
def maze(tmp_path):
    path = tmp_path / "maze.toml"
    path.write_text(MAZE)
    return load_task(str(path))


def test_the_shortest_way_on_a_free_grid_is_the_diagonal_and_a_wall_is_gone_round():
    shape = (5, 5)
    free = np.ones(25, dtype=bool)
    path = _shortest(free, shape, 1.0, 0, 24)
    assert path == [0, 6, 12, 18, 24]  # the diagonal, 4 sqrt(2) long
    free.reshape(shape)[2, :4] = False  # a wall with the way through at its end
    path = _shortest(free, shape, 1.0, 0, 20)
    cells = [divmod(c, 5) for c in path]
    assert all(free[c] for c in path) and (2, 4) in cells
    free.reshape(shape)[2, 4] = False
    assert _shortest(free, shape, 1.0, 0, 20) is None


def test_every_cell_of_the_plan_is_a_feature_size_clear_of_every_obstacle(maze):
    points = detour_path(maze)
    r = maze.scales.feature
    inner = points[1:-1]
    for name in maze.obstacles:
        assert maze.regions[name].signed_distance(inner).min() >= r
    # the plan goes through both gaps: above W1 (y > 1.6) and below W2 (y < 0.4)
    assert inner[np.abs(inner[:, 0] - 1.3) < 0.1, 1].min() > 1.6
    assert inner[np.abs(inner[:, 0] - 2.6) < 0.1, 1].max() < 0.4
    np.testing.assert_array_equal(points[0], maze.start)
    np.testing.assert_array_equal(points[-1], maze.goal)


def test_a_task_without_obstacles_has_no_detour(tmp_path):
    path = tmp_path / "open.toml"
    path.write_text(MAZE.split("[obstacles.W1]")[0].replace("G (!W1 & !W2) & ", ""))
    task = load_task(str(path))
    assert not task.obstacles and detour_path(task) is None and detour_theta(task) is None


def test_the_detour_start_is_the_fit_of_the_plan(maze):
    theta = detour_theta(maze)
    Y = maze.dmp.positions(theta)
    # the fit cuts the plan's corners a little, but it goes round both racks
    assert maze.robustness(Y) > -maze.scales.feature
    assert Y[np.abs(Y[:, 0] - 1.3) < 0.05, 1].min() > 1.4


def test_the_extra_restarts_begin_round_the_obstacles_where_the_straight_starts_fail(maze):
    result = train(maze, seed=0, progress=False)
    first_four = result.restarts[:4]
    assert not any(s.satisfied for s in first_four)  # from the straight line: stuck in a rack
    assert result.satisfied and result.best_restart >= 4
    again = train(maze, seed=0, progress=False)
    np.testing.assert_array_equal(again.theta, result.theta)


def test_a_plan_through_points_passes_each_in_order_round_the_obstacles(maze):
    """Via a point in the bay's top-left corner past W1 (on no shortest way): the plan visits it, then the goal."""
    via = np.array([1.8, 1.8])
    points = detour_path(maze, [via])
    cell = max(maze.scales.feature / 2, 0.0)
    near = np.flatnonzero(np.linalg.norm(points - via, axis=1) <= cell)
    assert near.size  # it passes the point (to the grid's cell)
    after = points[near[0]:]
    assert np.all(after[:, 0] >= 1.4 - 1e-9)  # and does not go back past W1
    for name in maze.obstacles:
        assert maze.regions[name].signed_distance(points[1:-1]).min() >= maze.scales.feature
    np.testing.assert_array_equal(points[-1], maze.goal)
    # without points, the plan of before
    np.testing.assert_array_equal(detour_path(maze, []), detour_path(maze))


def test_a_maze_whose_key_is_behind_the_start_is_solved_through_its_door():
    """heldout5's point-maze-key, seed 1: its first four restarts end squeezed round a wall's end where it meets
    the hall's edge (a gap of width 0); the detour through the places a restart visited (K, then G) goes
    through the door, the only way from K to G, and the extra restart from it satisfies the formula."""
    from pathlib import Path

    task = load_task(Path(__file__).resolve().parent.parent / "benchmarks" / "suite" / "heldout5" / "point-maze-key.toml")
    result = train(task, seed=1, progress=False)
    assert not any(s.satisfied for s in result.restarts[:4])
    assert result.satisfied and result.best_restart >= 4
    assert result.route[-3:] == ["K", "Door", "G"]


def _with_basis(tmp_path, n: int):
    path = tmp_path / f"maze-{n}.toml"
    path.write_text(MAZE + f"\n[dmp]\nbasis = {n}\n")
    return load_task(str(path))


def test_explain_says_the_family_is_the_limit_where_two_basis_functions_cannot_go_round(tmp_path):
    from pibb_tl.diagnosis import diagnose

    coarse = _with_basis(tmp_path, 2)
    result = train(coarse, seed=0, progress=False)
    assert not result.satisfied  # two weights per dimension: no way round both racks
    found = [f.message for f in result.findings if f.part == "resolution"]
    assert found and found[0].startswith("resolution: with 2 basis functions per dimension the DMP family is likely")
    # the default family follows the plan: a failing path gets no resolution finding
    fine = _with_basis(tmp_path, 10)
    straight = fine.dmp.positions(np.zeros(fine.n_params))
    findings = diagnose(fine, straight)
    assert findings[0].robustness < 0 and not [f for f in findings if f.part == "resolution"]
