"""Training speed: one command, prints markdown tables.

    python benchmarks/bench_training.py [--seeds 20] [--skip-ur5e]

Tables:

1. Case 1 in the paper's mode (satisfy cost, one PI^BB run, the paper's
   parameters): median wall time until the mean trajectory first satisfies the
   formula exactly, over ``--seeds`` seeds, against the paper's reported 6.94 s
   (measured on their machine; the ratio is theirs / ours). Target: <= 0.1 s.
2. The default (reliable) method: median wall time per task of a whole
   ``pibb_tl.train`` call (all restarts), with success and route; the UR5e
   task runs through the environment (one seed).
3. Where the time of one PI^BB update goes for case 1 (per-call costs measured
   in this run): the batch rollout, the smoothed robustness, the optimizer's
   update, as a share of a full update.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import pibb_tl
from pibb_tl.optim import PIBB
from pibb_tl.training import first_satisfied_update, make_cost_function, paper_task, settings_for

PAPER_CASE1_SECONDS = 6.94


def time_to_first_satisfaction(seed: int, max_updates: int = 1000) -> tuple[float | None, int | None]:
    """Wall time (s) and updates until the mean of a paper-mode run satisfies case 1.

    The run is timed as it is (its callback only reads the clock); which update
    first satisfied the formula exactly is found afterwards from the history,
    so the measurement adds no robustness evaluations to the timed loop.
    """
    task = paper_task("case1")
    cost_fn = make_cost_function(task, backend="kinematic")
    stamps: list[float] = []
    pibb = PIBB(task.n_params, seed=seed, config=settings_for(task, "paper").pibb)
    start = time.perf_counter()
    result = pibb.optimize(cost_fn, max_updates=max_updates, progress=False,
                           callback=lambda _: stamps.append(time.perf_counter() - start))
    first = first_satisfied_update(task, result.history.mean)
    return (None, None) if first is None else (stamps[first - 1], first)


def _per_call(fn, n: int = 500) -> float:
    fn()
    start = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - start) / n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--skip-ur5e", action="store_true", help="leave out the UR5e task (about 45 s)")
    args = parser.parse_args()

    times, updates = [], []
    for seed in range(args.seeds):
        t, u = time_to_first_satisfaction(seed)
        if t is not None:
            times.append(t)
            updates.append(u)
    median = statistics.median(times) if times else float("nan")
    print("## Case 1, paper mode: wall time to first exact satisfaction\n")
    print("| seeds | satisfied | median updates | median wall time [s] | paper [s] | speed-up |")
    print("|---|---|---|---|---|---|")
    print(f"| {args.seeds} | {len(times)}/{args.seeds} | {statistics.median(updates) if updates else '-'} "
          f"| {median:.4f} | {PAPER_CASE1_SECONDS} | {PAPER_CASE1_SECONDS / median:.0f}x |\n")

    print("## Default (reliable) method: wall time of `pibb_tl.train` per task\n")
    print("| task | seeds | satisfied | routes (first region) | median updates | median wall time [s] |")
    print("|---|---|---|---|---|---|")
    tasks = [("case1", args.seeds), ("case2-prefer-a", args.seeds), ("case2-prefer-b", args.seeds)]
    if not args.skip_ur5e:
        tasks.append(("ur5e-reagent", 1))
    for name, seeds in tasks:
        results = [pibb_tl.train(name, seed=s, progress=False) for s in range(seeds)]
        routes = [r.route[0] if r.route else "-" for r in results]
        route_text = ", ".join(f"{k}: {routes.count(k)}" for k in sorted(set(routes)))
        print(f"| {name} | {seeds} | {sum(r.satisfied for r in results)}/{seeds} | {route_text} "
              f"| {statistics.median(r.updates for r in results):.0f} "
              f"| {statistics.median(r.wall_time_s for r in results):.3f} |")

    task = paper_task("case1")
    rng = np.random.default_rng(0)
    thetas = rng.normal(scale=50.0, size=(20, task.n_params))
    Y = task.dmp.positions(thetas)
    smooth = task.evaluator(smooth=True)
    rollout = _per_call(lambda: task.dmp.positions(thetas))
    robustness = _per_call(lambda: smooth(Y))
    mean_eval = _per_call(lambda: task.cost(task.dmp.positions(thetas[:1])))
    pibb = PIBB(task.n_params, seed=0)
    costs = rng.random(20)

    def one_update() -> None:
        samples = pibb.ask()
        pibb.tell(samples, costs)

    update = _per_call(one_update)
    total = rollout + robustness + mean_eval + update
    print("\n## Case 1: cost of one PI^BB update (M = 20, T = 101, D = 2)\n")
    print("| part | time per update [us] | share |")
    print("|---|---|---|")
    for part, value in [("DMP rollout of 20 samples (one matrix product)", rollout),
                        ("smoothed robustness of 20 samples", robustness),
                        ("cost of the mean (1 rollout + robustness)", mean_eval),
                        ("PI^BB ask + tell (sampling, weights, eigh)", update)]:
        print(f"| {part} | {value * 1e6:.1f} | {value / total:.0%} |")
    print(f"| total | {total * 1e6:.1f} | 100% |")


if __name__ == "__main__":
    main()
