"""Sweeps (``pibb_tl.sweep``, ``pibb-tl sweep``): arguments, weights, and runs on a local Ray.

The argument and formula tests need no Ray. The run tests share one local Ray
(``num_cpus=2``; it takes seconds to start) and are skipped when the
``[sweep]`` extra is not installed.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from pibb_tl.sweep import RAY_MISSING, ray_map
from pibb_tl.sweep import _sweep as sweep
from pibb_tl.sweep._ray import _check_reachable
from pibb_tl.cli import EXIT_BAD_INPUT, EXIT_SATISFIED, main
from pibb_tl.logic.parser import parse
from pibb_tl.task import load_task
from pibb_tl.training import save_result, train

#: A small real budget: one restart per route, a few updates.
SMALL = ["pibb.max_updates=4", "pibb.restarts=1"]
SMALL_KW = {"max_updates": 4, "restarts": 1}


# ----------------------------------------------------------------------------- arguments (no Ray)

def test_parse_set_reads_toml_values_and_keeps_their_text():
    assert sweep.parse_set("pibb.lambda_init=0.01,0.05") == ("pibb.lambda_init", [("0.01", 0.01), ("0.05", 0.05)])
    key, values = sweep.parse_set("regions.A.center=[0.2, 0.7],[0.3,0.7]")
    assert key == "regions.A.center" and [v for _, v in values] == [[0.2, 0.7], [0.3, 0.7]]
    assert sweep.parse_set("cost.mode=satisfy,'margin'")[1] == [("satisfy", "satisfy"), ("'margin'", "margin")]
    assert sweep.parse_set("pibb.samples=20")[1] == [("20", 20)]  # an integer stays an integer


@pytest.mark.parametrize("text, fragment", [
    ("pibb.lambda_init", "expected KEY=VALUE"),
    ("=1", "expected KEY=VALUE"),
    ("pibb.samples=10,,20", "empty value"),
    ("pibb.seed=1", "use --seeds"),
])
def test_parse_set_errors(text, fragment):
    with pytest.raises(sweep.SweepError, match=fragment):
        sweep.parse_set(text)


@pytest.mark.parametrize("text, fragment", [
    ("A", "expected NAME=W1"), ("A=1,0", "positive"), ("A=-1", "positive"), ("A=inf", "positive"),
    ("A=x", "positive"), ("1A=2", "expected NAME=W1"), ("A=1e308", "between 1e-06 and 1e"),
])
def test_parse_weights_errors(text, fragment):
    with pytest.raises(sweep.SweepError, match=fragment):
        sweep.parse_weights(text)


def test_reweight_equals_the_formula_written_with_that_weight():
    base = parse("(F A @2 | F B @1) & F G & (!G U (A | B)) & G !O")
    new, changed = sweep.reweight(base, "A", 3.0)
    assert changed == 1
    oracle = parse("(F A @3 | F B @1) & F G & (!G U (A | B)) & G !O")
    assert new == oracle and str(new) == str(oracle)
    # and so evaluates like it; on the weighted disjunction itself the weight matters
    task = load_task("case2-prefer-a")
    Y = np.random.default_rng(0).uniform(-0.2, 1.2, size=(30, task.n_steps, 2))
    for f, g in ((new, oracle), (new.args[0], oracle.args[0])):
        assert np.array_equal(f.robustness(Y, regions=task.regions), g.robustness(Y, regions=task.regions))
    assert not np.allclose(base.args[0].robustness(Y, regions=task.regions),
                           new.args[0].robustness(Y, regions=task.regions))
    # nested and repeated weighted operators all change; unweighted ones are left alone
    nested, n = sweep.reweight(parse("G (A @1 & F B @2) & (F A @1 | F C @4) & (A | B)"), "A", 5.0)
    assert n == 2 and nested == parse("G (A @5 & F B @2) & (F A @5 | F C @4) & (A | B)")


def test_reweight_inside_time_bounded_operators():
    f = parse("G[0,0.5] (F[0.1,0.3] A @2 | F B @1) & (A U[0,1] (F A @1 | G B @1))")
    new, n = sweep.reweight(f, "A", 3.0)
    assert n == 2 and new == parse("G[0,0.5] (F[0.1,0.3] A @3 | F B @1) & (A U[0,1] (F A @3 | G B @1))")


def test_reweight_ambiguous_operand_is_an_error():
    with pytest.raises(sweep.SweepError, match="ambiguous"):
        sweep.reweight(parse("F A @1 | (A & B) @2"), "A", 3.0)


def test_plan_is_the_product_of_tasks_values_weights_and_seeds():
    combos = sweep.plan(["case2-prefer-a", "case2-prefer-b"], 2, sets=["pibb.lambda_init=0.01,0.05"],
                        weights=["A=1,3", "B=2"])
    assert len(combos) == 2 * 2 * 2 * 1 * 2
    assert len({c.folder for c in combos}) == len(combos)
    c = next(c for c in combos if c.task.name == "case2-prefer-b" and c.seed == 1 and c.weights[0] == ("A", "3"))
    assert c.task.pibb["lambda_init"] == float(dict(c.settings)["pibb.lambda_init"])
    assert c.task.formula == parse("(F A @3 | F B @2) & F G & (!G U (A | B)) & G !O")
    assert c.folder.startswith("case2-prefer-b_pibb.lambda_init=") and c.folder.endswith("_A@3_B@2-seed1")
    # Without variations a folder is named as `pibb-tl train` names it.
    assert [c.folder for c in sweep.plan(["case1"], 2)] == ["case1-seed0", "case1-seed1"]


def test_two_task_files_of_one_name_get_their_own_folders(tmp_path):
    from importlib import resources

    text = (resources.files("pibb_tl.tasks") / "case1.toml").read_text()
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    (tmp_path / "a" / "t.toml").write_text(text)
    (tmp_path / "b" / "t.toml").write_text(text.replace("radius = 0.10", "radius = 0.11", 1))
    folders = [c.folder for c in sweep.plan([tmp_path / "a" / "t.toml", tmp_path / "b" / "t.toml"], 1)]
    assert len(set(folders)) == 2 and all(f.startswith("case1-") and f.endswith("-seed0") for f in folders)


@pytest.mark.parametrize("kwargs, fragment", [
    ({"sets": ["pibb.lamda_init=0.1"]}, "key 'pibb.lamda_init': unknown key"),
    ({"sets": ["colour=red"]}, "key 'colour': unknown key"),
    ({"sets": ["regions.Z.radius=0.1"]}, "has no region 'Z'"),
    ({"sets": ["regions.A.radius=-1"]}, "regions.A"),
    ({"sets": ["start.x=1"]}, "'start' is not a table"),
    ({"sets": ["pibb.samples=5", "pibb.samples=6"]}, "given twice"),
    ({"weights": ["A=2"]}, "no weighted '&' or '|' operand that names A"),
    ({"method": "fast"}, "--method"),
    ({"tasks": ["case1", "case1"]}, "task case1 is given twice"),
    ({"seeds": 0}, "--seeds must be at least 1"),
])
def test_plan_rejects_bad_arguments_in_one_line(kwargs, fragment):
    kwargs = {"tasks": ["case1"], "seeds": 1, **kwargs}
    with pytest.raises(sweep.SweepError, match=fragment) as info:
        sweep.plan(kwargs.pop("tasks"), kwargs.pop("seeds"), **kwargs)
    assert len(str(info.value).splitlines()) == 1


def test_cli_bad_set_key_exits_2_in_one_line(capsys):
    assert main(["sweep", "case1", "--set", "pibb.lamda_init=0.1", "--out", "unused"]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pibb-tl sweep: error: --set pibb.lamda_init=0.1" in err[0]


def test_missing_ray_says_how_to_install(monkeypatch, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(sweep.SweepError, match=r"pip install 'pibb-tl\[sweep\]'"):
        sweep.run_sweep(sweep.plan(["case1"], 1, sets=SMALL), tmp_path, echo=None)
    assert main(["sweep", "case1", "--out", str(tmp_path)]) == EXIT_BAD_INPUT
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err == f"pibb-tl sweep: error: {RAY_MISSING}\n"


def test_an_address_where_nothing_listens_fails_in_seconds():
    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()  # nothing listens there now
    with pytest.raises(sweep.SweepError, match=f"--address 127.0.0.1:{port}: no Ray cluster answers there"):
        _check_reachable(f"127.0.0.1:{port}", "--address")
    _check_reachable("auto", "--address")  # left to Ray


def test_cpus_is_for_a_local_ray_only(monkeypatch, tmp_path):
    monkeypatch.setenv("RAY_ADDRESS", "10.0.0.1:6379")
    with pytest.raises(sweep.SweepError, match="--cpus is for a local Ray only"):
        sweep.run_sweep([], tmp_path, num_cpus=2, echo=None)


# ----------------------------------------------------------------------------- on a local Ray

try:
    import ray
except ImportError:  # CI without the [sweep] extra still runs everything above
    ray = None


@pytest.fixture(scope="module")
def local_ray():
    if ray is None:
        pytest.skip("the [sweep] extra (Ray) is not installed: pip install 'pibb-tl[sweep]'")
    # One Ray for the whole module: starting one costs seconds on a small machine.
    started = not ray.is_initialized()
    if started:
        # "local": never a `ray start` cluster that this machine may still list
        ray.init(address="local", num_cpus=2, include_dashboard=False, logging_level="warning")
    yield
    if started:
        ray.shutdown()


def _rows(out: Path) -> list[dict[str, str]]:
    with open(out / "results.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_sweep_runs_train_per_combination_and_resumes_only_the_missing(local_ray, tmp_path):
    combos = sweep.plan(["case1", "case2-prefer-a"], 2, sets=SMALL)
    records = sweep.run_sweep(combos, tmp_path, echo=None)
    assert [r.status for r in records] == ["ok"] * 4

    # Each folder is what `train` + `save_result` write for the same task, seed and settings.
    c = combos[1]
    reference = train(c.task, seed=c.seed, progress=False, **SMALL_KW)
    save_result(reference, tmp_path / "reference")
    folder = tmp_path / "runs" / c.folder
    assert np.array_equal(np.load(folder / "theta.npy"), reference.theta)
    stored = json.loads((folder / "result.json").read_text())
    expected = json.loads((tmp_path / "reference" / "result.json").read_text())
    for key in ("satisfied", "robustness", "route", "updates", "rollouts", "settings", "seed", "task"):
        assert stored[key] == expected[key], key
    for name in ("learning_curve.png", "trajectory.png", "checkpoints/run.json"):
        assert (folder / name).stat().st_size > 0, name

    # The table: one row per run with the run's own numbers, and a summary per task.
    rows = _rows(tmp_path)
    assert [(r["task"], r["seed"]) for r in rows] == [("case1", "0"), ("case1", "1"),
                                                      ("case2-prefer-a", "0"), ("case2-prefer-a", "1")]
    row = rows[1]
    assert (row["satisfied"], row["updates"], row["rollouts"]) == (
        str(expected["satisfied"]), str(expected["updates"]), str(expected["rollouts"]))
    assert row["route"] == "-".join(expected["route"])
    with open(tmp_path / "summary.csv", newline="") as f:
        summary = {r["group"]: r for r in csv.DictReader(f)}
    assert int(summary["all"]["runs"]) == 4
    assert int(summary["case1 pibb.max_updates=4 pibb.restarts=1"]["satisfied"]) == sum(
        r["satisfied"] == "True" for r in rows[:2])
    md = (tmp_path / "results.md").read_text()
    assert "| case1 | pibb.max_updates=4 pibb.restarts=1 | - | 1 | ok |" in md
    for name in ("satisfied.png", "rollouts.png"):
        assert (tmp_path / name).stat().st_size > 0

    # An interrupted sweep: one run killed while plotting (no trajectory.png), one never started.
    (tmp_path / "runs" / combos[0].folder / "trajectory.png").unlink()
    partial = tmp_path / "runs" / combos[3].folder
    for p in sorted(partial.rglob("*"), reverse=True):
        p.unlink() if p.is_file() else p.rmdir()
    partial.rmdir()
    kept = {c.folder: (tmp_path / "runs" / c.folder / "result.json").stat().st_mtime_ns for c in combos
            if c.folder != partial.name}
    again = sweep.run_sweep(combos, tmp_path, echo=None)
    assert [r.status for r in again] == ["ok", "reused", "reused", "ok"]
    for c, r in zip(combos, again):
        mtime = (tmp_path / "runs" / c.folder / "result.json").stat().st_mtime_ns
        assert (mtime == kept.get(c.folder)) == (r.status == "reused"), c.folder
    # The rerun of a run that had finished training resumes from its checkpoints: same result.
    assert np.array_equal(np.load(tmp_path / "runs" / combos[0].folder / "theta.npy"),
                          train(combos[0].task, seed=0, progress=False, **SMALL_KW).theta)
    assert [r["status"] for r in _rows(tmp_path)] == ["ok", "reused", "reused", "ok"]
    # A third time nothing is left to run.
    assert {r.status for r in sweep.run_sweep(combos, tmp_path, echo=None)} == {"reused"}


def test_failed_runs_are_reported_and_do_not_stop_the_sweep(local_ray, tmp_path, capsys):
    # Two ways a run fails: its training raises, or its worker process dies.
    def flaky(task, method, seed, folder):
        if seed == 1:
            raise RuntimeError("injected failure of seed 1")
        if seed == 2:
            os._exit(3)
        sweep.train_and_save(task, method, seed, folder)

    combos = sweep.plan(["case2-prefer-a"], 4, sets=SMALL)
    records = sweep.run_sweep(combos, tmp_path, runner=flaky)
    assert [r.status for r in records] == ["ok", "failed", "failed", "ok"]
    assert records[1].error == "RuntimeError: injected failure of seed 1"
    assert records[2].error.startswith("Ray: ") and len(records[2].error.splitlines()) == 1
    out = capsys.readouterr().out
    assert "case2-prefer-a pibb.max_updates=4 pibb.restarts=1 seed 1: FAILED: RuntimeError: injected" in out
    rows = _rows(tmp_path)
    assert [r["status"] for r in rows] == ["ok", "failed", "failed", "ok"]
    assert rows[1]["error"] == "RuntimeError: injected failure of seed 1" and rows[0]["error"] == ""
    assert "Traceback" in (tmp_path / "runs" / combos[1].folder / "error.txt").read_text()
    assert "| failed | - |" in (tmp_path / "results.md").read_text()
    with open(tmp_path / "summary.csv", newline="") as f:
        group = next(csv.DictReader(f))
    assert (group["runs"], group["failed"]) == ("4", "2")
    # A failed run is not finished: the next sweep runs exactly those again.
    again = sweep.run_sweep(combos, tmp_path, echo=None)
    assert [r.status for r in again] == ["reused", "ok", "ok", "reused"]
    assert not (tmp_path / "runs" / combos[1].folder / "error.txt").exists()


def test_cli_sweep_exit_codes(local_ray, tmp_path, capsys):
    args = ["sweep", "case1", "--seeds", "1", "--set", "pibb.max_updates=2", "--set", "pibb.restarts=1",
            "--out", str(tmp_path)]
    assert main(args) == EXIT_SATISFIED  # finished, whether satisfied or not
    out = capsys.readouterr().out
    assert "sweep: 1 runs, 0 already finished" in out and "case1 pibb.max_updates=2 pibb.restarts=1 seed 0:" in out
    assert main(args + ["--quiet"]) == EXIT_SATISFIED
    assert capsys.readouterr().out == ""
    assert (tmp_path / "runs" / "case1_pibb.max_updates=2_pibb.restarts=1-seed0" / "result.json").is_file()


def test_a_run_on_another_node_ships_the_same_folder_back(local_ray, tmp_path):
    # A worker on another node has no access to the driver's disk: its files come back as bytes.
    c = sweep.plan(["case2-prefer-a"], [3], sets=SMALL)[0]
    job = {"task": c.task.to_dict(), "source": c.task.source, "method": c.method, "seed": c.seed,
           "driver_node": "another-node", "folder": str(tmp_path / "never-written")}
    reply = sweep.execute_job(job)
    assert reply["ok"] and not (tmp_path / "never-written").exists()
    assert {"result.json", "theta.npy", "learning_curve.png", "trajectory.png"} <= set(reply["files"])
    sweep.write_shipped(tmp_path / "shipped", reply["files"])
    assert sweep.completed(c, tmp_path / "shipped") == reply["summary"]
    local = train(c.task, seed=3, progress=False, **SMALL_KW)
    assert np.array_equal(np.load(tmp_path / "shipped" / "theta.npy"), local.theta)


def test_ray_map_keeps_the_order_of_the_calls(local_ray):
    assert ray_map([lambda k=k: k * k for k in range(5)]) == [0, 1, 4, 9, 16]


def test_reproduction_on_ray_equals_the_one_by_one_run(local_ray):
    from pibb_tl.reproduction import run_experiments

    here = run_experiments([0], max_updates=3, progress=False)
    on_ray = run_experiments([0], max_updates=3, progress=False, map_fn=ray_map)
    assert [(r.experiment, r.optimizer) for r in on_ray] == [(r.experiment, r.optimizer) for r in here]
    for a, b in zip(here, on_ray):
        assert (a.satisfied, a.robustness, a.route, a.updates, a.rollouts, a.curve) == (
            b.satisfied, b.robustness, b.route, b.updates, b.rollouts, b.curve), a.experiment
        assert np.array_equal(a.trajectory, b.trajectory)


@pytest.mark.slow
def test_killed_sweep_command_finishes_only_the_missing_runs(tmp_path):
    if ray is None:
        pytest.skip("the [sweep] extra (Ray) is not installed")
    """The real thing: `pibb-tl sweep` killed (SIGKILL) after two runs, then run again."""
    cmd = [sys.executable, "-m", "pibb_tl.cli", "sweep", "case1", "case2-prefer-a", "--seeds", "3",
           "--cpus", "2", "--out", str(tmp_path)]
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}  # a local Ray of its own
    with open(tmp_path / "first.log", "w") as log:
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env)
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and (tmp_path / "first.log").read_text().count("\n[") < 1:
            time.sleep(0.2)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    time.sleep(5)  # the killed sweep's workers end with their driver
    combos = sweep.plan(["case1", "case2-prefer-a"], 3)
    finished = {c.folder for c in combos if sweep.completed(c, tmp_path / "runs" / c.folder) is not None}
    assert 1 <= len(finished) < len(combos)
    second = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=600)
    assert second.returncode == EXIT_SATISFIED, second.stderr
    assert f"{len(finished)} already finished" in second.stdout
    statuses = {r["folder"].removeprefix("runs/"): r["status"] for r in _rows(tmp_path)}
    assert {f for f, s in statuses.items() if s == "reused"} == finished
    assert {s for f, s in statuses.items() if f not in finished} == {"ok"}
