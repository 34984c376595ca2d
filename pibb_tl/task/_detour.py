r"""A start round the obstacles: the path the extra restarts begin from.

PI^BB is a local search: every restart begins at the task's ``theta_init``
(the unforced path, about the straight line from start to goal, or a
demonstration) and follows its samples from there. Where obstacles stand
across that line with the way round far away (a maze of racks whose way
through is at alternate ends), the signed distance is the same wherever the
path crosses an obstacle, so no sample near the line is better than another
and every restart ends inside one.

So when none of a run's restarts has satisfied the formula, the extra
restarts (:func:`pibb_tl.training.train`) begin from a path planned round the
task's obstacles instead: the shortest path on a grid of cells half the
task's feature size ``r`` wide, through the cells at least ``r`` from every
obstacle (signed distance, :mod:`pibb_tl.regions`), from the start to the
goal (Dijkstra, ``scipy.sparse.csgraph``), walked at constant speed and
fitted by the task's DMP (least squares, :meth:`pibb_tl.dmp.DMP.fit`). On
the way it passes, in order, the centres of the regions the most robust
failed restart entered (but a region holding the start): a restart that
failed still found which places the formula sends the path to and in which
order, and the plan finds the way between them (a key fetched behind the
start, then a door: heldout5's ``point-maze-key``). The formula's other parts
(windows, what must not be entered when) are left to PI^BB, as from any start. ``pibb-tl explain`` uses the same plan to say when the DMP family
is the limit (:func:`pibb_tl.diagnosis.diagnose`: the fit misses the plan
by more than ``r``).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence

import numpy as np

from pibb_tl.task._scales import bounding_box
from pibb_tl.task._task import Task

__all__ = ["MAX_CELLS", "detour_path", "detour_theta"]

#: The most grid cells a plan may use; a larger task gets coarser cells.
MAX_CELLS = 200_000


def detour_theta(task: Task, via: Sequence[np.ndarray] = ()) -> np.ndarray | None:
    """The DMP parameters of a path from start to goal round ``task``'s obstacles, or None.

    None where the task has no obstacles or the grid has no way through.
    ``via``: points (m) the path passes in order on its way (:func:`detour_path`).

    Returns
    -------
    numpy.ndarray or None
        ``theta`` (``task.n_params``,) in the task's parameterization: the
        least-squares fit of :func:`detour_path` walked at constant speed.
    """
    points = detour_path(task, via)
    return None if points is None else task.dmp.fit(_at_constant_speed(points, task.dmp.n_steps))


def detour_path(task: Task, via: Sequence[np.ndarray] = ()) -> np.ndarray | None:
    """The planned polyline (K, D) (m): the start, the centres of the grid cells passed, the goal; or None.

    With ``via`` (points, m), the shortest way from the start to the first,
    from each to the next, and from the last to the goal, one after the other.
    """
    obstacles = [task.regions[name] for name in task.obstacles]
    if not obstacles:
        return None
    r = task.scales.feature
    start, goal = np.asarray(task.start, float), np.asarray(task.goal, float)
    # the task's own box, unpadded: a way round outside it would leave the workspace the task describes
    lo, hi = bounding_box((start, goal), task.regions)
    cell = max(r / 2, float(np.prod(hi - lo) / MAX_CELLS) ** (1 / len(lo)))
    shape = tuple(int(n) for n in np.maximum(np.ceil((hi - lo) / cell), 1).astype(int) + 1)
    axes = [lo[d] + cell * np.arange(shape[d]) for d in range(len(lo))]
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(lo))
    free = np.min([o.signed_distance(centres) for o in obstacles], axis=0) >= r
    stops = [start, *(np.clip(np.asarray(v, float), lo, hi) for v in via), goal]
    cells = [int(np.ravel_multi_index(tuple(np.rint((p - lo) / cell).astype(int)), shape)) for p in stops]
    free[cells] = True
    passed: list[int] = []
    for first, last in zip(cells, cells[1:]):
        leg = _shortest(free, shape, cell, first, last)
        if leg is None:
            return None
        passed += leg[1:] if passed else leg
    return np.vstack([start, centres[passed[1:-1]], goal])


def _shortest(free: np.ndarray, shape: tuple[int, ...], cell: float, first: int, last: int) -> list[int] | None:
    """The cells of the shortest way from ``first`` to ``last`` through ``free`` cells (8/26-neighbours)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    index = np.arange(free.size).reshape(shape)
    rows, cols, weights = [], [], []
    for step in itertools.product((-1, 0, 1), repeat=len(shape)):
        if not any(step) or step < (0,) * len(shape):
            continue  # each undirected edge once
        src = index[tuple(slice(max(0, -s), n - max(0, s)) for s, n in zip(step, shape))].ravel()
        dst = index[tuple(slice(max(0, s), n - max(0, -s)) for s, n in zip(step, shape))].ravel()
        ok = free[src] & free[dst]
        rows.append(src[ok])
        cols.append(dst[ok])
        weights.append(np.full(int(ok.sum()), cell * float(np.linalg.norm(step))))
    graph = coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(free.size, free.size)).tocsr()
    dist, pred = dijkstra(graph, directed=False, indices=first, return_predecessors=True)
    if not np.isfinite(dist[last]):
        return None
    path = [last]
    while path[-1] != first:
        path.append(int(pred[path[-1]]))
    return path[::-1]


def _at_constant_speed(points: np.ndarray, n: int) -> np.ndarray:
    """``n`` samples of the polyline ``points`` equally spaced along its length."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    at = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(at, s, points[:, d]) for d in range(points.shape[1])], axis=1)
