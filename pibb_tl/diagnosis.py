"""Why a trajectory fails (or only just holds) its formula.

:func:`diagnose` follows the exact robustness of a trajectory down the
formula to the predicate and the time that decide it, and says so in words::

    F C: closest approach 0.083 m at t = 1.24 s
    G !O: inside O by 0.020 m at t = 0.61 s
    tracking: error up to 0.470 m (first above 0.035 m at t = 0.90 s), 27 arm-obstacle contacts
    exploration: all 20 samples of the last update had the same cost

The descent follows the exact (max/min) semantics of SPEC section 3 on the
formula in negation normal form: an ``&`` binds through its smallest operand
(weights applied), an ``|`` through its largest, ``F`` at the time of its best
value, ``G`` at the time of its worst, ``U`` and ``T`` through the operand
that limits the best witness. The top-level conjuncts of the formula are
reported one by one, failing ones first, so each message names the part of
the formula the user wrote.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np

from pibb_tl.logic.syntax import (
    And, Atom, Always, Bottom, Compare, Coord, Eventually, Not, Or, Then, Top, Until,
)
from pibb_tl.logic import Formula
from pibb_tl.task import Task, detour_theta

__all__ = ["Finding", "diagnose", "binding_point"]

# Trackers below this fraction of the task's feature size count as faithful.
_TRACKING_FRACTION = 0.5


class Finding(NamedTuple):
    """One reason, with where it binds.

    Attributes
    ----------
    part : str
        The part of the formula (a top-level conjunct), ``"tracking"`` or
        ``"exploration"``.
    robustness : float
        Exact robustness of ``part`` at ``t = 0`` (m); NaN for non-formula findings.
    message : str
        One line for a person, starting with ``part``.
    time : float or None
        Time (s) at which it binds.
    point : numpy.ndarray or None
        Trajectory point (D,) at that time, for plots.
    """

    part: str
    robustness: float
    message: str
    time: float | None
    point: np.ndarray | None


def _sig(f: Formula, Y: np.ndarray, regions: Mapping[str, Any], dt: float | None = None) -> np.ndarray:
    return np.asarray(f.signal(Y, regions=regions, dt=dt), dtype=float)


def _timed_binding(f: Formula, Y: np.ndarray, regions: Mapping[str, Any], t: int, dt: float | None):
    """``binding_point`` of an operator with a time window: witnesses only inside ``t + [lo, hi]``."""
    T = len(Y)
    lo, hi = f.interval.steps(dt)
    a, b = t + lo, min(t + hi, T - 1)
    if a > b:
        return f, t  # the window lies past the end of the trace: the operator itself decides
    if isinstance(f, (Eventually, Always)):
        s = _sig(f.arg, Y, regions, dt)[a:b + 1]
        best = np.argmax(s) if isinstance(f, Eventually) else np.argmin(s)
        return binding_point(f.arg, Y, regions, a + int(best), dt=dt)
    left, right = _sig(f.left, Y, regions, dt)[t:b + 1], _sig(f.right, Y, regions, dt)[t:b + 1]
    # witness t' in the window: psi at t' and, before it from t, phi throughout (U) or once (T)
    acc = np.minimum if isinstance(f, Until) else np.maximum
    guard = np.concatenate([[np.inf if isinstance(f, Until) else -np.inf], acc.accumulate(left)[:-1]])
    cand = np.minimum(right, guard)
    w = (a - t) + int(np.argmax(cand[a - t:]))
    if right[w] <= guard[w] or w == 0:
        return binding_point(f.right, Y, regions, t + w, dt=dt)
    pick = np.argmin(left[:w]) if isinstance(f, Until) else np.argmax(left[:w])
    return binding_point(f.left, Y, regions, t + int(pick), dt=dt)


def _weighted(values: np.ndarray, weights: Sequence[float] | None, conj: bool) -> np.ndarray:
    """SPEC section 3's per-operand transforms a_i (and) / o_i (or)."""
    if not weights:
        return values
    wb = np.asarray(weights, dtype=float) / float(sum(weights))
    pos = values > 0
    if conj:
        return np.where(pos, (1 - wb) * values, wb * values)
    return np.where(pos, wb * values, (1 - wb) * values)


def binding_point(f: Formula, Y: np.ndarray, regions: Mapping[str, Any], t: int = 0,
                  dt: float | None = None) -> tuple[Formula, int]:
    """The predicate (or negated predicate) and sample index that decide ``f`` at sample ``t``.

    ``f`` must be in negation normal form; ``dt`` (s) is needed for time windows.
    """
    if isinstance(f, (And, Or)):
        vals = np.array([_sig(a, Y, regions, dt)[t] for a in f.args])
        vals = _weighted(vals, f.weights, isinstance(f, And))
        i = int(np.argmin(vals) if isinstance(f, And) else np.argmax(vals))
        return binding_point(f.args[i], Y, regions, t, dt=dt)
    if isinstance(f, (Eventually, Always, Until, Then)) and f.interval is not None:
        return _timed_binding(f, Y, regions, t, dt)
    if isinstance(f, Eventually):
        s = _sig(f.arg, Y, regions, dt)[t:]
        return binding_point(f.arg, Y, regions, t + int(np.argmax(s)), dt=dt)
    if isinstance(f, Always):
        s = _sig(f.arg, Y, regions, dt)[t:]
        return binding_point(f.arg, Y, regions, t + int(np.argmin(s)), dt=dt)
    if isinstance(f, (Until, Then)):
        left, right = _sig(f.left, Y, regions, dt)[t:], _sig(f.right, Y, regions, dt)[t:]
        if isinstance(f, Until):
            # witness t': psi at t' and phi on [t, t'): min(psi_t', min phi_[t, t'))
            guard = np.concatenate([[np.inf], np.minimum.accumulate(left)[:-1]])
            cand = np.minimum(right, guard)
            w = int(np.argmax(cand))
            if right[w] <= guard[w]:
                return binding_point(f.right, Y, regions, t + w, dt=dt)
            return binding_point(f.left, Y, regions, t + int(np.argmin(left[:w])), dt=dt)
        # phi at t', psi at some t'' > t': min(phi_t', max psi_(t', T))
        later = np.concatenate([np.maximum.accumulate(right[::-1])[::-1][1:], [-np.inf]])
        cand = np.minimum(left, later)
        w = int(np.argmax(cand))
        if left[w] <= later[w]:
            return binding_point(f.left, Y, regions, t + w, dt=dt)
        return binding_point(f.right, Y, regions, t + w + 1 + int(np.argmax(right[w + 1:])), dt=dt)
    return f, t


def _describe(leaf: Formula, value: float, task: Task) -> str:
    """Words for a predicate's robustness ``value`` (m)."""
    neg = isinstance(leaf, Not)
    base = leaf.arg if neg else leaf
    if isinstance(base, Atom):
        if neg:
            return (f"inside {base.name} by {-value:.3f} m" if value < 0
                    else f"clearance from {base.name} {value:.3f} m")
        return (f"closest approach to {base.name} {-value:.3f} m" if value < 0
                else f"inside {base.name} by {value:.3f} m")
    if isinstance(base, Compare) and isinstance(base.term, Coord):
        axis = "xyz"[base.term.axis]
        return f"{leaf} misses by {-value:.3f} m" if value < 0 else f"{leaf} holds by {value:.3f} m ({axis})"
    if isinstance(base, (Top, Bottom)):
        return str(leaf)
    return f"{leaf}: {value:+.3f} m"


def _conjuncts(f: Formula) -> list[Formula]:
    return list(f.args) if isinstance(f, And) and not f.weights else [f]


def _implicit_findings(task: Task, points: np.ndarray, times: np.ndarray,
                       info: Mapping[str, Any] | None) -> list[Finding]:
    """A robot's implicit conjuncts as findings: the table top and the joint speeds (the UR5e's ``info``)."""
    if info is None or "table_clearance" not in info:
        return []
    out = []
    table = np.asarray(info["table_clearance"], dtype=float)
    if table.size and np.isfinite(table.min()):
        t = int(np.argmin(table))
        depth = float(table[t])
        where = f"{-depth:.3f} m into the table top" if depth < 0 else f"{depth:.3f} m above the table top"
        out.append(Finding("table", depth, f"table: the robot {where} at t = {times[t]:.2f} s "
                           f"({int(info.get('table_contacts', 0))} samples in it)", float(times[t]), points[t].copy()))
    if "joint_speed_margin" in info:
        out.append(Finding("joint speed", float(info["joint_speed_margin"]),
                           f"joint speed: peak {np.degrees(float(info['joint_speed_max'])):.0f} deg/s against the "
                           f"limit {np.degrees(float(info['joint_speed_limit'])):.0f} deg/s "
                           f"({int(info.get('joint_speed_violations', 0))} steps over it)", None, None))
    return out


def _resolution_findings(task: Task) -> list[Finding]:
    """``resolution``, where the DMP family cannot follow a path round the task's obstacles.

    The path is :func:`pibb_tl.task.detour_path` (the shortest way a feature
    size ``r`` clear of every obstacle); the family is the limit when even its
    least-squares fit of that path (:func:`pibb_tl.task.detour_theta`) goes
    more than ``r / 2`` into an obstacle (docs/training.md, "The DMP's
    resolution"). It is reported for a failing trajectory only: a fit is a
    proxy (PI^BB may still find a way the fit of this one path misses).
    """
    theta = detour_theta(task)
    if theta is None:
        return []
    fitted = task.dmp.positions(theta)
    depth, name = min((float(task.regions[n].signed_distance(fitted).min()), n) for n in task.obstacles)
    r = task.scales.feature
    if depth >= -r / 2:
        return []
    return [Finding("resolution", float("nan"),
                    f"resolution: with {task.n_basis} basis functions per dimension the DMP family is likely "
                    f"the limit: even its closest fit of a path round the obstacles goes {-depth:.3f} m into "
                    f"{name}, more than half the feature size {r:.3f} m; a task file may set [dmp] basis "
                    f"(e.g. {2 * task.n_basis})", None, None)]


def diagnose(
    task: Task,
    trajectory: np.ndarray,
    info: Mapping[str, Any] | None = None,
    sample_costs: np.ndarray | None = None,
) -> list[Finding]:
    """Findings for an executed trajectory, most binding first.

    Parameters
    ----------
    task : Task
    trajectory : numpy.ndarray, shape (T, D)
        The executed trajectory (m).
    info : mapping, optional
        The environment's ``info`` of the episode: its ``clearances`` make the
        obstacles whole-robot predicates, as in the episode; tracking and
        contact figures of the UR5e are reported when present.
    sample_costs : numpy.ndarray, shape (M,), optional
        Costs of the last update's samples: all equal means PI^BB got no
        signal (reported as ``exploration``).

    Returns
    -------
    list of Finding
        Failing conjuncts (robustness <= 0) first, most violated first; a
        satisfied formula gives its tightest conjunct alone. Tracking and
        exploration findings follow.
    """
    points = np.asarray(trajectory, dtype=float)
    times = np.arange(points.shape[0]) * task.dt
    # a robot's obstacles are measured on the whole robot, as the episode did
    Y, regions = task.with_clearances(points, None if info is None else info.get("clearances"))
    findings: list[Finding] = []
    for part in _conjuncts(task.formula):
        rho = float(part.robustness(Y, regions=regions, dt=task.dt))
        leaf, t = binding_point(part.nnf(), Y, regions, dt=task.dt)
        value = float(_sig(leaf, Y, regions, task.dt)[t])
        msg = f"{part}: {_describe(leaf, value, task)} at t = {times[t]:.2f} s"
        findings.append(Finding(str(part), rho, msg, float(times[t]), points[t].copy()))
    findings.extend(_implicit_findings(task, points, times, info))
    findings.sort(key=lambda f: f.robustness)
    failing = [f for f in findings if f.robustness <= 0]
    out = failing if failing else findings[:1]
    if info is not None and "tracking_error_max" in info:
        errors = np.asarray(info.get("tracking_errors", []), dtype=float)
        limit = _TRACKING_FRACTION * task.scales.feature
        contacts = int(info.get("contacts", 0))
        if float(info["tracking_error_max"]) > limit or contacts:
            where = ""
            over = np.flatnonzero(errors > limit)
            if over.size:
                where = f" (first above {limit:.3f} m at t = {times[min(over[0], len(times) - 1)]:.2f} s)"
            out.append(Finding(
                "tracking", float("nan"),
                f"tracking: error up to {float(info['tracking_error_max']):.3f} m{where}, "
                f"{contacts} arm-obstacle contacts", None, None))
    if failing:
        out.extend(_resolution_findings(task))
    if sample_costs is not None and len(sample_costs) > 1 and np.ptp(sample_costs) == 0.0:
        out.append(Finding(
            "exploration", float("nan"),
            f"exploration: all {len(sample_costs)} samples of the last update had the same cost "
            f"({float(sample_costs[0]):.4g}): PI^BB got no signal", None, None))
    return out
