"""MuJoCo scene composition from a task, with `mujoco.MjSpec`.

The base scene (`pibb_tl/assets/ur5e/scene.xml`, loaded by the robot registry,
:func:`pibb_tl.envs.robots.base_spec`) is the project's UR5e on a
table whose top is the plane z = 0, with the robot base at the world origin:
task coordinates are world coordinates in metres. `build_spec` adds a task's
geometry to it (regions, obstacles, the human workspace and the start marker,
made by :mod:`pibb_tl.envs.task_geoms`, where their geom names are defined),
the task's objects (:mod:`pibb_tl.envs.grasp`) and the cameras that frame the
task (:data:`CAMERAS`). The regions' labels (the bare region names) are drawn
by `pibb_tl.envs.rendering.render_frame`, which writes them into the rendered
scene: MuJoCo's own label option would print the full geom name
``region/<name>`` and every other geom's name with it.

`task` is duck-typed: `regions` (dict name -> object with `to_dict()`, the
task file's fields: ``{"shape": "sphere" | "box" | "cylinder", "center": [...],
"radius": r}`` / ``"half_size": [...]`` / ``"radius", "half_height"`` with the
cylinder axis along z, checked by `pibb_tl.regions.region_from_dict`),
`obstacles` (tuple of names), `human_workspace` (region or None), `dimension`
(2 or 3) and `plane_height` (metres); `start` and `goal` are optional.

The parsed and compiled base scene is cached (loading the meshes costs about
0.7 s); every call returns an independent copy.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import mujoco
import numpy as np

from pibb_tl.errors import PibbTlError
from pibb_tl.regions import Region

from pibb_tl.envs import grasp
from pibb_tl.envs.robots import base_spec
from pibb_tl.envs.task_geoms import (
    COLUMN_PREFIX, FOOTPRINT_PREFIX, HUMAN_WORKSPACE, OBSTACLE_CLEARANCE, OBSTACLE_PREFIX, REGION_GROUP,
    REGION_PREFIX, START_MARKER, add_task_geoms, as_region,
)

__all__ = [
    "CAMERA",
    "CAMERAS",
    "EE_SITE",
    "build_model",
    "build_scene",
    "build_spec",
    "region_name",
]

#: Name of the flange site (Menagerie's name): the end effector.
EE_SITE = "attachment_site"
#: Name of the camera that frames the task area.
CAMERA = "task_cam"
#: Cameras of a task scene (see `_frame_cameras`): the default 3/4 view,
#: the base scene's front view, and an orthographic top view.
CAMERAS = ("task_cam", "front_cam", "top_cam")

# Error messages.
_BAD_DIMENSION = "task.dimension must be 2 or 3, got {!r}"
_BAD_PLANE_HEIGHT = "task.plane_height must be a finite number of metres for a planar task, got {!r}"
_PLANE_BELOW_TABLE = "task.plane_height {:.3f} m is at or below the table top (z = 0)"
_UNKNOWN_OBSTACLE = "obstacle {!r} is not in task.regions"

#: The static body that holds a task's obstacles in a scene with objects (see `build_spec`).
_OBSTACLE_BODY = "obstacles"


def region_name(name: str) -> str:
    """The geom name of region ``name`` (``region/<name>``).

    Parameters
    ----------
    name : str

    Returns
    -------
    str
    """
    return REGION_PREFIX + name


def build_spec(task: Any | None = None) -> mujoco.MjSpec:
    """Builds the scene spec: the base scene plus the task's geometry.

    Parameters
    ----------
    task : task-like or None
        None for the bare scene, or a task-like object (see the module
        docstring) whose regions, obstacles and human workspace are added.

    Returns
    -------
    mujoco.MjSpec
        A new spec owned by the caller (not compiled since the task geometry
        was added; edit it further or call ``.compile()``).

    Raises
    ------
    PibbTlError
        A bad dimension, plane height, obstacle name or region fields (the
        message names the region). It is a ``ValueError``.
    FileNotFoundError
        The package's scene files are missing.
    """
    spec = base_spec()
    if task is None:
        return spec
    dimension = task.dimension
    if dimension not in (2, 3):
        raise PibbTlError(_BAD_DIMENSION.format(dimension))
    plane_height = 0.0
    if dimension == 2:
        plane_height = _finite_float(task.plane_height, _BAD_PLANE_HEIGHT)
        if plane_height <= 0.0:
            raise PibbTlError(_PLANE_BELOW_TABLE.format(plane_height))
    obstacles = tuple(task.obstacles)
    for name in obstacles:
        if name not in task.regions:
            raise PibbTlError(_UNKNOWN_OBSTACLE.format(name))
    regions = {name: as_region(region, dimension, f"region {name!r}") for name, region in task.regions.items()}
    workspace = getattr(task, "human_workspace", None)
    if workspace is not None:
        workspace = as_region(workspace, dimension, "human_workspace")
    start = getattr(task, "start", None)
    # With objects, the obstacles stand on a static body of their own, not on
    # the world: MuJoCo tests the world body against every moving body at every
    # step, outside its sweep and prune, so an obstacle on the world costs a
    # test per gripper and arm body per step wherever they are; on a body of its
    # own only the bodies whose boxes reach it are tested. The world keeps the
    # floor, which only the bottles touch there (objects.py), and the region
    # marks, which touch nothing (on the obstacles' body their boxes would make
    # it reach everything).
    holder = None
    if getattr(task, "objects", None) and obstacles:
        holder = spec.worldbody.add_body(name=_OBSTACLE_BODY)
    add_task_geoms(spec.worldbody, regions, obstacles, workspace,
                   None if start is None else np.asarray(start, dtype=float), dimension, plane_height, holder)
    objects = grasp.task_objects(task)
    if objects is not None:
        grasp.add_objects(spec, objects, getattr(task, "dt", None))
    _frame_cameras(spec, task, regions, plane_height)
    return spec


def build_model(task: Any | None = None) -> mujoco.MjModel:
    """Builds and compiles the scene for ``task`` (see `build_spec`).

    Parameters
    ----------
    task : task-like or None
        None for the bare scene, or a task-like object.

    Returns
    -------
    mujoco.MjModel

    Raises
    ------
    PibbTlError
        See `build_spec`.
    FileNotFoundError
        The package's scene files are missing.
    """
    return build_spec(task).compile()


#: Alias named in docs/ARCHITECTURE.md: the compiled scene for a task.
build_scene = build_model


def _finite_float(value: Any, message: str) -> float:
    try:
        result = float(value)
    except (TypeError, ValueError):
        raise PibbTlError(message.format(value)) from None
    if not math.isfinite(result):
        raise PibbTlError(message.format(value))
    return result


def _look_at(camera: mujoco.MjsCamera, pos: np.ndarray, target: np.ndarray) -> None:
    forward = target - pos
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    if np.linalg.norm(right) < 1e-9:  # looking straight down: image right = world +x
        right = np.array([1.0, 0.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    camera.pos = [float(v) for v in pos]
    camera.alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
    camera.alt.xyaxes = [*map(float, right), *map(float, up)]


def _frame_cameras(spec: mujoco.MjSpec, task: Any, regions: Mapping[str, Region], plane_height: float) -> None:
    """Points the task scene's cameras at the task's area (see :data:`CAMERAS`).

    The area is the x-y bounding box of the start, the goal and every region,
    grown by 0.1 m. ``task_cam`` looks at it from the robot's right and in
    front, 40 degrees down, far enough to hold the whole box; ``front_cam`` is
    the base scene's front view; ``top_cam`` is orthographic, straight down,
    image right = world +x and image up = world +y (as the trajectory plots),
    so that a region at plane height lies exactly over its footprint.
    """
    points = [np.asarray(p, float)[:2] for p in (getattr(task, "start", None), getattr(task, "goal", None))
              if p is not None]
    top = plane_height
    for region in regions.values():
        c = np.asarray(region.center, float)
        half = np.asarray(region.half_extent, float)[:2]
        points += [c[:2] - half, c[:2] + half]
        # a planar cylinder's column stands 2 * half_height tall
        top = max(top, float(c[2]) if c.size == 3 else 0.0, 2.0 * float(getattr(region, "half_height", None) or 0.0))
    lo, hi = np.min(points, axis=0) - 0.1, np.max(points, axis=0) + 0.1
    centre = np.r_[(lo + hi) / 2.0, 0.0]
    half = (hi - lo) / 2.0
    base = spec.camera(CAMERA)
    front = spec.worldbody.add_camera(name="front_cam", pos=list(base.pos), quat=list(base.quat), fovy=base.fovy)
    front.alt.type = base.alt.type
    front.alt.xyaxes = list(base.alt.xyaxes)
    # 3/4 view: the whole box and the tallest thing of the task in a 45 degree field
    radius = float(np.hypot(*half)) + 0.05
    target = centre + [0.0, 0.0, 0.35 * top]
    direction = np.array([0.55, -0.60, 0.62])
    distance = radius / math.tan(math.radians(base.fovy / 2.0)) * 1.1
    _look_at(base, target + distance * direction / np.linalg.norm(direction), target)
    top_cam = spec.camera("top_cam")
    _look_at(top_cam, centre + [0.0, 0.0, 2.0], centre)
    top_cam.proj = mujoco.mjtProjection.mjPROJ_ORTHOGRAPHIC
    # an orthographic camera's fovy is the view's height (m); frames are 4:3
    top_cam.fovy = float(max(2.0 * half[1], 2.0 * half[0] * 0.75))
