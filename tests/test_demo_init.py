"""DMPs from a demonstration: the fit, demo files, ``[dmp] init``, ``--init`` and re-targeting."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

import pibb_tl
from pibb_tl.cli import main
from pibb_tl.task import DemoFileError, fit_demo, read_demo, with_demo, write_demo
from pibb_tl.dmp import DMP
from pibb_tl.task import TaskFileError
from pibb_tl.training import method_task, train

SUITE = Path(__file__).resolve().parent.parent / "benchmarks" / "suite"
POINT_SUITE = sorted(p for p in SUITE.glob("*/*.toml") if pibb_tl.load_task(p).robot == "point")
WAREHOUSE = SUITE / "tune" / "warehouse.toml"


def _closed_form(dmp: DMP) -> np.ndarray:
    """A smooth closed-form path from start to goal with a sideways bump, at rest at both ends."""
    s = dmp.times / dmp.duration
    blend = 10 * s**3 - 15 * s**4 + 6 * s**5  # minimum-jerk profile
    bump = np.sin(np.pi * s) ** 2
    return dmp.start + np.outer(blend, dmp.goal - dmp.start) + np.outer(bump, [-0.1, 0.3])


def test_fit_of_a_closed_form_path_is_the_least_squares_solution_and_converges():
    errors = []
    for n_basis in (5, 10, 20, 40):
        dmp = DMP([0.0, 0.0], [1.0, 0.5], duration=2.0, n_basis=n_basis, scaling="length")
        target = _closed_form(dmp)
        theta = dmp.fit(target, ridge=0.0)
        residual = (dmp.positions(theta) - target).reshape(-1)
        # Normal equations: the residual is orthogonal to every response column.
        R = dmp.response
        assert np.abs(R @ residual).max() <= 1e-9 * np.linalg.norm(R) * max(np.linalg.norm(residual), 1e-12)
        errors.append(np.abs(residual).max())
    assert all(a > b for a, b in zip(errors, errors[1:])), errors
    assert errors[1] < 2e-3 and errors[-1] < 2e-5  # metres, on a 1.1 m movement


def test_fit_resamples_a_demo_given_at_its_own_times():
    dmp = DMP([0.0, 0.0], [1.0, 1.0], duration=1.0, n_basis=10, scaling="length")
    knots_t = np.array([0.0, 0.13, 0.4, 0.71, 1.0])
    knots_y = np.array([[0.0, 0.0], [0.1, 0.4], [0.5, 0.6], [0.9, 0.7], [1.0, 1.0]])
    # The same piecewise-linear path, sampled at the DMP's times or given by its corners only.
    dense = np.column_stack([np.interp(dmp.times, knots_t, knots_y[:, d]) for d in range(2)])
    assert np.allclose(dmp.fit(knots_y, times=knots_t), dmp.fit(dense), atol=1e-10)


def test_the_fitted_path_does_not_depend_on_the_parameterization():
    task = pibb_tl.load_task(WAREHOUSE)
    demo = read_demo(WAREHOUSE.with_suffix(".path.csv"), 2)
    paper = method_task(task, "paper")
    assert (task.scaling, paper.scaling) == ("length", "g-y0")
    ours = task.dmp.positions(task.dmp.fit(demo.positions, demo.times, ridge=0.0))
    theirs = paper.dmp.positions(paper.dmp.fit(demo.positions, demo.times, ridge=0.0))
    assert np.allclose(ours, theirs, atol=1e-8)  # both span the same paths; only theta's units differ


def test_retargeting_a_fitted_theta_adds_the_same_displacement_to_the_new_unforced_path():
    old = DMP([0.0, 0.0], [1.0, 0.5], duration=2.0, scaling="length")
    theta = old.fit(_closed_form(old))
    new = DMP([0.3, -0.2], [-0.5, 1.4], duration=2.0, scaling="length")
    shape_old = old.positions(theta) - old.unforced.positions
    shape_new = new.positions(theta) - new.unforced.positions
    assert np.allclose(shape_new, shape_old, atol=1e-12)
    assert np.allclose(new.positions(theta)[0], new.start) and np.abs(shape_old).max() > 0.05
    # The paper's scaling multiplies the shape by g - y0 instead: not a re-targeting property.
    g_old = DMP([0.0, 0.0], [1.0, 0.5], duration=2.0, scaling="g-y0")
    g_new = DMP([0.3, -0.2], [-0.5, 1.4], duration=2.0, scaling="g-y0")
    th = g_old.fit(_closed_form(g_old))
    assert not np.allclose(g_new.positions(th) - g_new.unforced.positions,
                           g_old.positions(th) - g_old.unforced.positions, atol=1e-3)


@pytest.mark.parametrize("toml", POINT_SUITE, ids=lambda p: p.stem)
def test_the_suite_hand_drawn_demos_fit_to_satisfying_motions(toml: Path):
    task = pibb_tl.load_task(toml)
    theta = fit_demo(task, toml.with_suffix(".path.csv"))
    assert task.robustness(task.dmp.positions(theta)) > 0


def test_dmp_init_in_a_task_file_is_relative_to_it_and_gives_theta_init(tmp_path: Path):
    folder = tmp_path / "tasks"
    (folder / "demos").mkdir(parents=True)
    shutil.copy(WAREHOUSE.with_suffix(".path.csv"), folder / "demos" / "hand.csv")
    text = WAREHOUSE.read_text() + '\n[dmp]\ninit = "demos/hand.csv"\n'
    (folder / "warehouse.toml").write_text(text)
    task = pibb_tl.load_task(folder / "warehouse.toml")
    assert task.init == str((folder / "demos" / "hand.csv").resolve())
    plain = pibb_tl.load_task(WAREHOUSE)
    assert plain.theta_init is None
    assert np.allclose(task.theta_init, fit_demo(plain, WAREHOUSE.with_suffix(".path.csv")))
    # It survives a round trip through the task-file schema (replace re-reads the file).
    assert task.replace(**{"cost.goal": 2.0}).init == task.init


def _bad_demos() -> list[tuple[str, str, int | None, str]]:
    """(name, file content, line at fault, words of the message) for a 2-D task."""
    return [
        ("empty", "", None, "empty"),
        ("no header", "0.0,0.0,0.0\n1.0,1.0,1.0\n", 1, "header"),
        ("3-D header", "t,x,y,z\n0,0,0,0\n1,1,1,1\n", 1, "2-D"),
        ("too few values", "t,x,y\n0,0,0\n1,1\n", 3, "2 values, expected 3"),
        ("not a number", "t,x,y\n0,0,0\n1,one,1\n", 3, "column x: 'one' is not a number"),
        ("nan", "t,x,y\n0,0,0\n1,nan,1\n", 3, "not a finite number"),
        ("inf", "t,x,y\n# comment\n0,0,0\n1,1,inf\n", 4, "not a finite number"),
        ("times go back", "t,x,y\n0,0,0\n0.5,1,1\n0.5,2,2\n", 4, "times must increase"),
        ("one sample", "t,x,y\n0,0,0\n", None, "at least 2 samples"),
        ("after the duration", "t,x,y\n0,0,0\n2.5,1,1\n3.5,2,2\n", 4, "after the task's duration (3 s)"),
        ("before the start", "t,x,y\n-0.5,0,0\n1,1,1\n", 2, "before the task's start"),
    ]


@pytest.mark.parametrize("name,content,line,words", _bad_demos(), ids=[c[0] for c in _bad_demos()])
def test_a_bad_demo_is_a_one_line_error_naming_the_file_and_line(tmp_path: Path, name, content, line, words):
    demo = tmp_path / "demo.csv"
    demo.write_text(content)
    task = pibb_tl.load_task(WAREHOUSE)  # 2-D, duration 3 s
    with pytest.raises(DemoFileError) as info:
        with_demo(task, demo)
    assert info.value.line == line and words in str(info.value)
    assert str(info.value).startswith(str(demo)) and "\n" not in str(info.value)
    # The same through the task file's [dmp] init: a TaskFileError at load, naming the key.
    toml = tmp_path / "task.toml"
    toml.write_text(WAREHOUSE.read_text() + '\n[dmp]\ninit = "demo.csv"\n')
    with pytest.raises(TaskFileError) as info2:
        pibb_tl.load_task(toml)
    assert info2.value.key == "dmp.init" and "demo.csv" in str(info2.value) and words in str(info2.value)
    assert (line is None) or f"line {line}" in str(info2.value)


def test_unreadable_and_missing_demo_files(tmp_path: Path):
    latin = tmp_path / "latin.csv"
    latin.write_bytes("t,x,y\n0,0,0\n1,1,1 # caf\xe9\n".encode("latin-1"))
    with pytest.raises(DemoFileError, match="not UTF-8"):
        read_demo(latin, 2)
    with pytest.raises(DemoFileError, match="no such file"):
        read_demo(tmp_path / "missing.csv", 2)


def test_write_demo_reads_back_exactly(tmp_path: Path):
    t = np.array([0.0, 0.1, 0.25, 1.0 / 3.0])
    Y = np.random.default_rng(0).normal(size=(4, 3))
    demo = read_demo(write_demo(tmp_path / "d.csv", t, Y), 3)
    assert np.array_equal(demo.times, t) and np.array_equal(demo.positions, Y)


def test_training_starts_from_the_demo():
    task = pibb_tl.load_task(WAREHOUSE)
    hand = with_demo(task, WAREHOUSE.with_suffix(".path.csv"))
    # One update: the mean stays next to the satisfying demo; from theta = 0 it is nowhere near.
    started = train(hand, seed=0, progress=False, max_updates=1, extra_restarts=0)
    assert started.satisfied and started.restarts[0].first_satisfied_update == 1
    assert len(started.restarts) == 1 and started.settings.branch_routes is False
    cold = train(task, seed=0, progress=False, max_updates=1, restarts=1, extra_restarts=0)
    assert not cold.satisfied


def test_cli_train_init(tmp_path: Path, capsys):
    out = tmp_path / "run"
    code = main(["train", str(WAREHOUSE), "--init", str(WAREHOUSE.with_suffix(".path.csv")), "--out", str(out),
                 "--quiet", "--max-updates", "3"])
    assert code == 0 and (out / "theta.npy").is_file()
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x,y\n0,0,0\n1,1\n")
    capsys.readouterr()
    code = main(["train", str(WAREHOUSE), "--init", str(bad), "--out", str(tmp_path / "r2"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.count("\n") == 0 and "bad.csv: line 3" in err
