"""A task's geometry as MuJoCo geoms: regions, obstacles, the human workspace, S.

:func:`pibb_tl.envs.scene.build_spec` adds them to the base scene, in this order:

* regions (every name of ``task.regions`` that is not an obstacle) become
  translucent, non-colliding geoms (contype = conaffinity = 0, geom group
  :data:`REGION_GROUP`) named ``region/<name>``, coloured by
  :func:`pibb_tl.palette.region_colours`. For a planar task (dimension 2, x-y
  centres) they are thin discs or flat boxes at the end-effector plane z =
  ``task.plane_height``, each with a faint copy on the table,
  ``footprint/<name>`` (seen at an angle, a disc at plane height is displaced
  by perspective; the footprint shows where it lies relative to the human
  workspace), and a fainter column between the two, ``column/<name>`` (a
  planar region is every height above its footprint). For a 3-D task they are
  the shapes themselves.
* obstacles (``task.obstacles``) become real collision geoms (contype =
  conaffinity = 1, group 0) named ``obstacle/<name>``: for a planar task a
  vertical prism over the obstacle's x-y section standing on the table from
  z = 0 up to ``plane_height +`` :data:`OBSTACLE_CLEARANCE` (3 cm above the
  end-effector plane): the end effector (the flange and the wrist-3 link,
  which reach down to the plane with the tool pointing down) cannot pass over
  it and must go around, while the links higher up (wrist 2 from about 4.5 cm
  above the plane, wrist 1 and the forearm from about 6 cm) pass over it. A
  planar cylinder's ``half_height`` makes it a column of height
  ``2 * half_height`` instead. For a 3-D task the shape itself.
* the human workspace (``task.human_workspace``, optional) becomes a shaded,
  non-colliding flat box (or disc) lying on the table, named
  ``human_workspace``, from its x-y section.
* the start: a dot at the start point on a pin down to a small disc on the
  table, ``marker/S``.

A region is drawn from the :class:`pibb_tl.regions.Region` it is (its
``center``, ``half_extent`` and whether its x-y section is a disc); the
MuJoCo primitive of each shape is the shape's own hook (``solid()``,
``prism()``, :mod:`pibb_tl.regions`): a shape without one is an error, never a
silent cylinder. Every non-colliding geom casts no shadow: it would darken
what it marks.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
from typing import Any

import mujoco
import numpy as np

from pibb_tl import palette
from pibb_tl.errors import PibbTlError
from pibb_tl.regions import Region, region_from_dict

__all__ = [
    "COLUMN_PREFIX",
    "FOOTPRINT_PREFIX",
    "HUMAN_WORKSPACE",
    "OBSTACLE_CLEARANCE",
    "OBSTACLE_PREFIX",
    "REGION_GROUP",
    "REGION_PREFIX",
    "START_MARKER",
    "add_task_geoms",
    "as_region",
]

#: Geom name prefixes of the task geometry.
REGION_PREFIX = "region/"
OBSTACLE_PREFIX = "obstacle/"
#: Geom name of the shaded human workspace.
HUMAN_WORKSPACE = "human_workspace"
#: Geom name prefix of a planar region's copy on the table.
FOOTPRINT_PREFIX = "footprint/"
#: Geom name prefix of a planar region's faint column from the table to the plane.
COLUMN_PREFIX = "column/"
#: Geom name of the start marker (a dot at the start point, a pin down to the table).
START_MARKER = "marker/S"
#: Planar obstacles rise this far (m) above the end-effector plane: above the
#: flange and wrist 3 (the end effector goes around), below wrist 2 (about
#: 0.045 m), wrist 1 and the forearm (about 0.06 m), which may pass over.
OBSTACLE_CLEARANCE = 0.03
#: Geom group of the regions and the human workspace (visible by default).
REGION_GROUP = 1

# Half thickness (m) of the flat region discs and boxes at the plane height:
# thin enough to read as an area, thick enough not to flicker (z-fighting).
_REGION_HALF_THICKNESS = 0.002
# The human workspace lies on the table top; its top face 2 mm above z = 0 so
# that it is never hidden by the table surface.
_WORKSPACE_HALF_THICKNESS = 0.001
# Opacities: a region over the table, its copy on the table, its column, the
# workspace under them all.
_REGION_ALPHA = 0.35
_FOOTPRINT_ALPHA = 0.45
_COLUMN_ALPHA = 0.07
_WORKSPACE_ALPHA = 0.3

# Error messages.
_NO_TO_DICT = "{}: a region must have a to_dict() method, got {!r}"
_NO_GEOMETRY = ("unknown region shape {}: it has no {}() hook, so it has no collision geometry "
                "(a shape gives its own, pibb_tl.regions)")
_BAD_DIMENSION = "{}: center must have {} finite coordinates, got {!r}"
_COLUMN_BELOW_PLANE = ("{}: a planar column must reach above the end-effector plane: its top 2 * half_height = "
                       "{:.3f} m is not above plane_height {:.3f} m")


def as_region(region: Any, dimension: int, where: str) -> Region:
    """The shape a task-like region stands for, checked against the task's dimension.

    Parameters
    ----------
    region : object with ``to_dict()``
        A :class:`pibb_tl.regions.Region` or anything whose ``to_dict()``
        gives the task file's fields.
    dimension : int
        The task's dimension, 2 or 3.
    where : str
        Names the region in error messages (``"region 'A'"``).

    Returns
    -------
    Region
        Built by :func:`pibb_tl.regions.region_from_dict`, which checks the fields.

    Raises
    ------
    PibbTlError
        No ``to_dict()``, bad fields, or a centre that is not ``dimension``-D.
    """
    to_dict = getattr(region, "to_dict", None)
    if not callable(to_dict):
        raise PibbTlError(_NO_TO_DICT.format(where, region))
    shape = region_from_dict(to_dict(), where=where)
    if shape.dimension != dimension:
        raise PibbTlError(_BAD_DIMENSION.format(where, dimension, list(shape.center)))
    return shape


def add_task_geoms(
    world: mujoco.MjsBody,
    regions: Mapping[str, Region],
    obstacles: Collection[str],
    workspace: Region | None,
    start: np.ndarray | None,
    dimension: int,
    plane_height: float,
    obstacle_body: mujoco.MjsBody | None = None,
) -> None:
    """Adds the task's geoms to ``world`` (see the module docstring).

    Parameters
    ----------
    world : mujoco.MjsBody
        The spec's world body.
    regions : mapping of str to Region
        Every region of the task, obstacles included, in the task's order
        (from :func:`as_region`).
    obstacles : collection of str
        The names in ``regions`` that are obstacles.
    workspace : Region or None
        The human workspace.
    start : ndarray or None
        The start point; nothing is marked unless it has ``dimension`` finite
        coordinates and lies above the table.
    dimension : int
        2 (planar, at ``plane_height``) or 3.
    plane_height : float
        The end-effector plane (m) of a planar task; unused in 3-D.
    obstacle_body : mujoco.MjsBody, optional
        A static body to hold the obstacles instead of ``world`` (their
        positions are world positions: the body sits at the origin, unrotated).

    Raises
    ------
    PibbTlError
        A planar cylinder obstacle whose column does not reach above the plane.
    """
    colours = palette.region_colours(regions, obstacles)
    for name, region in regions.items():
        if name in obstacles:
            _add_obstacle(world if obstacle_body is None else obstacle_body, OBSTACLE_PREFIX + name, region,
                          dimension, plane_height)
            continue
        colour = colours[name]
        if dimension == 3:
            _add_geom(world, REGION_PREFIX + name, *_solid(region), region.center, colour.rgba(_REGION_ALPHA),
                      collide=False)
            continue
        _add_flat(world, REGION_PREFIX + name, region, plane_height, _REGION_HALF_THICKNESS,
                  colour.rgba(_REGION_ALPHA))
        _add_flat(world, FOOTPRINT_PREFIX + name, region, 3 * _WORKSPACE_HALF_THICKNESS, _WORKSPACE_HALF_THICKNESS,
                  colour.rgba(_FOOTPRINT_ALPHA))
        _add_flat(world, COLUMN_PREFIX + name, region, plane_height / 2.0, plane_height / 2.0,
                  colour.rgba(_COLUMN_ALPHA))
    if workspace is not None:
        _add_flat(world, HUMAN_WORKSPACE, workspace, _WORKSPACE_HALF_THICKNESS, _WORKSPACE_HALF_THICKNESS,
                  palette.HUMAN_WORKSPACE.rgba(_WORKSPACE_ALPHA))
    if start is not None:
        _add_start_marker(world, start, dimension, plane_height)


def _geom(region: Region, hook: str, *args: float) -> tuple[mujoco.mjtGeom, tuple[float, ...]]:
    """The MuJoCo primitive and size a region's own hook gives (``solid``, ``prism``): each shape says its own."""
    make = getattr(region, hook, None)
    if not callable(make):
        raise PibbTlError(_NO_GEOMETRY.format(type(region).__name__, hook))
    kind, size = make(*args)
    return getattr(mujoco.mjtGeom, f"mjGEOM_{kind.upper()}"), tuple(size)


def _solid(region: Region) -> tuple[mujoco.mjtGeom, tuple[float, ...]]:
    """The MuJoCo primitive and size of the region's own 3-D shape."""
    return _geom(region, "solid")


def _prism(region: Region, half_height: float) -> tuple[mujoco.mjtGeom, tuple[float, ...]]:
    """The MuJoCo primitive and size of the upright prism over the region's x-y section."""
    return _geom(region, "prism", half_height)


def _add_geom(
    world: mujoco.MjsBody,
    name: str,
    geom_type: mujoco.mjtGeom,
    size: Sequence[float],
    pos: Sequence[float],
    rgba: Sequence[float],
    *,
    collide: bool,
) -> mujoco.MjsGeom:
    """A geom of the world body: a collision geom (group 0) or a shadowless mark (:data:`REGION_GROUP`)."""
    geom = world.add_geom()
    geom.name = name
    geom.type = geom_type
    geom.size = [float(s) for s in size] + [0.0] * (3 - len(size))
    geom.pos = [float(p) for p in pos]
    geom.rgba = [float(c) for c in rgba]
    geom.contype = geom.conaffinity = 1 if collide else 0
    geom.group = 0 if collide else REGION_GROUP
    if not collide:
        geom.castshadow = False
    return geom


def _add_flat(world: mujoco.MjsBody, name: str, region: Region, z: float, half_thickness: float,
              rgba: Sequence[float]) -> None:
    """A non-colliding prism over the region's x-y section, centred at height ``z``."""
    cx, cy = region.center[:2]
    _add_geom(world, name, *_prism(region, half_thickness), (cx, cy, z), rgba, collide=False)


def _add_obstacle(world: mujoco.MjsBody, name: str, region: Region, dimension: int, plane_height: float) -> None:
    """An obstacle: its own shape in 3-D, a prism on the table in 2-D (see the module docstring)."""
    rgba = palette.OBSTACLE.rgba()
    if dimension == 3:
        _add_geom(world, name, *_solid(region), region.center, rgba, collide=True)
        return
    # By default the prism reaches just above the end-effector plane, so the
    # end effector must go around it, as the formula's G !O requires; a column
    # that does not reach above the plane would show a post the end effector
    # may fly over while the formula forbids its footprint.
    half_height = getattr(region, "half_height", None)
    if half_height is None:
        half_height = (plane_height + OBSTACLE_CLEARANCE) / 2.0
    elif 2.0 * half_height <= plane_height:
        raise PibbTlError(_COLUMN_BELOW_PLANE.format(name, 2.0 * half_height, plane_height))
    cx, cy = region.center
    _add_geom(world, name, *_prism(region, half_height), (cx, cy, half_height), rgba, collide=True)


def _add_start_marker(world: mujoco.MjsBody, start: np.ndarray, dimension: int, plane_height: float) -> None:
    """S: a dot where the motion starts, on a pin down to a small disc on the table."""
    if start.shape != (dimension,) or not np.isfinite(start).all():
        return  # the task validates its own start; nothing to mark
    height = plane_height if dimension == 2 else float(start[2])
    if height <= 0.0:
        return
    x, y = float(start[0]), float(start[1])
    ink = palette.MARKER
    _add_geom(world, START_MARKER, mujoco.mjtGeom.mjGEOM_SPHERE, (0.012,), (x, y, height), ink.rgba(),
              collide=False)
    _add_geom(world, START_MARKER + "/pin", mujoco.mjtGeom.mjGEOM_CYLINDER, (0.002, height / 2),
              (x, y, height / 2), ink.rgba(0.5), collide=False)
    _add_geom(world, START_MARKER + "/base", mujoco.mjtGeom.mjGEOM_CYLINDER, (0.02, _WORKSPACE_HALF_THICKNESS),
              (x, y, 3 * _WORKSPACE_HALF_THICKNESS), ink.rgba(0.6), collide=False)
