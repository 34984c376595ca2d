"""The robot registry (pibb_tl.envs.robots): per robot its env, its checks at load, its scene files."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from pibb_tl.envs import POINT_ENV_ID, UR5E_ENV_ID, env_id_for, robots
from pibb_tl.task import load_task

ROOT = Path(__file__).resolve().parents[1]


def test_the_registry_names_each_robot_once():
    assert robots.robot_names() == ("point", "ur5e")
    assert robots.robot_for("ur5e") is robots.UR5E and robots.robot_for("point") is robots.POINT
    assert robots.DEFAULT_ROBOT == "point"
    with pytest.raises(robots.UnknownRobot, match="unknown robot 'kuka'"):
        robots.robot_for("kuka")


def test_env_ids_come_from_the_registry():
    assert (POINT_ENV_ID, UR5E_ENV_ID) == (robots.POINT.env_id, robots.UR5E.env_id)
    assert env_id_for(load_task("case1")) == POINT_ENV_ID
    assert env_id_for(load_task("ur5e-reagent")) == UR5E_ENV_ID
    assert env_id_for(object()) == POINT_ENV_ID  # no robot: the default one


def test_what_each_robot_is():
    assert robots.UR5E.simulated and robots.UR5E.holds_objects
    assert not robots.POINT.simulated and not robots.POINT.holds_objects
    assert load_task("ur5e-reagent").robot_spec is robots.UR5E


def _geometry(**changes):
    fields = dict(dimension=3, start=np.array([0.45, 0.0, 0.3]), goal=np.array([0.45, 0.2, 0.3]),
                  plane_height=0.0, dt=0.02, regions={}, obstacles=(), objects=None)
    return SimpleNamespace(**{**fields, **changes})


def test_the_ur5e_checks_the_table_before_the_reach():
    under = _geometry(goal=np.array([9.0, 9.0, -0.1]))  # out of reach too, but under the table first
    key, message = robots.UR5E.load_problems(under)[0]
    assert key == "goal" and "under the table top" in message
    assert robots.POINT.load_problems(under) == []
    assert robots.UR5E.load_problems(_geometry()) == []


def test_the_bare_scene_is_loaded_without_the_scene_module():
    sys.path.insert(0, str(ROOT / "tests"))
    import import_rules

    tree = import_rules.Tree.of({"pibb_tl": ROOT / "pibb_tl", "pibb_tl.envs": ROOT / "envs"})
    targets = {imp.target for name in tree.modules if name.startswith("pibb_tl.envs.robots")
               for imp in tree.imports(name)}
    assert not any(t.startswith(("pibb_tl.envs.scene", "pibb_tl.task")) for t in targets), targets


def test_a_task_from_the_loader_is_not_checked_again(monkeypatch):
    from pibb_tl.envs.ur5e_dmp import UR5eDMPEnv

    task = load_task("ur5e-reagent")
    calls = []
    monkeypatch.setattr(robots.UR5e, "reach_problems", lambda self, t: calls.append(t) or [])
    UR5eDMPEnv(task)
    assert calls == [] and task.checked
    copy = dataclasses.replace(task)  # built without the loader: checked by the env
    assert not copy.checked
    UR5eDMPEnv(copy)
    assert calls == [copy]


def test_an_unknown_region_shape_has_no_collision_geometry():
    from pibb_tl.envs import task_geoms
    from pibb_tl.errors import PibbTlError

    class Blob:
        half_extent = (0.1, 0.1, 0.1)

    with pytest.raises(PibbTlError, match="unknown region shape Blob"):
        task_geoms._solid(Blob())
    with pytest.raises(PibbTlError, match="unknown shape"):
        task_geoms.as_region(SimpleNamespace(to_dict=lambda: {"shape": "blob", "center": [0, 0, 0]}), 3, "region 'B'")
