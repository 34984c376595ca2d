#!/usr/bin/env python3
"""Training from a demonstration against training from theta = 0, on the task suite.

    python benchmarks/bench_demo_init.py [--seeds 5] [--noise 2.0] [--ur5e] [--jobs 1]

For every point task of ``benchmarks/suite/*/`` (with ``--ur5e`` the UR5e tasks
too) and seeds ``0..N-1``, three runs of ``pibb_tl.train`` with its defaults
(what ``pibb-tl train`` does):

``theta = 0``
    the task as it is;
``hand-drawn demo``
    ``--init NAME.path.csv``: the suite's hand-drawn satisfying path (straight
    segments between a dozen waypoints, corners included);
``rough demo``
    ``--init`` a rough copy of it: every waypoint but the first and the last
    displaced by Gaussian noise of standard deviation ``noise x r`` per
    coordinate (``r`` the task's feature size, the smallest region the
    formula names; seed = the run's seed). Most of these no longer satisfy
    the formula (the column "rough demo satisfied" counts those that do).

**Rollouts to satisfaction** are the rollouts a run spent before the first
PI^BB update whose mean satisfies the formula exactly (on the planned path),
the rollouts of earlier restarts that never got there included; a run that
never gets there counts as its total. The initial mean (the demo's fit) is not
a rollout of the run, so a satisfying demo costs one update (21 rollouts).
Every run starts from scratch (no checkpoints). Prints a markdown table (the
median over the seeds and the runs satisfied at the end).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SUITE = HERE / "suite"


def rollouts_to_satisfaction(result) -> int:
    """Rollouts before the first update whose mean satisfied, over the restarts in order."""
    spent = 0
    for r in result.restarts:
        if r.first_satisfied_update is not None:
            per_update = r.rollouts / max(r.updates, 1)
            return spent + int(round(r.first_satisfied_update * per_update))
        spent += r.rollouts
    return spent


def rough_demo(task, path: Path, noise: float, seed: int, out: Path) -> tuple[Path, bool]:
    """Write the rough copy of the hand-drawn path; also whether its fit satisfies the task."""
    from pibb_tl.task import read_demo, write_demo

    demo = read_demo(path, task.dimension)
    Y = demo.positions.copy()
    rng = np.random.default_rng(seed)
    Y[1:-1] += rng.normal(0.0, noise * task.scales.feature, Y[1:-1].shape)
    write_demo(out, demo.times, Y)
    theta = task.dmp.fit(Y, times=demo.times)
    return out, bool(task.robustness(task.dmp.positions(theta)) > 0)


def one(job: tuple[str, int, float]) -> dict:
    """The three runs of one task and seed."""
    toml, seed, noise = job
    import pibb_tl
    from pibb_tl.task import with_demo
    from pibb_tl.training import evaluate, train

    task = pibb_tl.load_task(toml)
    hand = Path(toml).with_suffix(".path.csv")
    row: dict = {"task": Path(toml).stem, "seed": seed}
    with tempfile.TemporaryDirectory() as tmp:
        rough, rough_ok = rough_demo(task, hand, noise, seed, Path(tmp) / "rough.csv")
        row["rough_satisfied"] = rough_ok
        for label, t in (("zero", task), ("hand", with_demo(task, hand)), ("rough", with_demo(task, rough))):
            result = train(t, seed=seed, progress=False)
            ok = bool(result.satisfied)
            if task.robot == "ur5e":  # no arm contact either, as bench_suite requires
                ok = ok and int(evaluate(result.task, result.theta).get("contacts", 0)) == 0
            row[label] = {"to_sat": rollouts_to_satisfaction(result), "total": result.rollouts, "satisfied": ok}
    return row


def table(rows: list[dict], seeds: int, noise: float) -> str:
    def cell(runs: list[dict]) -> str:
        med = statistics.median(r["to_sat"] for r in runs)
        return f"{med:.0f} ({sum(r['satisfied'] for r in runs)}/{len(runs)})"

    lines = [
        f"Median rollouts to satisfaction over {seeds} seeds (runs satisfied at the end); "
        f"rough demo = hand-drawn waypoints + N(0, ({noise:g} r)^2) noise.",
        "",
        "| task | theta = 0 | hand-drawn demo | rough demo | rough demo satisfied | ratio theta=0 / rough "
        "| total rollouts theta = 0 / rough |",
        "|---|---|---|---|---|---|---|",
    ]
    by_task: dict[str, list[dict]] = {}
    for r in rows:
        by_task.setdefault(r["task"], []).append(r)
    fewer = 0
    all_zero, all_rough = [], []
    for name, runs in by_task.items():
        zero = [r["zero"] for r in runs]
        hand = [r["hand"] for r in runs]
        rough = [r["rough"] for r in runs]
        mz = statistics.median(r["to_sat"] for r in zero)
        mr = statistics.median(r["to_sat"] for r in rough)
        fewer += mr < mz
        all_zero += [r["to_sat"] for r in zero]
        all_rough += [r["to_sat"] for r in rough]
        lines.append(f"| {name} | {cell(zero)} | {cell(hand)} | {cell(rough)} | "
                     f"{sum(r['rough_satisfied'] for r in runs)}/{len(runs)} | {mz / max(mr, 1):.1f}x | "
                     f"{statistics.median(r['total'] for r in zero):.0f} / "
                     f"{statistics.median(r['total'] for r in rough):.0f} |")
    lines.append(f"| **all** | {statistics.median(all_zero):.0f} | | {statistics.median(all_rough):.0f} | | "
                 f"{statistics.median(all_zero) / max(statistics.median(all_rough), 1):.1f}x | |")
    lines += ["", f"The rough demo needs fewer rollouts (median) than theta = 0 on {fewer} of {len(by_task)} tasks."]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--noise", type=float, default=2.0, help="waypoint noise of the rough demo, in feature sizes")
    parser.add_argument("--ur5e", action="store_true", help="the UR5e suite tasks too (minutes per run)")
    parser.add_argument("--jobs", type=int, default=1, help="processes at once")
    args = parser.parse_args()
    import pibb_tl

    files = sorted(SUITE.glob("*/*.toml"))
    files = [f for f in files if args.ur5e or pibb_tl.load_task(f).robot == "point"]
    jobs = [(str(f), s, args.noise) for f in files for s in range(args.seeds)]
    if args.jobs > 1:
        with ProcessPoolExecutor(args.jobs) as pool:
            rows = list(pool.map(one, jobs))
    else:
        rows = [one(j) for j in jobs]
    print(f"{len(files)} suite tasks, {args.seeds} seeds, {os.cpu_count()} CPUs, python {sys.version.split()[0]}\n")
    print(table(rows, args.seeds, args.noise))


if __name__ == "__main__":
    main()
