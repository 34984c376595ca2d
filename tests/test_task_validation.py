"""Validation at the door: every bad task file is a one-line TaskFileError naming the file and the key.

Table-driven: each case is a crafted file (a small edit of a good task file,
or bytes that are no task file at all) and the key the error must name
(``None``: the file as a whole). Every case is loaded through
:func:`pibb_tl.load_task`; a sample of every class also goes through the CLI,
which must exit 2 with that one line on stderr. A second part checks the
other side of each limit: what the loader accepts at its bounds builds, runs
and costs finite numbers, so nothing accepted fails later.
"""

from __future__ import annotations

import dataclasses
import os
import re
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from pibb_tl.task import _checks as checks
from pibb_tl import validate as _validate
from pibb_tl.cli import main
from pibb_tl.dmp import DMP, MAX_GAIN
from pibb_tl.task import Task, TaskFileError, load_task

POINT = """\
name = "mini"
dimension = 2
start = [0.0, 0.0]
goal = [1.0, 1.0]
duration = 1.0
dt = 0.01
formula = "F A & G !O"

[regions.A]
shape = "sphere"
center = [0.25, 0.75]
radius = 0.1

[obstacles.O]
shape = "sphere"
center = [0.5, 0.5]
radius = 0.1
"""

UR5E = """\
name = "arm"
dimension = 2
robot = "ur5e"
plane_height = 0.25
start = [0.60, 0.35]
goal = [0.30, -0.35]
duration = 4.0
dt = 0.02
formula = "F A & G !O"

[regions.A]
shape = "sphere"
center = [0.5879, -0.0591]
radius = 0.07

[obstacles.O]
shape = "sphere"
center = [0.45, 0.0]
radius = 0.06
"""


def edit(text: str, section: str, key: str, value: str | None) -> str:
    """``text`` with ``key = value`` set in ``[section]`` ("" = top level), or the key removed (None)."""
    lines = text.splitlines()
    start = 0 if not section else next((i + 1 for i, line in enumerate(lines) if line == f"[{section}]"), None)
    if start is None:
        lines += ["", f"[{section}]"]
        start = len(lines)
    end = next((i for i in range(start, len(lines)) if lines[i].startswith("[")), len(lines))
    for i in range(start, end):
        if re.match(rf"{re.escape(key)}\s*=", lines[i]):
            if value is None:
                del lines[i]
            else:
                lines[i] = f"{key} = {value}"
            break
    else:
        lines.insert(start, f"{key} = {value}")
    return "\n".join(lines) + "\n"


def edits(text: str, *changes: tuple[str, str, str | None]) -> str:
    for change in changes:
        text = edit(text, *change)
    return text


def rename_region(text: str, old: str, new: str, formula: str) -> str:
    return edit(text.replace(f"[regions.{old}]", f"[regions.{new}]"), "", "formula", formula)


# (case id, file content: str is UTF-8 text, bytes are written as they are, the key the error names)
_BYTES = np.random.default_rng(13).integers(0, 256, 4096, dtype=np.uint8).tobytes()
CASES: list[tuple[str, str | bytes, str | None]] = [
    # -- values the loader used to accept and that crashed later (issue 13)
    ("coordinate z in a 2-D task", edit(POINT, "", "formula", '"F A & G (z > 0)"'), "formula"),
    ("dimension 2.0", edit(POINT, "", "dimension", "2.0"), "dimension"),
    ("dimension true", edit(POINT, "", "dimension", "true"), "dimension"),
    ("amplitude with g-y0", edits(POINT, ("dmp", "scaling", '"g-y0"'), ("dmp", "amplitude", "[1.0, 1.0]")),
     "dmp.amplitude"),
    ("amplitude with the default scaling", edit(POINT, "dmp", "amplitude", "[1.0, 1.0]"), "dmp.amplitude"),
    ("k1 1e13", edit(POINT, "smoothing", "k1", "1e13"), "smoothing.k1"),
    ("k2 inf", edit(POINT, "smoothing", "k2", "inf"), "smoothing.k2"),
    ("alpha_z 1e300", edit(POINT, "dmp", "alpha_z", "1e300"), "dmp.alpha_z"),
    ("beta_z 1e300", edit(POINT, "dmp", "beta_z", "1e300"), "dmp.beta_z"),
    ("lambda_max < lambda_min", edits(POINT, ("pibb", "lambda_min", "0.1"), ("pibb", "lambda_max", "0.01")),
     "pibb.lambda_max"),
    ("lambda_max without lambda_min", edit(POINT, "pibb", "lambda_max", "0.01"), "pibb.lambda_max"),
    ("dt 0.01000000005", edit(POINT, "", "dt", "0.01000000005"), "dt"),
    ("samples 20.0", edit(POINT, "pibb", "samples", "20.0"), "pibb.samples"),
    ("basis 10.0", edit(POINT, "dmp", "basis", "10.0"), "dmp.basis"),
    ("seed -1", edit(POINT, "pibb", "seed", "-1"), "pibb.seed"),
    # -- sizes
    ("duration 1e6", edit(POINT, "", "duration", "1e6"), "duration"),
    ("duration 1e4", edit(POINT, "", "duration", "1e4"), "duration"),
    ("basis 1e8", edit(POINT, "dmp", "basis", "100000000"), "dmp.basis"),
    ("samples 1e6", edit(POINT, "pibb", "samples", "1000000"), "pibb.samples"),
    ("memory: nested until over 2001 steps", edits(POINT, ("", "duration", "20.0"),
                                                    ("", "formula", '"F (A U O) & G !O"')), "duration"),
    ("memory: 10000 samples of 10001 steps", edits(POINT, ("", "duration", "100.0"),
                                                    ("pibb", "samples", "10000")), "pibb.samples"),
    ("too many regions", POINT + "".join(
        f'\n[obstacles.W{i}]\nshape = "sphere"\ncenter = [{i}.0, 9.0]\nradius = 0.1\n' for i in range(300)),
     "obstacles"),
    # -- numbers that would overflow
    ("goal 1e300", edit(POINT, "", "goal", "[1e300, 1e300]"), "goal"),
    ("region radius 1e4", edit(POINT, "regions.A", "radius", "1e4"), "regions.A.radius"),
    ("region centre 1e300", edit(POINT, "regions.A", "center", "[1e300, 0.0]"), "regions.A.center"),
    ("negative radius", edit(POINT, "regions.A", "radius", "-1.0"), "regions.A.radius"),
    ("path_length 1e308", edit(POINT, "cost", "path_length", "1e308"), "cost.path_length"),
    ("margin 1e300", edit(POINT, "cost", "margin", "1e300"), "cost.margin"),
    ("goal weight -1", edit(POINT, "cost", "goal", "-1.0"), "cost.goal"),
    ("lambda_init 1e300", edit(POINT, "pibb", "lambda_init", "1e300"), "pibb.lambda_init"),
    # -- names
    ("name of 5000 characters", edit(POINT, "", "name", '"' + "n" * 5000 + '"'), "name"),
    ("name with a newline", edit(POINT, "", "name", '"two\\nlines"'), "name"),
    ("region named U", rename_region(POINT, "A", "U", '"F U & G !O"'), "regions.U"),
    ("region named T", rename_region(POINT, "A", "T", '"G !O"'), "regions.T"),
    ("region named true", rename_region(POINT, "A", "true", '"G !O"'), "regions.true"),
    ("region named x", rename_region(POINT, "A", "x", '"G !O"'), "regions.x"),
    ("region named dist", rename_region(POINT, "A", "dist", '"G !O"'), "regions.dist"),
    ("region named not", rename_region(POINT, "A", "not", '"G !O"'), "regions.not"),
    ("non-ASCII region name", rename_region(POINT, "A", '"Aé"', '"G !O"'), "regions.Aé"),
    ("region name of 65 characters", rename_region(POINT, "A", "A" * 65, '"G !O"'), "regions." + "A" * 65),
    # -- the UR5e
    ("UR5e plane_height 0", edit(UR5E, "", "plane_height", "0.0"), "plane_height"),
    ("UR5e plane_height -0.1", edit(UR5E, "", "plane_height", "-0.1"), "plane_height"),
    ("UR5e dt 0.0125 (physics step 0.002)", edit(UR5E, "", "dt", "0.0125"), "dt"),
    ("UR5e dt 0.003", edits(UR5E, ("", "duration", "3.0"), ("", "dt", "0.003")), "dt"),
    ("UR5e start [5, 5]", edit(UR5E, "", "start", "[5.0, 5.0]"), "start"),
    ("UR5e start at the base", edit(UR5E, "", "start", "[0.0, 0.0]"), "start"),
    ("UR5e goal [5, -5]", edit(UR5E, "", "goal", "[5.0, -5.0]"), "goal"),
    ("UR5e region out of reach", edit(UR5E, "regions.A", "center", "[1.5, 0.0]"), "regions.A.center"),
    ("UR5e 3 m plane", edit(UR5E, "", "plane_height", "3.0"), "plane_height"),
    # -- files that are no task file
    ("random bytes", _BYTES, None),
    ("an ELF binary", b"\x7fELF\x02\x01\x01\x00" + bytes(8) + _BYTES[:512], None),
    ("Latin-1 text", edit(POINT, "", "description", '"caf\xe9"').encode("latin-1"), None),
    ("TOML array nested 100k deep", "x = " + "[" * 100_000 + "]" * 100_000 + "\n", None),
    ("inline tables nested 10k deep", "x = " + "{a = " * 10_000 + "1" + "}" * 10_000 + "\n", None),
    ("larger than 1 MiB", POINT + "# " + "x" * (1 << 20) + "\n", None),
    ("not TOML", "name = \n", None),
    ("empty file", "", "name"),
]


def _write(folder: Path, index: int, content: str | bytes) -> Path:
    path = folder / f"case{index:02d}.toml"
    path.write_bytes(content if isinstance(content, bytes) else content.encode("utf-8"))
    return path


def _check_message(exc: TaskFileError, path: Path, key: str | None) -> None:
    message = str(exc)
    assert exc.key == key, message
    where = f"{path}: key '{key}'" if key is not None else f"{path}: "
    assert message.startswith(where), message
    assert "\n" not in message or key == "formula", message  # one line (a formula error adds its caret)
    assert len(message) < 600, message


def test_every_bad_file_is_a_one_line_error_naming_file_and_key(tmp_path, capsys):
    assert load_task(_write(tmp_path, 99, POINT)).name == "mini"  # the base files are good
    assert load_task(_write(tmp_path, 98, UR5E)).name == "arm"
    for i, (case, content, key) in enumerate(CASES):
        path = _write(tmp_path, i, content)
        with pytest.raises(TaskFileError) as info:
            load_task(path)
        _check_message(info.value, path, key)
    with capsys.disabled():
        print(f"\n[bad task files] {len(CASES)} crafted files tried, each refused at load with its key")


# One or two of every class: values, sizes, overflow, names, the UR5e, unreadable files.
CLI_SAMPLE = ["coordinate z in a 2-D task", "dimension 2.0", "amplitude with g-y0", "k1 1e13", "alpha_z 1e300",
              "dt 0.01000000005", "duration 1e6", "basis 1e8", "goal 1e300", "name of 5000 characters",
              "region named U", "UR5e plane_height 0", "UR5e dt 0.0125 (physics step 0.002)", "UR5e start [5, 5]",
              "random bytes", "an ELF binary", "Latin-1 text", "TOML array nested 100k deep"]


@pytest.mark.parametrize("case", CLI_SAMPLE)
def test_the_cli_exits_2_with_the_same_line(case, tmp_path, capsys):
    index = [c[0] for c in CASES].index(case)
    _, content, key = CASES[index]
    path = _write(tmp_path, index, content)
    rc = main(["eval", str(path), "--theta", str(tmp_path / "theta.npy")])
    err = capsys.readouterr().err
    assert rc == 2, (case, err)
    assert "Traceback" not in err
    where = f"{path}: key '{key}'" if key is not None else f"{path}: "
    assert where in err, (case, err)
    if key != "formula":
        assert len(err.strip().splitlines()) == 1, err


def test_unreadable_files(tmp_path):
    missing = "t" * 5000
    with pytest.raises(TaskFileError) as info:
        load_task(missing)  # a name the system refuses: too long for a file name
    assert "\n" not in str(info.value) and len(str(info.value)) < 300
    with pytest.raises(TaskFileError, match="not a regular file"):
        load_task(tmp_path)
    if Path("/proc/self/mem").exists():  # a regular file that even root cannot read from offset 0
        with pytest.raises(TaskFileError, match="cannot read the task file"):
            load_task("/proc/self/mem")


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0, reason="root reads files without permission")
def test_a_file_without_read_permission(tmp_path):
    path = _write(tmp_path, 0, POINT)
    path.chmod(0)
    try:
        with pytest.raises(TaskFileError, match="cannot read the task file: Permission denied"):
            load_task(path)
    finally:
        path.chmod(0o600)


# ----------------------------------------------------------------------------- one rule for duration / dt
@pytest.mark.parametrize("eps", [0.0, 1e-13, 1e-11, 5e-10, 2e-9, 5e-9, 1e-7, 1e-3])
def test_loader_and_dmp_share_the_duration_dt_rule(eps):
    dt = 0.01 * (1.0 + eps)
    try:
        DMP([0.0, 0.0], [1.0, 1.0], duration=1.0, dt=dt)
        dmp_accepts = True
    except ValueError:
        dmp_accepts = False
    try:
        Task.from_dict({**_base_dict(), "dt": dt})
        loader_accepts = True
    except TaskFileError as exc:
        assert exc.key == "dt"
        loader_accepts = False
    assert loader_accepts == dmp_accepts == (eps <= _validate.STEP_RTOL)


def test_decimal_periods_pass_the_rule():
    for total, step, n in [(0.3, 0.1, 3), (4.0, 0.02, 200), (1.0, 0.01, 100), (0.7, 0.1, 7), (0.02, 0.002, 10)]:
        assert _validate.steps(total, step) == n


# ----------------------------------------------------------------------------- the other side of each bound
def _base_dict() -> dict:
    return load_task("case1").to_dict()


def test_what_the_loader_accepts_at_its_bounds_runs_with_finite_costs():
    import gymnasium as gym

    import pibb_tl  # noqa: F401 - registers the environments

    data = _base_dict()
    far = checks.MAX_LENGTH
    data.update(start=[-far, -far], goal=[far, far])
    data["regions"]["A"].update(center=[far, -far], radius=far)
    data["dmp"].update(alpha_z=MAX_GAIN, beta_z=MAX_GAIN, basis=50)
    data["smoothing"] = {"k1": 1e12, "k2": 1e12}
    data["cost"] = {"margin": far, "path_length": checks.MAX_WEIGHT, "goal": checks.MAX_WEIGHT}
    data["pibb"] = {"lambda_init": checks.MAX_WEIGHT, "lambda_min": 1e-9, "lambda_max": checks.MAX_WEIGHT}
    for scaling in ("length", "g-y0", "none"):
        data["dmp"]["scaling"] = scaling
        task = Task.from_dict(data)
        env = gym.make("pibb_tl/PointDMP-v0", task=task).unwrapped
        env.reset(seed=0)
        thetas = np.random.default_rng(0).uniform(-1, 1, (8, task.n_params)) * env.theta_max
        thetas[0] = env.theta_max  # the corner of the action space
        for theta in thetas:
            _, reward, _, _, info = env.step(theta)
            assert np.isfinite(reward) and np.isfinite(info["robustness"]), (scaling, info["cost"])


def test_a_trajectory_at_the_sample_limit_builds():
    data = _base_dict()
    data.update(duration=(checks.MAX_STEPS - 1) * 0.01)
    task = Task.from_dict(data)
    assert task.n_steps == checks.MAX_STEPS
    with pytest.raises(TaskFileError, match=f"limit {checks.MAX_STEPS}"):
        Task.from_dict({**data, "duration": checks.MAX_STEPS * 0.01})


def test_names_the_loader_accepts_read_as_their_region():
    for name in ("A", "G", "F", "O1", "_x", "goal_rack", "Tb"):
        assert checks.referenceable(name), name
    for name in ("U", "T", "R", "D", "true", "false", "x", "y", "z", "dist", "not", "and", "or"):
        assert not checks.referenceable(name), name


def test_memory_estimate_bounds_the_measured_peak():
    """The estimate is at least the memory one update's DMP and smoothed robustness allocate (tracemalloc)."""
    cases = [("(A T B) & (!B U A) & G (!O1 & !O2)", 400), ("F (A U B) & G !O1", 300), ("G (F A) & G !O2", 600)]
    for formula, T in cases:
        data = {**_base_dict(), "formula": formula, "duration": (T - 1) * 0.01}
        data["pibb"] = {"samples": 20}
        task = Task.from_dict(data)
        estimate, _ = checks.memory_estimate(task.n_steps, 2, task.n_basis, 20, task.formula)
        theta = np.random.default_rng(1).normal(size=(20, task.n_params))
        tracemalloc.start()
        try:
            dmp = dataclasses.replace(task).dmp  # a fresh DMP, built while traced
            task.robustness(dmp.positions(theta), smooth=True)
            _, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
        assert peak <= estimate, (formula, peak, estimate)
        assert estimate <= 20 * peak, (formula, peak, estimate)  # and not wildly above it


# ----------------------------------------------------------------------------- the environments' constructors
def test_huge_actions_are_rejected_not_executed():
    import gymnasium as gym

    import pibb_tl  # noqa: F401
    from pibb_tl.envs.base import ActionError

    env = gym.make("pibb_tl/PointDMP-v0", task="case1").unwrapped
    env.reset(seed=0)
    theta = np.zeros(env.n_params)
    theta[3] = 1e300
    with pytest.raises(ActionError, match=r"entry 3 is 1e\+300, outside the action space \[-1000, 1000\]"):
        env.step(theta)
    theta[3] = env.theta_max  # the bound itself is inside
    _, reward, _, _, _ = env.step(theta)
    assert np.isfinite(reward)
    with pytest.raises(ActionError, match="outside the action space"):
        env.step_batch(np.stack([np.zeros(env.n_params), theta * 2]))


@pytest.mark.parametrize("kwargs, name", [
    ({"width": 0}, "width"), ({"height": -4}, "height"), ({"width": 10.5}, "width"),
    ({"width": 100_000}, "width"), ({"theta_max": 1e300}, "theta_max"), ({"theta_max": 0.0}, "theta_max"),
    ({"render_fps": 0}, "render_fps"), ({"margin": -1.0}, "margin"),
])
def test_point_env_constructor_rejects(kwargs, name):
    from pibb_tl.envs.point_dmp import PointDMPEnv

    with pytest.raises(_validate.InvalidValue) as info:
        PointDMPEnv("case1", **kwargs)
    assert info.value.name == name


@pytest.mark.parametrize("change, key", [({"plane_height": -1.0}, "plane_height"), ({"dt": 0.0125, "duration": 4.0},
                                                                                      "dt"),
                                         ({"start": np.array([5.0, 5.0])}, "start")])
def test_ur5e_env_checks_a_task_built_without_the_loader(change, key):
    from pibb_tl.envs.ur5e_dmp import UR5eDMPEnv

    task = dataclasses.replace(load_task("ur5e-reagent"), **change)
    with pytest.raises(TaskFileError) as info:
        UR5eDMPEnv(task)
    assert info.value.key == key


def test_a_time_window_in_a_task_with_objects_is_refused(tmp_path):
    """The primitives stop the path's clock, so a window there would not be in the motion's seconds."""
    from importlib import resources

    from pibb_tl.envs.ur5e_dmp import UR5eDMPEnv

    reagent = resources.files("pibb_tl.tasks").joinpath("ur5e-reagent.toml").read_text()
    timed = reagent.replace('& F G &', '& F[0,3] G &')
    assert timed != reagent
    path = tmp_path / "reagent-timed.toml"
    path.write_text(timed)
    with pytest.raises(TaskFileError) as info:
        load_task(path)
    assert info.value.key == "formula" and checks.ERR_WINDOW_WITH_OBJECTS in str(info.value)
    # the same window without objects (the arm alone: no primitive, the clock never stops) loads
    (tmp_path / "arm-timed.toml").write_text(edit(UR5E, "", "formula", '"F[0,3] A & G !O"'))
    assert load_task(tmp_path / "arm-timed.toml").formula.timed
    # and the environment refuses a Task built without the loader
    task = dataclasses.replace(load_task("ur5e-reagent"), formula_text="(F A @1 | F B @2) & F[0,3] G & G !O")
    with pytest.raises(TaskFileError) as info:
        UR5eDMPEnv(task)
    assert info.value.key == "formula"
