#!/usr/bin/env python3
"""Exploration that adapts against the fixed exploration it replaced, on the suite's point tasks.

    python benchmarks/bench_exploration.py      # about a minute on 2 CPUs

The default (docs/training.md, "Exploration that adapts"): the exploration
starts at ``0.05 L``, PI^BB's covariance update may shrink it to
``min(0.05 L, 0.5 r)``, and after every ``stall_updates`` (10) updates
without a better mean it starts from ``0.05 L`` again. The baseline, measured
in the same run, is the rule before it: ``lambda_min = lambda_init`` (the
exploration never shrinks) and no growth. For every point task of
``benchmarks/suite/*/`` and seeds 0-4, ``pibb_tl.train`` with each; prints a
markdown table: runs satisfied, median exact robustness (m), median wall time
of ``train``, and the ratio of the median wall times. The UR5e tasks
(seconds to a minute a run) are in ``bench_suite.py``'s tables.
"""

from __future__ import annotations

import glob
import statistics
import time
from pathlib import Path

import pibb_tl
from pibb_tl.training import train

SUITE = Path(__file__).resolve().parent / "suite"
SEEDS = 5
#: A stall that never comes (a ``None`` override would mean "the default").
NEVER = 10**9


def _runs(task, **overrides) -> list[tuple[bool, float, float]]:
    runs = []
    for seed in range(SEEDS):
        t0 = time.perf_counter()
        result = train(task, seed=seed, progress=False, **overrides)
        runs.append((result.satisfied, result.robustness, time.perf_counter() - t0))
    return runs


def main() -> None:
    print("| task | fixed (before): satisfied, median robustness, median wall | adaptive (default): the same "
          "| wall ratio fixed / adaptive |")
    print("|---|---|---|---|")
    totals = {"fixed": 0, "adaptive": 0}
    n = 0
    for f in sorted(glob.glob(str(SUITE / "*" / "*.toml"))):
        task = pibb_tl.load_task(f)
        if task.robot_spec.simulated:
            continue
        lam = task.scales.exploration_variance
        variants = {"fixed": _runs(task, lambda_min=lam, stall_updates=NEVER), "adaptive": _runs(task)}
        cells = []
        for label, runs in variants.items():
            totals[label] += sum(r[0] for r in runs)
            cells.append(f"{sum(r[0] for r in runs)}/{SEEDS}, {statistics.median(r[1] for r in runs):+.4f}, "
                         f"{statistics.median(r[2] for r in runs):.2f} s")
        ratio = statistics.median(r[2] for r in variants["fixed"]) / statistics.median(
            r[2] for r in variants["adaptive"])
        n += SEEDS
        print(f"| {Path(f).parent.name}/{task.name} | {cells[0]} | {cells[1]} | {ratio:.2f} |", flush=True)
    print(f"| **all** | **{totals['fixed']}/{n}** | **{totals['adaptive']}/{n}** | |")


if __name__ == "__main__":
    main()
