"""The grasp and place primitives inserted into an episode's planned path.

:func:`schedule` turns the DMP's path at plane height into the executed
episode: minimum-jerk Cartesian moves down to the bottle and back, timed by
:data:`TIMING` (see :mod:`pibb_tl.envs.grasp` for the overview and the
reasons for the durations).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from pibb_tl.envs.grasp._objects import BOTTLE_HEIGHT, CLOSED, OPEN, Objects, rack_slot_floor

__all__ = [
    "GRASP_BELOW_TOP",
    "GRASP_PHASES",
    "PLACE_GAP",
    "PLACE_PHASES",
    "TIMING",
    "Schedule",
    "schedule",
]

#: Where the pads close on the bottle: the pinch point this far below its top (m).
GRASP_BELOW_TOP = 0.03
#: Height (m) of the bottle's bottom above the slot's floor when the place opens.
PLACE_GAP = 0.003

#: Primitive durations (s), see the module docstring.
TIMING: Mapping[str, float] = {
    "approach": 0.16, "descend": 0.4, "close": 0.2, "lift": 0.4, "open": 0.16, "retreat": 0.4, "return": 0.16,
}
GRASP_PHASES = ("approach", "descend", "close", "lift", "return")
PLACE_PHASES = ("approach", "descend", "open", "retreat", "return")


class Schedule(NamedTuple):
    """The executed episode: the DMP path with the primitives inserted.

    Attributes
    ----------
    points : ndarray, shape (N, 3)
        Cartesian targets of the flange, one per control step (m).
    gripper : ndarray, shape (N,)
        Gripper command at each control step (``OPEN`` .. ``CLOSED``).
    samples : ndarray, shape (T,)
        Index into ``points`` of each DMP sample.
    bottle : str or None
        The bottle region the grasp fetches, or None (no grasp).
    phases : mapping
        Name -> (first, last + 1) control steps of each phase
        (``grasp.approach`` .. ``place.return``).
    """

    points: np.ndarray
    gripper: np.ndarray
    samples: np.ndarray
    bottle: str | None
    phases: Mapping[str, tuple[int, int]]


def _steps(duration: float, dt: float) -> int:
    return max(1, int(round(duration / dt)))


def _min_jerk(a: np.ndarray, b: np.ndarray, n: int, duration: float, va: np.ndarray | None = None,
              vb: np.ndarray | None = None) -> np.ndarray:
    """n points from a (excluded) to b (included) in ``duration`` seconds, minimum jerk.

    The quintic with velocities ``va`` at a and ``vb`` at b (default: at rest)
    and zero acceleration at both ends: where a primitive leaves the path and
    where it joins it again, the arm keeps the path's velocity.
    """
    za = np.zeros_like(a) if va is None else va * duration
    zb = np.zeros_like(a) if vb is None else vb * duration
    s = (np.arange(1, n + 1) / n)[:, None]
    h10 = s - 6 * s**3 + 8 * s**4 - 3 * s**5  # quintic Hermite basis (zero end accelerations)
    h01 = 10 * s**3 - 15 * s**4 + 6 * s**5
    h11 = -4 * s**3 + 7 * s**4 - 3 * s**5
    return a + h01 * (b - a) + h10 * za + h11 * zb


def _visit(path_xy: np.ndarray, region: Any, after: int, target: Sequence[float]) -> int | None:
    """The sample nearest ``target`` during the first visit of ``region`` at or after ``after``."""
    inside = np.asarray(region.signed_distance(path_xy)) <= 0.0
    inside[:after] = False
    hits = np.flatnonzero(inside)
    if hits.size == 0:
        return None
    first = int(hits[0])
    # the visit: the run of consecutive samples inside from its first one
    gaps = np.flatnonzero(~inside[first:])
    last = first + (int(gaps[0]) if gaps.size else inside.size - first)
    d = np.linalg.norm(path_xy[first:last] - np.asarray(target), axis=1)
    return first + int(np.argmin(d))


def _first_bottle(xy: np.ndarray, objects: Objects) -> tuple[str, int] | None:
    """The bottle whose region the path ``xy`` (T, 2) visits first and the sample it is grasped at
    (ties by name), or None without a visit."""
    first = None
    for name, centre in objects.bottles.items():
        t = _visit(xy, objects.bottle_regions[name], 0, centre)
        if t is not None and (first is None or t < first[1] or (t == first[1] and name < first[0])):
            first = (name, t)
    return first


def schedule(path: np.ndarray, objects: Objects, dt: float, pinch_offset: float) -> Schedule:
    """Inserts the grasp and place primitives into a planned path.

    Parameters
    ----------
    path : ndarray, shape (T, 3)
        The DMP path lifted to the plane (flange targets, m).
    objects : Objects
        The task's objects.
    dt : float
        Control period (s), the task's ``dt``.
    pinch_offset : float
        Distance (m) from the flange to the pinch site along the tool axis.

    Returns
    -------
    Schedule
        The executed episode; without a visit of a bottle region, the path as
        it is (gripper open).
    """
    P = np.asarray(path, dtype=float)
    T = P.shape[0]
    xy = P[:, :2]
    first = _first_bottle(xy, objects)
    if first is None:
        return Schedule(P.copy(), np.full(T, OPEN), np.arange(T), None, {})
    bottle, t_grasp = first
    t_place = _visit(xy, objects.rack_region, t_grasp + 1, objects.slot)

    grasp_z = BOTTLE_HEIGHT - GRASP_BELOW_TOP + pinch_offset
    # the bottle's bottom PLACE_GAP above the floor, held where it was grasped
    place_z = rack_slot_floor() + PLACE_GAP + grasp_z

    pieces: list[np.ndarray] = []
    grip: list[np.ndarray] = []
    phases: dict[str, tuple[int, int]] = {}
    samples = np.empty(T, dtype=int)
    count = 0

    def add(points: np.ndarray, command: float, phase: str | None = None) -> None:
        nonlocal count
        pieces.append(points)
        grip.append(np.full(len(points), command))
        if phase is not None:
            phases[phase] = (count, count + len(points))
        count += len(points)

    def add_path(lo: int, hi: int, command: float) -> None:
        samples[lo:hi] = count + np.arange(hi - lo)
        add(P[lo:hi], command)

    def primitive(kind: str, t: int, xy_target: Sequence[float], low_z: float) -> None:
        at = P[t]
        # the path's velocity at the sample: the approach leaves it, the return joins it, at that speed
        velocity = (P[min(t + 1, T - 1)] - P[max(t - 1, 0)]) / (dt * max(1, min(t + 1, T - 1) - max(t - 1, 0)))
        above = np.array([xy_target[0], xy_target[1], at[2]])
        low = np.array([xy_target[0], xy_target[1], low_z])
        before, after = (OPEN, CLOSED) if kind == "grasp" else (CLOSED, OPEN)
        moves = {"approach": (at, above, before, velocity, None), "descend": (above, low, before, None, None),
                 "lift": (low, above, after, None, None), "retreat": (low, above, after, None, None),
                 "return": (above, at, after, None, velocity)}
        for phase in GRASP_PHASES if kind == "grasp" else PLACE_PHASES:
            n = _steps(TIMING[phase], dt)
            if phase in ("close", "open"):
                add(np.repeat(low[None], n, axis=0), after, f"{kind}.{phase}")
            else:
                a, b, command, va, vb = moves[phase]
                add(_min_jerk(a, b, n, n * dt, va, vb), command, f"{kind}.{phase}")

    add_path(0, t_grasp + 1, OPEN)
    primitive("grasp", t_grasp, objects.bottles[bottle], grasp_z)
    if t_place is None:
        add_path(t_grasp + 1, T, CLOSED)
    else:
        add_path(t_grasp + 1, t_place + 1, CLOSED)
        primitive("place", t_place, objects.slot, place_z)
        add_path(t_place + 1, T, OPEN)
    return Schedule(np.concatenate(pieces), np.concatenate(grip), samples, bottle, phases)
