r"""A task's own length scales, and the defaults derived from them.

A task file holds what the task means (geometry, formula, timing). Everything
the method needs beyond that (exploration, smoothing, margin, stopping) is
derived here from three numbers of the task, so that the same rules serve a
5 cm task and a 5 m task (``docs/training.md``, "Defaults scaled to the
task", has the measurements):

``extent`` ``L``
    The largest side (m) of the axis-aligned box that holds the start, the
    goal and every region of the task (obstacles included).
``feature`` ``r``
    The smallest inradius (m) among the regions the formula names: the
    finest detail the trajectory must resolve (a region to enter, a gap to
    pass, an obstacle to clear).
``samples`` ``T``
    Samples per trajectory.

The rules, with the DMP in its length parameterization (a unit of ``theta``
is one metre of displacement, :mod:`pibb_tl.dmp`):

=================================  =============================================
exploration std                    ``0.05 L`` per weight at the start
                                   (``lambda_init = (0.05 L)^2``)
exploration floor                  ``min(0.05 L, 0.5 r)``: the covariance
                                   update may shrink the std to half the
                                   feature size (``lambda_min``), and it grows
                                   back to ``0.05 L`` when the search stalls
                                   (``stall_updates``, :mod:`pibb_tl.training`)
smoothing ``k1 = k2``              ``1.6 ln(T) / r``: the log-sum-exp soft-min
                                   of ``T`` values lies at most ``ln(T) / k =
                                   r / 1.6`` below the exact min
margin ``m``                       ``r``: keep improving until the path is a
                                   whole feature size clear
plateau tolerance                  ``1e-2 r``: an update that improves the
                                   mean's cost by less does not count
=================================  =============================================

For case 1 (``L = 1``, ``r = 0.1``, ``T = 101``) these give ``k = 73.8``
(the measured default was 75) and ``m = 0.1`` (the paper-era default).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import NamedTuple

import numpy as np

from pibb_tl.regions import Region

__all__ = [
    "TaskScales",
    "bounding_box",
    "task_scales",
    "EXPLORATION_FRACTION",
    "EXPLORATION_FLOOR_FRACTION",
    "SMOOTHING_GAIN",
    "PLATEAU_FRACTION",
]

#: Exploration standard deviation per DMP weight, as a fraction of the extent.
EXPLORATION_FRACTION = 0.05
#: The smallest exploration standard deviation, as a fraction of the feature size.
#: A hold inside a feature (``G[a,b] W``) needs the samples to stay inside it:
#: with the std at ``0.05 L`` the PI^BB mean jitters by about a centimetre
#: from update to update (docs/training.md, "How the defaults were judged").
EXPLORATION_FLOOR_FRACTION = 0.5
#: ``k = SMOOTHING_GAIN * ln(T) / r``.
SMOOTHING_GAIN = 1.6
#: Plateau tolerance as a fraction of the margin.
PLATEAU_FRACTION = 1e-2


class TaskScales(NamedTuple):
    """The length scales of a task and the defaults derived from them.

    Attributes
    ----------
    extent : float
        ``L``, the largest side of the task's bounding box (m).
    feature : float
        ``r``, the smallest inradius of a region the formula names (m).
    samples : int
        ``T``, samples per trajectory.
    """

    extent: float
    feature: float
    samples: int

    @property
    def exploration_std(self) -> float:
        """Default PI^BB exploration std per weight (m): ``0.05 L``."""
        return EXPLORATION_FRACTION * self.extent

    @property
    def exploration_variance(self) -> float:
        """Default ``lambda_init`` (m^2): the std squared."""
        return self.exploration_std**2

    @property
    def exploration_floor(self) -> float:
        """Default ``lambda_min`` (m^2): ``min(0.05 L, 0.5 r)^2``."""
        return min(self.exploration_std, EXPLORATION_FLOOR_FRACTION * self.feature) ** 2

    @property
    def smoothing(self) -> float:
        """Default ``k1 = k2`` (1/m): ``1.6 ln(T) / r``."""
        return SMOOTHING_GAIN * math.log(max(self.samples, 2)) / self.feature

    @property
    def margin(self) -> float:
        """Default margin of the margin cost (m): ``r``."""
        return self.feature

    @property
    def plateau_tolerance(self) -> float:
        """Smallest improvement of the mean's cost that counts (m): ``1e-2 r``."""
        return PLATEAU_FRACTION * self.margin


def bounding_box(points: Iterable[np.ndarray], regions: Mapping[str, Region]) -> tuple[np.ndarray, np.ndarray]:
    """The corners (D,), (D,) (m) of the axis-aligned box that holds ``points`` and every region's box."""
    lows, highs = [], []
    for p in points:
        p = np.asarray(p, dtype=float)
        lows.append(p)
        highs.append(p)
    for region in regions.values():
        c = np.asarray(region.center, dtype=float)
        h = np.asarray(region.half_extent, dtype=float)
        lows.append(c - h)
        highs.append(c + h)
    return np.min(lows, axis=0), np.max(highs, axis=0)


def task_scales(
    points: Iterable[np.ndarray],
    regions: Mapping[str, Region],
    names: Iterable[str],
    samples: int,
) -> TaskScales:
    """The scales of a task.

    Parameters
    ----------
    points : iterable of array_like, each (D,)
        The start and the goal (m).
    regions : mapping of str to Region
        Every region of the task, obstacles included (all enter the extent).
    names : iterable of str
        The regions the formula names (their sizes set the feature size). With
        none (a formula of coordinates only) the feature size is 5% of the
        extent.
    samples : int
        Samples per trajectory.
    """
    low, high = bounding_box(points, regions)
    sizes = [regions[n].inradius for n in names if n in regions]
    extent = float(np.max(high - low))
    if extent <= 0.0:  # a task that stays at one point: size it by its regions, or 1 m
        extent = max(min(sizes, default=0.0), 1.0)
    feature = min(sizes) if sizes else EXPLORATION_FRACTION * extent
    return TaskScales(extent=extent, feature=float(feature), samples=int(samples))
