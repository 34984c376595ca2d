"""Figures: learning curves and trajectories over a task's regions (matplotlib).

Everything is drawn with matplotlib's non-interactive ``Agg`` backend, so the
functions work on headless machines and never open a window. Each function
writes one PNG and returns its path. A region is drawn as its outline
(:meth:`pibb_tl.regions.Region.footprint`) in its colour from
:mod:`pibb_tl.palette`, the same as in the environments' frames.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pibb_tl import palette
from pibb_tl.files import atomic_write

if TYPE_CHECKING:
    from pibb_tl.regions import Region
    from pibb_tl.task import Task

__all__ = ["plot_learning_curves", "plot_mean_std_curves", "plot_trajectories", "draw_region", "pyplot",
           "save_figure"]

#: Opacity of a filled region, and of the human workspace under the regions
#: (fainter: it is the background they are read against).
REGION_ALPHA = 0.35
WORKSPACE_ALPHA = 0.15


def pyplot():
    """``matplotlib.pyplot`` with the Agg backend, imported on first use.

    Imported lazily and with Agg forced: plotting is optional at import time
    of the library, and a headless node has no display for other backends.
    """
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def save_figure(fig, path: str | Path) -> Path:
    """Write ``fig`` to ``path`` and close it; returns the path.

    Atomically and through no link (:func:`pibb_tl.files.atomic_write`), in
    the format the suffix names (PNG without one).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fmt = path.suffix[1:].lower() or "png"
    try:
        atomic_write(path, lambda fh: fig.savefig(fh, format=fmt, dpi=120, bbox_inches="tight"))
    finally:
        pyplot().close(fig)
    return path


def draw_region(
    ax,
    region: Region,
    *,
    colour: str,
    label: str | None,
    filled: bool = True,
    axes: tuple[int, int] = (0, 1),
    alpha: float = REGION_ALPHA,
    label_offset: tuple[float, float] = (0.0, 0.0),
):
    """Draw a region's outline on the plane of ``axes`` (default x-y) on ``ax``.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
    region : Region
        Drawn as its :meth:`~pibb_tl.regions.Region.footprint` on that plane.
    colour : str
        A matplotlib colour (for instance a :attr:`pibb_tl.palette.Colour.hex`).
    label : str or None
        Text written at the region's centre.
    filled : bool, default True
        A translucent area, else an outline only.
    axes : (int, int), default (0, 1)
        The coordinates of the plane.
    alpha : float, default :data:`REGION_ALPHA`
        Opacity of the filled area.
    label_offset : (float, float), default (0, 0)
        Where the label sits relative to the centre, in points (a marker
        there would hide it: :func:`plot_trajectories` moves it above).

    Returns
    -------
    matplotlib.patches.Polygon
        The patch added to ``ax``.
    """
    from matplotlib.patches import Polygon

    a, b = axes
    cx, cy = region.center[a], region.center[b]
    patch = Polygon(region.footprint(axes=axes), closed=True, facecolor=colour if filled else "none",
                    edgecolor=colour, alpha=alpha if filled else 1.0)
    ax.add_patch(patch)
    if label:
        from matplotlib import patheffects

        ax.annotate(label, (cx, cy), xytext=label_offset, textcoords="offset points", ha="center", va="center",
                    fontsize=11, weight="bold", zorder=5,
                    path_effects=[patheffects.withStroke(linewidth=3, foreground=palette.BACKGROUND.hex)])
    return patch


def _marked(region: Region, points: Sequence[np.ndarray], axes: tuple[int, int]) -> bool:
    """Whether a marker (S, G) lies on ``region``'s label: within half its inradius of the centre, on ``axes``."""
    a, b = axes
    c = np.array([region.center[a], region.center[b]], dtype=float)
    return any(np.hypot(*(np.array([p[a], p[b]], dtype=float) - c)) <= 0.5 * region.inradius for p in points)


def _label_workspace(ax, workspace: Region, axes: tuple[int, int]) -> None:
    """"human workspace" in its top-left corner, inside the shaded area."""
    from matplotlib import patheffects

    outline = workspace.footprint(axes=axes)
    ax.annotate("human workspace", (outline[:, 0].min(), outline[:, 1].max()), xytext=(3, -3),
                textcoords="offset points", ha="left", va="top", fontsize=8, style="italic",
                color=palette.MARKER.hex, zorder=5,
                path_effects=[patheffects.withStroke(linewidth=2, foreground=palette.BACKGROUND.hex)])


def plot_trajectories(
    task: Task,
    trajectories: np.ndarray | Sequence[np.ndarray],
    path: str | Path,
    *,
    title: str | None = None,
    highlight: int | None = None,
    findings: Sequence = (),
    planned: np.ndarray | None = None,
    parts: float | None = None,
) -> Path:
    """Plot trajectories over the task's regions, obstacles and S/G.

    A 2-D task is drawn from the top (x-y); a 3-D task in three views: top
    (x-y), front (x-z) and side (y-z).

    Parameters
    ----------
    task : Task
    trajectories : array (T, D), (M, T, D) or a sequence of (T, D) arrays
        In the task's coordinates (metres).
    path : str or Path
        The PNG to write.
    title : str, optional
        Default: the task's name and formula.
    highlight : int, optional
        Index of a trajectory to draw thicker (e.g. the best run).
    findings : sequence of :class:`pibb_tl.diagnosis.Finding`, optional
        Marked where they bind (a red cross and the part of the formula).
    planned : array (T, D), optional
        The planned path of a robot's executed one (the first trajectory),
        drawn dashed beside it.
    parts : float, optional
        With ``planned``: the distance (m) from which the two count as
        parted; the samples farther apart are marked (a ring) and the
        largest gap is labelled.

    Returns
    -------
    Path
        ``path``.
    """
    plt = pyplot()
    trajs = [np.asarray(trajectories)] if np.ndim(trajectories) == 2 else list(trajectories)
    views = [(0, 1)] if task.dimension == 2 else [(0, 1), (0, 2), (1, 2)]
    fig, axs = plt.subplots(1, len(views), figsize=(5.5 * len(views), 5.5), squeeze=False)
    colours = palette.region_colours(task.regions, task.obstacles)
    for ax, (a, b) in zip(axs[0], views):
        _draw_scene(ax, task, colours, (a, b))
        for i, Y in enumerate(trajs):
            emphasis = highlight is None and len(trajs) == 1 or i == highlight
            ax.plot(Y[:, a], Y[:, b], color=palette.PATH.hex, lw=2.0 if emphasis else 0.8,
                    alpha=1.0 if emphasis else 0.45)
        if planned is not None:
            _draw_planned(ax, trajs[0], planned, parts, (a, b))
            if ax is axs[0][-1]:
                ax.legend(loc="best", fontsize=7)
        _draw_markers(ax, task, findings, (a, b))
        ax.set_aspect("equal")
        ax.set_xlabel(f"{'xyz'[a]} [m]")
        ax.set_ylabel(f"{'xyz'[b]} [m]")
        ax.grid(alpha=0.3)
        ax.autoscale_view()
    fig.suptitle(title or f"{task.name}: {task.formula_text}", fontsize=9)
    return save_figure(fig, path)


def _draw_scene(ax, task: Task, colours: Mapping, axes: tuple[int, int]) -> None:
    """The human workspace (under everything) and the task's regions, named, in the view ``axes``."""
    if task.human_workspace is not None:
        draw_region(ax, task.human_workspace, colour=palette.HUMAN_WORKSPACE.hex, label=None, axes=axes,
                    alpha=WORKSPACE_ALPHA)
        _label_workspace(ax, task.human_workspace, axes)
    for name, region in task.regions.items():
        # a region holding S or G (the goal region, usually) has its name above the marker, not under it
        offset = (0.0, 14.0) if _marked(region, (task.start, task.goal), axes) else (0.0, 0.0)
        draw_region(ax, region, colour=colours[name].hex, label=name, axes=axes, label_offset=offset)


def _draw_planned(ax, executed: np.ndarray, planned: np.ndarray, parts: float | None,
                  axes: tuple[int, int]) -> None:
    """The planned path dashed; with ``parts`` (m), the executed samples farther than that from it ringed
    and the largest gap labelled."""
    a, b = axes
    ax.plot(planned[:, a], planned[:, b], "--", color=palette.PATH.hex, lw=1.0, alpha=0.6, label="planned")
    gap = np.linalg.norm(executed - planned, axis=1)
    if parts is not None and gap.max() > parts:
        apart = np.flatnonzero(gap > parts)
        ax.plot(executed[apart, a], executed[apart, b], "o", mfc="none", color=palette.FINDING.hex,
                ms=6, label=f"executed > {parts * 1000:.0f} mm off the plan")
        k = int(np.argmax(gap))
        ax.annotate(f"{gap[k] * 1000:.0f} mm", (executed[k, a], executed[k, b]), textcoords="offset points",
                    xytext=(8, -12), fontsize=8, color=palette.FINDING_TEXT.hex)


def _draw_markers(ax, task: Task, findings: Sequence, axes: tuple[int, int]) -> None:
    """S, G and each finding where it binds (a red cross and its part of the formula)."""
    a, b = axes
    ax.plot(task.start[a], task.start[b], "s", color=palette.MARKER.hex, ms=8)
    ax.annotate("S", (task.start[a], task.start[b]), textcoords="offset points", xytext=(-12, -12))
    ax.plot(task.goal[a], task.goal[b], "*", color=palette.MARKER.hex, ms=12)
    for finding in findings:
        if finding.point is None:
            continue
        ax.plot(finding.point[a], finding.point[b], "x", color=palette.FINDING.hex, ms=12, mew=3)
        ax.annotate(finding.part, (finding.point[a], finding.point[b]), textcoords="offset points",
                    xytext=(8, 8), fontsize=8, color=palette.FINDING_TEXT.hex)


def plot_learning_curves(
    curves: Mapping[str, Sequence[float]],
    path: str | Path,
    *,
    title: str = "Learning curve",
    ylabel: str = "cost of the mean theta",
) -> Path:
    """Plot one cost-per-update curve for each label (e.g. each restart).

    Parameters
    ----------
    curves : mapping of str to sequence of float
        Label -> the cost after each update.
    path : str or Path
        The PNG to write.
    title, ylabel : str
        The figure's title and y-axis label.

    Returns
    -------
    Path
        ``path``.
    """
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, values in curves.items():
        values = np.asarray(values, dtype=float)
        ax.plot(np.arange(1, len(values) + 1), values, label=label, lw=1.5)
    ax.set_xlabel("update")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    if len(curves) > 1:
        ax.legend(fontsize=8)
    return save_figure(fig, path)


def plot_mean_std_curves(
    runs_by_method: Mapping[str, Sequence[Sequence[float]]],
    path: str | Path,
    *,
    title: str = "Learning curves (mean and std over runs)",
    ylabel: str = "normalised cost",
    normalise: bool = True,
) -> Path:
    """Mean and standard deviation of learning curves over runs (paper Fig. 1b).

    Runs that stopped early (converged) are padded with their last value, so a
    converged run keeps counting as converged. With ``normalise`` each run is
    divided by its first value, which puts costs of different units (wTLTL and
    the conventional cost) on one axis.

    Parameters
    ----------
    runs_by_method : mapping of str to sequence of sequence of float
        Method -> its runs' learning curves (of any lengths).
    path : str or Path
        Where the figure goes (a PNG; its folder is made).
    title : str
    ylabel : str
    normalise : bool, default True
        Divide each run by its first value.

    Returns
    -------
    Path
        The PNG written.
    """
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for label, runs in runs_by_method.items():
        length = max(len(r) for r in runs)
        padded = np.array([np.pad(np.asarray(r, float), (0, length - len(r)), mode="edge") for r in runs])
        if normalise:
            first = padded[:, :1]
            padded = np.divide(padded, first, out=np.zeros_like(padded), where=first > 0)
        mean, std = padded.mean(axis=0), padded.std(axis=0)
        x = np.arange(1, length + 1)
        ax.plot(x, mean, label=f"{label} (n={len(runs)})")
        ax.fill_between(x, mean - std, mean + std, alpha=0.25)
    ax.set_xlabel("update")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)
