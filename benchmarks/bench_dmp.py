"""DMP rollouts per second: pibb_tl's DMP against movement_primitives' DMP.

Same settings for both, measured in the same run: 2-D, kappa = 10 basis
functions per dimension, duration 1 s, dt = 0.01 s (101 samples), batches of
M = 20 parameter vectors (one PI^BB update). pibb_tl computes a batch as one
matrix product with a response matrix precomputed in the constructor;
movement_primitives integrates each rollout (its default step function, at
its default internal step int_dt = 0.001 s).

Run: ``python benchmarks/bench_dmp.py [--seconds S]``; prints a markdown table.
"""

from __future__ import annotations

import argparse
import platform
import time
from typing import Callable

import numpy as np

from pibb_tl.dmp import DMP

START = np.array([0.0, 0.0])
GOAL = np.array([1.0, 1.0])
N_DIMS, N_BASIS, DURATION, DT, M = 2, 10, 1.0, 0.01, 20


def rate(fn: Callable[[], object], rollouts_per_call: int, seconds: float) -> float:
    """Best-of-5 rollouts per second of ``fn`` over about ``seconds`` in total."""
    fn()  # warm-up (caches, lazy imports)
    t0 = time.perf_counter()
    fn()
    once = max(time.perf_counter() - t0, 1e-7)
    calls = max(1, int(seconds / 5 / once))
    best = 0.0
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        elapsed = time.perf_counter() - t0
        best = max(best, calls * rollouts_per_call / elapsed)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="time budget per measurement")
    args = parser.parse_args()
    thetas = np.random.default_rng(0).normal(0.0, np.sqrt(0.05), (M, N_DIMS * N_BASIS)) * 50.0

    t0 = time.perf_counter()
    ours = DMP(START, GOAL, duration=DURATION, dt=DT, n_basis=N_BASIS)
    build_ms = (time.perf_counter() - t0) * 1e3

    rows: list[tuple[str, float]] = [
        ("pibb_tl DMP.positions, batch M=20", rate(lambda: ours.positions(thetas), M, args.seconds)),
        ("pibb_tl DMP.rollout (pos+vel+acc), batch M=20", rate(lambda: ours.rollout(thetas), M, args.seconds)),
        ("pibb_tl DMP.positions, single M=1", rate(lambda: ours.positions(thetas[0]), 1, args.seconds)),
    ]

    mp_note = ""
    try:
        import movement_primitives
        from movement_primitives.dmp import DMP as MPDMP
        from movement_primitives.dmp._dmp import DEFAULT_DMP_STEP_FUNCTION
    except ImportError:
        mp_note = "movement_primitives not installed (pip install pibb-tl[bench])"
    else:
        theirs = MPDMP(n_dims=N_DIMS, execution_time=DURATION, dt=DT, n_weights_per_dim=N_BASIS)
        theirs.configure(start_y=START, goal_y=GOAL)

        def mp_batch(step: str) -> Callable[[], object]:
            def run() -> None:
                for w in thetas:
                    theirs.set_weights(w)
                    theirs.open_loop(step_function=step)
            return run

        T, Y = theirs.open_loop()
        assert Y.shape == (ours.n_steps, N_DIMS), Y.shape
        mp_note = f"movement_primitives {movement_primitives.__version__}, default step function {DEFAULT_DMP_STEP_FUNCTION!r}"
        rows.append((f"movement_primitives DMP.open_loop ({DEFAULT_DMP_STEP_FUNCTION}), M=20",
                     rate(mp_batch(DEFAULT_DMP_STEP_FUNCTION), M, args.seconds)))
        if DEFAULT_DMP_STEP_FUNCTION != "euler":
            rows.append(("movement_primitives DMP.open_loop (euler), M=20", rate(mp_batch("euler"), M, args.seconds)))

    print(f"DMP rollouts per second: {N_DIMS}-D, kappa={N_BASIS}, {ours.n_steps} steps "
          f"(duration {DURATION} s, dt {DT} s); numpy {np.__version__}, Python {platform.python_version()}, "
          f"{platform.machine()}")
    if mp_note:
        print(f"({mp_note})")
    print(f"pibb_tl DMP construction (response matrix): {build_ms:.1f} ms, once per task\n")
    reference = rows[0][1]
    mp_rows = [r for r in rows if r[0].startswith("movement_primitives")]
    print("| implementation | rollouts/s | pibb_tl batch / this |")
    print("|---|---:|---:|")
    for name, value in rows:
        print(f"| {name} | {value:,.0f} | {reference / value:,.1f}x |")
    if mp_rows:
        print(f"\nRatio, pibb_tl batched positions / {mp_rows[0][0]}: {reference / mp_rows[0][1]:,.0f}x")


if __name__ == "__main__":
    main()
