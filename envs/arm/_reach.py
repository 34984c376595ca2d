"""What the UR5e can reach, checked when a UR5e task is loaded (installed as ``pibb_tl.envs.arm``).

The task loader (:mod:`pibb_tl.task`) asks this module whether a task's
control period is a whole multiple of the physics step and whether the arm
can put its end effector, pointing down, at the task's start, goal and region
centres, and anywhere on the plane of a planar task. A task that fails is
refused at load with the unreachable point named, instead of training with an
IK failure at every control step.

Reach is decided by the tracker's own IK (:meth:`CartesianTracker.solve_ik`),
on the bare UR5e scene: the task's geometry does not change the arm's
kinematics. The start must be reached from the ``home`` pose, as every
episode's first point is; the other points may also be reached by
continuation from a reachable anchor (:func:`reach_error`), as a path reaches
them. The model and the tracker are built once per process (about 1 s, the
meshes) and each point is solved once (milliseconds).
"""

from __future__ import annotations

import threading
from functools import lru_cache

import numpy as np

__all__ = ["ANCHOR_RADIUS", "CONTINUATION_STEPS", "PLANE_PROBES", "PLANE_PROBES_TEXT", "physics_timestep",
           "plane_reachable", "reach_error"]

#: Distances (m) from the base axis, along world x, at which a plane is probed:
#: the plane is reachable when one of them is (the base turns freely, so the
#: direction does not matter).
PLANE_PROBES = (0.45, 0.3, 0.6, 0.15, 0.75)
PLANE_PROBES_TEXT = ", ".join(f"{r:g}" for r in sorted(PLANE_PROBES)) + " m from the base"

_lock = threading.Lock()


@lru_cache(maxsize=1)
def _tracker():
    import mujoco

    from pibb_tl.envs.scene import build_model
    from pibb_tl.envs.arm._tracker import CartesianTracker

    model = build_model(None)
    return CartesianTracker(model, mujoco.MjData(model), control_dt=model.opt.timestep)


def physics_timestep() -> float:
    """The UR5e scene's physics step ``model.opt.timestep`` (s)."""
    return float(_tracker().model.opt.timestep)


#: Straight-line steps of the continuation from an anchor to a point (see :func:`reach_error`).
CONTINUATION_STEPS = 20
#: Distance (m) from the base axis of the anchor at a point's own azimuth and height.
ANCHOR_RADIUS = 0.45


def _solve(tracker, point: np.ndarray, warm: bool) -> tuple[float, bool]:
    if not warm:
        tracker.reset()
    _, err, converged = tracker.solve_ik(point)
    return float(err), bool(converged)


@lru_cache(maxsize=4096)
def reach_error(point: tuple[float, float, float], *, from_home: bool = False) -> float | None:
    """None if the end effector reaches ``point`` (world m) pointing down, else the IK's remaining error (m).

    The IK is local, so a point it misses from the ``home`` pose may still be
    reached along a path, as the tracker reaches every point after the
    first. Unless ``from_home`` (the criterion for a path's first point, which
    the tracker solves from ``home``), a missed point is tried again by
    continuation: from an anchor ``ANCHOR_RADIUS`` from the base axis at the
    point's own azimuth and height, solved from ``home``, the target moves to
    the point in :data:`CONTINUATION_STEPS` warm-started steps.
    """
    tracker = _tracker()
    target = np.asarray(point, dtype=float)
    with _lock:  # the tracker's IK data is shared
        err, converged = _solve(tracker, target, warm=False)
        if not converged and not from_home:
            xy = float(np.hypot(target[0], target[1]))
            direction = target[:2] / xy if xy > 1e-9 else np.array([1.0, 0.0])
            anchor = np.array([*(ANCHOR_RADIUS * direction), target[2]])
            _, ok = _solve(tracker, anchor, warm=False)
            if ok:
                for s in np.linspace(0.0, 1.0, CONTINUATION_STEPS + 1)[1:]:
                    e, converged = _solve(tracker, anchor + s * (target - anchor), warm=True)
                err = min(err, e)
        tracker.reset()
    return None if converged else float(err)


def plane_reachable(height: float) -> bool:
    """Whether some point of the plane ``z = height`` (m) is within reach, pointing down."""
    # The most comfortable radius first: a reachable plane costs one solve.
    return any(reach_error((r, 0.0, float(height)), from_home=True) is None for r in PLANE_PROBES)
