"""The pibb-tl command: subcommands on built-in tasks and bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from pibb_tl.cli import EXIT_BAD_INPUT, EXIT_SATISFIED, main


def _run(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pibb_tl.cli", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


def test_tasks_lists_the_builtins(capsys):
    assert main(["tasks"]) == EXIT_SATISFIED
    out = capsys.readouterr().out
    for name in ("case1", "case2-prefer-a", "case2-prefer-b"):
        assert name in out


def test_train_then_eval_round_trip(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["train", "case1", "--out", str(out), "--quiet", "--restarts", "1", "--seed", "2"])
    assert code == EXIT_SATISFIED
    result = json.loads((out / "result.json").read_text())
    for key in ("task", "seed", "satisfied", "robustness", "smooth_robustness", "cost", "updates",
                "rollouts", "wall_time_s", "theta"):
        assert key in result
    assert result["satisfied"] is True and result["seed"] == 2
    for name in ("theta.npy", "learning_curve.png", "trajectory.png", "checkpoints/restart-0.npz"):
        assert (out / name).stat().st_size > 0, name
    capsys.readouterr()
    assert main(["eval", "case1", "--theta", str(out / "theta.npy")]) == EXIT_SATISFIED
    report = json.loads(capsys.readouterr().out)
    assert report["robustness"] == pytest.approx(result["robustness"], abs=1e-12)


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["train", "case9"], "no task named 'case9'"),
        (["eval", "case1", "--theta", "missing.npy"], "no such file"),
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path, args, fragment):
    proc = _run(*args, cwd=tmp_path)
    assert proc.returncode == EXIT_BAD_INPUT
    assert "Traceback" not in proc.stderr
    assert fragment in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


def test_malformed_task_file_and_bad_formula_exit_2(tmp_path):
    bad_key = tmp_path / "bad_key.toml"
    bad_key.write_text(
        'name = "x"\ndimension = 2\nstart = [0.0]\ngoal = [1.0, 1.0]\nduration = 1.0\ndt = 0.01\nformula = "true"\n'
    )
    proc = _run("train", str(bad_key), cwd=tmp_path)
    assert proc.returncode == EXIT_BAD_INPUT and "Traceback" not in proc.stderr
    assert "bad_key.toml: key 'start'" in proc.stderr

    bad_formula = tmp_path / "bad_formula.toml"
    bad_formula.write_text(
        'name = "x"\ndimension = 2\nstart = [0.0, 0.0]\ngoal = [1.0, 1.0]\nduration = 1.0\n'
        'dt = 0.01\nformula = "F (A & )"\n[regions.A]\nshape = "sphere"\ncenter = [0.5, 0.5]\nradius = 0.1\n'
    )
    proc = _run("train", str(bad_formula), cwd=tmp_path)
    assert proc.returncode == EXIT_BAD_INPUT and "Traceback" not in proc.stderr
    assert "key 'formula'" in proc.stderr and "^" in proc.stderr


def test_theta_of_the_wrong_shape_exits_2(tmp_path, capsys):
    path = tmp_path / "theta.npy"
    np.save(path, np.zeros(7))
    assert main(["eval", "case1", "--theta", str(path)]) == EXIT_BAD_INPUT
    assert "expected 20 parameters" in capsys.readouterr().err
    np.save(path, np.full(20, np.nan))
    assert main(["eval", "case1", "--theta", str(path)]) == EXIT_BAD_INPUT
    assert "NaN" in capsys.readouterr().err


def test_render_writes_a_readable_mp4(tmp_path, capsys):
    import imageio.v3 as iio

    from pibb_tl.training import train

    result = train("case2-prefer-b", seed=0, progress=False, restarts=1)
    theta_path = tmp_path / "theta.npy"
    np.save(theta_path, result.theta)
    video = tmp_path / "out" / "case2.mp4"
    assert main(["render", "case2-prefer-b", "--theta", str(theta_path), "--out", str(video)]) == EXIT_SATISFIED
    frames = np.stack(list(iio.imiter(video)))
    # 1 s of motion at the environment's 30 frames/s, plus the first frame
    assert 25 <= len(frames) <= 40
    assert frames.std() > 5 and np.abs(frames[-1].astype(int) - frames[0].astype(int)).mean() > 0.1


def test_reproduce_subcommand(tmp_path, capsys):
    out = tmp_path / "repro"
    assert main(["reproduce", "--seeds", "1", "--out", str(out), "--quiet", "--max-updates", "400"]) == EXIT_SATISFIED
    printed = capsys.readouterr().out
    assert "| case1 wTLTL (paper) | PI^BB | 1/1 |" in printed
    assert (out / "results.md").read_text() in printed
    assert main(["reproduce", "--seeds", "0", "--out", str(out)]) == EXIT_BAD_INPUT
