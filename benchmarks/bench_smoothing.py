#!/usr/bin/env python3
"""Tight smoothing at the end of a restart, against none, on the suite's holds and tightest tasks.

    python benchmarks/bench_smoothing.py [--seeds 3]     # about 5 minutes on 2 CPUs

The default (docs/training.md, "Smoothing that is tight where it matters"):
a restart whose result is solved goes on for ``patience`` updates with
``k1 = k2`` four times the task's (``TrainSettings.tightening``), and keeps
that refinement only where the physics judges it solved and more robust.
The baseline, in the same run, is the same training without it
(``tightening=0``: off; a ``None`` override means "the default"). The
tasks: the suite's holds in small features (``G[a,b] W``:
``ur5e-wash-dwell``, ``ur5e-probe-socket``, ``ur5e-glue-dot``,
``glue-line-wait``) and its two smallest features (``small-gate``,
``micro-cell-sequence``). Prints a markdown table per task: runs satisfied,
median exact robustness (m), median smoothed robustness (m, the task's own
``k``: the gap between the two is what the rule is about), median wall time
of ``train`` and the ratio of the wall times.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from pibb_tl.training import train

SUITE = Path(__file__).resolve().parent / "suite"
TASKS = ("heldout3/ur5e-wash-dwell", "heldout4/ur5e-probe-socket", "heldout4/ur5e-glue-dot",
         "heldout3/glue-line-wait", "tune/small-gate", "heldout/micro-cell-sequence")


def _runs(path: Path, seeds: int, **overrides) -> list[tuple[bool, float, float, float]]:
    out = []
    for seed in range(seeds):
        t0 = time.perf_counter()
        result = train(str(path), seed=seed, progress=False, **overrides)
        out.append((result.solved, result.robustness, result.smooth_robustness, time.perf_counter() - t0))
    return out


def _cell(runs: list[tuple[bool, float, float, float]]) -> str:
    return (f"{sum(r[0] for r in runs)}/{len(runs)}, {statistics.median(r[1] for r in runs):+.4f}, "
            f"{statistics.median(r[2] for r in runs):+.4f}, {statistics.median(r[3] for r in runs):.1f} s")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=3)
    args = parser.parse_args()
    print("| task | none: solved, exact, smoothed, wall | tight (default): the same | wall ratio tight / none |")
    print("|---|---|---|---|")
    for name in TASKS:
        path = SUITE / f"{name}.toml"
        none, tight = _runs(path, args.seeds, tightening=0), _runs(path, args.seeds)
        ratio = statistics.median(r[3] for r in tight) / statistics.median(r[3] for r in none)
        print(f"| {name} | {_cell(none)} | {_cell(tight)} | {ratio:.2f} |", flush=True)


if __name__ == "__main__":
    main()
