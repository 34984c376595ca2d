"""The task frame at the loader: nothing of a UR5e task under the table top, keys blamed right.

The world frame is the task frame: the table top is the plane z = 0, the
robot base stands at the origin (README, "The frame"). The minimum heights
the loader applies (:data:`pibb_tl.envs.robots.MIN_FLANGE_HEIGHT`,
:data:`~pibb_tl.envs.robots.MIN_PLANE_WITH_OBJECTS`) are measured again here
from the MuJoCo model, so a change of the model or of the bottle moves them
or fails; each refusal names the file and the key at fault, and every
built-in and suite task still loads.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from pibb_tl.envs import robots as checks
from pibb_tl.cli import main
from pibb_tl.task import Task, TaskFileError, builtin_tasks, load_task

ROOT = Path(__file__).resolve().parents[1]
SUITE = sorted((ROOT / "benchmarks" / "suite").glob("*/*.toml"))

ARM3 = """\
name = "arm3"
dimension = 3
robot = "ur5e"
start = [0.45, 0.25, 0.30]
goal = [0.45, -0.25, 0.30]
duration = 4.0
dt = 0.02
formula = "F A & G !O"

[regions.A]
shape = "sphere"
center = [0.50, 0.0, 0.20]
radius = 0.05

[obstacles.O]
shape = "sphere"
center = [0.475, 0.125, 0.25]
radius = 0.035
"""

ARM2 = """\
name = "arm2"
dimension = 2
robot = "ur5e"
plane_height = 0.25
start = [0.45, 0.25]
goal = [0.45, -0.25]
duration = 4.0
dt = 0.02
formula = "F A"

[regions.A]
shape = "sphere"
center = [0.50, 0.0]
radius = 0.05
"""

REAGENT = resources.files("pibb_tl.tasks").joinpath("ur5e-reagent.toml").read_text(encoding="utf-8")


def _lines(text: str, old: str, new: str) -> str:
    assert text.count(old) == 1, old
    return text.replace(old, new)


def _region_a(text: str, body: str) -> str:
    """``text`` with the fields of ``[regions.A]`` replaced by ``body``."""
    head, rest = text.split("[regions.A]\n")
    tail = rest[rest.index("\n\n"):] if "\n\n" in rest else "\n"
    return f"{head}[regions.A]\n{body}{tail}"


def _lowest(model, data, g: int) -> float:
    """World z of the lowest point of geom ``g`` (the arm's primitives, the gripper's boxes and meshes)."""
    import mujoco

    kind, size, centre = model.geom_type[g], model.geom_size[g], data.geom_xpos[g]
    R = data.geom_xmat[g].reshape(3, 3)
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return centre[2] - abs(R[2, 2]) * size[1] - size[0] * np.sqrt(max(0.0, 1.0 - R[2, 2] ** 2))
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return centre[2] - abs(R[2, 2]) * size[1] - size[0]
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return centre[2] - np.abs(R[2, :]) @ size
    if kind == mujoco.mjtGeom.mjGEOM_MESH:
        mesh = model.geom_dataid[g]
        first = model.mesh_vertadr[mesh]
        vertices = model.mesh_vert[first:first + model.mesh_vertnum[mesh]]
        return float((centre + vertices @ R.T)[:, 2].min())
    raise AssertionError(f"geom {g}: type {kind} not measured")


def _home(model):
    """Data at the ``home`` keyframe (the tool pointing down), and the flange site's id."""
    import mujoco

    from pibb_tl.envs.scene import EE_SITE

    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home"))
    mujoco.mj_kinematics(model, data)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, EE_SITE)
    np.testing.assert_allclose(data.site_xmat[site].reshape(3, 3)[:, 2], [0.0, 0.0, -1.0], atol=1e-5)  # down
    return data, site


def _colliding(model, g: int) -> bool:
    return bool(model.geom_contype[g] or model.geom_conaffinity[g])


# ----------------------------------------------------------------------------- the heights, from the model
def test_min_flange_height_is_the_wrist_geometry_below_the_flange():
    """The flange's collision cylinder is the lowest of the wrist's geoms: 0.5 mm beyond attachment_site."""
    from pibb_tl.envs.scene import build_model

    model = build_model(None)
    data, site = _home(model)
    below = {}
    for g in range(model.ngeom):
        body = model.body(model.geom_bodyid[g]).name
        if _colliding(model, g) and body.startswith("wrist_"):
            below[model.geom(g).name] = data.site_xpos[site][2] - _lowest(model, data, g)
    lowest = max(below, key=below.get)
    assert lowest == "wrist_3_collision", below
    assert below[lowest] == pytest.approx(checks.MIN_FLANGE_HEIGHT, abs=1e-6)
    assert sorted(below.values())[-2] < -0.04  # wrist 2's is well above the flange


def test_min_plane_with_objects_is_the_carried_bottle_over_the_rack():
    """pinch offset + bottle height - grasp depth + the rack's wall height, and the open pads over a bottle."""
    from pibb_tl.envs.grasp import _objects as objects, _primitives as primitives
    from pibb_tl.envs.scene import build_model

    model = build_model(load_task("ur5e-reagent"))
    data, site = _home(model)
    pinch = objects.pinch_offset(model)
    drop = pinch + objects.BOTTLE_HEIGHT - primitives.GRASP_BELOW_TOP  # the carried bottle's bottom
    walls = max(data.geom_xpos[g][2] + model.geom_size[g][2] for g in range(model.ngeom)
                if model.geom(g).name.startswith(objects.RACK_BODY + "/wall"))
    pads = max(data.site_xpos[site][2] - _lowest(model, data, g) for g in range(model.ngeom)
               if _colliding(model, g) and model.body(model.geom_bodyid[g]).name.startswith(objects.GRIPPER_PREFIX))
    # the numbers the docs and the message give
    assert (round(pinch, 3), round(drop, 3), round(walls, 3)) == (0.156, 0.246, 0.045)
    assert round(pads, 3) == 0.160
    need = max(drop + walls, pads + objects.BOTTLE_HEIGHT, drop)
    assert need <= checks.MIN_PLANE_WITH_OBJECTS < need + 1e-3
    assert load_task("ur5e-reagent").plane_height >= checks.MIN_PLANE_WITH_OBJECTS


# ----------------------------------------------------------------------------- refusals, each with its key
REFUSED: list[tuple[str, str, str, str]] = [
    # (case, file, key, part of the message)
    ("3-D start under the table", _lines(ARM3, "start = [0.45, 0.25, 0.30]", "start = [0.45, 0.25, -0.05]"),
     "start", "z = -0.05 m is under the table top"),
    ("3-D goal on the table top", _lines(ARM3, "goal = [0.45, -0.25, 0.30]", "goal = [0.45, -0.25, 0.0]"),
     "goal", "z = 0 m is at the table top"),
    ("3-D goal 0.4 mm above the table", _lines(ARM3, "goal = [0.45, -0.25, 0.30]", "goal = [0.45, -0.25, 0.0004]"),
     "goal", f"cannot go below z = {checks.MIN_FLANGE_HEIGHT:g} m"),
    ("3-D region wholly under the table",
     _region_a(ARM3, 'shape = "box"\ncenter = [0.5, 0.0, -0.05]\nhalf_size = [0.05, 0.05, 0.03]'),
     "regions.A.center", "lies wholly under the table top: its top is at z = -0.02 m"),
    ("3-D cylinder under the table",
     _region_a(ARM3, 'shape = "cylinder"\ncenter = [0.5, 0.0, -0.2]\nradius = 0.05\nhalf_height = 0.1'),
     "regions.A.center", "wholly under the table top"),
    ("plane_height in a 3-D UR5e task", _lines(ARM3, 'robot = "ur5e"\n', 'robot = "ur5e"\nplane_height = 0.3\n'),
     "plane_height", "is for 2-D tasks only"),
    ("plane_height 0 in a 3-D UR5e task", _lines(ARM3, 'robot = "ur5e"\n', 'robot = "ur5e"\nplane_height = 0.0\n'),
     "plane_height", "is for 2-D tasks only"),
    ("plane_height in a 3-D point task", _lines(ARM3, 'robot = "ur5e"\n', 'plane_height = 0.3\n'),
     "plane_height", "is for 2-D tasks only"),
    ("2-D plane on the table top", _lines(ARM2, "plane_height = 0.25", "plane_height = 0.0"),
     "plane_height", f"must be at least {checks.MIN_FLANGE_HEIGHT:g} m"),
    ("2-D plane under the table", _lines(ARM2, "plane_height = 0.25", "plane_height = -0.1"),
     "plane_height", f"must be at least {checks.MIN_FLANGE_HEIGHT:g} m"),
    ("objects: plane 0.05 m (issue 19)", _lines(REAGENT, "plane_height = 0.38", "plane_height = 0.05"),
     "plane_height", f"must be at least {checks.MIN_PLANE_WITH_OBJECTS:g} m in a task with [objects]"),
    ("objects: plane 1 mm too low", _lines(REAGENT, "plane_height = 0.38",
                                          f"plane_height = {checks.MIN_PLANE_WITH_OBJECTS - 0.001:.3f}"),
     "plane_height", "the rack's 0.045 m walls"),
    ("2-D obstacle column below the plane",
     ARM2 + '\n[obstacles.O]\nshape = "cylinder"\ncenter = [0.6, 0.1]\nradius = 0.04\nhalf_height = 0.1\n',
     "obstacles.O.half_height", "makes a column 0.2 m tall on the table, not above the plane z = 0.25 m"),
    # -- the key that is wrong
    ("2-entry sphere center in 3-D", _region_a(ARM3, 'shape = "sphere"\ncenter = [0.5, 0.0]\nradius = 0.05'),
     "regions.A.center", "center has 2 coordinates but the task has dimension 3"),
    ("2-entry box center in 3-D, 3-entry half_size",
     _region_a(ARM3, 'shape = "box"\ncenter = [0.5, 0.0]\nhalf_size = [0.05, 0.05, 0.05]'),
     "regions.A.center", "center has 2 coordinates but the task has dimension 3"),
    ("2-entry cylinder center in 3-D",
     _region_a(ARM3, 'shape = "cylinder"\ncenter = [0.5, 0.0]\nradius = 0.05\nhalf_height = 0.05'),
     "regions.A.center", "center has 2 coordinates but the task has dimension 3"),
    ("3-entry center in 2-D", _region_a(ARM2, 'shape = "sphere"\ncenter = [0.5, 0.0, 0.2]\nradius = 0.05'),
     "regions.A.center", "center has 3 coordinates but the task has dimension 2"),
    ("box given radius", _region_a(ARM3, 'shape = "box"\ncenter = [0.5, 0.0, 0.2]\nradius = 0.05'),
     "regions.A.radius", "unknown field 'radius' for shape 'box' (allowed: shape, center, half_size)"),
    ("box given radius and half_size",
     _region_a(ARM3, 'shape = "box"\ncenter = [0.5, 0.0, 0.2]\nradius = 0.05\nhalf_size = [0.05, 0.05, 0.05]'),
     "regions.A.radius", "unknown field 'radius' for shape 'box'"),
    ("sphere given half_size", _region_a(ARM3, 'shape = "sphere"\ncenter = [0.5, 0.0, 0.2]\nhalf_size = [0.05]'),
     "regions.A.half_size", "unknown field 'half_size' for shape 'sphere'"),
    ("3-D cylinder without half_height", _region_a(ARM3, 'shape = "cylinder"\ncenter = [0.5, 0.0, 0.2]\nradius = 0.05'),
     "regions.A.half_height", "a 3-D cylinder needs half_height (its axis is z)"),
    ("2-entry human_workspace center in 3-D",
     ARM3 + '\n[human_workspace]\nshape = "box"\ncenter = [0.4, 0.0]\nhalf_size = [0.1, 0.1, 0.1]\n',
     "human_workspace.center", "center has 2 coordinates but the task has dimension 3"),
]


@pytest.mark.parametrize("case, text, key, part", REFUSED, ids=[c[0] for c in REFUSED])
def test_the_loader_refuses_with_the_key_at_fault(case, text, key, part, tmp_path):
    path = tmp_path / "task.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(TaskFileError) as info:
        load_task(path)
    message = str(info.value)
    assert info.value.key == key, message
    assert message.startswith(f"{path}: key '{key}': "), message
    assert part in message, message
    assert "\n" not in message and len(message) < 600, message


def test_the_cli_refuses_a_start_under_the_table_with_exit_2(tmp_path, capsys):
    path = tmp_path / "under.toml"
    path.write_text(REFUSED[0][1], encoding="utf-8")
    rc = main(["eval", str(path), "--theta", str(tmp_path / "theta.npy")])
    err = capsys.readouterr().err
    assert rc == 2 and f"{path}: key 'start': z = -0.05 m is under the table top" in err, err
    assert len(err.strip().splitlines()) == 1, err


# ----------------------------------------------------------------------------- what still loads
ACCEPTED: list[tuple[str, str]] = [
    ("3-D region partly under the table",
     _region_a(ARM3, 'shape = "box"\ncenter = [0.5, 0.0, -0.01]\nhalf_size = [0.05, 0.05, 0.04]')),
    ("3-D goal at the minimum height", _lines(ARM3, "goal = [0.45, -0.25, 0.30]",
                                              f"goal = [0.45, -0.25, {checks.MIN_FLANGE_HEIGHT}]")),
    ("3-D obstacle under the table (an obstacle is not a place to reach)",
     _lines(ARM3, "center = [0.475, 0.125, 0.25]", "center = [0.475, 0.125, -0.2]")),
    ("objects: plane at the minimum", _lines(REAGENT, "plane_height = 0.38",
                                             f"plane_height = {checks.MIN_PLANE_WITH_OBJECTS}")),
    ("2-D point task with plane_height (unused)", _lines(ARM2, 'robot = "ur5e"\n', "")),
]


@pytest.mark.parametrize("case, text", ACCEPTED, ids=[c[0] for c in ACCEPTED])
def test_what_the_rules_allow_loads(case, text, tmp_path):
    path = tmp_path / "task.toml"
    path.write_text(text, encoding="utf-8")
    task = load_task(path)
    assert Task.from_dict(task.to_dict()).to_dict() == task.to_dict()


@pytest.mark.parametrize("name", builtin_tasks() + [str(p.relative_to(ROOT)) for p in SUITE])
def test_every_builtin_and_suite_task_loads(name):
    task = load_task(name if not name.endswith(".toml") else ROOT / name)
    data = task.to_dict()
    assert ("plane_height" in data) == (task.dimension == 2)  # a 3-D task's dict reads back
    assert Task.from_dict(data).to_dict() == data
    if task.robot == "ur5e" and task.dimension == 2:
        floor = checks.MIN_PLANE_WITH_OBJECTS if task.objects else checks.MIN_FLANGE_HEIGHT
        assert task.plane_height >= floor
    elif task.robot == "ur5e":
        assert min(task.start[2], task.goal[2]) >= checks.MIN_FLANGE_HEIGHT


def test_the_suite_is_there():
    assert len(SUITE) >= 20 and any("ur5e" in p.name for p in SUITE)
