"""Robustness throughput: pibb_tl (exact and smoothed, batched) vs rtamt (offline, per trace).

Run ``python benchmarks/bench_robustness.py`` (add ``--quick`` for fewer
repeats). For each formula and trace length it evaluates the same 20 traces
with both libraries in the same run and prints per-trace times, the speed-up
of our exact robustness over rtamt, and the largest |difference| of the
values at t = 0.

Fairness notes:

* Our timings start from the raw trajectories ``Y (20, T, 2)``, region signed
  distances included; rtamt is handed the per-step predicate values of the
  regions as input signals (``a``, ``b``, ``o1`` ...), so only its temporal
  logic is timed.
* rtamt has no "then": ``A T B`` is written ``eventually(a and
  not(next(not(eventually(b)))))``, the same function (``b`` strictly after
  ``a``). rtamt's ``next`` is +inf at the last sample, so the double negation
  makes the empty "later" -inf there, where we give -rho_max; values are
  compared after clipping to +-rho_max. (``eventually[1,T](b)`` would say the
  same, but in rtamt 0.4 a bounded operator corrupts a variable shared with
  another conjunct: IndexError in ``until``.)
* rtamt has no weights: case 2 is timed with our weighted formula, and the
  value difference is taken against our unweighted twin of it.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from dataclasses import dataclass

import numpy as np

from pibb_tl.logic import parse
from pibb_tl.regions import Sphere

RHO_MAX = 1e3
M = 20

CASE1 = {"A": Sphere((0.25, 0.75), 0.10), "B": Sphere((0.75, 0.30), 0.10),
         "O1": Sphere((0.55, 0.60), 0.10), "O2": Sphere((0.30, 0.30), 0.10)}
CASE2 = {"A": Sphere((0.20, 0.75), 0.12), "B": Sphere((0.75, 0.20), 0.12),
         "G": Sphere((1.00, 1.00), 0.10), "O": Sphere((0.50, 0.50), 0.20)}


@dataclass
class Case:
    label: str
    ours: str
    rtamt: str
    regions: dict
    twin: str | None = None  # our formula with rtamt's meaning, if ours differs (weights)


CASES = [
    Case("case 1", "(A T B) & (!B U A) & G (!O1 & !O2)",
         "(eventually(a and (not(next(not(eventually(b))))))) and ((not b) until a) and (always((not o1) and (not o2)))",
         CASE1),
    Case("case 2 (wA=1, wB=2)", "(F A @1 | F B @2) & F G & (!G U (A | B)) & G !O",
         "((eventually(a)) or (eventually(b))) and (eventually(g)) and ((not g) until (a or b)) and (always(not o))",
         CASE2, twin="(F A | F B) & F G & (!G U (A | B)) & G !O"),
    Case("G (x > 0) & F (y < 1)", "G (x > 0) & F (y < 1)", "(always(x > 0)) and (eventually(y < 1))", {}),
    Case("!(x > 0.5) U (y > 0.5)", "!(x > 0.5) U (y > 0.5)", "(not(x > 0.5)) until (y > 0.5)", {}),
]


def traces(T: int, seed: int = 0) -> np.ndarray:
    """20 smooth random paths from (0, 0) to (1, 1), like PI^BB's DMP samples."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, T)[None, :, None]
    base = s * np.ones((M, 1, 2))
    bumps = sum(rng.normal(0, 0.25, (M, 1, 2)) * np.sin((i + 1) * np.pi * s) for i in range(3))
    return base + bumps


class Given:
    """A "region" that hands back precomputed signed distances: our logic alone, on rtamt's inputs."""

    def __init__(self, sd: np.ndarray) -> None:
        self.sd = sd
        self.dimension = 2

    def signed_distance(self, P: np.ndarray) -> np.ndarray:
        return self.sd


def best_time(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def rtamt_spec(case: Case, T: int):
    import rtamt

    spec = rtamt.StlDiscreteTimeSpecification()
    names = [n.lower() for n in case.regions] or ["x", "y"]
    for n in names:
        spec.declare_var(n, "float")
    spec.spec = case.rtamt
    spec.parse()
    return spec, names


def rtamt_inputs(case: Case, Y: np.ndarray) -> list[dict]:
    """Per trace: rtamt's dataset, floats (rtamt mis-evaluates int samples)."""
    out = []
    for y in Y:
        d = {"time": list(range(len(y)))}
        if case.regions:
            for name, region in case.regions.items():
                d[name.lower()] = (-region.signed_distance(y)).tolist()
        else:
            d["x"], d["y"] = y[:, 0].tolist(), y[:, 1].tolist()
        out.append(d)
    return out


def run(quick: bool) -> list[dict]:
    rows = []
    for case in CASES:
        f = parse(case.ours, names=case.regions or None)
        exact = f.compile(regions=case.regions)
        smooth = f.compile(regions=case.regions, smooth=True)
        twin = parse(case.twin).compile(regions=case.regions) if case.twin else exact
        for T in (100, 500):
            Y = traces(T)
            reps = 20 if quick else 200
            t_exact = best_time(lambda: exact(Y), reps) / M
            t_smooth = best_time(lambda: smooth(Y), reps) / M
            if case.regions:
                given = {n: Given(r.signed_distance(Y)) for n, r in case.regions.items()}
                logic = f.compile(regions=given)
                t_logic = best_time(lambda: logic(Y), reps) / M
            else:
                t_logic = t_exact  # rtamt computes the comparisons itself, as we do
            spec, _ = rtamt_spec(case, T)
            data = rtamt_inputs(case, Y)
            values = []

            def rt():
                values.clear()
                for d in data:
                    values.append(spec.evaluate(d)[0][1])

            t_rt = best_time(rt, 2 if quick else 5) / M
            theirs = np.clip(np.array(values, dtype=float), -RHO_MAX, RHO_MAX)
            diff = float(np.max(np.abs(twin(Y) - theirs)))
            rows.append(dict(formula=case.label, T=T, exact_us=t_exact * 1e6, logic_us=t_logic * 1e6,
                             smooth_us=t_smooth * 1e6, rtamt_us=t_rt * 1e6, speedup=t_rt / t_logic,
                             speedup_y=t_rt / t_exact, diff=diff))
    return rows


def print_table(rows: list[dict]) -> None:
    head = (f"{'formula':<24} {'T':>4} {'exact':>8} {'exact':>8} {'smooth':>8} {'rtamt':>8} "
            f"{'speed-up':>9} {'speed-up':>9} {'max|diff|':>10}")
    sub = (f"{'':<24} {'':>4} {'from Y':>8} {'logic':>8} {'from Y':>8} {'':>8} {'logic':>9} {'from Y':>9} {'vs rtamt':>10}")
    print(head)
    print(sub)
    print("-" * len(head))
    for r in rows:
        print(f"{r['formula']:<24} {r['T']:>4} {r['exact_us']:>8.2f} {r['logic_us']:>8.2f} {r['smooth_us']:>8.2f} "
              f"{r['rtamt_us']:>8.1f} {r['speedup']:>8.0f}x {r['speedup_y']:>8.0f}x {r['diff']:>10.2e}")
    print(f"\nmicroseconds per trace (batches of {M}, best of N). 'from Y': from raw trajectories, region")
    print("signed distances included; 'logic': same inputs as rtamt (region predicates precomputed).")
    print("speed-up = rtamt / ours, exact robustness; max|diff| = largest |ours - rtamt| at t = 0.")


# ----------------------------------------------------------------------------- k1/k2 measurement
def _pibb_case1(k: float, seed: int, max_updates: int = 200) -> tuple[int | None, int | None, float]:
    """PI^BB (paper defaults) on case 1 with cost ``max(0, -rho~)``.

    Returns the first update after which the mean trajectory satisfies the
    task (exact robustness > 0), the first after which its smoothed cost is 0
    (SPEC's convergence), and the wall time to the latter (or to the budget).
    """
    from pibb_tl.dmp import DMP
    from pibb_tl.pibb import PIBB

    t0 = time.perf_counter()
    dmp = DMP(start=(0.0, 0.0), goal=(1.0, 1.0), duration=1.0, dt=0.01)
    f = parse(CASES[0].ours)
    smooth = f.compile(regions=CASE1, smooth=True, k1=k, k2=k)
    exact = f.compile(regions=CASE1)
    opt = PIBB(dmp.n_params, seed=seed)
    satisfied = None
    for update in range(1, max_updates + 1):
        thetas = opt.ask()
        opt.tell(thetas, np.maximum(0.0, -smooth(dmp.positions(thetas))))
        mean_path = dmp.positions(opt.mean[None])
        if satisfied is None and exact(mean_path)[0] > 0:
            satisfied = update
        if smooth(mean_path)[0] >= 0:
            return satisfied, update, time.perf_counter() - t0
    return satisfied, None, time.perf_counter() - t0


def k_sweep(ks=(5, 10, 20, 30, 50, 75, 100, 200), seeds=range(10)) -> None:
    print(f"PI^BB on case 1, paper defaults, {len(seeds)} seeds, budget 200 updates, cost max(0, -rho~)")
    print(f"{'k1 = k2':>8} {'satisfied':>10} {'median upd':>11} {'converged':>10} {'median upd':>11} {'median s':>9}")
    for k in ks:
        runs = [_pibb_case1(float(k), seed) for seed in seeds]
        sat = [r[0] for r in runs if r[0] is not None]
        conv = [r[1] for r in runs if r[1] is not None]
        med = lambda v: f"{np.median(v):.0f}" if v else "-"  # noqa: E731
        secs = float(np.median([r[2] for r in runs]))
        print(f"{k:>8} {len(sat):>6}/{len(runs):<3} {med(sat):>11} {len(conv):>6}/{len(runs):<3} {med(conv):>11} {secs:>9.3f}")
    print("satisfied: exact robustness of the mean > 0; converged: smoothed cost of the mean = 0 (SPEC)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    ap.add_argument("--k-sweep", action="store_true",
                    help="measure PI^BB on case 1 for several k1 = k2 (10 seeds each) instead")
    args = ap.parse_args(argv)
    if args.k_sweep:
        k_sweep()
        return 0
    try:
        import rtamt  # noqa: F401
    except ImportError:
        print("rtamt is not installed: pip install 'pibb-tl[bench]'", file=sys.stderr)
        return 1
    warnings.simplefilter("ignore")
    print_table(run(args.quick))
    return 0


if __name__ == "__main__":
    sys.exit(main())
