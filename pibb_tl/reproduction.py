"""Reproducing the paper's 2-D cases (SPEC section 7) over many seeds.

For every seed this trains

* case 1 with the wTLTL cost (paper method) and with the conventional cost of
  Stulp 2012 (paper eq. 7), by PI^BB and by CMA-ES;
* both case 2 variants with the paper method and with the reliable default
  method (margin cost + restarts), by PI^BB, and with the paper method by CMA-ES;

and writes a markdown table, the raw numbers (JSON) and the figures (learning
curves as the paper's Fig. 1b, trajectories of all runs as Figs. 1a and 2).
Run it with ``python scripts/reproduce_paper.py`` or ``pibb-tl reproduce``.
"""

from __future__ import annotations

import dataclasses
import json
import platform
import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pibb_tl import plots
from pibb_tl.files import atomic_write
from pibb_tl.training import RunFigures
from pibb_tl.optim import conventional_cost, optimize_cmaes
from pibb_tl.optim import PIBB
from pibb_tl.task import Task, load_task
from pibb_tl.training import make_cost_function, paper_task, regions_visited, settings_for, train

__all__ = ["Run", "run_experiments", "write_report", "reproduce"]

#: The paper's reported mean learning times (s) on its machine, for reference.
PAPER_SECONDS = {"case1 wTLTL": 6.94, "case1 conventional": 7.89,
                 "case2-prefer-a": 7.97, "case2-prefer-b": 8.04}


@dataclasses.dataclass
class Run(RunFigures):
    """One training run of one experiment (the figures of :class:`~pibb_tl.training.RunFigures`, and these).

    Attributes
    ----------
    experiment : str
        E.g. ``"case1 wTLTL (paper)"``.
    optimizer : str
        ``"PI^BB"`` or ``"CMA-ES"``.
    seed : int
    satisfied : bool
        Exact robustness > 0.
    robustness : float
        Exact robustness of the result (m).
    route : list of str
        The regions visited, in order.
    """

    experiment: str
    optimizer: str
    seed: int
    satisfied: bool
    robustness: float
    route: list[str]

    def row(self) -> dict[str, Any]:
        """The run as a JSON-ready dict (a line of ``runs.json``)."""
        data = dataclasses.asdict(self)
        data["trajectory"] = self.trajectory.tolist()
        return data


def _conventional_cost_fn(task: Task) -> Callable[[np.ndarray], np.ndarray]:
    obstacles = [task.regions[n] for n in task.obstacles]
    targets = [task.regions[n] for n in ("A", "B")]
    return lambda thetas: conventional_cost(task.dmp.positions(thetas), obstacles, targets, task.dt)


def _direct_run(experiment: str, optimizer: str, task: Task, cost_fn, seed: int, max_updates: int) -> Run:
    """One optimisation of ``cost_fn`` (tol 0), judged by ``task``'s exact robustness."""
    if optimizer == "PI^BB":
        # The paper method's hyperparameters, the task file's [pibb] table
        # included, built as training builds them.
        pibb = PIBB(task.n_params, seed=seed, config=settings_for(task, "paper").pibb)
        result = pibb.optimize(cost_fn, max_updates=max_updates, progress=False)
    else:
        result = optimize_cmaes(cost_fn, task.n_params, max_updates=max_updates, seed=seed, progress=False)
    Y = task.dmp.positions(result.theta)
    rho = float(task.robustness(Y))
    return Run(experiment, optimizer, seed, rho > 0, rho, regions_visited(task, Y), **RunFigures.of(task, result, Y))


def run_experiments(seeds: Sequence[int], *, max_updates: int = 1000, progress: bool = True,
                    map_fn: Callable[[list[Callable[[], Run]]], list[Run]] | None = None) -> list[Run]:
    """Run every experiment of the reproduction for ``seeds``.

    ``map_fn`` runs a list of zero-argument calls and returns their results in
    order, e.g. :func:`pibb_tl.sweep.ray_map` (``pibb-tl reproduce --ray``):
    every (experiment, seed) is then one Ray task. Default: one after the other.
    """
    from tqdm import tqdm  # not tqdm.auto: it imports asyncio (~50 ms)

    case1 = paper_task("case1")
    jobs: list[tuple[str, str, Callable[[int], Run]]] = []
    for optimizer in ("PI^BB", "CMA-ES"):
        jobs.append(("case1 wTLTL (paper)", optimizer,
                     lambda s, o=optimizer: _direct_run("case1 wTLTL (paper)", o, case1, make_cost_function(case1, backend="kinematic"), s, max_updates)))
        jobs.append(("case1 conventional", optimizer,
                     lambda s, o=optimizer: _direct_run("case1 conventional", o, case1, _conventional_cost_fn(case1), s, max_updates)))
    for variant in ("case2-prefer-a", "case2-prefer-b"):
        posed = paper_task(variant)
        for optimizer in ("PI^BB", "CMA-ES"):
            name = f"{variant} (paper)"
            jobs.append((name, optimizer, lambda s, o=optimizer, t=posed, n=name:
                         _direct_run(n, o, t, make_cost_function(t, backend="kinematic"), s, max_updates)))
        jobs.append((f"{variant} (reliable)", "PI^BB", lambda s, v=variant: _reliable_run(v, s, max_updates)))

    if map_fn is not None:
        return list(map_fn([lambda job=job, s=seed: job(s) for _, _, job in jobs for seed in seeds]))
    runs: list[Run] = []
    bar = tqdm(total=len(jobs) * len(seeds), desc="reproduction", disable=not progress, dynamic_ncols=True)
    for name, optimizer, job in jobs:
        for seed in seeds:
            bar.set_postfix_str(f"{name} {optimizer} seed {seed}")
            runs.append(job(seed))
            bar.update()
    bar.close()
    return runs


def _reliable_run(variant: str, seed: int, max_updates: int) -> Run:
    start = time.perf_counter()
    result = train(variant, method="reliable", seed=seed, progress=False, max_updates=max_updates)
    best = result.restarts[result.best_restart]
    firsts = [r.first_satisfied_update for r in result.restarts if r.first_satisfied_update]
    return Run(
        f"{variant} (reliable)", "PI^BB", seed, result.satisfied, result.robustness, result.route,
        updates=result.updates, rollouts=result.rollouts, wall_time_s=time.perf_counter() - start,
        first_satisfied_update=min(firsts) if firsts else None, curve=best.curve, trajectory=result.trajectory,
    )


def _median(values: Sequence[float]) -> float | None:
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else None


def _fmt(value: float | None, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def summarise(runs: Sequence[Run]) -> list[dict[str, Any]]:
    """One row per (experiment, optimizer): success rate, routes, medians."""
    rows = []
    keys = list(dict.fromkeys((r.experiment, r.optimizer) for r in runs))
    for experiment, optimizer in keys:
        group = [r for r in runs if (r.experiment, r.optimizer) == (experiment, optimizer)]
        first_regions = [r.route[0] if r.route else "-" for r in group]
        rows.append({
            "experiment": experiment,
            "optimizer": optimizer,
            "runs": len(group),
            "satisfied": sum(r.satisfied for r in group),
            "route_A_first": first_regions.count("A"),
            "route_B_first": first_regions.count("B"),
            "median_updates": _median([r.updates for r in group]),
            "median_first_satisfied_update": _median([r.first_satisfied_update for r in group]),
            "median_rollouts": _median([r.rollouts for r in group]),
            "median_wall_time_s": _median([r.wall_time_s for r in group]),
        })
    return rows


def write_report(runs: Sequence[Run], out_dir: str | Path, *, seeds: Sequence[int]) -> Path:
    """Write ``results.md``, ``runs.json`` and the figures into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows = summarise(runs)
    lines = [
        "# Reproduction of the paper's 2-D cases",
        "",
        f"Generated by `python scripts/reproduce_paper.py --seeds {len(seeds)}` "
        f"({len(seeds)} seeds: {seeds[0]}..{seeds[-1]}), on {platform.processor() or platform.machine()}, "
        f"Python {platform.python_version()}. Do not edit by hand.",
        "",
        "Satisfied = exact robustness of the final mean > 0. Route = first region entered "
        "(A or B). Updates = updates until the run stopped (converged: mean cost 0 for the paper "
        "method; plateau or budget for the reliable method); first sat. = first update whose mean "
        "satisfies the formula exactly. Wall time includes every restart.",
        "",
        "| experiment | optimizer | satisfied | A first | B first | median updates "
        "| median first sat. update | median rollouts | median wall time [s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row['experiment']} | {row['optimizer']} | {row['satisfied']}/{row['runs']} "
            f"| {row['route_A_first']} | {row['route_B_first']} | {_fmt(row['median_updates'], '.0f')} "
            f"| {_fmt(row['median_first_satisfied_update'], '.0f')} | {_fmt(row['median_rollouts'], '.0f')} "
            f"| {_fmt(row['median_wall_time_s'], '.3f')} |"
        )
    lines += ["", "Paper's reported mean learning times (their machine): "
              + ", ".join(f"{k} {v} s" for k, v in PAPER_SECONDS.items()) + ".", ""]
    figures = _figures(runs, out)
    lines += ["## Figures", ""] + [f"![{p.stem}]({p.name})" for p in figures] + [""]
    text = "\n".join(lines).encode()
    record = (json.dumps({"rows": rows, "runs": [r.row() for r in runs]}) + "\n").encode()
    atomic_write(out / "results.md", lambda fh: fh.write(text))  # atomically, through no link
    atomic_write(out / "runs.json", lambda fh: fh.write(record))
    return out / "results.md"


def _figures(runs: Sequence[Run], out: Path) -> list[Path]:
    def select(experiment: str, optimizer: str = "PI^BB") -> list[Run]:
        return [r for r in runs if r.experiment == experiment and r.optimizer == optimizer]

    paths = [plots.plot_mean_std_curves(
        {"wTLTL cost": [r.curve for r in select("case1 wTLTL (paper)")],
         "conventional cost": [r.curve for r in select("case1 conventional")]},
        out / "case1_learning_curves.png",
        title="Case 1, PI^BB: cost of the mean (normalised by the first update)",
    )]
    for experiment, filename, task_name in [
        ("case1 wTLTL (paper)", "case1_trajectories.png", "case1"),
        ("case1 conventional", "case1_conventional_trajectories.png", "case1"),
        ("case2-prefer-a (reliable)", "case2_prefer_a_reliable.png", "case2-prefer-a"),
        ("case2-prefer-b (reliable)", "case2_prefer_b_reliable.png", "case2-prefer-b"),
        ("case2-prefer-a (paper)", "case2_prefer_a_paper.png", "case2-prefer-a"),
        ("case2-prefer-b (paper)", "case2_prefer_b_paper.png", "case2-prefer-b"),
    ]:
        group = select(experiment)
        if group:
            ok = sum(r.satisfied for r in group)
            paths.append(plots.plot_trajectories(
                load_task(task_name), [r.trajectory for r in group], out / filename,
                title=f"{experiment}, PI^BB: {len(group)} runs, {ok} satisfied",
            ))
    return paths


def reproduce(seeds: int = 20, out_dir: str | Path = "docs/reproduction", *, max_updates: int = 1000,
              progress: bool = True, map_fn: Callable[[list[Callable[[], Run]]], list[Run]] | None = None) -> Path:
    """Run everything for seeds ``0..seeds-1`` and write the report; returns ``results.md``.

    ``map_fn``: see :func:`run_experiments`.
    """
    seed_list = list(range(seeds))
    runs = run_experiments(seed_list, max_updates=max_updates, progress=progress, map_fn=map_fn)
    return write_report(runs, out_dir, seeds=seed_list)
