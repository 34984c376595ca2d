"""The UR5e environment pibb_tl/UR5eDMP-v0 and the ur5e-reagent task."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import subprocess
import sys
import textwrap
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import pibb_tl.envs  # noqa: F401 - registers the environments
from pibb_tl.envs.ur5e_dmp import UR5eDMPEnv
from pibb_tl.task import load_task

ID = "pibb_tl/UR5eDMP-v0"
TASK = "ur5e-reagent"
#: Documented bound of the tracking error of a learned, contact-free reagent
#: path (m); measured about 1 mm (see benchmarks/bench_ur5e.py).
TRACKING_BOUND = 5e-3


def _gl_available() -> bool:
    """Offscreen GL works (probed in a subprocess: a failing backend may abort)."""
    probe = "import mujoco; r = mujoco.Renderer(mujoco.MjModel.from_xml_string('<mujoco/>'), 8, 8); r.close()"
    try:
        return subprocess.run([sys.executable, "-c", probe], capture_output=True, timeout=60).returncode == 0
    except (subprocess.SubprocessError, OSError):
        return False


needs_gl = pytest.mark.skipif(not _gl_available(), reason="no offscreen OpenGL (MUJOCO_GL=egl)")


@pytest.fixture(scope="module")
def env() -> UR5eDMPEnv:
    e = UR5eDMPEnv(task=TASK)
    yield e
    e.close()


def test_check_env() -> None:
    from gymnasium.utils.passive_env_checker import env_render_passive_checker

    from pibb_tl.envs.viewer import display_problem

    e = gym.make(ID, task=TASK)
    gl = _gl_available()
    window = gl and display_problem() is None  # render_mode="human" (MuJoCo's viewer) needs a display
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*symmetric and normalized space.*")
        check_env(e.unwrapped, skip_render_check=not window)
        if gl and not window:  # check_env's own loop over the render modes, "human" left out
            for mode in (m for m in e.unwrapped.metadata["render_modes"] if m != "human"):
                other = gym.make(ID, task=TASK, render_mode=mode)
                other.reset()
                env_render_passive_checker(other.unwrapped)
                other.close()
    e.close()


def test_info_contract(env: UR5eDMPEnv) -> None:
    task = env.task
    obs, _ = env.reset(seed=0)
    assert obs.shape == (2 * (2 + len(task.regions)),)
    theta = np.zeros(task.n_params)
    _, reward, terminated, truncated, info = env.step(theta)
    assert terminated and not truncated
    T = task.n_steps
    assert info["trajectory"].shape == (T, 2) and info["ee_positions"].shape == (T, 3)
    np.testing.assert_allclose(info["trajectory"], info["ee_positions"][:, :2])
    np.testing.assert_allclose(info["planned_trajectory"], task.dmp.positions(theta))
    np.testing.assert_allclose(info["planned_ee_positions"][:, 2], task.plane_height)
    # the formula is evaluated on the achieved path
    # obstacles on the whole arm: the end effector's distance and the arm's clearance
    assert info["robustness"] == pytest.approx(task.robustness(info["trajectory"], clearances=info["clearances"]))
    assert info["robustness"] <= task.robustness(info["trajectory"]) + 1e-12
    assert reward == pytest.approx(-task.cost(info["trajectory"], clearances=info["clearances"]))
    for key in ("tracking_error_max", "tracking_error_mean"):
        assert isinstance(info[key], float) and info[key] >= 0
    for key in ("joint_limit_hits", "ik_failures", "contacts"):
        assert isinstance(info[key], int)
    # theta = 0 is the straight line S-G: through the obstacle, which stops the arm
    assert info["contacts"] > 0 and not info["satisfied"]


def test_reachable_workspace(env: UR5eDMPEnv) -> None:
    """The task's area (S, G, regions +- 0.05 m) is reachable pointing down.

    Swept as the tracker sees it: a continuous raster from S, each IK solve
    warm-started from the previous point.
    """
    task = env.task
    pts = [task.start, task.goal] + [np.asarray(r.to_dict()["center"]) for r in task.regions.values()]
    lo, hi = np.min(pts, 0) - 0.05, np.max(pts, 0) + 0.05
    xs = np.linspace(lo[0], hi[0], 41)
    rows = [np.c_[xs if k % 2 == 0 else xs[::-1], np.full(41, y)] for k, y in enumerate(np.linspace(hi[1], lo[1], 25))]
    sweep = np.vstack([task.start[None], *rows])
    P = np.c_[sweep, np.full(len(sweep), task.plane_height)]
    Q, errs, hits, failures, worst = env.tracker.plan(P)
    assert failures == 0 and worst < 1e-4 and hits == 0, worst
    for q in Q[:: 50]:
        assert env.tracker.site_rotation(q)[:, 2] @ [0.0, 0.0, -1.0] > 1 - 1e-8


def test_geometry_of_the_reagent_task() -> None:
    """S-G crosses O; A is the shorter detour, inside the human workspace; B preferred."""
    task = load_task(TASK)
    S, G = task.start, task.goal
    line = S + (G - S) * np.linspace(0, 1, 201)[:, None]
    assert task.regions["O"].signed_distance(line).min() < 0
    c = {n: np.asarray(task.regions[n].to_dict()["center"]) for n in "AB"}
    length = {n: np.linalg.norm(c[n] - S) + np.linalg.norm(G - c[n]) for n in "AB"}
    assert length["A"] < length["B"]
    assert task.human_workspace is not None
    assert task.human_workspace.signed_distance(c["A"]) < 0 < task.human_workspace.signed_distance(c["B"])
    assert "@1" in task.formula_text and "B @2" in task.formula_text
    assert task.robot == "ur5e" and task.plane_height > 0


def test_determinism_and_reset() -> None:
    theta = np.random.default_rng(0).normal(0.0, 30.0, 20)
    a, b = UR5eDMPEnv(task=TASK), UR5eDMPEnv(task=TASK)
    a.reset(seed=1)
    b.reset(seed=1)
    fresh = (b.data.qpos.copy(), b.data.qvel.copy(), b.data.ctrl.copy(), b.data.mocap_pos.copy())
    ia = a.step(theta)[-1]
    a.step(-theta)  # something else in between
    a.reset(seed=1)  # the whole state comes back
    for x, y in zip((a.data.qpos, a.data.qvel, a.data.ctrl, a.data.mocap_pos), fresh):
        np.testing.assert_array_equal(x, y)
    ib = a.step(theta)[-1]
    ic = b.step(theta)[-1]
    for i in (ib, ic):
        np.testing.assert_array_equal(ia["ee_positions"], i["ee_positions"])
        assert ia["robustness"] == i["robustness"] and ia["cost"] == i["cost"]
    a.close()
    b.close()


def test_bad_actions_raise(env: UR5eDMPEnv) -> None:
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3))
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step(np.full(env.n_params, np.nan))
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step(np.full(env.n_params, -np.inf))


def test_unreachable_flagged(env: UR5eDMPEnv) -> None:
    env.reset(seed=0)
    theta = np.full(env.n_params, env.theta_max)  # a path metres outside the reach
    _, reward, terminated, _, info = env.step(theta)
    assert terminated and np.isfinite(reward)
    assert info["unreachable"] and info["ik_failures"] > 0
    assert np.all(np.isfinite(info["ee_positions"]))
    _, _, _, _, info = env.step(env.action_space.sample())  # the corner cases check_env uses
    assert np.all(np.isfinite(info["ee_positions"]))


@needs_gl
def test_rendering_frames() -> None:
    e = gym.make(ID, task=TASK, render_mode="rgb_array_list", width=160, height=120)
    e.reset(seed=0)
    theta = np.random.default_rng(0).normal(0.0, 30.0, 20)
    e.step(theta)
    frames = e.render()
    task = load_task(TASK)
    assert len(frames) == int(np.floor(task.duration * e.metadata["render_fps"] + 1e-9)) + 1
    assert all(f.shape == (120, 160, 3) and f.dtype == np.uint8 for f in frames)
    assert min(f.std() for f in frames) > 5  # not blank
    diffs = [np.abs(frames[k + 1].astype(int) - frames[k].astype(int)).sum() for k in range(len(frames) - 1)]
    assert sum(d > 0 for d in diffs) > len(diffs) // 2  # the arm moves
    e.close()
    e = gym.make(ID, task=TASK, render_mode="rgb_array", width=160, height=120)
    e.reset(seed=0)
    before = e.render()
    e.step(theta)
    after = e.render()
    assert before.shape == (120, 160, 3) and not np.array_equal(before, after)
    e.close()
    e.close()  # closing twice is fine


_SPAWN_SCRIPT = textwrap.dedent(
    """
    import os, sys
    os.environ.setdefault("MUJOCO_GL", "egl")
    import numpy as np, gymnasium as gym
    import pibb_tl.envs
    # a GL context in the parent first ...
    env = gym.make("pibb_tl/UR5eDMP-v0", render_mode="rgb_array", width=64, height=48)
    env.reset(seed=0)
    assert env.render().std() > 0
    # ... then workers, spawned (forked workers would inherit the GL context and hang)
    envs = gym.vector.AsyncVectorEnv(
        [lambda: gym.make("pibb_tl.envs:pibb_tl/UR5eDMP-v0")] * 2, context=sys.argv[1]
    )
    envs.reset(seed=0)
    thetas = np.random.default_rng(0).normal(0.0, 30.0, (2, 20))
    _, reward, terminated, _, _ = envs.step(thetas)
    assert terminated.all() and np.isfinite(reward).all()
    _, _, _, _, info = env.step(thetas[1])
    assert abs(-info["cost"] - reward[1]) < 1e-12, (info["cost"], reward)
    envs.close()
    env.close()
    print("OK")
    """
)


@needs_gl
@pytest.mark.parametrize("context", ["spawn", "forkserver"])
def test_async_vector_env_after_parent_gl(context: str) -> None:
    try:
        out = subprocess.run(
            [sys.executable, "-c", _SPAWN_SCRIPT, context],
            capture_output=True, text=True, timeout=180,
        )
    except subprocess.TimeoutExpired:
        pytest.fail(f"AsyncVectorEnv(context={context!r}) hung after the parent created a GL context")
    assert out.returncode == 0 and "OK" in out.stdout, out.stderr[-3000:]


def test_train_reagent_through_the_env() -> None:
    """PI^BB (seed 0) trains ur5e-reagent via the env as a black box, through B.

    The samples of an update run through a SyncVectorEnv (reset, one step);
    the optimizer sees only the rewards. Budget: at most 25 updates (measured:
    satisfied after about 10, ~1 s per update on 2 cores); the learned path goes
    through B, not A, never enters O, touches nothing, and is tracked within
    TRACKING_BOUND.
    """
    from pibb_tl.logic.routes import routes
    from pibb_tl.optim import PIBB
    from pibb_tl.training import settings_for

    task = load_task(TASK)
    s = settings_for(task)
    # trained towards the preferred route, as pibb_tl.train's first restart is
    steered = task.replace(formula=str(routes(task.formula)[0].formula))
    M = s.pibb.samples
    envs = gym.vector.SyncVectorEnv([lambda: gym.make(ID, task=steered)] * M)
    evaluator = UR5eDMPEnv(task=steered)  # stops on the preferred route (it implies the formula)
    opt = PIBB(task.n_params, lambda_init=s.pibb.lambda_init, lambda_min=s.pibb.lambda_min,
               samples=M, eliteness=s.pibb.eliteness, seed=0)
    info: dict = {}
    try:
        for _ in range(25):
            thetas = opt.ask()
            envs.reset(seed=0)
            _, reward, terminated, _, _ = envs.step(thetas)
            assert terminated.all()
            opt.tell(thetas, -np.asarray(reward))
            evaluator.reset(seed=0)
            info = evaluator.step(opt.mean)[-1]  # the mean (the brief called it `theta`)
            if info["satisfied"] and info["contacts"] == 0:
                break
    finally:
        envs.close()
        evaluator.close()
    assert info["satisfied"], info["robustness"]
    Y = info["trajectory"]
    assert task.regions["B"].signed_distance(Y).min() < 0  # through B
    assert task.regions["A"].signed_distance(Y).min() > 0  # not A
    assert task.regions["O"].signed_distance(Y).min() > 0  # never in O
    assert info["contacts"] == 0 and not info["unreachable"]
    assert info["tracking_error_max"] < TRACKING_BOUND


def _same(a, b) -> bool:
    """Bit-for-bit equality of info values: arrays, numbers, None, dicts and (named) tuples of them."""
    if isinstance(a, dict):
        return isinstance(b, dict) and a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (tuple, list)):
        return type(a) is type(b) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return np.array_equal(np.asarray(a), np.asarray(b))


def test_step_batch_is_bit_identical_to_one_step_per_sample():
    """All samples of an update in one multi-threaded rollout equal the episodes run one by one."""
    env = UR5eDMPEnv(task=TASK)
    thetas = np.random.default_rng(5).normal(0, 0.03, (5, env.n_params))
    try:
        single = []
        for theta in thetas:
            env.reset(seed=0)
            single.append(env.step(theta)[-1])
        for nthread in (1, 2):
            env.reset(seed=0)
            results = env.tracker.track_batch([env._lift(env.task.dmp.positions(t)) for t in thetas], nthread=nthread)
            for one, batch in zip(single, results):
                assert np.array_equal(one["ee_positions"], batch.ee_positions)
                assert np.array_equal(one["joint_positions"], batch.joint_positions)
                assert one["contacts"] == batch.contacts
        env.reset(seed=0)
        rewards, infos = env.step_batch(thetas)
        for one, batch, reward in zip(single, infos, rewards):
            assert reward == -one["cost"]
            for key, value in one.items():
                assert _same(value, batch[key]), key
    finally:
        env.close()
