"""Failure diagnosis: the binding part of the formula and where it binds, on crafted trajectories."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pibb_tl.cli import main
from pibb_tl.diagnosis import diagnose
from pibb_tl.task import Task

TASK = {
    "name": "diag", "dimension": 2, "start": [0.0, 0.0], "goal": [1.0, 0.0], "duration": 1.0, "dt": 0.01,
    "formula": "F A & G !O & (!G U A)",
    "regions": {"A": {"shape": "sphere", "center": [0.5, 0.3], "radius": 0.1},
                "G": {"shape": "sphere", "center": [0.8, 0.0], "radius": 0.05}},
    "obstacles": {"O": {"shape": "sphere", "center": [0.4, 0.0], "radius": 0.1}},
}
LINE = np.stack([np.linspace(0, 1, 101), np.zeros(101)], axis=1)   # x = t (m), y = 0


def test_a_straight_line_through_o_past_a_names_each_violation_and_where():
    task = Task.from_dict(TASK)
    found = {f.part: f for f in diagnose(task, LINE)}
    # F A: closest approach |(0.5, 0.3) - (0.5, 0)| - 0.1 = 0.2 m at x = 0.5 (t = 0.50 s)
    assert found["F A"].message == "F A: closest approach to A 0.200 m at t = 0.50 s"
    # G !O: deepest inside O at its centre x = 0.4, by the radius 0.1 m
    assert found["G !O"].message == "G !O: inside O by 0.100 m at t = 0.40 s"
    assert np.allclose(found["G !O"].point, [0.4, 0.0])
    # !G U A: A is never reached; the best witness is limited by A's closest approach (before G)
    assert found["!G U A"].robustness == pytest.approx(-0.2)
    assert "A" in found["!G U A"].message
    # failing parts come most violated first; each robustness is the part's exact one
    order = [f.robustness for f in diagnose(task, LINE)]
    assert order == sorted(order) and all(r < 0 for r in order)


def test_entering_g_before_a_binds_the_until_on_g():
    task = Task.from_dict(TASK)
    # go to G first (t = 0.3 s, deepest at its centre), then up into A
    Y = np.concatenate([np.linspace([0, 0.3], [0.8, 0.0], 30), np.linspace([0.8, 0.0], [0.5, 0.3], 71)])
    (until,) = [f for f in diagnose(task, Y) if f.part == "!G U A"]
    assert "inside G" in until.message and until.robustness < 0


def test_a_satisfied_trajectory_reports_its_tightest_part_and_tracking_and_exploration():
    task = Task.from_dict({**TASK, "formula": "F A & G !O"})
    Y = np.concatenate([np.linspace([0, 0], [0.5, 0.3], 50), np.linspace([0.5, 0.3], [1.0, 0.0], 51)])
    # half the feature size (the smallest named region, 0.1 m) is the tracking bound
    findings = diagnose(task, Y, info={"tracking_errors": np.r_[np.zeros(90), np.full(11, 0.2)],
                                       "tracking_error_max": 0.2, "contacts": 27},
                        sample_costs=np.full(20, 0.4))
    assert len(findings) == 3 and findings[0].robustness > 0
    assert findings[1].message == ("tracking: error up to 0.200 m (first above 0.050 m at t = 0.90 s), "
                                   "27 arm-obstacle contacts")
    assert findings[2].message.startswith("exploration: all 20 samples of the last update had the same cost")


def test_cli_explain_prints_the_reasons_and_draws_them(tmp_path, capsys):
    path = tmp_path / "diag.toml"
    lines = [f'{k} = {json.dumps(v)}' for k, v in TASK.items() if not isinstance(v, dict)]
    for section in ("regions", "obstacles"):
        for name, spec in TASK[section].items():
            lines.append(f"[{section}.{name}]")
            lines += [f"{k} = {json.dumps(v)}" for k, v in spec.items()]
    path.write_text("\n".join(lines) + "\n")
    theta = tmp_path / "theta.npy"
    np.save(theta, np.zeros(20))
    assert main(["explain", str(path), "--theta", str(theta)]) == 1
    out = capsys.readouterr().out
    assert "NOT satisfied" in out and "G !O: inside O by" in out
    assert (tmp_path / "explain.png").stat().st_size > 0
