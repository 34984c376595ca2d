"""The UR5e: its scene files, its reach and the table, checked when a UR5e task loads.

The loader (:mod:`pibb_tl.task`) asks :data:`UR5E` once per task file
(:meth:`UR5e.load_problems`), the table first, then the reach:

* **the table** (:func:`table_problems`): no start, goal, plane or region
  under the table top z = 0, at the measured minimum heights
  (:data:`MIN_FLANGE_HEIGHT`, :data:`MIN_PLANE_WITH_OBJECTS`). It needs no
  model, so a point under the table is blamed on the table, not on the reach;
* **the reach** (:func:`reach_problems`): the plane above the table, the
  control period a whole multiple of the physics step, and the end effector,
  pointing down, at the start, the goal, the region centres and somewhere on
  the plane of a planar task. A task that fails is refused at load with the
  unreachable point named, instead of training with an IK failure at every
  control step.

Reach is decided by the tracker's own IK (:meth:`~pibb_tl.envs.arm.CartesianTracker.solve_ik`)
on the bare UR5e scene (:func:`base_spec`, loaded here from the scene file, so
the check needs nothing of :mod:`pibb_tl.envs.scene`, which adds a task's
geometry to the same spec): the task's geometry does not change the arm's
kinematics. The start must be reached from the ``home`` pose, as every
episode's first point is; the other points may also be reached by
continuation from a reachable anchor (:func:`reach_error`), as a path reaches
them. The model and the tracker are built once per process (about 1 s, the
meshes) and each point is solved once (milliseconds).
"""

from __future__ import annotations

import importlib.resources
import pathlib
import threading
from collections.abc import Mapping, Sequence
from functools import lru_cache
from typing import Any

import numpy as np

from pibb_tl import validate as _validate
from pibb_tl.envs.robots._robot import Problem, Robot, TaskGeometry

__all__ = [
    "ANCHOR_RADIUS",
    "ASSETS_DIR",
    "CONTINUATION_STEPS",
    "MIN_FLANGE_HEIGHT",
    "MIN_PLANE_WITH_OBJECTS",
    "PLANE_PROBES",
    "PLANE_PROBES_TEXT",
    "UR5E",
    "UR5e",
    "base_spec",
    "model_path",
    "physics_timestep",
    "plane_reachable",
    "reach_error",
    "reach_problems",
    "scene_path",
    "table_problems",
]

#: Folder of the UR5e model, scene and meshes inside the installed package.
ASSETS_DIR = importlib.resources.files("pibb_tl.assets") / "ur5e"
_MISSING_ASSET = "the UR5e scene is missing from the installed package: {}"

#: Lowest height (m) of the flange, ``attachment_site`` (the end effector of a
#: UR5e task without objects), above the table top z = 0, the tool pointing
#: down as the tracker holds it. Measured from the model: the flange's
#: collision cylinder (``wrist_3_collision``, half length 23 mm at 77.5 mm
#: along the wrist-3 link, the site at 100 mm) ends 0.5 mm beyond the site,
#: and it is the lowest of the wrist's geoms (wrist 2's is 45 mm above the
#: site, wrist 1's 60 mm); ``tests/test_task_frame.py`` measures it again.
#: The start, the goal (3-D) and the plane (2-D) must be at least this high.
MIN_FLANGE_HEIGHT = 0.0005
#: Lowest plane height (m) of a UR5e task with ``[objects]``. Its flange path
#: lies on the plane, and the Robotiq 2F-85 and a carried bottle hang below it:
#: the pinch point 155.8 mm below the flange (``pinch_offset``), the bottle
#: held 30 mm below its top (``GRASP_BELOW_TOP``), so its bottom 245.8 mm below
#: the flange (155.8 + 120 - 30): lower, the carried bottle is in the table and
#: the grasp's "descend" goes up. At plane height it must also pass over the
#: rack's walls (45 mm above the table) into the slot: 245.8 + 45 = 290.8 mm,
#: rounded up to the millimetre. (The open gripper's pads, 160.4 mm below the
#: flange, pass over a standing 120 mm bottle from 280.4 mm.) Measured from
#: the model by ``tests/test_task_frame.py``; the reagent tasks fly at 0.38 m.
MIN_PLANE_WITH_OBJECTS = 0.291

#: Distances (m) from the base axis, along world x, at which a plane is probed:
#: the plane is reachable when one of them is (the base turns freely, so the
#: direction does not matter).
PLANE_PROBES = (0.45, 0.3, 0.6, 0.15, 0.75)
PLANE_PROBES_TEXT = ", ".join(f"{r:g}" for r in sorted(PLANE_PROBES)) + " m from the base"
#: Straight-line steps of the continuation from an anchor to a point (see :func:`reach_error`).
CONTINUATION_STEPS = 20
#: Distance (m) from the base axis of the anchor at a point's own azimuth and height.
ANCHOR_RADIUS = 0.45

_lock = threading.Lock()  # the tracker's IK data is shared
_spec_lock = threading.Lock()
_base_spec = None


def _asset(filename: str) -> pathlib.Path:
    path = pathlib.Path(str(ASSETS_DIR / filename))
    if not path.is_file():
        raise FileNotFoundError(_MISSING_ASSET.format(path))
    return path


def scene_path() -> pathlib.Path:
    """The path of the base scene ``scene.xml`` (the UR5e on its table).

    Raises
    ------
    FileNotFoundError
        The package data is missing.
    """
    return _asset("scene.xml")


def model_path() -> pathlib.Path:
    """The path of the bare robot model ``ur5e.xml`` (what the base scene includes).

    Raises
    ------
    FileNotFoundError
        The package was installed without its model.
    """
    return _asset("ur5e.xml")


def base_spec():
    """A fresh copy of the base scene's ``mujoco.MjSpec`` (parsed and compiled once per process)."""
    import mujoco

    global _base_spec
    with _spec_lock:
        if _base_spec is None:
            spec = mujoco.MjSpec.from_file(str(scene_path()))
            # The base's collision cylinder and the upper arm's stay 3 mm (the
            # shoulder cylinder) and 13 mm (the tube) apart at every joint angle:
            # the pan turns both about the base's axis, the lift turns the
            # shoulder cylinder about its own. Not parent and child, MuJoCo would
            # still test them at every step for a contact that cannot happen.
            spec.add_exclude(bodyname1="base", bodyname2="upper_arm_link")
            # Compiling once loads and processes the meshes; later copies
            # compile in a tenth of the time.
            spec.compile()
            _base_spec = spec
        return _base_spec.copy()


@lru_cache(maxsize=1)
def _tracker():
    import mujoco

    from pibb_tl.envs.arm import CartesianTracker

    model = base_spec().compile()
    return CartesianTracker(model, mujoco.MjData(model), control_dt=model.opt.timestep)


def physics_timestep() -> float:
    """The UR5e scene's physics step ``model.opt.timestep`` (s)."""
    return float(_tracker().model.opt.timestep)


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
    with _lock:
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


def reach_problems(task: TaskGeometry) -> list[Problem]:
    """The ``(key, message)`` problems of a UR5e task: plane, control period and reach.

    Imports MuJoCo (:mod:`pibb_tl.envs.arm`), so only a UR5e task pays for it.
    """
    dimension, plane_height, dt = task.dimension, task.plane_height, task.dt
    if dimension == 2 and not plane_height > 0.0:
        return [("plane_height", f"must be above the table (> 0 m) for a planar UR5e task; got {plane_height!r}")]
    step = physics_timestep()
    try:
        _validate.steps(dt, step, total_name="dt", step_name="the physics step")
    except _validate.InvalidValue:
        return [("dt", f"must be a whole multiple of the UR5e model's physics step ({step:g} s); got {dt!r}")]
    if dimension == 2 and not plane_reachable(plane_height):
        return [("plane_height", f"the UR5e reaches no point of the plane z = {plane_height:g} m with the tool "
                 f"pointing down (tried {PLANE_PROBES_TEXT})")]

    def lift(p: np.ndarray) -> tuple[float, float, float]:
        p = np.asarray(p, dtype=float)
        return (float(p[0]), float(p[1]), float(plane_height if dimension == 2 else p[2]))

    points = [("start", lift(task.start)), ("goal", lift(task.goal))]
    points += [(f"regions.{n}.center", lift(r.center)) for n, r in task.regions.items() if n not in task.obstacles]
    problems: list[Problem] = []
    for key, point in points:
        # A path's first point is solved from the home pose; the others along the path.
        miss = reach_error(point, from_home=key == "start")
        if miss is not None:
            shown = ", ".join(f"{v:g}" for v in point)
            how = "from the home pose" if key == "start" else "from the home pose or along a path"
            problems.append((key, f"the UR5e cannot reach ({shown}) m (world frame) with the tool pointing down: "
                             f"the closest IK solution {how} stays {miss:.3f} m away"))
    return problems


_FLANGE = (f"the flange (attachment_site, the end effector) cannot go below z = {MIN_FLANGE_HEIGHT:g} m "
           "with the tool pointing down (its collision cylinder reaches 0.5 mm beyond it); z = 0 is the table top")


def _plane_problems(task: TaskGeometry) -> list[Problem]:
    """:func:`table_problems` of a planar task: the plane's height and the obstacle columns."""
    plane_height, problems = task.plane_height, []
    if task.objects and plane_height < MIN_PLANE_WITH_OBJECTS:
        problems.append(("plane_height", (
            f"must be at least {MIN_PLANE_WITH_OBJECTS:g} m in a task with [objects]; got {plane_height:g}: the "
            "flange flies on the plane with the gripper below it, and a carried bottle's bottom hangs 0.246 m "
            "below the flange (pinch point 0.156 m, bottle 0.12 m held 0.03 m below its top); it must clear the "
            "table and the rack's 0.045 m walls (z = 0 is the table top)")))
    elif not task.objects and plane_height < MIN_FLANGE_HEIGHT:
        problems.append(("plane_height", f"must be at least {MIN_FLANGE_HEIGHT:g} m; got {plane_height:g}: "
                         + _FLANGE))
    for name in task.obstacles:
        # A planar obstacle is a column on the table (pibb_tl.envs.task_geoms); one given a
        # half_height must reach above the plane, or the arm would fly over what G !O forbids.
        half_height = getattr(task.regions[name], "half_height", None)
        if half_height is not None and 2.0 * half_height <= plane_height:
            problems.append((f"obstacles.{name}.half_height", (
                f"makes a column {2.0 * half_height:g} m tall on the table, not above the plane z = "
                f"{plane_height:g} m the end effector moves on: make half_height more than half the plane "
                "height, or remove it (the column then reaches 0.03 m above the plane)")))
    return problems


def table_problems(task: TaskGeometry) -> list[Problem]:
    """The ``(key, message)`` problems of a UR5e task with the table top, the plane z = 0.

    The rules (README, "Task files: the frame"):

    * 2-D: ``plane_height`` at least :data:`MIN_FLANGE_HEIGHT` without
      objects, :data:`MIN_PLANE_WITH_OBJECTS` with ``[objects]``; an
      obstacle cylinder's column (``2 half_height`` tall, standing on the
      table) reaching above the plane, as the scene requires;
    * 3-D: the start's and the goal's z at least :data:`MIN_FLANGE_HEIGHT`;
      a region (not an obstacle) whose top is below it lies wholly under
      the table (the end effector can never be inside) and is refused; one
      partly under it is allowed (its part above the table can be reached).

    Needs no model (the heights are measured constants), so it runs before
    :func:`reach_problems`, and a point under the table is blamed on the
    table rather than on the reach.

    Parameters
    ----------
    task : TaskGeometry
        Its start and goal (m, world frame; 2-D: x, y on the plane), plane
        height (m), regions (obstacles included, not checked here) and
        ``objects`` (empty or None: none).

    Returns
    -------
    list of (str, str)
        Empty when there is no problem.
    """
    if task.dimension == 2:
        return _plane_problems(task)
    problems: list[Problem] = []
    for key, point in (("start", task.start), ("goal", task.goal)):
        z = float(np.asarray(point, dtype=float)[2])
        if z < MIN_FLANGE_HEIGHT:
            where = "under the table top" if z < 0.0 else "at the table top"
            problems.append((key, f"z = {z:g} m is {where}: {_FLANGE}"))
    for name, region in task.regions.items():
        if name in task.obstacles:
            continue
        top = float(region.center[2]) + float(region.half_extent[2])
        if top < MIN_FLANGE_HEIGHT:
            problems.append((f"regions.{name}.center", (
                f"the region lies wholly under the table top: its top is at z = {top:g} m, and {_FLANGE} "
                "(a region partly above the table is allowed)")))
    return problems


class UR5e(Robot):
    """The UR5e's registry entry: the table, the reach and the layout of its objects."""

    def load_problems(self, task: TaskGeometry) -> list[Problem]:
        """:func:`table_problems`, then (none found) :func:`reach_problems`."""
        return table_problems(task) or reach_problems(task)

    def reach_problems(self, task: TaskGeometry) -> list[Problem]:
        """:func:`reach_problems`."""
        return reach_problems(task)

    def layout_problems(self, bottles: Sequence[str], rack: str, regions: Mapping[str, Any],
                        obstacles: Sequence[str]) -> list[Problem]:
        """Where the bottles and the rack stand (:func:`pibb_tl.envs.grasp.layout_problems`).

        Two bottles in one place, a bottle or the rack in an obstacle, a bottle
        in the rack's slot or its walls: layouts the physics would resolve by
        throwing things about. Imports MuJoCo (the objects' module).
        """
        from pibb_tl.envs.grasp import layout_problems

        def centre(name: str) -> tuple[float, float]:
            c = regions[name].center
            return float(c[0]), float(c[1])

        return layout_problems({b: centre(b) for b in bottles}, rack, centre(rack),
                               {n: regions[n] for n in obstacles if n in regions})


#: The registry's entry for ``robot = "ur5e"``.
UR5E = UR5e(
    name="ur5e",
    env_id="pibb_tl/UR5eDMP-v0",
    entry_point="pibb_tl.envs.ur5e_dmp:UR5eDMPEnv",
    vector_entry_point="pibb_tl.envs.vector:ur5e_vector_env",
    simulated=True,
    holds_objects=True,
)
