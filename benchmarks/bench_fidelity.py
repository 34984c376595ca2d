"""The UR5e's fidelities (physics, kinematic, plan): one command, prints markdown tables.

    python benchmarks/bench_fidelity.py [--task ur5e-reagent] [--repeats 5]
                                        [--train] [--seeds 3] [--baseline REV]
                                        [--suite] [--suite-seeds 5] [--jobs 2] [--sets SET ...]

Rows:

* **episodes**: an update's 20 samples of the task (for the reagent tasks round
  a hand-made way through B, so that they grasp and place as a training's
  later updates do, ``bench_ur5e.via_b_samples``), the kinematic and the plan
  fidelity against the physics, batched (``step_batch``, the way training
  runs them) and one by one (``step``), interleaved, best of ``--repeats``
  (target: at least 8x cheaper);
* **training** (``--train``): ``pibb-tl train`` of ``ur5e-reagent`` and
  ``ur5e-reagent-prefer-a``, seeds ``0 .. --seeds - 1``, with today's defaults
  (three fidelities) against git revision ``--baseline`` (default ``64ca5d7``,
  physics only), each in a subprocess of its own, one after the other; the
  verdict, route, updates and wall time of each, the ratio of the wall times,
  and the training's wall time in units of the wall time of 100 physics
  episodes of its learned theta measured in the same run (batched 20 at a
  time, as training runs them; target: at most 100), and the gap between the
  first fidelity's and the physics robustness of the chosen restart's first
  result (``result.json``'s ``fidelity``);
* **suite** (``--suite``): every UR5e task of the suite's sets and the UR5e
  built-ins, ``--suite-seeds`` seeds each, trained with today's defaults
  (``fidelity="plan"``) and with ``fidelity="kinematic"`` (the two-fidelity
  rule that was the default before, the same results bit for bit), the runs
  of both interleaved, ``--jobs`` at a time: satisfied (and solved) runs, the
  median and worst wall time, and how many runs went on in the kinematic
  fidelity.

The baseline runs from a copy of the revision's tree (``git archive``) put
first on ``PYTHONPATH``, with this checkout's dependencies.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_ur5e import via_b_samples  # noqa: E402

import pibb_tl.envs  # noqa: E402,F401 - registers the environments
from pibb_tl.envs.ur5e_dmp import UR5eDMPEnv  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
TRAIN_TASKS = ("ur5e-reagent", "ur5e-reagent-prefer-a")
#: The preferred route of each training task (its formula's weights).
PREFERRED = {"ur5e-reagent": ["B", "G"], "ur5e-reagent-prefer-a": ["A", "G"]}


def _timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def bench_episodes(task: str, repeats: int) -> list[tuple[str, str, str, str]]:
    envs = {f: UR5eDMPEnv(task=task, fidelity=f) for f in ("physics", "kinematic", "plan")}
    thetas = via_b_samples(envs["physics"], 20)

    def batch(env):
        env.reset(seed=0)
        env.step_batch(thetas)

    def one_by_one(env):
        for th in thetas:
            env.reset(seed=0)
            env.step(th)

    best = {(f, m): np.inf for f in envs for m in ("batch", "one")}
    for _ in range(repeats):
        for f, env in envs.items():
            best[f, "batch"] = min(best[f, "batch"], _timed(lambda: batch(env)) / len(thetas))
            best[f, "one"] = min(best[f, "one"], _timed(lambda: one_by_one(env)) / len(thetas))
    rows = []
    for m, label in (("batch", "batched (step_batch)"), ("one", "one by one (step)")):
        p, k, q = best["physics", m], best["kinematic", m], best["plan", m]
        rows.append((f"{task}: an update's 20 episodes, {label}", f"physics {p * 1e3:.1f} ms, kinematic "
                     f"{k * 1e3:.2f} ms, plan {q * 1e3:.2f} ms per episode", f"{p / k:.1f}x", f"{p / q:.1f}x"))
    for env in envs.values():
        env.close()
    return rows


def _baseline_tree(rev: str, where: Path) -> Path:
    """The revision's tree at ``where``, with ``pibb_tl/envs`` and ``pibb_tl/assets`` linked as installed."""
    tar = subprocess.run(["git", "-C", str(ROOT), "archive", rev], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(where)], input=tar, check=True)
    (where / "pibb_tl" / "envs").symlink_to(where / "envs")
    (where / "pibb_tl" / "assets").symlink_to(where / "assets")
    return where


def _train(task: str, seed: int, out: Path, pythonpath: str | None) -> dict:
    env = dict(os.environ, MUJOCO_GL="egl")
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    code = "import sys; from pibb_tl.cli import main; sys.exit(main(sys.argv[1:]))"
    t = time.perf_counter()
    subprocess.run([sys.executable, "-c", code, "train", task, "--seed", str(seed), "--out", str(out), "--quiet"],
                   env=env, cwd=out.parent, capture_output=True, text=True)
    wall = time.perf_counter() - t
    result = json.loads((out / "result.json").read_text())
    result["command_s"] = wall
    return result


def _hundred_physics(task: str, theta: np.ndarray) -> float:
    """Wall time (s) of 100 physics episodes of ``theta``, 20 per batched call."""
    env = UR5eDMPEnv(task=task)
    batch = np.tile(theta, (20, 1))
    env.reset(seed=0)
    env.step_batch(batch[:1])
    t = time.perf_counter()
    for _ in range(5):
        env.reset(seed=0)
        env.step_batch(batch)
    env.close()
    return time.perf_counter() - t


def bench_training(rev: str, seeds: int) -> list[tuple[str, ...]]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        base = _baseline_tree(rev, Path(tempfile.mkdtemp(dir=tmp)))
        for task in TRAIN_TASKS:
            for seed in range(seeds):
                before = _train(task, seed, tmp / f"{task}-{seed}-before", str(base))
                after = _train(task, seed, tmp / f"{task}-{seed}-after", None)
                hundred = _hundred_physics(task, np.load(tmp / f"{task}-{seed}-after" / "theta.npy"))

                def verdict(r):
                    ok = "solved" if r.get("solved", r["satisfied"]) else "NOT solved"
                    # the bottle is fetched at the route's first region; a way on to G may pass over the other
                    preferred = r["route"][:1] == PREFERRED[task][:1]
                    return f"{ok}, {'-'.join(r['route'])}{'' if preferred else ' (not preferred)'}"

                fid = after["restarts"][after["best_restart"]]["fidelity"]
                first = fid["first_result"]
                gap = abs(first[fid["training"]] - first["physics"])
                rows.append((f"{task} seed {seed}",
                             f"{verdict(before)}, {before['updates']} upd, {before['wall_time_s']:.1f} s",
                             f"{verdict(after)}, {after['updates']} upd, {after['wall_time_s']:.1f} s",
                             f"{before['wall_time_s'] / after['wall_time_s']:.1f}x",
                             f"{hundred:.1f} s", f"{100 * after['wall_time_s'] / hundred:.0f}",
                             f"{gap:.1e} m" + "".join(f", went on in {f}" for f in fid["went_on"])))
    return rows


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--task", default="ur5e-reagent")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--train", action="store_true", help="also train the reagent tasks against --baseline")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--baseline", default="64ca5d7", help="git revision of the physics-only training")
    p.add_argument("--suite", action="store_true", help="also train the suite's UR5e tasks, plan against kinematic")
    p.add_argument("--suite-seeds", type=int, default=5)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--sets", nargs="+", default=None, help="only these suite sets (default: all)")
    args = p.parse_args()
    print("| episodes | cost | physics / kinematic | physics / plan |\n|---|---|---|---|")
    for row in bench_episodes(args.task, args.repeats):
        print("| " + " | ".join(row) + " |")
    if args.train:
        print(f"\n| training | before ({args.baseline}, physics only) | after (three fidelities) | before / after "
              "| 100 physics episodes of the result | training in physics episodes | plan vs physics "
              "robustness of the first result |\n|---|---|---|---|---|---|---|")
        for row in bench_training(args.baseline, args.seeds):
            print("| " + " | ".join(row) + " |", flush=True)
    if args.suite:
        print("\n| task (set) | satisfied (solved), plan / kinematic first | median wall (s), plan / kinematic | "
              "worst wall (s), plan / kinematic | kinematic / plan (median) | runs that went on in kinematic |"
              "\n|---|---|---|---|---|---|")
        for row in bench_suite_ur5e(args.suite_seeds, args.jobs, args.sets):
            print("| " + " | ".join(row) + " |", flush=True)


def suite_ur5e_tasks(sets: list[str] | None = None) -> list[tuple[str, str]]:
    """``(path or built-in name, set)`` of every UR5e task of the suite's sets (``sets``: only those) and of the
    built-ins."""
    import tomllib

    from pibb_tl.task import builtin_tasks

    found = [(str(f), f.parent.name) for f in sorted((ROOT / "benchmarks" / "suite").glob("*/*.toml"))
             if (sets is None or f.parent.name in sets) and tomllib.loads(f.read_text()).get("robot") == "ur5e"]
    return found + [(name, "built-in") for name in builtin_tasks() if name.startswith("ur5e")]


def bench_suite_ur5e(seeds: int, jobs: int, sets: list[str] | None = None) -> list[tuple[str, ...]]:
    import statistics
    from concurrent.futures import ThreadPoolExecutor

    from bench_suite import _run

    tasks = suite_ur5e_tasks(sets)
    work = [(t, s, f) for t, _ in tasks for s in range(seeds) for f in ("plan", "kinematic")]
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        runs = list(pool.map(lambda w: _run(ROOT, w[0], w[1], 900, {"fidelity": w[2]}), work))
    grouped: dict[tuple[str, str], list[dict]] = {}
    for (task, _, fidelity), run in zip(work, runs):
        grouped.setdefault((task, fidelity), []).append(run)
    rows = []
    for task, part in tasks:
        by = {f: grouped[task, f] for f in ("plan", "kinematic")}

        def sat(rs):
            ok = [r for r in rs if "error" not in r]
            return f"{sum(r['satisfied'] for r in ok)} ({sum(r['solved'] for r in ok)})/{len(rs)}"

        def walls(rs):
            return [r["wall_s"] for r in rs if "error" not in r] or [float("nan")]

        med = {f: statistics.median(walls(rs)) for f, rs in by.items()}
        went = sum(1 for r in by["plan"] if r.get("went_on"))
        rows.append((f"{Path(task).stem} ({part})", f"{sat(by['plan'])} / {sat(by['kinematic'])}",
                     f"{med['plan']:.1f} / {med['kinematic']:.1f}",
                     f"{max(walls(by['plan'])):.1f} / {max(walls(by['kinematic'])):.1f}",
                     f"{med['kinematic'] / med['plan']:.1f}x", f"{went}/{seeds}"))
    return rows


if __name__ == "__main__":
    main()
