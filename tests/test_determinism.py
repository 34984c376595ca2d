"""Same inputs, same bits: UR5e episodes in any batch, any order, any process, in each fidelity (issue 19).

The oracle is the episode run alone, in a fresh environment. Before the fix a
batch of samples drawn round a learned reagent result (episodes that grasp,
carry and place a bottle) differed from the same samples in another order by
up to 3e-4 in cost: ``mujoco.rollout`` reused each thread's ``MjData``, whose
solver warm start and sleeping bodies are not part of the full physics state.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import pibb_tl.envs  # noqa: F401 - registers the environments
from pibb_tl.envs.ur5e_dmp import FIDELITIES, UR5eDMPEnv

LEARNED = Path(__file__).parent / "data" / "ur5e-reagent-learned-theta.npy"
TASK = "ur5e-reagent"


def _samples(n: int, seed: int) -> np.ndarray:
    """PI^BB-like samples round the learned reagent mean: most grasp and place, some knock or drop."""
    theta = np.load(LEARNED)
    return theta + np.random.default_rng(seed).normal(0.0, 0.11, (n, theta.size))


def _digest(rewards: np.ndarray, infos: list[dict]) -> str:
    h = hashlib.sha256(np.ascontiguousarray(rewards).tobytes())
    for info in infos:
        for key in ("trajectory", "joint_positions", "tracking_errors"):  # the plan tracks nothing
            h.update(np.ascontiguousarray(info.get(key, np.empty(0))).tobytes())
    return h.hexdigest()


@pytest.fixture(scope="module")
def env() -> UR5eDMPEnv:
    e = UR5eDMPEnv(task=TASK)
    yield e
    e.close()


@pytest.fixture(scope="module", params=FIDELITIES)
def any_env(request) -> UR5eDMPEnv:
    e = UR5eDMPEnv(task=TASK, fidelity=request.param)
    yield e
    e.close()


def test_a_batch_equals_its_episodes_alone_in_any_composition(any_env: UR5eDMPEnv) -> None:
    env = any_env
    thetas = _samples(10, 0)
    alone = []
    for theta in thetas:
        env.reset(seed=0)
        alone.append(env.step(theta)[1])
    alone = np.array(alone)
    assert len(np.unique(alone)) == len(alone)  # the samples really differ
    rng = np.random.default_rng(1)
    for order in (np.arange(10), np.arange(10)[::-1], rng.permutation(10), rng.permutation(10)[:4]):
        env.reset(seed=0)
        rewards, _ = env.step_batch(thetas[order])
        np.testing.assert_array_equal(rewards, alone[order])
    # mixed with other episodes, and after them
    env.reset(seed=0)
    mixed = np.concatenate([_samples(5, 7), thetas[:3]])
    rewards, _ = env.step_batch(mixed)
    np.testing.assert_array_equal(rewards[5:], alone[:3])


@pytest.mark.parametrize("nthread", [1, 2, 3])
def test_the_thread_count_does_not_change_an_episode(env: UR5eDMPEnv, nthread: int) -> None:
    thetas = _samples(6, 2)
    env.reset(seed=0)
    paths = [env._schedule(env.task.dmp.positions(t)) for t in thetas]
    ref = env.tracker.track_batch([p for p, _, _ in paths], nthread=1, extra_controls=[x for *_, x in paths])
    out = env.tracker.track_batch([p for p, _, _ in paths], nthread=nthread, extra_controls=[x for *_, x in paths])
    for a, b in zip(ref, out):
        np.testing.assert_array_equal(a.qpos, b.qpos)


_CHILD = textwrap.dedent("""
    import hashlib, sys, numpy as np
    sys.path.insert(0, {tests!r})
    from test_determinism import _digest, _samples
    from pibb_tl.envs.ur5e_dmp import UR5eDMPEnv
    env = UR5eDMPEnv(task={task!r}, fidelity={fidelity!r})
    env.reset(seed=0)
    print(_digest(*env.step_batch(_samples(8, 3))))
""")


def test_two_processes_at_the_same_time_give_the_same_bits(any_env: UR5eDMPEnv) -> None:
    env = any_env
    code = _CHILD.format(tests=str(Path(__file__).parent), task=TASK, fidelity=env.fidelity)
    envvars = {**os.environ, "MUJOCO_GL": "egl"}
    procs = [subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True, env=envvars) for _ in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    for p, (out, err) in zip(procs, outs):
        assert p.returncode == 0, err
    env.reset(seed=0)
    here = _digest(*env.step_batch(_samples(8, 3)))
    assert outs[0][0].strip() == outs[1][0].strip() == here


def test_two_trainings_at_the_same_time_give_the_same_result(tmp_path: Path) -> None:
    import json

    outs = [tmp_path / f"run{i}" for i in range(2)]
    cmd = [sys.executable, "-c", "import sys; from pibb_tl.cli import main; sys.exit(main(sys.argv[1:]))",
           "train", "ur5e-reagent", "--restarts", "1", "--max-updates", "6", "--quiet"]
    procs = [subprocess.Popen([*cmd, "--out", str(o)], env={**os.environ, "MUJOCO_GL": "egl"},
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for o in outs]
    for p in procs:
        _, err = p.communicate(timeout=900)
        assert p.returncode in (0, 1), err
    thetas = [(o / "theta.npy").read_bytes() for o in outs]
    assert thetas[0] == thetas[1]

    def figures(o: Path) -> dict:
        r = json.loads((o / "result.json").read_text())
        r.pop("wall_time_s")
        for x in r["restarts"]:
            x.pop("wall_time_s")
        return r

    assert figures(outs[0]) == figures(outs[1])
