#!/usr/bin/env python3
"""The exploration floor: the defaults against ``lambda_min = min(0.05 L, 0.5 r)^2``, on the suite's point tasks.

    python benchmarks/bench_exploration_floor.py      # about 30 s on 2 CPUs

A diagnostic for a candidate rule (docs/training.md, "How the defaults were
judged", heldout3): the default exploration std never falls below its start,
``0.05 L``; the candidate lets PI^BB's covariance adaptation shrink it to half
the task's feature size ``r``. For every point task of ``benchmarks/suite/*/``
and seeds 0-4, ``pibb_tl.train`` with the defaults and with the candidate
``lambda_min`` (``lambda_init`` unchanged). Prints a markdown table: runs
satisfied, median exact robustness (m), median wall time of ``train``.
The UR5e tasks take minutes a run and are left out.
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
FLOOR_FRACTION = 0.5


def main() -> None:
    print("| task | defaults: satisfied, median robustness, median wall | floor min(0.05 L, 0.5 r): the same |")
    print("|---|---|---|")
    totals = {"default": 0, "floor": 0}
    n = 0
    for f in sorted(glob.glob(str(SUITE / "*" / "*.toml"))):
        task = pibb_tl.load_task(f)
        if task.robot != "point":
            continue
        scales = task.scales
        floor = min(scales.exploration_std, FLOOR_FRACTION * scales.feature) ** 2
        cells = []
        for label, overrides in (("default", {}), ("floor", {"lambda_min": floor})):
            runs = []
            for seed in range(SEEDS):
                t0 = time.perf_counter()
                result = train(task, seed=seed, progress=False, **overrides)
                runs.append((result.satisfied, result.robustness, time.perf_counter() - t0))
            totals[label] += sum(r[0] for r in runs)
            cells.append(f"{sum(r[0] for r in runs)}/{SEEDS}, {statistics.median(r[1] for r in runs):+.4f}, "
                         f"{statistics.median(r[2] for r in runs):.2f} s")
        n += SEEDS
        print(f"| {Path(f).parent.name}/{task.name} | {cells[0]} | {cells[1]} |", flush=True)
    print(f"| **all** | **{totals['default']}/{n}** | **{totals['floor']}/{n}** |")


if __name__ == "__main__":
    main()
