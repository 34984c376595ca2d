"""The objects of a reagent task in the scene: the Robotiq 2F-85, the bottles, the rack.

The task file's ``[objects]`` (:func:`task_objects`), what they add to the
MjSpec scene (:func:`add_objects`), the collision bits that keep the grasp to
the finger pads and the table, floor and rack to the bottles, and the physics
step such a scene runs at (:data:`PHYSICS_STEP`). The overview of the whole
experiment, with the primitives (:mod:`.primitives`) and the outcome
(:mod:`.outcome`), is in :mod:`pibb_tl.envs.grasp`, which re-exports all three.
"""

from __future__ import annotations

import importlib.resources
import math
import pathlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

__all__ = [
    "BOTTLE_HEIGHT",
    "BOTTLE_MASS",
    "BOTTLE_PREFIX",
    "BOTTLE_RADIUS",
    "CLOSED",
    "GRIPPER_ACTUATOR",
    "GRIPPER_DIR",
    "GRIPPER_PREFIX",
    "OPEN",
    "PHYSICS_STEP",
    "PINCH_SITE",
    "RACK_BODY",
    "RACK_CLEARANCE",
    "Objects",
    "add_gripper",
    "add_objects",
    "gripper_path",
    "layout_problems",
    "physics_step",
    "pinch_offset",
    "rack_half_size",
    "rack_slot_floor",
    "task_objects",
]

#: Folder of the vendored Menagerie Robotiq 2F-85.
GRIPPER_DIR = importlib.resources.files("pibb_tl.assets") / "robotiq_2f85"
#: Name prefix of everything of the gripper in the scene.
GRIPPER_PREFIX = "gripper/"
#: The gripper's actuator: 0 = open, 255 = closed (Menagerie's range).
GRIPPER_ACTUATOR = GRIPPER_PREFIX + "fingers_actuator"
#: The site between the finger pads.
PINCH_SITE = GRIPPER_PREFIX + "pinch"
OPEN = 0.0
CLOSED = 255.0

#: Bottle body name prefix: ``bottle/<region>``.
BOTTLE_PREFIX = "bottle/"
#: A 100 ml glass reagent bottle: radius and height (m), filled mass (kg).
BOTTLE_RADIUS = 0.03
BOTTLE_HEIGHT = 0.12
BOTTLE_MASS = 0.2
# Glass on the pads: the pads' own friction decides (their geom priority).
_BOTTLE_FRICTION = (0.8, 0.01, 0.001)
_BOTTLE_RGBA = (0.55, 0.35, 0.15, 0.9)
_CAP_RGBA = (0.1, 0.1, 0.1, 1.0)

#: Rack body name.
RACK_BODY = "rack"
#: Gap (m) between the bottle and each wall of the slot.
RACK_CLEARANCE = 0.012
_RACK_WALL = 0.01  # wall thickness (m)
_RACK_WALL_HEIGHT = 0.04
_RACK_PLATE = 0.005  # plate thickness: the slot's floor (m)
_RACK_RGBA = (0.85, 0.85, 0.88, 1.0)

#: Largest physics step (s) of a scene with objects, against the bare UR5e
#: scene's 2 ms: the gripper's linkage and its contacts make a step three
#: times as costly, and at 4 ms (implicitfast, MuJoCo clamping the 2F-85's
#: 4-5 ms constraint time constants to twice the step) the reagent task's
#: learned path is tracked within 3.4 mm instead of 2.3 mm and the bottle
#: slips 8 mm in the pads instead of 3 mm (HOLD_TOLERANCE is 20 mm), for an
#: episode that costs 40 % less (measured in the README's reagent section).
PHYSICS_STEP = 0.004

_BAD_OBJECTS = "objects: {}"


# ----------------------------------------------------------------------------
# The task's objects.


@dataclass(frozen=True)
class Objects:
    """The bottles and the rack of a task, by region.

    Attributes
    ----------
    bottles : mapping
        Region name -> (x, y) of the bottle standing at its centre (m).
    rack : str
        The rack region's name.
    slot : tuple of float
        (x, y) of the rack's slot (m), the rack region's centre.
    bottle_regions, rack_region
        The regions themselves (signed distances).
    """

    bottles: Mapping[str, tuple[float, float]]
    rack: str
    slot: tuple[float, float]
    bottle_regions: Mapping[str, Any]
    rack_region: Any


def task_objects(task: Any) -> Objects | None:
    """The task's objects (its ``objects`` mapping: ``bottles``, ``rack``), or None.

    Raises
    ------
    ValueError
        When a name is not a region of the task, names an obstacle, the
        task is not planar, or the layout cannot exist (:func:`layout_problems`).
    """
    raw = getattr(task, "objects", None)
    if not raw:
        return None
    if task.dimension != 2:
        raise ValueError(_BAD_OBJECTS.format("bottles and a rack need a planar task (dimension = 2)"))
    regions = task.regions
    obstacles = set(getattr(task, "obstacles", ()))
    bottles = tuple(raw.get("bottles", ()))
    rack = raw.get("rack")
    if not bottles or rack is None:
        raise ValueError(_BAD_OBJECTS.format("needs bottles (a list of region names) and a rack (a region name)"))
    for name in (*bottles, rack):
        if name not in regions or name in obstacles:
            raise ValueError(_BAD_OBJECTS.format(f"{name!r} is not a region of the task"))
    if rack in bottles or len(set(bottles)) != len(bottles):
        raise ValueError(_BAD_OBJECTS.format("the rack and each bottle need a region of their own"))

    def centre(name: str) -> tuple[float, float]:
        c = np.asarray(regions[name].to_dict()["center"], dtype=float)
        return float(c[0]), float(c[1])

    problems = layout_problems({b: centre(b) for b in bottles}, rack, centre(rack),
                               {n: regions[n] for n in obstacles if n in regions})
    if problems:
        raise ValueError(_BAD_OBJECTS.format(f"{problems[0][0]}: {problems[0][1]}"))
    return Objects(
        bottles={b: centre(b) for b in bottles},
        rack=rack,
        slot=centre(rack),
        bottle_regions={b: regions[b] for b in bottles},
        rack_region=regions[rack],
    )


def rack_half_size() -> float:
    """Half the side (m) of the rack's square footprint: the slot, its clearance and the walls."""
    return BOTTLE_RADIUS + RACK_CLEARANCE + _RACK_WALL


def _section(region: Any) -> tuple[str, np.ndarray, np.ndarray]:
    """A region's x-y section (every planar obstacle stands on the table over it): a disc or a rectangle."""
    fields = region.to_dict()
    centre = np.asarray(fields["center"], dtype=float)[:2]
    if fields["shape"] == "box":
        return "box", centre, np.asarray(fields["half_size"], dtype=float)[:2]
    return "disc", centre, np.asarray([float(fields["radius"])])


def _square_gap(section: tuple[str, np.ndarray, np.ndarray], centre: np.ndarray, half: float) -> float:
    """Distance (m) between an axis-aligned square (``centre``, ``half``) and a section; <= 0 when they overlap."""
    kind, c, size = section
    offset = np.abs(c - centre)
    if kind == "box":
        return float(np.max(offset - size - half))  # apart along some axis by this much
    return float(np.linalg.norm(np.maximum(offset - half, 0.0)) - size[0])


def layout_problems(bottles: Mapping[str, Sequence[float]], rack: str, slot: Sequence[float],
                    obstacles: Mapping[str, Any]) -> list[tuple[str, str]]:
    """The ``(key, message)`` reasons a layout of bottles and rack cannot stand on the table.

    Every bottle (a cylinder of :data:`BOTTLE_RADIUS` standing at its
    region's centre), the rack (a square of :func:`rack_half_size` at its
    region's centre) and every obstacle (a prism standing on the table over
    its x-y section, :mod:`pibb_tl.envs.task_geoms`) start on the table, so
    two of them that overlap in x-y overlap in space: MuJoCo would push them
    apart at the first step (a bottle inside an obstacle is thrown metres
    away). Refused: two bottles closer than a bottle's diameter, a bottle or
    the rack overlapping an obstacle, a bottle already standing in the
    rack's slot (the task would be solved before it starts) or overlapping
    the rack's walls. Touching is allowed.

    Parameters
    ----------
    bottles : mapping
        Region name -> (x, y) of its bottle (m).
    rack : str
        The rack's region name.
    slot : (float, float)
        The rack's centre (m).
    obstacles : mapping
        Obstacle name -> region (``to_dict()`` with ``shape``, ``center``...).

    Returns
    -------
    list of (str, str)
        The task-file key at fault (``objects.bottles``, ``objects.rack``)
        and a message naming the regions; empty when the layout can exist.
    """
    problems: list[tuple[str, str]] = []
    xy = {name: np.asarray(p, dtype=float)[:2] for name, p in bottles.items()}
    s = np.asarray(slot, dtype=float)[:2]
    half = rack_half_size()
    names = list(xy)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            gap = float(np.linalg.norm(xy[a] - xy[b]))
            if gap < 2 * BOTTLE_RADIUS:
                problems.append(("objects.bottles", f"the bottles of regions {a!r} and {b!r} would overlap: their "
                                 f"centres are {gap:.3g} m apart, less than a bottle's diameter "
                                 f"({2 * BOTTLE_RADIUS:g} m)"))
    for name, p in xy.items():
        for obstacle, region in obstacles.items():
            kind, c, size = _section(region)
            if kind == "box":
                gap = float(np.linalg.norm(np.maximum(np.abs(p - c) - size, 0.0)))
                inside = bool(np.all(np.abs(p - c) <= size))
            else:
                gap = float(np.linalg.norm(p - c)) - size[0]
                inside = gap <= 0.0
            if inside or gap < BOTTLE_RADIUS:
                where = "inside" if inside else "overlapping"
                problems.append(("objects.bottles", f"the bottle of region {name!r} at ({p[0]:g}, {p[1]:g}) m would "
                                 f"stand {where} obstacle {obstacle!r} (a bottle's radius is {BOTTLE_RADIUS:g} m)"))
        offset = np.abs(p - s)
        if np.all(offset <= RACK_CLEARANCE + 1e-12):
            problems.append(("objects.bottles", f"the bottle of region {name!r} would already stand in the rack's "
                             f"slot (region {rack!r}): there is nothing left to place"))
        elif float(np.linalg.norm(np.maximum(offset - half, 0.0))) < BOTTLE_RADIUS:
            problems.append(("objects.bottles", f"the bottle of region {name!r} at ({p[0]:g}, {p[1]:g}) m would "
                             f"overlap the walls of the rack (region {rack!r}, {2 * half:g} m square at "
                             f"({s[0]:g}, {s[1]:g}) m)"))
    for obstacle, region in obstacles.items():
        if _square_gap(_section(region), s, half) < 0.0:
            problems.append(("objects.rack", f"the rack (region {rack!r}, a {2 * half:g} m square at ({s[0]:g}, "
                             f"{s[1]:g}) m) would stand in obstacle {obstacle!r}"))
    return problems


# ----------------------------------------------------------------------------
# Scene.


def gripper_path() -> pathlib.Path:
    """The vendored Menagerie ``2f85.xml``.

    Raises
    ------
    FileNotFoundError
        If the package data is missing.
    """
    path = pathlib.Path(str(GRIPPER_DIR / "2f85.xml"))
    if not path.is_file():
        raise FileNotFoundError(f"the Robotiq 2F-85 model is missing from the installed package: {path}")
    return path


def add_gripper(spec: mujoco.MjSpec, site: str = "attachment_site") -> None:
    """Attaches Menagerie's 2F-85 to ``site`` of ``spec`` (names prefixed ``gripper/``)."""
    gripper = mujoco.MjSpec.from_file(str(gripper_path()))
    # Menagerie's contact options for a stable friction grasp; set on both
    # sides so that attach has nothing to reconcile.
    spec.option.cone = gripper.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = gripper.option.impratio = 10.0
    spec.attach(gripper, prefix=GRIPPER_PREFIX, site=spec.site(site))


def physics_step(dt: float) -> float:
    """The physics step (s) of a scene with objects: the largest ``dt / n`` not above :data:`PHYSICS_STEP`."""
    return float(dt) / max(1, math.ceil(float(dt) / PHYSICS_STEP - 1e-9))


def add_objects(spec: mujoco.MjSpec, objects: Objects, dt: float | None = None) -> None:
    """Adds the gripper, the bottles and the rack of ``objects`` to ``spec``.

    With the task's control period ``dt``, the physics step becomes
    :func:`physics_step` (see :data:`PHYSICS_STEP`).
    """
    add_gripper(spec)
    for name, xy in objects.bottles.items():
        _add_bottle(spec, BOTTLE_PREFIX + name, xy)
    _add_rack(spec, objects.slot)
    _set_collision_bits(spec)
    spec.option.enableflags |= mujoco.mjtEnableBit.mjENBL_SLEEP
    if dt is not None:
        spec.option.timestep = physics_step(dt)


def _add_bottle(spec: mujoco.MjSpec, name: str, xy: Sequence[float]) -> None:
    half = BOTTLE_HEIGHT / 2
    body = spec.worldbody.add_body(name=name, pos=[xy[0], xy[1], half])
    body.add_freejoint(name=name)
    glass = body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[BOTTLE_RADIUS, half, 0.0],
                          mass=BOTTLE_MASS, rgba=list(_BOTTLE_RGBA))
    glass.friction = list(_BOTTLE_FRICTION)
    # the cap: looks only (no mass, no collisions)
    cap = body.add_geom(name=name + "/cap", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                        size=[0.6 * BOTTLE_RADIUS, 0.008, 0.0], pos=[0.0, 0.0, half + 0.008], rgba=list(_CAP_RGBA))
    cap.contype = cap.conaffinity = 0
    cap.mass = 0.0
    cap.group = 1


def _add_rack(spec: mujoco.MjSpec, slot: Sequence[float]) -> None:
    body = spec.worldbody.add_body(name=RACK_BODY, pos=[slot[0], slot[1], 0.0])
    inner = BOTTLE_RADIUS + RACK_CLEARANCE
    outer = inner + _RACK_WALL
    box = mujoco.mjtGeom.mjGEOM_BOX
    body.add_geom(name=RACK_BODY + "/floor", type=box, size=[outer, outer, _RACK_PLATE / 2],
                  pos=[0.0, 0.0, _RACK_PLATE / 2], rgba=list(_RACK_RGBA))
    z = _RACK_PLATE + _RACK_WALL_HEIGHT / 2
    mid = inner + _RACK_WALL / 2
    walls = ((mid, 0.0, _RACK_WALL / 2, outer), (-mid, 0.0, _RACK_WALL / 2, outer),
             (0.0, mid, inner, _RACK_WALL / 2), (0.0, -mid, inner, _RACK_WALL / 2))
    for i, (x, y, hx, hy) in enumerate(walls):
        body.add_geom(name=f"{RACK_BODY}/wall{i}", type=box, size=[hx, hy, _RACK_WALL_HEIGHT / 2],
                      pos=[x, y, z], rgba=list(_RACK_RGBA))


_PAD_BIT = 2  # the finger pads: they touch the bottles and the obstacles
_FINGER_BIT = 4  # the gripper's other parts: they touch the obstacles, not the bottles
_BOTTLE_BIT = 8  # the bottles: the only things the table, the floor and the rack touch
#: The geoms that hold the bottles up: the base scene's table (its body) and
#: floor, and the rack (its body).
_SUPPORT_BODIES = ("table", RACK_BODY)
_FLOOR = "floor"


def _set_collision_bits(spec: mujoco.MjSpec) -> None:
    """The grasp by the pads alone, and the table, floor and rack for the bottles only (see the module docstring)."""
    for geom in spec.geoms:
        if not (geom.contype or geom.conaffinity):
            continue
        body = geom.parent.name
        if body.startswith(GRIPPER_PREFIX):
            pad = geom.type == mujoco.mjtGeom.mjGEOM_BOX
            geom.contype, geom.conaffinity = (_PAD_BIT if pad else _FINGER_BIT), 0
        elif body.startswith(BOTTLE_PREFIX):
            geom.contype |= _BOTTLE_BIT
            geom.conaffinity |= _PAD_BIT
        elif body in _SUPPORT_BODIES or geom.name == _FLOOR:
            # Nothing of the robot comes near them: the primitives hold the
            # gripper at fixed heights (its pads 78 mm over the table and 39 mm
            # over the rack at their lowest; the loader keeps the path's plane
            # above them, MIN_PLANE_WITH_OBJECTS), the floor lies under the
            # table, and an arm link on the table is the table conjunct's to
            # refuse whatever the physics does (measured: 27 mm at the closest,
            # tests/test_grasp.py). So the robot's 18 moving bodies, which the
            # table's box overlaps at nearly every step, are not tested against
            # them.
            geom.contype, geom.conaffinity = 0, _BOTTLE_BIT
        elif not _on_arm(geom.parent):
            geom.conaffinity |= _PAD_BIT | _FINGER_BIT


def _on_arm(body: mujoco.MjsBody) -> bool:
    """Whether ``body`` belongs to the robot (is the UR5e's base or below it)."""
    while body is not None and body.name not in ("", "world"):
        if body.name == "base":
            return True
        body = body.parent
    return False


def rack_slot_floor() -> float:
    """Height (m) of the rack slot's floor above the table."""
    return _RACK_PLATE


def pinch_offset(model: mujoco.MjModel, site: str = "attachment_site") -> float:
    """Distance (m) from the flange ``site`` to :data:`PINCH_SITE` along the tool axis."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    s = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
    p = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, PINCH_SITE)
    if s < 0 or p < 0:
        raise ValueError(f"the model has no site {site!r} or {PINCH_SITE!r}")
    axis = data.site_xmat[s].reshape(3, 3)[:, 2]
    return float(axis @ (data.site_xpos[p] - data.site_xpos[s]))
