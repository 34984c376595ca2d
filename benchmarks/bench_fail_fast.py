#!/usr/bin/env python3
"""Fail fast: how long a run that cannot succeed takes, and what it says.

    python benchmarks/bench_fail_fast.py [--seeds 1]       # about a minute on 2 cores

Trains ``benchmarks/fail_fast/ur5e-impossible.toml`` (a UR5e task no path
satisfies: two 6 cm boxes 0.27 m apart held at the same time) with the
defaults of ``pibb-tl train``, and an impossible point task of the same kind
(``impossible-point.toml``).
Such a run goes through its whole budget, ``(restarts + extra_restarts) x
max_updates`` updates (8 x 300 by default: docs/training.md, "Why a run
failed"). Prints a markdown table: wall time against the 5-minute budget the
docs promise for a UR5e run, updates against the budget, and the binding
parts of the formula the result names (``result.json``'s ``diagnosis``).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import pibb_tl
from pibb_tl.training import DEFAULT_EXTRA_RESTARTS, DEFAULT_MAX_UPDATES, DEFAULT_RESTARTS, train

HERE = Path(__file__).resolve().parent
UR5E_BUDGET_S = 300.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=1)
    args = parser.parse_args()
    budget = (DEFAULT_RESTARTS + DEFAULT_EXTRA_RESTARTS) * DEFAULT_MAX_UPDATES
    print("| task | seed | satisfied | updates (budget) | wall time (s) | binding parts named |")
    print("|---|---|---|---|---|---|")
    for path in (HERE / "fail_fast" / "ur5e-impossible.toml", HERE / "fail_fast" / "impossible-point.toml"):
        task = pibb_tl.load_task(path)
        for seed in range(args.seeds):
            start = time.perf_counter()
            result = train(task, seed=seed, progress=False)
            wall = time.perf_counter() - start
            limit = f" (budget {UR5E_BUDGET_S:.0f})" if task.robot_spec.simulated else ""
            named = "; ".join(f.message for f in result.findings[:3])
            print(f"| {task.name} | {seed} | {result.satisfied} | {result.updates} ({budget}) | {wall:.1f}{limit} "
                  f"| {named} |", flush=True)


if __name__ == "__main__":
    main()
