"""Robustness throughput: pibb_tl (exact and smoothed, batched) vs rtamt (offline, per trace).

Run ``python benchmarks/bench_robustness.py`` (add ``--quick`` for fewer
repeats). For each formula, trace length and kind of traces it evaluates the
same 20 traces with both libraries in the same run and prints per-trace times,
the speed-ups and the largest |difference| of the values at t = 0.

Columns (microseconds per trace, batches of 20, best of N):

* ``public``: the README's call ``phi.robustness(Y, regions=...)`` on the
  batch, region distances included (it reuses the evaluator cached on the
  formula); ``public 1/call``: the same call once per single trace;
* ``compiled``: ``phi.compile(regions=...)`` once, then ``ev(Y)``;
* ``logic``: our evaluator handed the precomputed region predicates, as rtamt is;
* ``smooth``: the public smoothed call;
* ``rtamt preds``: rtamt given the per-step region predicates as input
  signals (only its temporal logic is timed); ``rtamt x,y``: rtamt given the
  raw coordinates, the region distances written in its own expression
  language (``0.1 - sqrt(pow(x - 0.25, 2) + pow(y - 0.75, 2))``), i.e. doing
  what the public call does. Formulas on coordinates have one rtamt column.

Speed-ups are like for like: ``public / rtamt x,y`` and ``logic / rtamt preds``.

Fairness notes:

* rtamt has no "then": ``A T B`` is written ``eventually(a and
  not(next(not(eventually(b)))))``, the same function (``b`` strictly after
  ``a``). rtamt's ``next`` is +inf at the last sample, so the double negation
  makes the empty "later" -inf there, where we give -rho_max; values are
  compared after clipping to +-rho_max.
* rtamt has no weights: case 2 is timed with our weighted formula, and the
  value difference is taken against our unweighted twin of it.
* Timed formulas: our windows are in seconds at dt = 0.01 s; rtamt runs with
  its default sampling period (1 s) and the same windows in samples, which is
  the same function. rtamt's bounded operators cost O(T x window) (Python
  loops over each window); ours are O(T) (van Herk sliding windows), which the
  two rows of ``G (F[0,w] (x > 0.3))`` with a short and a long ``w`` show.
* Traces: ``bumps`` are smooth paths from (0, 0) to (1, 1) like PI^BB's DMP
  samples; ``walk`` are random walks from (0, 0) (Gaussian steps of 0.03).
"""

from __future__ import annotations

import argparse
import gc
import re
import sys
import time
import warnings
from dataclasses import dataclass

import numpy as np

from pibb_tl.logic.robustness import DEFAULT_RHO_MAX
from pibb_tl.logic.parser import parse
from pibb_tl.regions import Sphere

RHO_MAX = DEFAULT_RHO_MAX
M = 20
DT = 0.01  # sampling period of the timed rows (s)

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
    timed: bool = False  # ours evaluates with dt = DT; rtamt's windows are in samples


CASES = [
    Case("case 1", "(A T B) & (!B U A) & G (!O1 & !O2)",
         "(eventually(a and (not(next(not(eventually(b))))))) and ((not b) until a) and (always((not o1) and (not o2)))",
         CASE1),
    Case("case 2 (wA=1, wB=2)", "(F A @1 | F B @2) & F G & (!G U (A | B)) & G !O",
         "((eventually(a)) or (eventually(b))) and (eventually(g)) and ((not g) until (a or b)) and (always(not o))",
         CASE2, twin="(F A | F B) & F G & (!G U (A | B)) & G !O"),
    Case("G (x > 0) & F (y < 1)", "G (x > 0) & F (y < 1)", "(always(x > 0)) and (eventually(y < 1))", {}),
    Case("!(x > 0.5) U (y > 0.5)", "!(x > 0.5) U (y > 0.5)", "(not(x > 0.5)) until (y > 0.5)", {}),
    Case("G[0,0.3] (x > -0.5) & F[0.2,0.8] (y > 0.5)", "G[0,0.3] (x > -0.5) & F[0.2,0.8] (y > 0.5)",
         "(always[0,30](x > -0.5)) and (eventually[20,80](y > 0.5))", {}, timed=True),
    Case("(x < 0.8) U[0.1,0.5] (y > 0.6)", "(x < 0.8) U[0.1,0.5] (y > 0.6)",
         "(x < 0.8) until[10,50] (y > 0.6)", {}, timed=True),
    Case("G (F[0,0.05] (x > 0.3))", "G (F[0,0.05] (x > 0.3))", "always(eventually[0,5](x > 0.3))", {}, timed=True),
    Case("G (F[0,2] (x > 0.3))", "G (F[0,2] (x > 0.3))", "always(eventually[0,200](x > 0.3))", {}, timed=True),
    Case("case 1, F[0,0.6] B added", "(A T B) & (!B U A) & G (!O1 & !O2) & F[0,0.6] B",
         "(eventually(a and (not(next(not(eventually(b))))))) and ((not b) until a) and "
         "(always((not o1) and (not o2))) and (eventually[0,60](b >= 0))", CASE1, timed=True),
]


def traces(T: int, seed: int = 0, kind: str = "bumps") -> np.ndarray:
    """20 paths: smooth random paths from (0, 0) to (1, 1) like PI^BB's DMP samples, or random walks."""
    rng = np.random.default_rng(seed)
    if kind == "walk":
        steps = rng.normal(0.0, 0.03, (M, T, 2))
        steps[:, 0] = 0.0
        return np.cumsum(steps, axis=1)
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


def best_time(fn, repeats: int, min_seconds: float = 0.0) -> float:
    """Best of at least ``repeats`` calls spread over at least ``min_seconds``.

    On a shared machine a stall of a few milliseconds can cover every one of a
    burst of fast calls; spreading them over a longer time lets the best one
    land outside the stalls.
    """
    best = float("inf")
    gc.collect()  # rtamt leaves cyclic garbage behind; timeit's practice: no collection while timing
    gc.disable()
    try:
        start, n = time.perf_counter(), 0
        while n < repeats or time.perf_counter() - start < min_seconds:
            t0 = time.perf_counter()
            fn()
            best = min(best, time.perf_counter() - t0)
            n += 1
    finally:
        gc.enable()
    return best


def _inside(region: Sphere) -> str:
    """rtamt's expression for "inside a 2-D sphere": minus its signed distance, from x and y."""
    (cx, cy), r = region.center, region.radius
    return f"({r} - sqrt(pow(x - {cx}, 2) + pow(y - {cy}, 2)))"


def rtamt_spec(case: Case, from_xy: bool):
    import rtamt

    text = case.rtamt
    if from_xy and case.regions:
        exprs = {n.lower(): _inside(r) for n, r in case.regions.items()}
        text = re.sub(r"\b(" + "|".join(exprs) + r")\b", lambda m: exprs[m.group(1)], text)
    spec = rtamt.StlDiscreteTimeSpecification()
    names = ["x", "y"] if from_xy or not case.regions else [n.lower() for n in case.regions]
    for n in names:
        spec.declare_var(n, "float")
    spec.spec = text
    spec.parse()
    return spec


def rtamt_inputs(case: Case, Y: np.ndarray, from_xy: bool) -> list[dict]:
    """Per trace: rtamt's dataset, floats (rtamt mis-evaluates int samples)."""
    out = []
    for y in Y:
        d = {"time": list(range(len(y)))}
        if case.regions and not from_xy:
            for name, region in case.regions.items():
                d[name.lower()] = (-region.signed_distance(y)).tolist()
        else:
            d["x"], d["y"] = y[:, 0].tolist(), y[:, 1].tolist()
        out.append(d)
    return out


def time_rtamt(case: Case, Y: np.ndarray, from_xy: bool, repeats: int) -> tuple[float, np.ndarray]:
    spec = rtamt_spec(case, from_xy)
    data = rtamt_inputs(case, Y, from_xy)
    values: list[float] = []

    def rt():
        values.clear()
        for d in data:
            values.append(spec.evaluate(d)[0][1])

    first = best_time(rt, 1)
    # rtamt's bounded until is O(T x window^2): a fraction of a second per trace at T = 500
    t = min(first, best_time(rt, repeats - 1 if first < 1.0 else 1)) / M
    return t, np.clip(np.array(values, dtype=float), -RHO_MAX, RHO_MAX)


def _ours(case: Case, Y: np.ndarray, reps: int, spread: float) -> dict:
    """Our timings of one row (seconds per trace)."""
    f = parse(case.ours, names=case.regions or None)
    dt = DT if case.timed else None
    regions = case.regions or None
    ev = f.compile(regions=regions, dt=dt)
    out = dict(public=best_time(lambda: f.robustness(Y, regions=regions, dt=dt), reps, spread),
               single=best_time(lambda: [f.robustness(y, regions=regions, dt=dt) for y in Y], reps // 4, spread),
               compiled=best_time(lambda: ev(Y), reps, spread),
               smooth=best_time(lambda: f.robustness(Y, regions=regions, dt=dt, smooth=True), reps, spread))
    if case.regions:
        logic = f.compile(regions={n: Given(r.signed_distance(Y)) for n, r in case.regions.items()}, dt=dt)
        out["logic"] = best_time(lambda: logic(Y), reps, spread)
    else:  # rtamt computes the comparisons itself, as we do
        out["logic"] = out["compiled"]
    return {k: v / M for k, v in out.items()}


def run(quick: bool) -> list[dict]:
    reps, rt_reps, spread, rounds = (20, 2, 0.0, 1) if quick else (200, 7, 0.3, 3)
    grid = [(case, kind, T) for case in CASES for kind in ("bumps", "walk") for T in (100, 500)]
    # Ours: the best of a few rounds through the whole grid, minutes apart, so that a slow
    # spell of this shared machine does not decide a row.
    ours: list[dict] = [{} for _ in grid]
    for _ in range(rounds):
        for i, (case, kind, T) in enumerate(grid):
            for k, v in _ours(case, traces(T, kind=kind), reps, spread).items():
                ours[i][k] = min(v, ours[i].get(k, np.inf))
    rows = []
    for (case, kind, T), t in zip(grid, ours):
        Y = traces(T, kind=kind)
        dt = DT if case.timed else None
        twin = parse(case.twin if case.twin else case.ours).compile(regions=case.regions or None, dt=dt)
        t_rt, theirs = time_rtamt(case, Y, False, rt_reps)
        t_rt_xy, theirs_xy = time_rtamt(case, Y, True, rt_reps) if case.regions else (t_rt, theirs)
        values = twin(Y)
        diff = float(max(np.max(np.abs(values - theirs)), np.max(np.abs(values - theirs_xy))))
        rows.append(dict(formula=case.label, T=T, kind=kind, public_us=t["public"] * 1e6,
                         single_us=t["single"] * 1e6, compiled_us=t["compiled"] * 1e6, logic_us=t["logic"] * 1e6,
                         smooth_us=t["smooth"] * 1e6, rtamt_us=t_rt * 1e6, rtamt_xy_us=t_rt_xy * 1e6,
                         speedup_public=t_rt_xy / t["public"], speedup_logic=t_rt / t["logic"], diff=diff))
    return rows


def print_table(rows: list[dict]) -> None:
    print("| formula | T | traces | public | public 1/call | compiled | logic | smooth | rtamt preds | rtamt x,y "
          "| speed-up public / rtamt x,y | speed-up logic / rtamt preds | max\\|diff\\| |")
    print("|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['formula']} | {r['T']} | {r['kind']} | {r['public_us']:.2f} | {r['single_us']:.1f} | "
              f"{r['compiled_us']:.2f} | {r['logic_us']:.2f} | {r['smooth_us']:.2f} | {r['rtamt_us']:.1f} | "
              f"{r['rtamt_xy_us']:.1f} | {r['speedup_public']:.0f}x | {r['speedup_logic']:.0f}x | {r['diff']:.1e} |")
    print(f"\nMicroseconds per trace (batches of {M}, best of N; 'public 1/call': one trace per call).")
    print("Timed rows: windows in seconds at dt = 0.01 s (rtamt: the same windows in samples).")
    print("max|diff| = largest |ours - rtamt| at t = 0 over both rtamt inputs.")


# ----------------------------------------------------------------------------- k1/k2 measurement
def _pibb_case1(k: float, seed: int, max_updates: int = 200) -> tuple[int | None, int | None, float]:
    """PI^BB (paper defaults) on case 1 with cost ``max(0, -rho~)``.

    Returns the first update after which the mean trajectory satisfies the
    task (exact robustness > 0), the first after which its smoothed cost is 0
    (SPEC's convergence), and the wall time to the latter (or to the budget).
    """
    from pibb_tl.dmp import DMP
    from pibb_tl.optim import PIBB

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
