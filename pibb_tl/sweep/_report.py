"""The table and figures of a sweep: ``results.csv``, ``summary.csv``, ``results.md``, two PNGs."""

from __future__ import annotations

import csv
import io
import statistics
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

from pibb_tl.files import atomic_write

__all__ = ["ReportedRun", "summarise", "write_report", "write_tables"]


class _Grouped(Protocol):
    @property
    def group(self) -> str: ...


class ReportedRun(Protocol):
    """What the report reads of a run (the sweep's :class:`pibb_tl.sweep.RunRecord` is one).

    A protocol rather than the sweep's class, so that the report does not
    import the sweep that imports it.
    """

    @property
    def combination(self) -> _Grouped: ...
    @property
    def status(self) -> str: ...
    @property
    def summary(self) -> dict[str, Any] | None: ...
    def row(self) -> dict[str, Any]: ...


_RUN_COLUMNS = ("task", "settings", "weights", "method", "seed", "status", "satisfied", "robustness", "route",
                "updates", "rollouts", "wall_time_s", "folder", "error")
_SUMMARY_COLUMNS = ("group", "runs", "failed", "satisfied", "satisfied_rate", "routes", "median_updates",
                    "median_rollouts", "median_wall_time_s", "total_wall_time_s")


def summarise(records: Sequence[ReportedRun]) -> list[dict[str, Any]]:
    """One row per group (a combination less its seed), then one for the whole sweep."""
    groups: dict[str, list[ReportedRun]] = {}
    for r in records:
        groups.setdefault(r.combination.group, []).append(r)
    rows = [_aggregate(name, group) for name, group in groups.items()]
    if len(groups) > 1:
        rows.append(_aggregate("all", list(records)))
    return rows


def _aggregate(name: str, group: Sequence[ReportedRun]) -> dict[str, Any]:
    ok = [r.summary for r in group if r.summary is not None]
    routes = Counter("-".join(s.get("route", [])) or "(none)" for s in ok)

    def median(key: str) -> float | None:
        return statistics.median(float(s[key]) for s in ok) if ok else None

    satisfied = sum(bool(s.get("satisfied")) for s in ok)
    return {
        "group": name, "runs": len(group), "failed": len(group) - len(ok), "satisfied": satisfied,
        "satisfied_rate": satisfied / len(group) if group else 0.0,
        "routes": ", ".join(f"{route} x{n}" for route, n in routes.most_common()),
        "median_updates": median("updates"), "median_rollouts": median("rollouts"),
        "median_wall_time_s": median("wall_time_s"),
        "total_wall_time_s": sum(float(s["wall_time_s"]) for s in ok),
    }


def _write_csv(path: Path, columns: Sequence[str], rows: Iterable[Mapping[str, Any]]) -> None:
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(columns), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: "" if row.get(k) is None else row.get(k) for k in columns})
    text = buffer.getvalue().encode()
    atomic_write(path, lambda fh: fh.write(text))


def write_tables(records: Sequence[ReportedRun], out: Path) -> None:
    """Write ``results.csv`` (one row per run) and ``summary.csv`` (one per group, and \"all\")."""
    _write_csv(out / "results.csv", _RUN_COLUMNS, (r.row() for r in records))
    _write_csv(out / "summary.csv", _SUMMARY_COLUMNS, summarise(records))


def _cell(value: Any, spec: str = "") -> str:
    if value is None or value == "":
        return "-"
    if spec and isinstance(value, (int, float)) and not isinstance(value, bool):
        return format(value, spec)
    return str(value).replace("|", "\\|")


def write_report(records: Sequence[ReportedRun], out: Path, elapsed: float) -> list[Path]:
    """Write the tables, the figures and ``results.md``; returns the figures' paths."""
    write_tables(records, out)
    figures = _figures(records, out)
    _write_markdown(records, out, figures, elapsed)
    return figures


def _write_markdown(records: Sequence[ReportedRun], out: Path, figures: Sequence[Path], elapsed: float) -> None:
    rows = summarise(records)
    lines = [
        "# Sweep",
        "",
        f"{len(records)} runs ({sum(r.status == 'ok' for r in records)} run by the last command in "
        f"{elapsed:.1f} s, {sum(r.status == 'reused' for r in records)} reused, "
        f"{sum(r.status == 'failed' for r in records)} failed). Written by `pibb-tl sweep`; each run's folder "
        "(`runs/...`) is the one `pibb-tl train` writes. Satisfied: exact robustness > 0; route: the regions "
        "entered, in order; wall time: the run's own (every restart).",
        "",
        "## Summary",
        "",
        "| group | runs | failed | satisfied | routes | median updates | median rollouts "
        "| median wall time [s] | total wall time [s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        lines.append(
            f"| {_cell(row['group'])} | {row['runs']} | {row['failed']} | {row['satisfied']}/{row['runs']} "
            f"| {_cell(row['routes'])} | {_cell(row['median_updates'], '.0f')} "
            f"| {_cell(row['median_rollouts'], '.0f')} | {_cell(row['median_wall_time_s'], '.2f')} "
            f"| {_cell(row['total_wall_time_s'], '.2f')} |")
    lines += ["", "## Runs", "",
              "| task | settings | weights | seed | status | satisfied | robustness | route | updates | rollouts "
              "| wall time [s] | error |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in records:
        row = r.row()
        lines.append(
            f"| {_cell(row['task'])} | {_cell(row['settings'])} | {_cell(row['weights'])} | {row['seed']} "
            f"| {row['status']} | {_cell(row['satisfied'])} | {_cell(row['robustness'], '+.4f')} "
            f"| {_cell(row['route'])} | {_cell(row['updates'])} | {_cell(row['rollouts'])} "
            f"| {_cell(row['wall_time_s'], '.2f')} | {_cell(row['error'][:200])} |")
    if figures:
        lines += ["", "## Figures", ""] + [f"![{p.stem}]({p.name})" for p in figures]
    text = ("\n".join(lines) + "\n").encode()
    atomic_write(out / "results.md", lambda fh: fh.write(text))


def _figures(records: Sequence[ReportedRun], out: Path) -> list[Path]:
    """``satisfied.png`` (satisfied rate per group, by route) and ``rollouts.png`` (rollouts per run, per group)."""
    rows = [r for r in summarise(records) if r["group"] != "all"]
    if not rows:
        return []
    from pibb_tl.plots import pyplot, save_figure

    plt = pyplot()
    names = [r["group"] for r in rows]
    height = 0.6 + 0.45 * len(names)

    # Satisfied rate split by route: what a weighting changes is which route wins.
    routes = list(dict.fromkeys(
        "-".join(r.summary.get("route", [])) or "(none)"
        for r in records if r.summary is not None and r.summary.get("satisfied")))
    colours = dict(zip(routes, ("#2e86c1", "#28b463", "#d68910", "#8e44ad", "#17a589", "#cb4335") * 4))
    fig, ax = plt.subplots(figsize=(7, height))
    left = [0.0] * len(names)
    for route in routes:
        share = []
        for name, row in zip(names, rows):
            n = sum(1 for r in records if r.combination.group == name and r.summary is not None
                    and r.summary.get("satisfied") and ("-".join(r.summary.get("route", [])) or "(none)") == route)
            share.append(n / row["runs"])
        ax.barh(names, share, left=left, color=colours[route], label=f"route {route}")
        left = [a + b for a, b in zip(left, share)]
    for y, r in enumerate(rows):
        ax.text(min(r["satisfied_rate"], 1.0) + 0.01, y, f"{r['satisfied']}/{r['runs']}", va="center")
    ax.set_xlim(0, 1.15)
    ax.invert_yaxis()
    ax.set_xlabel("satisfied rate (exact robustness > 0), by the route taken")
    ax.set_title("Sweep: satisfied runs per task and weighting")
    if routes:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False)
    paths = [save_figure(fig, out / "satisfied.png")]

    fig, ax = plt.subplots(figsize=(7, height))
    for y, name in enumerate(names):
        group = [r for r in records if r.combination.group == name and r.summary is not None]
        values = [float(r.summary["rollouts"]) for r in group]
        colours = ["#28b463" if r.summary.get("satisfied") else "#c0392b" for r in group]
        # Seeds side by side within the group's band, so equal values stay visible.
        offsets = [y + 0.25 * (k - (len(values) - 1) / 2) / max(1, len(values) - 1) for k in range(len(values))]
        ax.scatter(values, offsets, c=colours, s=28, zorder=3)
        if values:
            ax.plot([statistics.median(values)] * 2, [y - 0.3, y + 0.3], color="black", lw=2)
    ax.set_yticks(range(len(names)), names)
    ax.set_ylim(len(names) - 0.5, -0.5)
    ax.set_xlabel("rollouts per run (green: satisfied, red: not; bar: median)")
    ax.set_title("Sweep: rollouts per task and weighting")
    ax.grid(axis="x", alpha=0.3)
    paths.append(save_figure(fig, out / "rollouts.png"))
    return paths
