"""Fault injection, round 3 (issue 23): one writer per folder, atomic exports, layouts that can exist, bounds.

Each case is a real run of the code (the CLI in this process, or a child
process where a second process is the point): a second writer into a folder
a live process writes, an export that runs out of space, links planted where
files go, ``[objects]`` layouts that cannot stand, demonstrations and options
beyond their bounds, time windows that read no sample, a sweep after its task
file was edited, a complex action, a theta of another task. Every case failed
on the code before issue 23's fixes and passes now. The module prints how
many cases of each class it tried (``fault cases tried (round 3): ...``),
the figures of docs/reliability.md.
"""

from __future__ import annotations

import dataclasses
import errno
import json
import os
import resource
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from pibb_tl.cli import EXIT_BAD_INPUT, EXIT_SATISFIED, main

ROOT = Path(__file__).resolve().parent.parent
RUNNER = Path(__file__).with_name("fault_runner.py")
CASES: Counter[str] = Counter()
pytestmark = pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs POSIX signals")
#: A via-B path of ur5e-reagent (tests/test_export.py): its fitted DMP exports without a problem.
REAGENT_WAYPOINTS = np.array([[0.0, 0.60, 0.33], [1.2, 0.30, 0.22], [2.0, 0.26, 0.10], [3.2, 0.50, -0.30],
                              [4.0, 0.56, -0.33]])
SMALL = ["--restarts", "1", "--max-updates", "3", "--quiet"]


@pytest.fixture(scope="module", autouse=True)
def _report_cases(request):
    yield
    line = "fault cases tried (round 3): " + ", ".join(f"{k} {v}" for k, v in sorted(CASES.items()))
    line += f"; total {sum(CASES.values())}"
    capture = request.config.pluginmanager.get_plugin("capturemanager")
    reporter = request.config.pluginmanager.get_plugin("terminalreporter")
    if capture is not None and reporter is not None:
        with capture.global_and_fixture_disabled():
            reporter.write_line("\n" + line)
    else:  # pragma: no cover
        print(line)


# ------------------------------------------------------------------ helpers
def _env() -> dict[str, str]:
    import pibb_tl

    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    root = str(Path(pibb_tl.__file__).resolve().parent.parent)
    env["PYTHONPATH"] = os.pathsep.join([root, env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


def one_line_error(capsys, *fragments: str) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1, err
    for fragment in fragments:
        assert fragment in err, err
    return err


def _wait_for(path: Path, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    deadline = time.monotonic() + timeout
    while not path.exists():
        if proc.poll() is not None:
            raise AssertionError(f"the child ended ({proc.returncode}) before {path.name}: "
                                 f"{proc.stderr.read() if proc.stderr else ''}")
        assert time.monotonic() < deadline, f"no {path} after {timeout} s"
        time.sleep(0.02)


class _PausedTrain:
    """``pibb-tl train case1 --out FOLDER`` in a child process, paused at its N-th cost call (a live writer)."""

    def __init__(self, folder: Path, tmp: Path, *extra: str, at: int = 5):
        self.argv = ["train", "case1", "--out", str(folder), "--restarts", "1", "--quiet", *extra]
        report = tmp / f"paused-{time.monotonic_ns()}.json"
        self.go = Path(str(report) + ".go")
        self.proc = subprocess.Popen([sys.executable, str(RUNNER), "pause", str(at), str(report), "--", *self.argv],
                                     env=_env(), cwd=tmp, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                     text=True)
        _wait_for(Path(str(report) + ".paused"), self.proc)

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
        self.proc.wait()


@pytest.fixture()
def no_simulation(monkeypatch):
    """Make any episode an error: a refusal must come before the first simulation."""
    import pibb_tl.export._motion as motion
    import pibb_tl.export._export as export

    def boom(*args, **kwargs):
        raise AssertionError("simulated before the refusal")

    monkeypatch.setattr(export, "executed_trajectory", boom)
    monkeypatch.setattr(motion, "executed_trajectory", boom)


@pytest.fixture(scope="module")
def reagent_theta(tmp_path_factory) -> Path:
    """A theta of ur5e-reagent that exports without a problem, beside no result.json."""
    from pibb_tl.task import load_task

    task = load_task("ur5e-reagent")
    folder = tmp_path_factory.mktemp("reagent")
    np.save(folder / "theta.npy", task.dmp.fit(REAGENT_WAYPOINTS[:, 1:], times=REAGENT_WAYPOINTS[:, 0]))
    return folder / "theta.npy"


@pytest.fixture(scope="module")
def case1_run(tmp_path_factory) -> Path:
    """A small finished case 1 run folder (result.json, theta.npy, plots, checkpoints)."""
    out = tmp_path_factory.mktemp("case1") / "run"
    assert main(["train", "case1", "--out", str(out), *SMALL]) in (0, 1)
    return out


@pytest.fixture()
def file_size_limit():
    """``set(n)``: files of this process cannot grow beyond ``n`` bytes (EFBIG, as a full disk); undone after."""
    old_limit = resource.getrlimit(resource.RLIMIT_FSIZE)
    old_handler = signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # the write fails instead of killing us

    def set_limit(n: int) -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (n, old_limit[1]))

    try:
        yield set_limit
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, old_limit)
        signal.signal(signal.SIGXFSZ, old_handler)


def _files(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


# ------------------------------------------------- one writer per output folder
def test_a_second_train_into_a_folder_in_use_is_refused_and_a_killed_one_leaves_no_lock(tmp_path, capsys):
    """Two `train` runs into one --out: the second is one line, exit 2, and touches nothing of the first."""
    out = tmp_path / "run"
    a = _PausedTrain(out, tmp_path)
    try:
        # What the first run may have in flight: a temporary of its own, not stale.
        live = out / "checkpoints" / ".run.json.inflight.tmp"
        live.write_text("{}")
        before = _files(out)
        for extra in (["--seed", "1"], ["--fresh"], []):  # another run, a --fresh one, the same command
            CASES["concurrent second writer"] += 1
            assert main([*a.argv, *extra]) == EXIT_BAD_INPUT
            one_line_error(capsys, str(out), "is writing into this folder", f"process {a.proc.pid}")
        assert _files(out) == before and live.exists()  # nothing written, nothing cleaned up
        # kill -9 of the holder: the kernel drops its lock, the same command resumes and finishes.
        CASES["concurrent second writer"] += 1
        a.kill()
        live.unlink()
        assert main(a.argv) == EXIT_SATISFIED
        result = json.loads((out / "result.json").read_text())
        assert result["seed"] == 0 and json.loads((out / "checkpoints" / "run.json").read_text())["settings"]["seed"] == 0
    finally:
        a.kill()


def test_sweep_export_and_a_sweeps_run_refuse_a_folder_in_use(tmp_path, capsys, reagent_theta, no_simulation,
                                                               monkeypatch):
    """While a `train` writes into a folder: `sweep --out`, `export --out` and a sweep's run there are refused."""
    from pibb_tl.sweep import _sweep as sweep

    held = tmp_path / "held"
    a = _PausedTrain(held, tmp_path)
    monkeypatch.setitem(sys.modules, "ray", None)  # refused before Ray is even imported
    try:
        before = _files(held)
        CASES["concurrent second writer"] += 1
        assert main(["sweep", "case1", "--seeds", "1", "--out", str(held), "--quiet"]) == EXIT_BAD_INPUT
        one_line_error(capsys, "is writing into this folder")
        CASES["concurrent second writer"] += 1
        assert main(["export", "ur5e-reagent", "--theta", str(reagent_theta), "--out", str(held)]) == EXIT_BAD_INPUT
        one_line_error(capsys, "is writing into this folder")
        CASES["concurrent second writer"] += 1
        (c,) = sweep.plan(["case1"], 1)
        with pytest.raises(Exception, match="is writing into this folder"):
            sweep.train_and_save(c.task, c.method, c.seed, held)
        assert _files(held) == before
    finally:
        a.kill()
    # A killed writer leaves no stale lock: the export now runs (here: up to its simulation).
    CASES["concurrent second writer"] += 1
    with pytest.raises(AssertionError, match="simulated before the refusal"):
        main(["export", "ur5e-reagent", "--theta", str(reagent_theta), "--out", str(held)])


# ------------------------------------------------------------------- exports
def test_a_reexport_that_runs_out_of_space_leaves_the_previous_export(tmp_path, capsys, reagent_theta,
                                                                      file_size_limit):
    out = tmp_path / "export"
    argv = ["export", "ur5e-reagent", "--theta", str(reagent_theta), "--out", str(out)]
    assert main(argv) == EXIT_SATISFIED
    capsys.readouterr()
    before = _files(out)
    for limit in (20_000, len(before["trajectory.csv"]) + 1000):  # the CSV, then the JSON does not fit
        CASES["export files"] += 1
        file_size_limit(limit)
        try:
            code = main(argv)
        finally:
            file_size_limit(resource.RLIM_INFINITY)
        assert code == EXIT_BAD_INPUT
        assert _files(out) == before  # the previous export, both files, as they were; no temporary left
        err = one_line_error(capsys, "File too large")
        assert str(out / "trajectory.") in err  # out-of-space errors name the file
    import hashlib

    doc = json.loads(before["trajectory.json"])  # the JSON names the CSV it goes with
    assert doc["csv_sha256"] == hashlib.sha256(before["trajectory.csv"]).hexdigest()


def test_a_pair_of_export_files_that_do_not_match_is_refused(tmp_path, reagent_theta):
    from pibb_tl.export import read_export_csv

    out = tmp_path / "export"
    assert main(["export", "ur5e-reagent", "--theta", str(reagent_theta), "--out", str(out)]) == EXIT_SATISFIED
    CASES["export files"] += 1
    csv = out / "trajectory.csv"
    csv.write_text(csv.read_text().replace("\n0,", "\n0.0,", 1))  # what a kill between the two renames leaves
    with pytest.raises(Exception, match="does not match"):
        read_export_csv(csv)


@pytest.mark.parametrize("name", ["trajectory.csv", "trajectory.json"])
def test_export_writes_through_no_link(name, tmp_path, capsys, reagent_theta):
    CASES["link at an output file"] += 1
    out = tmp_path / "export"
    out.mkdir()
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me\n")
    (out / name).symlink_to(victim)
    assert main(["export", "ur5e-reagent", "--theta", str(reagent_theta), "--out", str(out)]) == EXIT_BAD_INPUT
    one_line_error(capsys, "symbolic link")
    assert victim.read_text() == "keep me\n" and (out / name).is_symlink()


def test_train_video_and_explain_write_through_no_link(tmp_path, capsys, case1_run):
    victim = tmp_path / "victim.txt"
    victim.write_text("keep me\n")
    CASES["link at an output file"] += 1
    out = tmp_path / "run"
    out.mkdir()
    (out / "video.mp4").symlink_to(victim)
    assert main(["train", "case1", "--out", str(out), "--video", *SMALL]) == EXIT_BAD_INPUT
    assert "symbolic link" in capsys.readouterr().err
    assert victim.read_text() == "keep me\n"
    CASES["link at an output file"] += 1
    target = tmp_path / "explain.png"
    target.symlink_to(victim)
    assert main(["explain", "case1", "--theta", str(case1_run / "theta.npy"), "--out", str(target)]) == EXIT_BAD_INPUT
    assert "symbolic link" in capsys.readouterr().err
    assert victim.read_text() == "keep me\n"


@pytest.mark.parametrize("settle", ["1e9", "1e308", "3600", "10.5"])
def test_export_settle_is_bounded_before_any_simulation(settle, tmp_path, capsys, reagent_theta, no_simulation):
    CASES["export --settle"] += 1
    code = main(["export", "ur5e-reagent", "--theta", str(reagent_theta), "--out", str(tmp_path / "e"),
                 "--settle", settle])
    assert code == EXIT_BAD_INPUT
    one_line_error(capsys, "--settle", "from 0 to 10")
    assert not (tmp_path / "e").exists()


# ------------------------------------------------------------ [objects] layouts
_REAGENT = (ROOT / "pibb_tl" / "tasks" / "ur5e-reagent.toml").read_text()
_B = "center = [0.26, 0.10]"
_G = "center = [0.56, -0.33]"
LAYOUTS = {
    "two bottles at one place": ((_B, "center = [0.43, -0.02]"), "objects.bottles", "would overlap"),
    "overlapping bottles": ((_B, "center = [0.47, -0.02]"), "objects.bottles", "would overlap"),
    "a bottle inside an obstacle": ((_B, "center = [0.60, 0.02]"), "objects.bottles", "inside obstacle 'O'"),
    "a bottle overlapping an obstacle": ((_B, "center = [0.60, 0.07]"), "objects.bottles", "overlapping obstacle"),
    "the rack inside an obstacle": ((_G, "center = [0.60, -0.05]"), "objects.rack", "in obstacle 'O'"),
    "a bottle in the rack's slot": ((_B, "center = [0.565, -0.325]"), "objects.bottles", "slot"),
    "a bottle on the rack's walls": ((_B, "center = [0.56, -0.25]"), "objects.bottles", "walls of the rack"),
}


@pytest.mark.parametrize("case", list(LAYOUTS))
def test_object_layouts_that_cannot_exist_are_refused_at_load(case, tmp_path, capsys):
    from pibb_tl.task import TaskFileError, load_task

    CASES["impossible [objects] layout"] += 1
    (old, new), key, words = LAYOUTS[case]
    assert _REAGENT.count(old) == 1
    path = tmp_path / "layout.toml"
    path.write_text(_REAGENT.replace(old, new))
    with pytest.raises(TaskFileError) as info:
        load_task(str(path))
    assert info.value.key == key and words in str(info.value) and str(path) in str(info.value)
    assert main(["eval", str(path), "--theta", str(tmp_path / "none.npy")]) == EXIT_BAD_INPUT
    one_line_error(capsys, f"key '{key}'", words)


def test_a_layout_built_without_the_loader_is_refused_by_the_scene():
    from pibb_tl.envs.grasp import task_objects
    from pibb_tl.regions import Sphere
    from pibb_tl.task import load_task

    CASES["impossible [objects] layout"] += 1
    task = load_task("ur5e-reagent")
    moved = dataclasses.replace(task, regions=dict(task.regions, B=Sphere((0.43, -0.02), 0.06)))
    with pytest.raises(ValueError, match="would overlap"):
        task_objects(moved)
    # the other side of the bound: the built-in layout stands
    assert task_objects(task) is not None


# ---------------------------------------------------------------- demonstrations
def _demo_case(tmp_path: Path, name: str) -> Path:
    path = tmp_path / f"{name}.csv"
    if name == "a field over the csv limit":
        path.write_text("t,x,y\n0," + "1" * 200_000 + ",0\n1,1,1\n")
    elif name == "a file over the size limit":
        with open(path, "wb") as fh:  # sparse: 65 MiB of NUL bytes, nothing on disk
            fh.truncate((64 << 20) + 1)
    elif name == "a coordinate of 1e300":
        path.write_text("t,x,y\n0,0.1,0.1\n0.5,1e300,0.5\n1,0.9,0.9\n")
    elif name == "a header of 10000 characters":
        path.write_text("t,x," + "y" * 10_000 + "\n0,0,0\n1,1,1\n")
    return path


@pytest.mark.parametrize("name, words", [
    ("a field over the csv limit", "field larger than field limit"),
    ("a file over the size limit", "larger than 64 MiB"),
    ("a coordinate of 1e300", "beyond the task files' bound on lengths"),
    ("a header of 10000 characters", "the header must name the columns"),
])
def test_a_bad_demo_is_one_line_naming_it(name, words, tmp_path, capsys):
    CASES["--init demonstration"] += 1
    path = _demo_case(tmp_path, name)
    t0 = time.perf_counter()
    assert main(["train", "case1", "--init", str(path), "--out", str(tmp_path / "o"), *SMALL]) == EXIT_BAD_INPUT
    err = one_line_error(capsys, str(path), words)
    assert len(err) < 400  # what the file holds is echoed cut short
    assert time.perf_counter() - t0 < 5.0  # refused before it is read whole
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------- time windows
@pytest.mark.parametrize("formula, words", [
    ("F[0.001,0.009] A & F B", "holds no sample"),
    ("F[2,3] A & F B", "past the end of the trace"),
    ("F[0.6,1] F[0.6,1] A & F B", "past the end of the trace"),
    ("(!A U[1.5,2] B) & F A", "past the end of the trace"),
    ("G[1.2,3] !O1 & F A", "past the end of the trace"),
])
def test_a_time_window_that_reads_no_sample_is_refused_at_load(formula, words, tmp_path, capsys):
    from pibb_tl.task import TaskFileError, load_task

    CASES["time window"] += 1
    text = (ROOT / "pibb_tl" / "tasks" / "case1.toml").read_text()
    start = text.index("formula =")
    end = text.index("\n", start)
    path = tmp_path / "window.toml"
    path.write_text(text[:start] + f'formula = "{formula}"' + text[end:])
    with pytest.raises(TaskFileError) as info:
        load_task(str(path))
    assert info.value.key == "formula" and words in str(info.value) and str(path) in str(info.value)
    assert main(["train", str(path), "--out", str(tmp_path / "o"), *SMALL]) == EXIT_BAD_INPUT
    one_line_error(capsys, "key 'formula'", words)
    assert not (tmp_path / "o").exists()  # before any run file is written


def test_windows_partly_past_the_trace_still_load(tmp_path):
    from pibb_tl.task import load_task

    text = (ROOT / "pibb_tl" / "tasks" / "case1.toml").read_text()
    start = text.index("formula =")
    end = text.index("\n", start)
    for formula in ("F[0.5,3] A & F B", "F[0,0.01] F[0.99,2] A", "(!A U[0,0.995] B)"):
        path = tmp_path / "ok.toml"
        path.write_text(text[:start] + f'formula = "{formula}"' + text[end:])
        assert load_task(str(path)).formula.timed


# --------------------------------------------------------------------- sweeps
@pytest.mark.parametrize("option, value, words", [
    ("--cpus", "0", "--cpus"), ("--cpus", "-1", "--cpus"), ("--seeds", "100000000", "100000"),
])
def test_sweep_options_are_bounded_before_ray(option, value, words, tmp_path, capsys, monkeypatch):
    CASES["sweep options"] += 1
    monkeypatch.setitem(sys.modules, "ray", None)  # an error must come before Ray is imported
    t0 = time.perf_counter()
    assert main(["sweep", "case1", option, value, "--out", str(tmp_path / "s"), "--quiet"]) == EXIT_BAD_INPUT
    err = one_line_error(capsys, words)
    assert "address" not in err and "Ray is not installed" not in err
    assert time.perf_counter() - t0 < 10.0


def test_the_library_sweep_checks_its_bounds_too(tmp_path):
    from pibb_tl.sweep import _sweep as sweep

    CASES["sweep options"] += 1
    with pytest.raises(sweep.SweepError, match="--cpus"):
        sweep.run_sweep([], tmp_path, num_cpus=0)
    with pytest.raises(sweep.SweepError, match="more than 100000"):
        sweep.plan(["case1", "case2-prefer-a"], 50_001)


def test_a_long_sweep_folder_name_fits_the_file_system(tmp_path):
    from pibb_tl.sweep import _sweep as sweep

    CASES["sweep options"] += 1
    values = ",".join(f"'{c * 300}'" for c in "ab")
    combos = sweep.plan(["case1"], 2, sets=[f"description={values}"])
    names = [c.folder for c in combos]
    assert len(set(names)) == 4 and all(len(n.encode()) <= 255 for n in names)
    for n in names:
        (tmp_path / n).mkdir()  # the file system takes it


def test_a_sweep_does_not_reuse_a_run_of_an_edited_task_file(tmp_path):
    from pibb_tl.sweep import _sweep as sweep

    CASES["sweep reuse"] += 1
    task_file = tmp_path / "mine.toml"
    text = (ROOT / "pibb_tl" / "tasks" / "case1.toml").read_text()
    task_file.write_text(text)
    (c,) = sweep.plan([str(task_file)], 1, sets=["pibb.max_updates=3", "pibb.restarts=1"])
    folder = tmp_path / "runs" / c.folder
    sweep.train_and_save(c.task, c.method, c.seed, folder)
    assert sweep.completed(c, folder) is not None
    # The same name, seed and settings, another task: a region moved.
    edited = text.replace("center = [0.25, 0.75]", "center = [0.26, 0.75]")
    assert edited != text
    task_file.write_text(edited)
    (d,) = sweep.plan([str(task_file)], 1, sets=["pibb.max_updates=3", "pibb.restarts=1"])
    assert d.folder == c.folder and d.task.name == c.task.name
    assert sweep.completed(d, folder) is None
    # and train, into the same folder, refuses it too: the two agree, comparing the identity train recorded
    assert main(["train", str(task_file), "--out", str(folder), *SMALL]) == EXIT_BAD_INPUT
    stored = json.loads((folder / "checkpoints" / "run.json").read_text())
    from pibb_tl.training import run_identity

    assert run_identity(stored["task"], stored["settings"])[1] == sweep.run_digest(c) != sweep.run_digest(d)


# ---------------------------------------------------------------- the rest
def test_out_of_space_during_training_names_the_file(tmp_path, capsys, file_size_limit):
    CASES["out of space"] += 1
    out = tmp_path / "run"
    file_size_limit(8192)  # run.json fits, a checkpoint does not
    try:
        code = main(["train", "case1", "--out", str(out), *SMALL])
    finally:
        file_size_limit(resource.RLIM_INFINITY)
    assert code == EXIT_BAD_INPUT
    one_line_error(capsys, "File too large", str(out / "checkpoints" / "restart-0.npz"))
    assert [p.name for p in out.rglob("*.tmp")] == []


def test_atomic_write_names_the_file_of_a_failed_write(tmp_path):
    from pibb_tl.files import atomic_write

    CASES["out of space"] += 1
    (tmp_path / "f").write_text("old")

    def full(fh):
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(OSError) as info:
        atomic_write(tmp_path / "f", full)
    assert info.value.filename == str(tmp_path / "f") and info.value.errno == errno.ENOSPC
    assert (tmp_path / "f").read_text() == "old" and sorted(p.name for p in tmp_path.iterdir()) == ["f"]


def test_a_complex_action_is_refused():
    import gymnasium as gym

    import pibb_tl.envs  # noqa: F401
    from pibb_tl.envs.base import ActionError

    CASES["complex action"] += 1
    env = gym.make("pibb_tl/PointDMP-v0", task="case1")
    try:
        env.reset(seed=0)
        n = env.unwrapped.n_params
        with pytest.raises(ActionError, match="complex"):
            env.unwrapped.check_action(np.full(n, 0.1 + 0.5j))
        with pytest.raises(ActionError, match="complex"):
            env.step(np.full(n, 0.1 + 0.0j))  # even with no imaginary part: the type is wrong
        env.step(np.zeros(n))  # the other side: a real action runs
    finally:
        env.close()


@pytest.mark.parametrize("command", ["eval", "export"])
def test_a_theta_of_another_task_is_refused(command, case1_run, tmp_path, capsys, no_simulation):
    CASES["theta of another task"] += 1
    task = "case2-prefer-a" if command == "eval" else "ur5e-reagent"
    extra = ["--out", str(tmp_path / "e")] if command == "export" else []
    assert main([command, task, "--theta", str(case1_run / "theta.npy"), *extra]) == EXIT_BAD_INPUT
    one_line_error(capsys, "trained on task 'case1'", repr(task))
