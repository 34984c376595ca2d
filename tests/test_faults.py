"""Fault injection: kill -9 at random moments, damaged and foreign checkpoints, bad paths and options.

Every case is a real run of the code: a child process killed with SIGKILL (by
``tests/fault_runner.py`` at a chosen cost call or file replacement, or from
outside after a random delay) and then started again must end exactly where
an uninterrupted run ends (``theta.npy`` byte for byte, ``result.json`` and
every checkpoint's history equal, wall times aside); a finished run started
again must change no byte and evaluate no cost. Bad input must give one line
on stderr and exit code 2. The module prints how many cases of each class it
tried. The 50-kill-point measurement of ``docs/reliability.md`` is the slow
``test_random_kill_points_across_case1s_restarts``; its CI variant kills a few
points of a two-restart run.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pibb_tl.cli import EXIT_BAD_INPUT, EXIT_BROKEN_PIPE, EXIT_SATISFIED, main

RUNNER = Path(__file__).with_name("fault_runner.py")
CASES: Counter[str] = Counter()
pytestmark = pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs POSIX signals")


@pytest.fixture(scope="module", autouse=True)
def _report_cases(request):
    yield
    line = "fault cases tried: " + ", ".join(f"{k} {v}" for k, v in sorted(CASES.items()))
    line += f"; total {sum(CASES.values())}"
    capture = request.config.pluginmanager.get_plugin("capturemanager")
    reporter = request.config.pluginmanager.get_plugin("terminalreporter")
    if capture is not None and reporter is not None:
        with capture.global_and_fixture_disabled():  # shown even under -q and output capture
            reporter.write_line("\n" + line)
    else:  # pragma: no cover
        print(line)
    if os.environ.get("PIBB_TL_FAULT_REPORT"):
        Path(os.environ["PIBB_TL_FAULT_REPORT"]).with_suffix(".counts.json").write_text(json.dumps(CASES))


# ------------------------------------------------------------------ helpers
def _env() -> dict[str, str]:
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    # The child imports the same pibb_tl as this test session.
    import pibb_tl

    root = str(Path(pibb_tl.__file__).resolve().parent.parent)
    env["PYTHONPATH"] = os.pathsep.join([root, env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


def runner(mode: str, n: int, argv: list[str], report: Path, *, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(RUNNER), mode, str(n), str(report), "--", *argv],
                          capture_output=True, text=True, cwd=cwd, env=_env(), timeout=900)


def kill_after(delay: float, argv: list[str], *, cwd: Path) -> int:
    """Start ``pibb-tl ARGV`` and SIGKILL it ``delay`` seconds later (or let it finish first)."""
    proc = subprocess.Popen([sys.executable, "-m", "pibb_tl.cli", *argv], cwd=cwd, env=_env(),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        proc.wait(timeout=delay)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    return proc.returncode


def _without_wall_times(value):
    if isinstance(value, dict):
        return {k: _without_wall_times(v) for k, v in value.items() if k != "wall_time_s"}
    if isinstance(value, list):
        return [_without_wall_times(v) for v in value]
    return value


def checkpoint_contents(folder: Path) -> dict[str, dict]:
    """Every checkpoint's arrays and header, the header's wall time left out."""
    out = {}
    for path in sorted((folder / "checkpoints").glob("restart-*.npz")):
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files if k != "meta"}
            meta = _without_wall_times(json.loads(str(data["meta"])))
        out[path.name] = {"meta": meta, **{k: v.tobytes() for k, v in arrays.items()}}
    return out


def assert_same_run(resumed: Path, reference: Path) -> None:
    """``resumed`` ended exactly where the uninterrupted ``reference`` did (wall times aside)."""
    assert (resumed / "theta.npy").read_bytes() == (reference / "theta.npy").read_bytes()
    a, b = (json.loads((d / "result.json").read_text()) for d in (resumed, reference))
    assert _without_wall_times(a) == _without_wall_times(b)
    assert checkpoint_contents(resumed) == checkpoint_contents(reference)
    assert [p.name for p in resumed.rglob("*.tmp")] == []


def _builtin_text(name: str) -> str:
    from importlib import resources

    return (resources.files("pibb_tl.tasks") / f"{name}.toml").read_text()


def one_line_error(capsys, *fragments: str) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    for fragment in fragments:
        assert fragment in err, err
    return err


# ------------------------------------------- a finished run is never extended
@pytest.mark.parametrize("task", ["case1", "case2-prefer-b"])
def test_rerunning_a_finished_run_changes_no_byte_and_trains_nothing(task, tmp_path, capsys, monkeypatch):
    out = tmp_path / "run"
    assert main(["train", task, "--out", str(out), "--quiet"]) == EXIT_SATISFIED
    before = {name: (out / name).read_bytes() for name in ("result.json", "theta.npy")}
    checkpoints = checkpoint_contents(out)

    import pibb_tl.training._train as training

    def no_cost(*args, **kwargs):
        raise AssertionError("a finished run must not evaluate any cost")

    monkeypatch.setattr(training, "make_cost_function", no_cost)
    assert main(["train", task, "--out", str(out), "--quiet"]) == EXIT_SATISFIED
    assert {name: (out / name).read_bytes() for name in before} == before
    assert checkpoint_contents(out) == checkpoints
    CASES["rerun of a finished run"] += 1


def _ur5e_rerun_case(tmp_path: Path, argv: list[str]) -> tuple[Path, list[int]]:
    out = tmp_path / "ur5e"
    first = runner("none", 0, ["train", "ur5e-reagent", "--out", str(out), "--quiet", *argv],
                   tmp_path / "events.json", cwd=tmp_path)
    assert first.returncode in (0, 1), first.stderr
    before = {name: (out / name).read_bytes() for name in ("result.json", "theta.npy")}
    starts = json.loads((tmp_path / "events.json").read_text())["restart_starts"]
    again = runner("none", 0, ["train", "ur5e-reagent", "--out", str(out), "--quiet", *argv],
                   tmp_path / "events.json", cwd=tmp_path)
    assert again.returncode == first.returncode, again.stderr
    assert json.loads((tmp_path / "events.json").read_text())["cost"] == 0  # nothing trained
    assert {name: (out / name).read_bytes() for name in before} == before
    CASES["rerun of a finished run"] += 1
    return out, starts


def test_ur5e_rerun_changes_no_byte_and_a_kill_resumes_exactly(tmp_path):
    argv = ["--restarts", "1", "--max-updates", "1"]
    ref, starts = _ur5e_rerun_case(tmp_path, argv)
    # killed inside the second restart, the first one finished
    killed = _kill_and_resume(tmp_path, ["ur5e-reagent", *argv], [("cost", starts[1] + 1)], "killed")
    assert_same_run(killed, ref)
    CASES["kill -9 (cost, UR5e)"] += 1


@pytest.mark.slow
def test_rerunning_the_finished_default_ur5e_run_changes_no_byte(tmp_path):
    _ur5e_rerun_case(tmp_path, [])


# ------------------------------------------------------------- kill -9
def _reference(tmp_path: Path, argv: list[str]) -> tuple[Path, dict]:
    ref = tmp_path / "reference"
    proc = runner("none", 0, ["train", *argv, "--out", str(ref), "--quiet"], tmp_path / "ref.json", cwd=tmp_path)
    assert proc.returncode in (0, 1), proc.stderr
    return ref, json.loads((tmp_path / "ref.json").read_text())


def _restart_of(call: int, starts: list[int]) -> int:
    return int(np.searchsorted(starts, call - 1, side="right")) - 1


def _kill_and_resume(tmp_path: Path, argv: list[str], kills: list[tuple[str, float]], name: str,
                     happened: list[bool] | None = None) -> Path:
    """Run ``argv`` into a new folder, killed at each of ``kills`` in turn, then to the end.

    The first kill at a cost call or a replacement must happen (its point lies
    within the events of an uninterrupted run); a later one may find the run
    already past its point (resumed runs have fewer events left) and finish.
    ``happened`` collects which kills did.
    """
    out = tmp_path / name
    command = ["train", *argv, "--out", str(out), "--quiet"]
    for i, (mode, point) in enumerate(kills):
        if mode == "delay":
            code = kill_after(point, command, cwd=tmp_path)
        else:
            proc = runner(mode, int(point), command, tmp_path / f"{name}.json", cwd=tmp_path)
            code = proc.returncode
            assert code in ((-signal.SIGKILL,) if i == 0 else (-signal.SIGKILL, 0, 1)), (mode, point, proc.stderr)
        if happened is not None:
            happened.append(code == -signal.SIGKILL)
    final = runner("none", 0, command, tmp_path / f"{name}.json", cwd=tmp_path)
    assert final.returncode in (0, 1), final.stderr
    return out


def test_kill_points_resume_exactly(tmp_path):
    # Two restarts of case 1 that both stop on their plateau: kills inside the
    # first, inside the second after the first has finished (the defect of
    # issue 13), and inside a checkpoint write (a temporary left behind).
    argv = ["case1", "--restarts", "2", "--all-restarts"]
    ref, events = _reference(tmp_path, argv)
    starts = events["restart_starts"]
    assert len(starts) == 2
    points = [("cost", starts[0] + 7), ("cost", starts[1] + 11), ("replace", events["replace"] // 2)]
    for i, kill in enumerate(points):
        assert_same_run(_kill_and_resume(tmp_path, argv, [kill], f"killed-{i}"), ref)
        CASES[f"kill -9 ({kill[0]})"] += 1


@pytest.mark.slow
def test_random_kill_points_across_case1s_restarts(tmp_path):
    """50 random kill -9 points over case 1's four restarts (docs/reliability.md)."""
    argv = ["case1", "--all-restarts"]
    ref, events = _reference(tmp_path, argv)
    starts, n_cost, n_replace = events["restart_starts"], events["cost"], events["replace"]
    rng = np.random.default_rng(13)
    t0 = time.perf_counter()
    kill_after(60.0, ["train", *argv, "--out", str(tmp_path / "timing"), "--quiet"], cwd=tmp_path)
    run_time = time.perf_counter() - t0
    record = []
    for i in range(50):
        kills = []
        for _ in range(1 + int(rng.random() < 0.3)):  # 30 %: killed twice before the run is let finish
            u = rng.random()
            if u < 0.6:
                kills.append(("cost", int(rng.integers(1, n_cost + 1))))
            elif u < 0.8:
                kills.append(("replace", int(rng.integers(1, n_replace + 1))))
            else:
                kills.append(("delay", float(rng.uniform(0.0, run_time))))
        happened: list[bool] = []
        out = _kill_and_resume(tmp_path, argv, kills, f"killed-{i}", happened)
        assert_same_run(out, ref)
        for (mode, point), hit in zip(kills, happened):
            CASES[f"kill -9 ({mode})" if hit else f"kill point not reached ({mode})"] += 1
        record.append({"kills": kills, "happened": happened,
                       "restarts": [_restart_of(int(p), starts) if m == "cost" else None for m, p in kills]})
        shutil.rmtree(out)
    if os.environ.get("PIBB_TL_FAULT_REPORT"):
        Path(os.environ["PIBB_TL_FAULT_REPORT"]).write_text(json.dumps(
            {"events": events, "run_time_s": run_time, "cases": record}, indent=1))


# ------------------------------------------- damaged and foreign checkpoints
def _small_run(out: Path, *extra: str) -> int:
    return main(["train", "case1", "--out", str(out), "--quiet", "--restarts", "1", "--max-updates", "30", *extra])


def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _random_bytes(path: Path) -> None:
    path.write_bytes(np.random.default_rng(0).bytes(4096))


def _empty(path: Path) -> None:
    path.write_bytes(b"")


def _not_a_checkpoint(path: Path) -> None:
    np.savez(path.with_suffix(""), a=np.zeros(3))  # np.savez appends .npz


def _bad_header(path: Path) -> None:
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["meta"] = np.array("{not json")
    np.savez(path.with_suffix(""), **arrays)


def _rewrite_meta(path: Path, change) -> None:
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(str(arrays["meta"]))
    change(meta)
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(path.with_suffix(""), **arrays)


def _wrong_shapes(path: Path) -> None:
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["covariance"] = arrays["covariance"][:3]
    np.savez(path.with_suffix(""), **arrays)


def _version_1(path: Path) -> None:  # what pibb-tl wrote before run identities: no identity, no stop
    def change(meta):
        meta["version"] = 1
        meta.pop("identity")
        meta.pop("stop")

    _rewrite_meta(path, change)


DAMAGE = {
    "truncated": _truncate, "random bytes": _random_bytes, "empty": _empty,
    "another .npz": _not_a_checkpoint, "bad header": _bad_header, "wrong shapes": _wrong_shapes,
    "version 99": lambda p: _rewrite_meta(p, lambda m: m.update(version=99)),
    "no identity (version 1)": _version_1,
    "another identity": lambda p: _rewrite_meta(p, lambda m: m.update(identity="0" * 64 + "/restart-0")),
}


@pytest.mark.parametrize("damage", list(DAMAGE))
def test_damaged_checkpoint_is_refused_with_the_way_out(damage, tmp_path, capsys):
    out = tmp_path / "run"
    assert _small_run(out) == EXIT_SATISFIED
    reference = (out / "theta.npy").read_bytes()
    DAMAGE[damage](out / "checkpoints" / "restart-0.npz")
    capsys.readouterr()
    assert _small_run(out) == EXIT_BAD_INPUT
    one_line_error(capsys, "restart-0.npz", "--fresh")
    assert _small_run(out, "--fresh") == EXIT_SATISFIED
    assert (out / "theta.npy").read_bytes() == reference
    CASES["damaged checkpoint"] += 1


@pytest.mark.parametrize("content", ["{not json", "[1, 2]", ""])
def test_damaged_run_json_is_refused(content, tmp_path, capsys):
    out = tmp_path / "run"
    assert _small_run(out) == EXIT_SATISFIED
    (out / "checkpoints" / "run.json").write_text(content)
    capsys.readouterr()
    assert _small_run(out) == EXIT_BAD_INPUT
    one_line_error(capsys, "run.json", "--fresh")
    CASES["damaged run.json"] += 1


def test_foreign_checkpoints_are_refused(tmp_path, capsys):
    # Issue 13: case 1's checkpoints were resumed by case2-prefer-b once run.json was gone.
    out = tmp_path / "run"
    assert main(["train", "case1", "--out", str(out), "--quiet"]) == EXIT_SATISFIED
    (out / "checkpoints" / "run.json").unlink()
    capsys.readouterr()
    assert main(["train", "case2-prefer-b", "--out", str(out), "--quiet"]) == EXIT_BAD_INPUT
    one_line_error(capsys, "another run", "--fresh")
    assert main(["train", "case2-prefer-b", "--out", str(out), "--quiet", "--fresh", "--all-restarts"]) == EXIT_SATISFIED
    assert json.loads((out / "result.json").read_text())["route"] == ["B", "G"]
    CASES["foreign checkpoint"] += 1
    # another restart's file in restart 0's place, and another seed's
    other = tmp_path / "other"
    assert main(["train", "case2-prefer-b", "--out", str(other), "--quiet", "--seed", "1"]) == EXIT_SATISFIED
    for source in (out / "checkpoints" / "restart-1.npz", other / "checkpoints" / "restart-0.npz"):
        shutil.copy(source, out / "checkpoints" / "restart-0.npz")
        (out / "checkpoints" / "run.json").unlink()
        capsys.readouterr()
        assert main(["train", "case2-prefer-b", "--out", str(out), "--quiet", "--all-restarts"]) == EXIT_BAD_INPUT
        one_line_error(capsys, "another run", "--fresh")
        CASES["foreign checkpoint"] += 1


def test_stale_temporaries_are_removed(tmp_path):
    out = tmp_path / "run"
    assert _small_run(out) == EXIT_SATISFIED
    stale = [out / "checkpoints" / ".restart-0.npz.k1ll3d.tmp", out / "checkpoints" / ".run.json.x.tmp",
             out / ".result.json.y.tmp", out / ".theta.npy.z.tmp"]
    for path in stale:
        path.write_bytes(b"half a file")
    assert _small_run(out) == EXIT_SATISFIED
    assert [p for p in stale if p.exists()] == []
    CASES["stale temporary"] += len(stale)


@pytest.mark.parametrize("name", ["result.json", "theta.npy", "checkpoints/run.json",
                                  "checkpoints/restart-0.npz", "checkpoints"])
def test_links_in_the_output_folder_are_refused(name, tmp_path, capsys):
    out = tmp_path / "run"
    assert _small_run(out) == EXIT_SATISFIED
    target = tmp_path / "elsewhere"
    path = out / name
    if path.is_dir():
        shutil.move(path, target)
    else:
        target.write_bytes(path.read_bytes())
        path.unlink()
    path.symlink_to(target)
    before = sorted(p.name for p in target.iterdir()) if target.is_dir() else target.read_bytes()
    capsys.readouterr()
    assert _small_run(out) == EXIT_BAD_INPUT
    one_line_error(capsys, "symbolic link")
    after = sorted(p.name for p in target.iterdir()) if target.is_dir() else target.read_bytes()
    assert after == before  # nothing written through the link
    CASES["link in the output folder"] += 1


# ------------------------------------------------------------ output paths
def _read_only_folder(tmp_path: Path) -> Path:
    if os.geteuid() == 0:  # root writes into a chmod 555 folder; sysfs refuses everyone
        if not os.path.isdir("/sys") or _writable("/sys"):
            pytest.skip("no read-only folder available to root")
        return Path("/sys")
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    return folder


def _writable(folder: str) -> bool:
    try:
        fd, probe = __import__("tempfile").mkstemp(dir=folder)
    except OSError:
        return False
    os.close(fd)
    os.unlink(probe)
    return True


@pytest.mark.parametrize("kind", ["existing file", "/dev/null", "read-only folder", "inside a file"])
def test_a_bad_out_is_one_line_before_any_work(kind, tmp_path, capsys, monkeypatch):
    import pibb_tl.training._train as training

    monkeypatch.setattr(training, "train", lambda *a, **k: pytest.fail("trained despite a bad --out"))
    (tmp_path / "file").write_text("x")
    out = {"existing file": tmp_path / "file", "/dev/null": Path("/dev/null"),
           "read-only folder": _read_only_folder(tmp_path), "inside a file": tmp_path / "file" / "run"}[kind]
    assert main(["train", "case1", "--out", str(out), "--quiet"]) == EXIT_BAD_INPUT
    one_line_error(capsys, "--out")
    CASES["bad --out"] += 1


@pytest.mark.parametrize("name, folder", [("../../escape", "escape-seed0"), ("/etc/passwd", "etc_passwd-seed0"),
                                          ("..", "task-seed0"), ("Ünïcode name", "n_code_name-seed0")])
def test_the_default_folder_stays_under_runs(name, folder, tmp_path, monkeypatch, capsys):
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    task_file = work / "task.toml"
    lines = [line for line in _builtin_text("case1").splitlines() if not line.startswith("name")]
    task_file.write_text(f"name = {json.dumps(name)}\n" + "\n".join(lines) + "\n")
    code = main(["train", str(task_file), "--quiet", "--restarts", "1", "--max-updates", "5"])
    # The loader may refuse such a name (exit 2); if it takes it, the run lands under runs/.
    assert code in (0, 1, 2), capsys.readouterr().err
    written = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*") if p.is_file())
    assert all(p.startswith(str(Path("a", "b", "runs", folder))) or p == "a/b/task.toml" for p in written), written
    if code != EXIT_BAD_INPUT:
        assert (work / "runs" / folder / "result.json").is_file()
    CASES["task name as a path"] += 1


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=300), st.integers(0, 2**63))
def test_default_out_dir_is_one_folder_under_runs(name, seed):
    from pibb_tl.training import MAX_NAME, default_out_dir

    out = default_out_dir(name, seed)
    assert out.parent == Path("runs") and out.name.endswith(f"-seed{seed}")
    folder = out.name[: -len(f"-seed{seed}")]
    assert folder not in ("", ".", "..") and len(folder) <= MAX_NAME
    assert all(c.isascii() and (c.isalnum() or c in "._-") for c in folder)


def test_a_link_at_the_default_folder_is_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "elsewhere").mkdir()
    (tmp_path / "runs").symlink_to(tmp_path / "elsewhere")
    assert main(["train", "case1", "--quiet", "--restarts", "1", "--max-updates", "5"]) == EXIT_BAD_INPUT
    one_line_error(capsys, "symbolic link")
    assert list((tmp_path / "elsewhere").iterdir()) == []
    CASES["link in the output folder"] += 1


@pytest.fixture(scope="module")
def theta_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("theta") / "theta.npy"
    np.save(path, np.zeros(20))
    return path


@pytest.mark.parametrize("target, fragment", [("x.avi", ".mp4"), ("/dev/null/x.mp4", "--out"),
                                              ("folder.mp4", "not a regular file")])
def test_render_checks_its_target_before_rendering(target, fragment, theta_file, tmp_path, capsys, monkeypatch):
    import pibb_tl.recording as recording

    monkeypatch.setattr(recording, "episode_frames", lambda *a, **k: pytest.fail("rendered despite a bad --out"))
    monkeypatch.chdir(tmp_path)
    (tmp_path / "folder.mp4").mkdir()
    assert main(["render", "case1", "--theta", str(theta_file), "--out", target]) == EXIT_BAD_INPUT
    one_line_error(capsys, fragment)
    CASES["bad render target"] += 1


# ------------------------------------------------------------- bad options
@pytest.mark.parametrize("option, value", [
    ("--max-updates", "-1"), ("--max-rollouts", "-5"), ("--seed", "-1"), ("--restarts", "0"),
    ("--workers", "-2"), ("--seed", "one"), ("--max-updates", "1.5"),
])
def test_bad_numeric_options_are_one_line(option, value, tmp_path, capsys, monkeypatch):
    import pibb_tl.training._train as training

    monkeypatch.setattr(training, "train", lambda *a, **k: pytest.fail("trained despite a bad option"))
    assert main(["train", "case1", "--out", str(tmp_path / "r"), option, value]) == EXIT_BAD_INPUT
    one_line_error(capsys, option)
    CASES["bad numeric option"] += 1


def test_theta_that_is_not_a_npy_array(tmp_path, capsys):
    out = tmp_path / "run"
    assert _small_run(out) == EXIT_SATISFIED
    text = tmp_path / "theta.txt"
    text.write_text("0 0 0\n")
    strings = tmp_path / "strings.npy"
    np.save(strings, np.array(["a"] * 20))
    said = {}
    for path in (out / "checkpoints" / "restart-0.npz", text, strings):
        capsys.readouterr()
        assert main(["eval", "case1", "--theta", str(path)]) == EXIT_BAD_INPUT
        said[path.name] = one_line_error(capsys, "--theta")
        CASES["bad --theta"] += 1
    assert "not a NumPy .npy file" in said["theta.txt"] and "pickle" not in said["theta.txt"]


def test_eval_prints_standard_json(theta_file, capsys, monkeypatch):
    import pibb_tl.training as training  # the face: pibb-tl eval imports evaluate from it when it runs

    real = training.evaluate

    def overflowing(task, theta, **kwargs):
        info = dict(real(task, theta, **kwargs))
        info.update(cost=float("inf"), robustness=float("-inf"))
        return info

    monkeypatch.setattr(training, "evaluate", overflowing)
    capsys.readouterr()
    main(["eval", "case1", "--theta", str(theta_file)])

    def refuse(constant):
        raise AssertionError(f"non-standard JSON constant {constant}")

    report = json.loads(capsys.readouterr().out, parse_constant=refuse)
    assert report["cost"] is None and report["robustness"] is None
    CASES["non-finite number in JSON"] += 1


def test_a_cost_that_overflows_is_one_line(tmp_path, capsys):
    text = _builtin_text("case1")
    task_file = tmp_path / "huge.toml"
    task_file.write_text(text + "\n[cost]\npath_length = 1e308\n" if "[cost]" not in text else
                         text.replace("[cost]", "[cost]\npath_length = 1e308", 1))
    assert main(["train", str(task_file), "--out", str(tmp_path / "r"), "--quiet"]) == EXIT_BAD_INPUT
    one_line_error(capsys)
    CASES["overflowing cost"] += 1


def test_a_closed_pipe_ends_quietly(tmp_path):
    # `pibb-tl tasks | head -0`: the reader is gone before anything is written.
    proc = subprocess.Popen([sys.executable, "-m", "pibb_tl.cli", "tasks"], cwd=tmp_path, env=_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == EXIT_BROKEN_PIPE
    assert "Traceback" not in err and "BrokenPipe" not in err, err
    CASES["closed pipe"] += 1
