"""UR5e environment benchmark: one command, prints a markdown table.

    python benchmarks/bench_ur5e.py [--task ur5e-reagent] [--episodes 20] [--train]
                                    [--baseline-task T] [--baseline REV] [--ik-only] [--step-only]

Rows:

* episodes of ``UR5eDMP-v0`` (DMP rollout + IK + tracking + robustness)
  against raw ``mj_step`` of their very own physics steps (each episode's
  initial state and controls replayed, primitives and contacts included),
  measured in the same run on the same model (target: at most 2x, 2.5x with
  objects), with and without the whole-arm distances, and the IK pass alone:
  random thetas, for the reagent task an update's samples round a via-B way
  (grasp and place), and with ``--train`` the learned theta; the tracking
  error of the contact-free ones;
* the samples of one update (20 episodes) one by one (``step``) against one
  batched call (``step_batch``: the physics of all of them in one
  ``mujoco.rollout``, 1 and all threads), bit-identical results;
* the same update against the tracker of git revision ``--baseline`` (default
  ``f69e3db``, before the batched IK: one MuJoCo IK per path, the executed
  path read back by one ``mj_kinematics`` per control step), loaded from git
  into the same process and run on the same env, model and samples, one by one
  and batched at 1 and 2 threads; and ``pibb_tl.train`` of ``--baseline-task``
  (a UR5e task without objects: the baseline tracker cannot drive a gripper)
  with each tracker;
* with ``--train``: wall time of ``pibb_tl.train`` with the defaults of
  ``pibb-tl train`` (target at most 60 s on 2 cores);
* the closed-form IK (``pibb_tl.envs.arm.AnalyticIK.plan_batch``)
  against today's damped least squares (``ArmIK.plan_batch``, the tracker's)
  on one update's 20 paths of the task (for the reagent task round the via-B
  way), the paths of each length in one batch as the tracker plans them
  (target: at least 10x faster), with the largest joint difference and FK
  error; ``--ik-only`` prints these rows alone.

Random thetas have the default exploration std of the task (5% of its extent,
in metres of displacement: the length parameterization).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import time
import types
from typing import NamedTuple
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np

import pibb_tl.envs  # noqa: F401 - registers the environments
from pibb_tl.envs.ur5e_dmp import UR5eDMPEnv


def _best(fn, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _one_by_one(env: UR5eDMPEnv, thetas: np.ndarray) -> list[tuple[float, dict]]:
    """(reward, info) of each theta, one ``step`` at a time."""
    out = []
    for th in thetas:
        env.reset(seed=0)
        _, reward, _, _, info = env.step(th)
        out.append((reward, info))
    return out


def _batched(env: UR5eDMPEnv, thetas: np.ndarray, nthread: int) -> tuple[np.ndarray, list[dict]]:
    """``step_batch(thetas)`` with the tracker's physics on ``nthread`` threads."""
    env.reset(seed=0)
    original = env.tracker.track_batch
    env.tracker.track_batch = lambda paths, nthread=nthread, extra_controls=None: original(
        paths, nthread=nthread, extra_controls=extra_controls)
    try:
        return env.step_batch(thetas)
    finally:
        env.tracker.track_batch = original


class _Replay(NamedTuple):
    """One episode as the tracker runs it: its targets, their IK, its initial state and every physics step's controls."""

    targets: np.ndarray
    joints: np.ndarray
    state0: np.ndarray
    controls: np.ndarray


def _replays(env: UR5eDMPEnv, thetas: np.ndarray) -> list[_Replay]:
    """Each episode of ``thetas`` as :class:`_Replay` (the primitives and a gripper's controls included)."""
    tr = env.tracker
    out = []
    for th in thetas:
        env.reset(seed=0)
        targets, _, extra = env._schedule(np.asarray(env.task.dmp.positions(th), dtype=np.float64))
        (P, plan), = tr._plan_all([targets])
        _, _, _, state0, C = tr._prepare(P, plan, extra)
        out.append(_Replay(P, plan.joint_positions, state0, C))
    return out


#: A hand-made way of the reagent task through B (start, B, the rack G), fitted by the DMP: the
#: centre of the update samples of the reagent rows, so that they grasp and place as a training
#: update near its end does (random thetas round theta = 0 run into the column instead).
REAGENT_VIA_B = [[0.60, 0.33], [0.26, 0.10], [0.56, -0.33]]


def via_b_samples(env: UR5eDMPEnv, samples: int) -> np.ndarray:
    """An update's samples (the task's exploration std) round the DMP fitted to :data:`REAGENT_VIA_B`."""
    pts = np.asarray(REAGENT_VIA_B)
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    s = np.r_[0.0, np.cumsum(seg)] / seg.sum()
    u = np.linspace(0.0, 1.0, env.task.n_steps)
    u = u**3 * (10 - 15 * u + 6 * u * u)  # minimum-jerk timing: at rest at both ends
    theta = env.task.dmp.fit(np.c_[np.interp(u, s, pts[:, 0]), np.interp(u, s, pts[:, 1])])
    rng = np.random.default_rng(2)
    return theta + rng.normal(0.0, env.task.scales.exploration_std, (samples, env.n_params))


def bench_episode(task: str, episodes: int, theta: np.ndarray | str | None = None,
                  label: str = "random theta") -> list[tuple[str, str, str]]:
    """Episodes against raw ``mj_step`` of their very own physics steps.

    ``theta`` None: random thetas round 0 (the task's exploration std);
    ``"via B"``: an update's samples round the via-B way of the reagent task
    (:func:`via_b_samples`); an array: that theta ``episodes`` times. Each
    episode (``step``: IK, physics, whole-arm distances, contacts, a task's
    objects, robustness) is timed; then its own initial state and controls
    (every physics step, a gripper's included) are replayed by a plain
    ``mj_step`` loop, the physics the episode cannot do without. The IK and
    the whole-arm distances are timed alone too, so the ratio is also given
    without the distances.
    """
    env = UR5eDMPEnv(task=task)
    env.reset(seed=0)
    if theta is None:
        std = env.task.scales.exploration_std
        label = f"{label} (std {std:.3f} m)"
        thetas = np.random.default_rng(0).normal(0.0, std, (episodes, env.n_params))
    elif isinstance(theta, str):
        thetas = via_b_samples(env, episodes)
    else:
        thetas = np.repeat(np.asarray(theta, float)[None], episodes, axis=0)
    tr = env.tracker
    replays = _replays(env, thetas)
    m = env.model
    d = mujoco.MjData(m)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS.value

    def raw_fn() -> None:
        for r in replays:
            mujoco.mj_setState(m, d, r.state0, spec)
            for u in r.controls:
                d.ctrl[:] = u
                mujoco.mj_step(m, d)

    def episodes_fn() -> list:
        return [info for _, info in _one_by_one(env, thetas)]

    def plan_fn() -> None:
        for r in replays:
            tr.plan(r.targets)

    def clearance_fn() -> None:
        for r in replays:
            tr.clearances(r.joints)

    infos = episodes_fn()  # warm up (compiles the formula, caches)
    t_ep = _best(episodes_fn, 3) / episodes
    t_raw = _best(raw_fn, 3) / episodes
    t_plan = _best(plan_fn, 3) / episodes
    t_clear = _best(clearance_fn, 3) / episodes
    env.close()
    n_phys = float(np.mean([r.controls.shape[0] for r in replays]))
    contacts = sum(i["contacts"] > 0 for i in infos)
    objects = ""
    if "grasped" in infos[0]:
        objects = (f"; {sum(i['grasped'] is not None for i in infos)} grasp, "
                   f"{sum(bool(i['placed']) for i in infos)} place")
    free = [i for i in infos if i["contacts"] == 0]
    rows = [
        (f"episode wall time, {label}", f"{t_ep * 1e3:.2f} ms",
         f"{len(infos)} episodes of {env.task.n_steps} DMP samples, {n_phys:.0f} physics steps on average "
         f"(primitives included); {contacts} with arm-obstacle contact{objects}"),
        (f"raw mj_step of the same steps (each episode's state and controls), {label}", f"{t_raw * 1e3:.2f} ms",
         f"{t_raw / n_phys * 1e6:.2f} us per mj_step (contacts included)"),
        (f"ratio episode / raw, {label}", f"{t_ep / t_raw:.2f}x", "target <= 2x (2.5x with objects)"),
        (f"ratio episode less the whole-arm distances / raw, {label}", f"{(t_ep - t_clear) / t_raw:.2f}x",
         "the episode less the distances' own time (below)"),
        (f"IK of the path (tracker.plan), {label}", f"{t_plan * 1e3:.2f} ms",
         f"{np.mean([r.targets.shape[0] for r in replays]):.0f} points on average"),
        (f"whole-arm clearances (tracker.clearances), {label}", f"{t_clear * 1e3:.2f} ms",
         "mj_geomDistance, arm links x obstacles, pruned by bounding volumes; part of the episode time"),
    ]
    if free:
        rows.append(
            (
                f"tracking error, {label} (contact-free episodes)",
                f"max {max(i['tracking_error_max'] for i in free) * 1e3:.2f} mm",
                f"mean {np.mean([i['tracking_error_mean'] for i in free]) * 1e3:.2f} mm",
            )
        )
    return rows


def bench_batch(task: str, samples: int = 20) -> list[tuple[str, str, str]]:
    """One update's samples: one by one against ``step_batch`` (1 thread, all threads)."""
    env = UR5eDMPEnv(task=task)
    thetas = np.random.default_rng(1).normal(0.0, env.task.scales.exploration_std, (samples, env.n_params))

    def one_by_one() -> list:
        return [info for _, info in _one_by_one(env, thetas)]

    def batched(nthread: int) -> list:
        return _batched(env, thetas, nthread)[1]

    one_by_one()
    t1 = _best(one_by_one, 3) / samples
    threads = sorted({1, os.cpu_count() or 1})
    times = {n: _best(lambda n=n: batched(n), 3) / samples for n in threads}
    same = all(np.array_equal(a["trajectory"], b["trajectory"]) and a["cost"] == b["cost"]
               for a, b in zip(one_by_one(), batched(threads[-1])))
    env.close()
    rows = [("update's episodes one by one (step)", f"{1 / t1:.1f} episodes/s", f"{t1 * 1e3:.2f} ms per episode")]
    for n, t in times.items():
        rows.append((f"update's episodes batched (step_batch), {n} thread(s)", f"{1 / t:.1f} episodes/s",
                     f"{t1 / t:.2f}x one by one; bit-identical: {same}"))
    return rows


ROOT = Path(__file__).resolve().parent.parent
BASELINE_TASK = str(ROOT / "benchmarks" / "suite" / "heldout2" / "ur5e-plane-sidestep.toml")


def baseline_tracker(rev: str) -> type:
    """The ``CartesianTracker`` class of git revision ``rev`` (its envs/arm/_tracker.py, loaded from git)."""
    src = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:envs/arm/_tracker.py"],
                         check=True, capture_output=True, text=True).stdout
    module = types.ModuleType(f"baseline_tracker_{rev}")
    exec(compile(src, f"{rev}:envs/arm/_tracker.py", "exec"), module.__dict__)
    old = module.CartesianTracker

    class Baseline(old):  # the current env's call signature, without extra actuators
        def track(self, points, callback=None, extra_controls=None):
            if extra_controls:
                raise ValueError("the baseline tracker has no extra actuators (a gripper)")
            return super().track(points, callback)

        def track_batch(self, paths, nthread=None, extra_controls=None):
            if extra_controls and any(extra_controls):
                raise ValueError("the baseline tracker has no extra actuators (a gripper)")
            if hasattr(old, "track_batch"):
                return super().track_batch(paths, nthread)
            return [super(Baseline, self).track(p) for p in paths]

    return Baseline


def _with_tracker(env: UR5eDMPEnv, cls: type) -> None:
    env.tracker = cls(env.model, env.data, control_dt=env.dt, clearance_cutoff=env.tracker.clearance_cutoff)


def bench_against_baseline(task: str, rev: str, samples: int = 20) -> list[tuple[str, str, str]]:
    """One update's samples through this tracker and the baseline's, same env, same samples."""
    env = UR5eDMPEnv(task=task)
    thetas = np.random.default_rng(1).normal(0.0, env.task.scales.exploration_std, (samples, env.n_params))
    after = env.tracker
    _with_tracker(env, baseline_tracker(rev))
    trackers = {"before": env.tracker, "after": after}
    timings = {}
    results = {}
    for label, tracker in trackers.items():
        env.tracker = tracker
        _one_by_one(env, thetas)  # warm up
        timings[(label, "one by one")] = _best(lambda: _one_by_one(env, thetas), 3) / samples
        for n in (1, 2):
            timings[(label, f"batched, {n} thread{'s' if n > 1 else ''}")] = (
                _best(lambda n=n: _batched(env, thetas, n), 3) / samples)
        results[label] = np.asarray(_batched(env, thetas, 2)[0])
    env.close()
    base = timings[("before", "one by one")]
    name = Path(task).stem
    rows = []
    for (label, mode), t in timings.items():
        rows.append((f"{name}: update's episodes, tracker {label} ({rev if label == 'before' else 'this checkout'}), {mode}",
                     f"{1 / t:.1f} episodes/s", f"{base / t:.2f}x the baseline one by one"))
    diff = float(np.abs(results["before"] - results["after"]).max())
    rows.append((f"{name}: reward difference, before vs after", f"{diff:.2g}",
                 "the two IKs agree to their 1e-6 tolerance, not bit for bit"))
    return rows


def bench_train_against_baseline(task: str, rev: str) -> list[tuple[str, str, str]]:
    """``pibb_tl.train`` of ``task`` with the baseline tracker and with this one, same process."""
    import pibb_tl.envs.ur5e_dmp as ur5e_module
    from pibb_tl.training import train

    rows = []
    current = ur5e_module.CartesianTracker
    for label, cls in (("before", baseline_tracker(rev)), ("after", current)):
        ur5e_module.CartesianTracker = cls
        try:
            t0 = time.perf_counter()
            result = train(task, seed=0, progress=False)
            wall = time.perf_counter() - t0
        finally:
            ur5e_module.CartesianTracker = current
        rows.append((f"pibb_tl.train {Path(task).stem}, tracker {label} ({rev if label == 'before' else 'this checkout'})",
                     f"{wall:.1f} s", f"satisfied={result.satisfied}, {result.updates} updates"))
    return rows


def bench_analytic_ik(task: str, samples: int = 20) -> list[tuple[str, str, str]]:
    """One update's paths: the closed-form IK's ``plan_batch`` against ``ArmIK.plan_batch``, same paths.

    The samples are those of the episode rows (round the via-B way for the
    reagent task, else round theta = 0 with the task's exploration std), each
    scheduled as the env runs it (grasp and place primitives included); the
    paths of each length are planned in one batch, as the tracker does.
    """
    from pibb_tl.envs.arm import AnalyticIK

    env = UR5eDMPEnv(task=task)
    env.reset(seed=0)
    if "reagent" in Path(task).stem:
        thetas, label = via_b_samples(env, samples), "round the via-B way"
    else:
        std = env.task.scales.exploration_std
        thetas, label = np.random.default_rng(1).normal(0.0, std, (samples, env.n_params)), "round theta = 0"
    paths = [env._schedule(np.asarray(env.task.dmp.positions(th), dtype=np.float64))[0] for th in thetas]
    tr = env.tracker
    closed = AnalyticIK(env.model, tr.site_id, tr.joint_ids, orientation=tr.orientation, q_home=tr.q_home)
    groups = [np.stack([p for p in paths if p.shape[0] == T]) for T in sorted({p.shape[0] for p in paths})]

    def plan_all(plan_batch) -> list:
        return [plan for g in groups for plan in plan_batch(g)]

    plan_all(closed.plan_batch)  # warm up
    t_dls = t_closed = np.inf
    for _ in range(5):  # interleaved, so that a busy machine slows both alike
        t_dls = min(t_dls, _best(lambda: plan_all(tr.ik.plan_batch), 1))
        t_closed = min(t_closed, _best(lambda: plan_all(closed.plan_batch), 3))
    dls, exact = plan_all(tr.ik.plan_batch), plan_all(closed.plan_batch)
    # the FK error through MuJoCo's own kinematics, not the closed form's
    m, d = env.model, mujoco.MjData(env.model)
    fk_err = 0.0
    for plan, g in zip(exact, [p for g in groups for p in g]):
        for q, target in zip(plan.joint_positions, g):
            d.qpos[tr.qadr] = q
            mujoco.mj_kinematics(m, d)
            fk_err = max(fk_err, float(np.linalg.norm(d.site_xpos[tr.site_id] - target)))
    converged = [a.errors < 1e-6 for a in dls]
    diff = max(float(np.abs(a.joint_positions[c] - b.joint_positions[c]).max(initial=0.0))
               for a, b, c in zip(dls, exact, converged))
    env.close()
    n_points = sum(p.shape[0] for p in paths)
    name = Path(task).stem
    return [
        (f"{name}: IK of an update's {samples} paths, ArmIK.plan_batch (DLS, today's), {label}",
         f"{t_dls * 1e3:.1f} ms", f"{n_points} points in {len(groups)} batches (one per path length); "
         f"{sum(a.failures for a in dls)} failures, max error {max(a.error_max for a in dls):.1e} m"),
        (f"{name}: the same, AnalyticIK.plan_batch (closed form)", f"{t_closed * 1e3:.1f} ms",
         f"{t_dls / t_closed:.1f}x faster (target >= 10x); {sum(a.failures for a in exact)} failures"),
        (f"{name}: closed form, FK error of the planned joints (MuJoCo)", f"{fk_err:.1e} m",
         f"largest joint difference to ArmIK where it converged (1e-6 m): {diff:.1e} rad (the same branch)"),
    ]


def _profiler_clock() -> tuple[object, str]:
    """A clock for MuJoCo's timers (``mjcb_time``): a C function where there is one, else Python's."""
    import ctypes
    import ctypes.util

    name = ctypes.util.find_library("gomp")
    if name:
        try:
            clock = ctypes.CDLL(name).omp_get_wtime
        except (OSError, AttributeError):
            pass
        else:
            clock.restype = ctypes.c_double
            return clock, "omp_get_wtime"
    # a Python callback at every timer start and stop: the timers include its cost
    return time.perf_counter, "time.perf_counter (a Python callback: the timers include its overhead)"


#: MuJoCo's timers of one mj_step shown, as (label, timer), in the pipeline's order.
STEP_TIMERS = (
    ("kinematics (bodies, geoms, sites)", mujoco.mjtTimer.mjTIMER_POS_KINEMATICS),
    ("inertia (composite rigid body, factorisation)", mujoco.mjtTimer.mjTIMER_POS_INERTIA),
    ("collision: broadphase", mujoco.mjtTimer.mjTIMER_COL_BROAD),
    ("collision: midphase and narrowphase", mujoco.mjtTimer.mjTIMER_COL_NARROW),
    ("making the constraints (Jacobians, rows)", mujoco.mjtTimer.mjTIMER_POS_MAKE),
    ("velocity (bias forces, damping)", mujoco.mjtTimer.mjTIMER_VELOCITY),
    ("actuation", mujoco.mjtTimer.mjTIMER_ACTUATION),
    ("constraint solver", mujoco.mjtTimer.mjTIMER_CONSTRAINT),
    ("integration (implicitfast)", mujoco.mjtTimer.mjTIMER_ADVANCE),
)


def bench_step_profile(task: str, episodes: int) -> list[tuple[str, str, str]]:
    """``mj_step`` of ``task``'s scene on its own episodes: the cost of a step and its breakdown by MuJoCo's timers.

    The episodes are replayed (their initial state and every physics step's
    controls) by a plain ``mj_step`` loop, as in :func:`bench_episode`:
    first without the profiler (the step cost, best of 3), then once with
    ``mjcb_time`` set, reading ``data.timer`` and the contacts, constraint
    rows and solver iterations of every step.
    """
    env = UR5eDMPEnv(task=task)
    env.reset(seed=0)
    name = Path(task).stem
    if "reagent" in name:
        thetas, label = via_b_samples(env, episodes), "an update's samples round the via-B way"
    else:
        std = env.task.scales.exploration_std
        thetas = np.random.default_rng(0).normal(0.0, std, (episodes, env.n_params))
        label = f"random theta (std {std:.3f} m)"
    replays = _replays(env, thetas)
    m = env.model
    d = mujoco.MjData(m)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
    steps = sum(r.controls.shape[0] for r in replays)

    def run(record: list | None = None, timers: np.ndarray | None = None) -> None:
        for r in replays:
            mujoco.mj_resetData(m, d)  # clears the timers too
            mujoco.mj_setState(m, d, r.state0, spec)
            for u in r.controls:
                d.ctrl[:] = u
                mujoco.mj_step(m, d)
                if record is not None:
                    record.append((d.ncon, d.nefc, int(d.solver_niter[0])))
            if timers is not None:
                timers += d.timer.duration

    run()  # warm up
    t_step = _best(run, 3) / steps
    clock, clock_name = _profiler_clock()
    per_step: list = []
    timers = np.zeros(len(mujoco.mjTIMERSTRING))
    previous = mujoco.get_mjcb_time()
    mujoco.set_mjcb_time(clock)
    try:
        run(per_step, timers)
    finally:
        mujoco.set_mjcb_time(previous)
    env.close()
    stats = np.array(per_step)
    total = timers[mujoco.mjtTimer.mjTIMER_STEP]
    rows = [(f"mj_step of the {name} scene, {label}", f"{t_step * 1e6:.2f} us",
             f"{len(replays)} episodes, {steps} steps; per step {stats[:, 0].mean():.1f} contacts, "
             f"{stats[:, 1].mean():.1f} constraint rows, {stats[:, 2].mean():.2f} solver iterations "
             f"(at most {stats[:, 2].max()}); model: {m.nbody} bodies, {m.ngeom} geoms, nv {m.nv}, "
             f"{m.neq} equalities, {m.nexclude} excluded body pairs")]
    for what, timer in STEP_TIMERS:
        t = timers[timer]
        rows.append((f"  {what}", f"{t / steps * 1e6:.2f} us", f"{100 * t / total:.0f} % of the profiled step"))
    rows.append(("  the profiled step (its timers' total)", f"{total / steps * 1e6:.2f} us", f"clock: {clock_name}"))
    return rows


def bench_train(task: str) -> tuple[list[tuple[str, str, str]], np.ndarray]:
    from pibb_tl.training import evaluate, train

    t0 = time.perf_counter()
    result = train(task, seed=0, progress=False)
    wall = time.perf_counter() - t0
    info = evaluate(result.task, result.theta)
    return [
        (
            f"pibb_tl.train {task} (defaults of pibb-tl train, seed 0)",
            f"{wall:.1f} s",
            f"satisfied={info['satisfied']} rho={info['robustness']:.4f} route {'-'.join(result.route)}, "
            f"{result.updates} updates, tracking max {info['tracking_error_max'] * 1e3:.2f} mm, "
            f"contacts {info['contacts']}; target <= 60 s",
        )
    ], result.theta.copy()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--task", default="ur5e-reagent")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--train", action="store_true", help="also time training the task")
    p.add_argument("--baseline", default="f69e3db", help="git revision of the 'before' tracker")
    p.add_argument("--baseline-task", default=BASELINE_TASK, help="UR5e task without objects for the before/after rows")
    p.add_argument("--ik-only", action="store_true", help="only the closed-form IK against ArmIK")
    p.add_argument("--step-only", action="store_true", help="only mj_step of the scene and its timers")
    args = p.parse_args()
    if args.ik_only:
        _print(bench_analytic_ik(args.task))
        return
    if args.step_only:
        _print(bench_step_profile(args.task, args.episodes))
        return
    rows = bench_episode(args.task, args.episodes)
    if "reagent" in Path(args.task).stem:
        rows += bench_episode(args.task, args.episodes, "via B", "an update's samples round the via-B way")
    rows += bench_batch(args.task)
    rows += bench_against_baseline(args.baseline_task, args.baseline)
    if args.train:
        rows += bench_train_against_baseline(args.baseline_task, args.baseline)
    if args.train:
        train_rows, theta = bench_train(args.task)
        rows += bench_episode(args.task, args.episodes, theta, "learned theta")
        rows += train_rows
    rows += bench_analytic_ik(args.task)
    rows += bench_step_profile(args.task, args.episodes)
    _print(rows)


def _print(rows: list[tuple[str, str, str]]) -> None:
    print(f"| measure ({os.cpu_count()} CPUs, mujoco {mujoco.__version__}) | value | notes |")
    print("|---|---|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")


if __name__ == "__main__":
    main()
