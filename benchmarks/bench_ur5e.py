"""UR5e environment benchmark: one command, prints a markdown table.

    python benchmarks/bench_ur5e.py [--task ur5e-reagent] [--episodes 20] [--train] [--updates N]

Rows:

* one episode of ``UR5eDMP-v0`` (DMP rollout + IK + tracking + robustness)
  against raw ``mj_step`` for the same number of physics steps, measured in the
  same run on the same model (target: at most 2x), and the IK pass alone;
* the tracker's figures on the learned-like episode: tracking error max/mean;
* with ``--train``: wall time to train the task with PI^BB through the
  environment (samples of one update through a ``SyncVectorEnv``; target at
  most 60 s on 2 cores).
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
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


def bench_episode(
    task: str, episodes: int, theta: np.ndarray | None = None, label: str = "random theta (std 20)"
) -> list[tuple[str, str, str]]:
    """Episodes of ``theta`` (or random thetas) against raw mj_step of the same count."""
    env = UR5eDMPEnv(task=task)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    if theta is None:
        thetas = rng.normal(0.0, 20.0, (episodes, env.n_params))
    else:
        thetas = np.repeat(np.asarray(theta, float)[None], episodes, axis=0)
    n_phys = (env.task.n_steps - 1) * env.tracker.n_substeps

    def episodes_fn() -> None:
        for th in thetas:
            env.reset(seed=0)
            env.step(th)

    m = env.model
    d = mujoco.MjData(m)

    def raw_fn() -> None:
        for _ in range(episodes):
            mujoco.mj_resetDataKeyframe(m, d, 0)
            mujoco.mj_step(m, d, nstep=n_phys)

    tr = env.tracker
    paths = [env._lift(env.task.dmp.positions(th)) for th in thetas]

    def plan_fn() -> None:
        for P in paths:
            tr.plan(P)

    episodes_fn()  # warm up (compiles the formula, caches)
    t_ep = _best(episodes_fn, 3) / episodes
    t_raw = _best(raw_fn, 3) / episodes
    t_plan = _best(plan_fn, 3) / episodes
    infos = [env.step(th)[-1] for th in thetas[:5]]
    env.close()
    free = [i for i in infos if i["contacts"] == 0]
    contacts = sum(i["contacts"] > 0 for i in infos)
    rows = [
        (
            f"episode wall time, {label}",
            f"{t_ep * 1e3:.2f} ms",
            f"{env.task.n_steps} control steps, {n_phys} physics steps; {contacts}/{len(infos)} with arm-obstacle contact",
        ),
        ("raw mj_step, same steps (arm free)", f"{t_raw * 1e3:.2f} ms", f"{t_raw / n_phys * 1e6:.2f} us per mj_step"),
        (f"ratio episode / raw, {label}", f"{t_ep / t_raw:.2f}x", "target <= 2x (contacts make mj_step itself dearer)"),
        (f"IK of the path (tracker.plan), {label}", f"{t_plan * 1e3:.2f} ms", f"{env.task.n_steps} points"),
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


def bench_train(task: str, updates: int | None) -> tuple[list[tuple[str, str, str]], np.ndarray]:
    from pibb_tl.pibb import PIBB

    env0 = UR5eDMPEnv(task=task)
    t = env0.task
    settings = dict(t.pibb)
    samples = int(settings.get("samples", 20))
    n_updates = int(updates or settings.get("max_updates", 100))
    envs = gym.vector.SyncVectorEnv([lambda: gym.make("pibb_tl/UR5eDMP-v0", task=task)] * samples)
    opt = PIBB(
        t.n_params,
        lambda_init=float(settings.get("lambda_init", 0.05)),
        lambda_min=float(settings.get("lambda_min", 0.05)),
        samples=samples,
        eliteness=float(settings.get("eliteness", 10)),
        seed=int(settings.get("seed", 0)),
    )
    t0 = time.perf_counter()
    for _ in range(n_updates):
        thetas = opt.ask()
        envs.reset(seed=0)
        _, reward, _, _, _ = envs.step(thetas)
        opt.tell(thetas, -np.asarray(reward))
    wall = time.perf_counter() - t0
    env0.reset(seed=0)
    info = env0.step(opt.mean)[-1]
    envs.close()
    env0.close()
    return [
        (
            f"train {task} ({n_updates} updates x {samples} samples)",
            f"{wall:.1f} s",
            f"satisfied={info['satisfied']} rho={info['robustness']:.4f} "
            f"tracking max {info['tracking_error_max'] * 1e3:.2f} mm, contacts {info['contacts']}; target <= 60 s",
        )
    ], opt.mean.copy()


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--task", default="ur5e-reagent")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--train", action="store_true", help="also time training the task")
    p.add_argument("--updates", type=int, default=None, help="PI^BB updates for --train")
    args = p.parse_args()
    rows = bench_episode(args.task, args.episodes)
    if args.train:
        train_rows, theta = bench_train(args.task, args.updates)
        rows += bench_episode(args.task, args.episodes, theta, "learned theta")
        rows += train_rows
    print(f"| measure ({os.cpu_count()} CPUs, mujoco {mujoco.__version__}) | value | notes |")
    print("|---|---|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")


if __name__ == "__main__":
    main()
