#!/usr/bin/env python3
"""The task suite: tasks nobody tuned, trained with the defaults of `pibb-tl train`.

    python benchmarks/bench_suite.py [--seeds 5] [--part tune|heldout|builtins|all]
                                     [--baseline REV] [--jobs 2] [--run-timeout SECONDS]

``benchmarks/suite/tune/`` is the set the defaults were judged on while they
were written; ``benchmarks/suite/heldout/`` was written by someone else at the
same time and only run once the defaults were fixed; ``heldout2/`` was written
later, after a change made in view of ``heldout``'s first results (the extra
restarts), and only run after it; ``heldout3/`` (time windows in every
formula) was written by someone who had not seen the defaults' tuning or any
results, once the windows existed (docs/benchmarks.md tells the story). Every suite file holds
geometry, formula and timing only (no ``[pibb]``, ``[smoothing]``, ``[cost]``
or ``[dmp]``), and comes with a hand-drawn satisfying path
(``NAME.path.csv``: ``t, x, y[, z]`` waypoints, linearly interpolated).

For each task the script

1. proves the task feasible: fits the DMP to the hand-drawn path (a
   least-squares solve, ``DMP.fit``), runs it in the task's environment and
   requires exact satisfaction and, for the UR5e, no arm-obstacle contact;
2. trains it with the defaults of ``pibb-tl train`` (``pibb_tl.train`` with no
   override) for seeds ``0..N-1``, each run in its own process;
3. reports runs satisfied, runs on the preferred route (the executed path
   satisfies the most preferred route of ``pibb_tl.logic.routes``: "-" when the
   formula has no route choice), the median and the worst wall time.

``--part builtins`` trains the built-in tasks with the current code and with
the code of git revision ``--baseline`` (a temporary worktree, its own task
files) in the same run, ``--builtin-seeds`` seeds each (20; 3 for the UR5e).
Prints markdown tables.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
SUITE = HERE / "suite"
UR5E_BUILTIN_SEEDS = 3

# One training run, in a fresh interpreter whose sys.path starts at CODE (the
# current checkout or the baseline worktree). Prints one JSON line.
_RUN = r"""
import importlib.abc, importlib.util, json, os, sys, time
CODE = sys.argv[1]


class _Layout(importlib.abc.MetaPathFinder):
    # pibb_tl, pibb_tl.envs and pibb_tl.assets from CODE's own folders (the
    # user's layout maps envs/ and assets/ into the package), ahead of whatever
    # installation the interpreter has.
    def find_spec(self, name, path, target=None):
        for pkg, folder in (("pibb_tl.envs", "envs"), ("pibb_tl.assets", "assets"), ("pibb_tl", "pibb_tl")):
            if name == pkg or name.startswith(pkg + "."):
                base = os.path.join(CODE, folder, *name[len(pkg):].lstrip(".").split(".")) if name != pkg else os.path.join(CODE, folder)
                if os.path.isdir(base):
                    return importlib.util.spec_from_file_location(
                        name, os.path.join(base, "__init__.py"), submodule_search_locations=[base])
                if os.path.isfile(base + ".py"):
                    return importlib.util.spec_from_file_location(name, base + ".py")
                return None
        return None


sys.meta_path.insert(0, _Layout())
import numpy as np
import pibb_tl
from pibb_tl.training import evaluate, train
task = pibb_tl.load_task(sys.argv[2])
t0 = time.perf_counter()
result = train(task, seed=int(sys.argv[3]), progress=False, **json.loads(sys.argv[5] if len(sys.argv) > 5 else "{}"))
wall = time.perf_counter() - t0
info = evaluate(result.task, result.theta)
preferred = None
try:
    from pibb_tl.logic.routes import routes
except ImportError:  # a baseline without the route search: judged by this checkout's routes
    spec = importlib.util.spec_from_file_location("pibb_tl.logic.routes",
                                                  os.path.join(sys.argv[4], "pibb_tl", "logic", "routes.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    routes = module.routes
found = routes(task.formula)
if len(found) > 1:
    Y, regions = info["trajectory"], task.regions
    if hasattr(task, "with_clearances"):
        Y, regions = task.with_clearances(Y, info.get("clearances"))
    # a window needs the sampling period (a baseline without windows takes no dt)
    timing = {"dt": task.dt} if getattr(found[0].formula, "timed", False) else {}
    preferred = bool(found[0].formula.robustness(Y, regions=regions, **timing) > 0)
print(json.dumps({"satisfied": bool(result.satisfied), "preferred": preferred,
                  "robustness": float(result.robustness), "route": result.route, "wall_s": wall,
                  "contacts": int(info.get("contacts", 0)), "tracking_error_max": float(info.get("tracking_error_max", 0.0)),
                  "updates": int(result.updates), "solved": bool(info.get("solved", result.satisfied)),
                  "went_on": getattr(result.restarts[result.best_restart], "fidelity", {}).get("went_on")}))
"""


def _run(code: Path, task: str, seed: int, timeout: float | None = None, overrides: dict | None = None) -> dict:
    """One training of ``task`` (a built-in name or a path) in a fresh interpreter on the code at ``code``.

    ``overrides``: :func:`pibb_tl.train` keywords (JSON values). Returns the
    run's figures (``satisfied``, ``preferred``, ``robustness``, ``wall_s``...)
    or ``{"error": ...}``.
    """
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"), PYTHONPATH=str(code))
    try:
        proc = subprocess.run([sys.executable, "-c", _RUN, str(code), task, str(seed), str(ROOT),
                               json.dumps(overrides or {})],
                              capture_output=True, text=True, env=env, cwd=str(code), timeout=timeout)
    except subprocess.TimeoutExpired:
        # an unsatisfied run may go through every restart (many minutes on the UR5e): a row, not a hang
        run = {"error": f"stopped after --run-timeout {timeout:g} s", "timeout_s": timeout}
    else:
        if proc.returncode != 0:
            run = {"error": proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else f"exit {proc.returncode}"}
        else:
            run = json.loads(proc.stdout.strip().splitlines()[-1])
    # a part prints its table only once every run is done, and one run can take many minutes: say each
    # one as it ends (stderr, so the tables on stdout stay clean)
    verdict = run.get("error") or (f"satisfied={run['satisfied']} robustness {run['robustness']:+.4f} "
                                   f"{run['wall_s']:.1f} s")
    print(f"  {Path(task).stem} seed {seed} ({code.name}): {verdict}", file=sys.stderr, flush=True)
    return run


def prove_feasible(path: Path) -> dict:
    """Fit the DMP to ``NAME.path.csv`` and run it: satisfied, robustness, contacts."""
    import numpy as np

    import pibb_tl
    from pibb_tl.training import evaluate

    task = pibb_tl.load_task(path)
    data = np.loadtxt(path.with_suffix(".path.csv"), delimiter=",", skiprows=1, ndmin=2)
    theta = task.dmp.fit(data[:, 1:], times=data[:, 0])
    info = evaluate(task, theta)
    return {"satisfied": bool(info["satisfied"]) and int(info.get("contacts", 0)) == 0,
            "robustness": float(info["robustness"]), "contacts": int(info.get("contacts", 0))}


def _table_rows(name: str, runs: list[dict], extra: str = "") -> str:
    ok = [r for r in runs if "error" not in r]
    sat = sum(r["satisfied"] for r in ok)
    prefs = [r["preferred"] for r in ok if r["preferred"] is not None]
    pref = f"{sum(prefs)}/{len(runs)}" if prefs else "-"
    walls = [r["wall_s"] for r in ok]
    median = f"{statistics.median(walls):.1f}" if walls else "-"
    rho = f"{statistics.median(r['robustness'] for r in ok):+.4f}" if ok else "-"
    errors = "; ".join(sorted({r["error"] for r in runs if "error" in r}))
    contacts = max((r["contacts"] for r in ok), default=0)
    return f"| {name} {extra}| {sat}/{len(runs)} | {pref} | {rho} | {median} | {_worst(runs)} | {contacts} | {errors} |"


def _worst(runs: list[dict]) -> str:
    """The longest wall time of the runs (s); a run stopped by ``--run-timeout`` counts as at least that."""
    walls = [r["wall_s"] if "error" not in r else r.get("timeout_s", float("nan")) for r in runs]
    walls = [w for w in walls if w == w]
    return f"{max(walls):.1f}" if walls else "-"


def _header(first: str) -> str:
    return (f"| {first} | satisfied | preferred route | median robustness (m) | median wall (s) | "
            "worst wall (s) | max contacts | errors |\n|---|---|---|---|---|---|---|---|")


def run_suite(part: str, seeds: int, jobs: int, timeout: float | None = None) -> tuple[str, list[dict]]:
    files = sorted((SUITE / part).glob("*.toml"))
    lines = [f"### {part} set ({len(files)} tasks, {seeds} seeds each)", "",
             "| task | feasibility (fitted hand-drawn path) |", "|---|---|"]
    for f in files:
        proof = prove_feasible(f)
        verdict = "satisfied" if proof["satisfied"] else "NOT FEASIBLE"
        lines.append(f"| {f.stem} | {verdict}, robustness {proof['robustness']:+.4f}, {proof['contacts']} contacts |")
    lines += ["", _header("task")]
    jobs_list = [(f, s) for f in files for s in range(seeds)]
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        results = list(pool.map(lambda fs: _run(ROOT, str(fs[0]), fs[1], timeout), jobs_list))
    all_runs: list[dict] = []
    for i, f in enumerate(files):
        runs = results[i * seeds:(i + 1) * seeds]
        all_runs += runs
        lines.append(_table_rows(f.stem, runs))
    lines.append(_totals(all_runs))
    return "\n".join(lines), all_runs


def _totals(runs: list[dict]) -> str:
    ok = [r for r in runs if "error" not in r]
    prefs = [r for r in ok if r["preferred"] is not None]
    n_pref = sum(1 for r in runs if r.get("preferred") is not None) or len(prefs)
    return (f"| **all** | **{sum(r['satisfied'] for r in ok)}/{len(runs)}** | "
            f"**{sum(r['preferred'] for r in prefs)}/{n_pref}** | | | **{_worst(runs)}** | | |")


def run_builtins(seeds: int, baseline: str, jobs: int, timeout: float | None = None) -> str:
    from pibb_tl.task import builtin_tasks

    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "baseline"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(base), baseline],
                       check=True, capture_output=True)
        try:
            jobs_list = []
            for name in builtin_tasks():
                n = min(seeds, UR5E_BUILTIN_SEEDS) if name.startswith("ur5e") else seeds
                for code, label in ((base, f"before ({baseline})"), (ROOT, "after")):
                    jobs_list += [(name, label, code, s) for s in range(n)]
            with ThreadPoolExecutor(max_workers=jobs) as pool:
                results = list(pool.map(lambda j: _run(j[2], j[0], j[3], timeout), jobs_list))
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)], capture_output=True)
    grouped: dict[tuple[str, str], list[dict]] = {}
    for (name, label, _, _), res in zip(jobs_list, results):
        grouped.setdefault((name, label), []).append(res)
    lines = ["### Built-in tasks, before and after, same run", "", _header("task (code)")]
    for (name, label), runs in grouped.items():
        lines.append(_table_rows(name, runs, f"({label}) "))
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=5, help="seeds per suite task")
    parser.add_argument("--builtin-seeds", type=int, default=20, help="seeds per built-in point task")
    sets = sorted(p.name for p in SUITE.iterdir() if p.is_dir())
    parser.add_argument("--part", choices=(*sets, "builtins", "all"), default="all",
                        help="a suite set (a folder of benchmarks/suite/), the built-in tasks, or all")
    parser.add_argument("--baseline", default="1bc8b35", help="git revision of the 'before' code (builtins)")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="runs at once (processes)")
    parser.add_argument("--json", type=Path, default=None, help="also write every run as JSON here")
    parser.add_argument("--run-timeout", type=float, default=None, metavar="SECONDS",
                        help="stop a run after this long and count it as an error row (default: no limit)")
    parser.add_argument("--doc", type=Path, default=None,
                        help="also write the tables as the suite section of this markdown file "
                        "(docs/benchmarks.md), replacing the section there")
    args = parser.parse_args()
    parts = (*sets, "builtins") if args.part == "all" else (args.part,)
    head = f"Runs at once: {args.jobs} on {os.cpu_count()} CPUs (wall times include that sharing).\n"
    print(head)
    dump, texts = {}, [head]
    for part in parts:
        if part == "builtins":
            text = run_builtins(args.builtin_seeds, args.baseline, args.jobs, args.run_timeout)
        else:
            text, dump[part] = run_suite(part, args.seeds, args.jobs, args.run_timeout)
        text = text.replace("\n\n", f"\n\n{head}\n", 1)  # each part says how it was run
        print(text + "\n", flush=True)
        texts.append(text + "\n")
    if args.json:
        args.json.write_text(json.dumps(dump, indent=1))
    if args.doc:
        write_section(args.doc, "\n".join(texts), " ".join(sys.argv[1:]))


SECTION = "## Task suite: defaults on tasks nobody tuned"


def write_section(doc: Path, body: str, argv: str) -> None:
    """Write the tables of this run into the suite section of ``doc``.

    Each part is a ``### `` subsection; the parts run now replace their old
    subsections, the others (from an earlier run) stay. The rest of the file
    stays as it is.
    """
    text = doc.read_text() if doc.is_file() else ""
    before, _, old = text.partition(SECTION)
    parts = _subsections(old)
    parts.update(_subsections(body))
    header = (f"{SECTION}\n\nEach part below comes from `python benchmarks/bench_suite.py --part PART --doc "
              f"docs/benchmarks.md` (this run: `{argv}`); see the script's docstring for the columns.\n\n")
    doc.write_text((before.rstrip() + "\n\n" if before.strip() else "") + header + "\n".join(parts.values()))


def _subsections(text: str) -> dict[str, str]:
    """``### `` subsections of ``text`` keyed by their title's first word."""
    out: dict[str, str] = {}
    for chunk in text.split("\n### ")[1:] if not text.startswith("### ") else ("\n" + text).split("\n### ")[1:]:
        out[chunk.split()[0]] = "### " + chunk.rstrip() + "\n"
    return out


if __name__ == "__main__":
    main()
