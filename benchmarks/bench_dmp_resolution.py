#!/usr/bin/env python3
"""When 10 basis functions per dimension stop being enough: the DMP family against the paths tasks need.

    python benchmarks/bench_dmp_resolution.py      # about 20 s

Two tables (markdown):

1. **The suite's hand-drawn paths.** Every task of ``benchmarks/suite/*/``
   comes with a path that satisfies it (``NAME.path.csv``). Its
   least-squares fit by the task's DMP with 5, 10, 20 and 40 basis functions
   per dimension: the largest distance between the fit and the drawn path,
   in units of the task's feature size ``r``, and whether the fitted path
   still satisfies the formula (its exact robustness on the planned path; on
   the UR5e the whole arm is not measured here). 10 is the default.
2. **Places in order.** A path through ``K`` places on a circle of radius
   ``L / 2``, visited in order in ``duration`` seconds (a star polygon, the
   hardest order for a smooth path), fitted with ``n`` basis functions: the
   largest miss of a place's centre, in units of the place's radius
   ``0.05 L``, for ``K`` = 2..12 and ``n`` = 5..40. A miss above 1 means the
   family cannot pass through every place even when the rest is free.

The finding these measure (docs/training.md, "The DMP's resolution"): the
family is the limit where the path must turn more often than about once per
basis function; ``pibb-tl explain`` says so when a failed run's task has a
path round its obstacles that the DMP cannot follow (``diagnose``).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

import pibb_tl
from pibb_tl.dmp import DMP

SUITE = Path(__file__).resolve().parent / "suite"
BASES = (5, 10, 20, 40)


def _fit_error(dmp: DMP, times: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, float]:
    theta = dmp.fit(points, times=times)
    Y = dmp.positions(theta)
    drawn = np.stack([np.interp(dmp.times, times, points[:, d]) for d in range(points.shape[1])], axis=1)
    return Y, float(np.linalg.norm(Y - drawn, axis=1).max())


def suite_table() -> None:
    print("| task | r (m) | " + " | ".join(f"{n} basis: miss / r, satisfied" for n in BASES) + " |")
    print("|---|---|" + "---|" * len(BASES))
    for f in sorted(SUITE.glob("*/*.toml")):
        task = pibb_tl.load_task(f)
        data = np.loadtxt(f.with_suffix(".path.csv"), delimiter=",", skiprows=1, ndmin=2)
        cells = []
        for n in BASES:
            dmp = task.replace(**{"dmp.basis": n}).dmp
            Y, miss = _fit_error(dmp, data[:, 0], data[:, 1:])
            cells.append(f"{miss / task.scales.feature:.2f}, {'yes' if task.robustness(Y) > 0 else 'no'}")
        print(f"| {f.parent.name}/{task.name} | {task.scales.feature:.3f} | " + " | ".join(cells) + " |", flush=True)


def places_table(L: float = 1.0, duration: float = 4.0) -> None:
    ks = range(2, 13)
    print()
    print("| places K | " + " | ".join(f"{n} basis" for n in BASES) + " |")
    print("|---|" + "---|" * len(BASES))
    radius = 0.05 * L
    for k in ks:
        # a star polygon: the largest step round the circle that still visits every place once
        step = max(s for s in range(1, (k + 1) // 2 + 1) if math.gcd(s, k) == 1)
        angles = 2 * np.pi * ((np.arange(k) * step) % k) / k
        centres = (L / 2) * np.stack([np.cos(angles), np.sin(angles)], axis=1)
        start, goal = centres[0] - [0.2 * L, 0.0], centres[-1] + [0.0, 0.2 * L]
        points = np.vstack([start, centres, goal])
        times = np.linspace(0.0, duration, len(points))
        cells = []
        for n in BASES:
            dmp = DMP(start, goal, duration=duration, dt=0.01, n_basis=n, scaling="length")
            Y, _ = _fit_error(dmp, times, points)
            miss = max(float(np.linalg.norm(Y - c, axis=1).min()) for c in centres)
            cells.append(f"{miss / radius:.2f}")
        print(f"| {k} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    suite_table()
    places_table()
