"""The sweeps' Ray options: retries, CPUs and physics threads per run, the job's runtime_env.

Oracle: Ray itself (a local Ray in a fresh process: the task's own
environment variables and the options of the remote function).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from pibb_tl.sweep import _sweep as sweep
from pibb_tl.sweep import SweepError
from pibb_tl.sweep import check_cpus_per_run, remote_function, run_threads, runtime_env_of
from pibb_tl.cli import main

ray = pytest.importorskip("ray", reason="the [sweep] extra (Ray) is not installed")


def test_a_run_keeps_rays_retries_of_system_failures_and_retries_no_exception() -> None:
    options = remote_function(lambda: None, 2.0)._default_options
    assert options == {"num_cpus": 2.0, "retry_exceptions": False}  # max_retries: Ray's default (3)
    assert [run_threads(c) for c in (0.25, 1, 1.5, 2, 8)] == [1, 1, 1, 2, 8]


def test_bad_cpus_per_run_and_runtime_env_are_one_line(tmp_path, capsys) -> None:
    for bad in (0, -1.0, float("inf"), "x", True):
        with pytest.raises(SweepError, match="positive number of CPUs"):
            check_cpus_per_run(bad, None, None)
    with pytest.raises(SweepError, match="more than the 2 CPUs of the local Ray"):
        check_cpus_per_run(3, None, 2)
    assert check_cpus_per_run(64, "ray://head:10001", None) == 64.0  # a cluster's CPUs are its own
    assert runtime_env_of({"env_vars": {"A": "1"}}) == {"env_vars": {"A": "1"}}
    path = tmp_path / "env.json"
    path.write_text('{"py_modules": ["dist/pibb_tl-0.1.0-py3-none-any.whl"]}')
    assert runtime_env_of(str(path)) == {"py_modules": ["dist/pibb_tl-0.1.0-py3-none-any.whl"]}
    for bad, fragment in (("{x", "not JSON"), ("[1]", "is a JSON object"), (str(tmp_path / "no.json"), "readable")):
        with pytest.raises(SweepError, match=fragment):
            runtime_env_of(bad)
    for args, fragment in ((["--cpus-per-run", "0"], "--cpus-per-run must be"),
                           (["--runtime-env", "{x"], "--runtime-env: not JSON")):
        assert main(["sweep", "case1", "--out", str(tmp_path / "out"), *args]) == 2
        err = capsys.readouterr().err
        assert fragment in err and err.count("\n") == 1


def test_run_sweep_gives_the_runtime_env_to_ray_init(monkeypatch, tmp_path) -> None:
    seen = {}

    def connect(address, num_cpus, runtime_env=None):
        seen.update(address=address, runtime_env=runtime_env)
        raise RuntimeError("stop here")

    monkeypatch.setattr(sweep, "connect", connect)
    combos = sweep.plan(["case1"], 1)
    with pytest.raises(RuntimeError, match="stop here"):
        sweep.run_sweep(combos, tmp_path, runtime_env='{"env_vars": {"A": "1"}}', echo=None)
    assert seen["runtime_env"] == {"env_vars": {"A": "1"}}


_PROBE = """
import json, os
from pibb_tl.sweep import ray_map
from pibb_tl.envs.ur5e_dmp import physics_threads

def probe():
    return [os.environ.get("PIBB_TL_PROBE"), os.environ.get("PIBB_TL_NTHREAD"), physics_threads()]

print(json.dumps(ray_map([probe, probe], num_cpus=2, cpus_per_call=2,
                         runtime_env={"env_vars": {"PIBB_TL_PROBE": "from the runtime_env"}})))
"""


def test_each_run_gets_the_runtime_env_and_as_many_physics_threads_as_cpus() -> None:
    """A local Ray of its own (a fresh process): the task sees the job's env_vars and its CPUs as threads."""
    env = {k: v for k, v in os.environ.items() if k not in ("RAY_ADDRESS", "PIBB_TL_NTHREAD")}
    out = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=300, env=env)
    assert out.returncode == 0, out.stderr[-3000:]
    assert json.loads(out.stdout.strip().splitlines()[-1]) == [["from the runtime_env", "2", 2]] * 2
