"""Obstacles of a robot task are measured on the whole arm (SPEC section 8, revision 2)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from pibb_tl.envs.scene import build_model
from pibb_tl.envs.arm import CartesianTracker
from pibb_tl.envs.ur5e_dmp import UR5eDMPEnv
from pibb_tl.task import Task

BASE = {
    "name": "arm-test", "dimension": 3, "robot": "ur5e", "start": [0.45, 0.25, 0.35],
    "goal": [0.45, -0.25, 0.35], "duration": 2.0, "dt": 0.02, "formula": "F G & G !O",
    "regions": {"G": {"shape": "sphere", "center": [0.45, -0.25, 0.35], "radius": 0.05}},
}


def _task(center, radius, measured_on=None) -> Task:
    obstacle = {"shape": "sphere", "center": [float(c) for c in center], "radius": radius}
    if measured_on:
        obstacle["measured_on"] = measured_on
    return Task.from_dict({**BASE, "obstacles": {"O": obstacle}})


def _forearm_surface_point(model: mujoco.MjModel, q: np.ndarray, up: bool = False):
    """A point on the forearm tube's surface at pose q, and the outward normal there.

    The normal is horizontal (across the tube), or with ``up`` the tube's top.
    """
    d = mujoco.MjData(model)
    tracker = CartesianTracker(model, d, control_dt=0.02)
    d.qpos[tracker.qadr] = q
    mujoco.mj_kinematics(model, d)
    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "forearm_collision_tube")
    axis = d.geom_xmat[g].reshape(3, 3)[:, 2]
    if up:
        normal = np.array([0.0, 0.0, 1.0]) - axis[2] * axis
    else:
        normal = np.cross(axis, [0.0, 0.0, 1.0])
    normal /= np.linalg.norm(normal)
    return d.geom_xpos[g] + model.geom_size[g][0] * normal, normal


@pytest.mark.parametrize("gap", [0.001, 0.0, -0.005])
def test_clearance_agrees_with_the_geometry_and_with_mujoco_contacts(gap):
    probe = _task([0.45, 0.9, 0.9], 0.02)               # an obstacle far away, to find the pose
    model = build_model(probe)
    q = CartesianTracker(model, mujoco.MjData(model), control_dt=0.02).q_home
    surface, normal = _forearm_surface_point(model, q)
    R = 0.03
    task = _task(surface + (R + gap) * normal, R)
    model = build_model(task)
    data = mujoco.MjData(model)
    tracker = CartesianTracker(model, data, control_dt=0.02, clearance_cutoff=0.1)
    clearance = tracker.clearances(q[None])["O"][0]
    assert clearance == pytest.approx(gap, abs=1e-6)        # the closed form: a sphere beside a capsule
    data.qpos[tracker.qadr] = q
    mujoco.mj_forward(model, data)
    contacts = tracker.obstacles.count_contacts(data)
    if gap > 0:
        assert contacts == 0
    elif gap < 0:
        assert contacts > 0
    # the end effector is far from O, so only the arm decides
    ee = data.site_xpos[tracker.site_id]
    assert np.linalg.norm(ee - task.regions["O"].center) > 0.1


def test_an_episode_where_only_the_forearm_hits_o_is_not_satisfied():
    far = _task([0.45, 0.9, 0.9], 0.02)
    env = UR5eDMPEnv(task=far)
    env.reset(seed=0)
    theta = np.zeros(env.n_params)
    info = env.step(theta)[-1]
    assert info["satisfied"]
    # put O on the forearm's path at mid-episode, clear of the end effector's path
    t = len(info["joint_positions"]) // 2
    # above the forearm, 3 mm into it: the forearm grazes it as it passes underneath
    surface, normal = _forearm_surface_point(env.model, info["joint_positions"][t], up=True)
    center = surface + (0.03 - 0.003) * normal
    env.close()
    ee_clearance = np.linalg.norm(info["ee_positions"] - center, axis=1).min() - 0.03
    assert ee_clearance > 0.03
    results = {}
    for measured_on in ("robot", "end_effector"):
        env = UR5eDMPEnv(task=_task(center, 0.03, measured_on))
        env.reset(seed=0)
        results[measured_on] = env.step(theta)[-1]
        env.close()
    arm, ee = results["robot"], results["end_effector"]
    assert arm["contacts"] > 0 and arm["clearances"]["O"].min() < 0
    assert not arm["satisfied"] and arm["robustness"] < 0
    assert ee["satisfied"]                                   # the end-effector-only semantics misses it
    # G !O is at most the arm's smallest clearance, and the robustness at most that
    assert arm["robustness"] <= arm["clearances"]["O"].min() + 1e-12


def test_a_point_task_ignores_measured_on_and_the_loader_checks_it():
    task = Task.from_dict({**BASE, "robot": "point", "obstacles": {"O": {"shape": "sphere",
                                                                          "center": [0, 0, 0], "radius": 0.1}}})
    assert task.robot_obstacles == ()
    with pytest.raises(ValueError, match="measured_on"):
        _task([0, 0, 0], 0.1, "elbow")
