"""Batched numpy kinematics (envs/arm/_kinematics.py) against MuJoCo's own, on the UR5e scene and a toy tree."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from pibb_tl.envs.arm import Kinematics, SiteChain, dls_step, rotation_error
from pibb_tl.envs.arm import ARM_JOINTS


@pytest.fixture(scope="module")
def ur5e():
    from pibb_tl.task import load_task

    return _model()


def _model() -> mujoco.MjModel:
    import gymnasium as gym

    from pibb_tl.envs import UR5E_ENV_ID
    from pibb_tl.task import load_task

    env = gym.make(UR5E_ENV_ID, task=load_task("ur5e-reagent")).unwrapped
    return env.model


# A toy tree with every joint kind MuJoCo has, anchors off the body origins and a ref != 0.
TOY = """
<mujoco>
  <worldbody>
    <body name="a" pos="0.1 0.2 0.3" quat="0.9 0.1 0.3 0.2">
      <joint name="h" type="hinge" axis="0.3 0.4 0.5" pos="0.05 -0.02 0.1" ref="0.4"/>
      <geom size="0.1" pos="0.02 0.03 0.04"/>
      <body name="b" pos="0 0.3 0" euler="10 20 30">
        <joint name="s" type="slide" axis="1 1 0" pos="0.1 0 0"/>
        <geom type="box" size="0.1 0.1 0.1" pos="0.1 0 0"/>
        <body name="c" pos="0 0 0.2">
          <joint name="ball" type="ball" pos="0 0.05 0"/>
          <geom size="0.05" pos="0 0 0.1"/>
          <site name="tip" pos="0.01 0.02 0.2" euler="5 -10 15"/>
        </body>
      </body>
    </body>
    <body name="f" pos="1 0 0">
      <freejoint/>
      <geom size="0.1" pos="0 0.1 0"/>
    </body>
  </worldbody>
</mujoco>
"""


def _random_qpos(model: mujoco.MjModel, rng: np.random.Generator, B: int) -> np.ndarray:
    q = np.tile(model.qpos0, (B, 1))
    for j in range(model.njnt):
        adr = model.jnt_qposadr[j]
        kind = int(model.jnt_type[j])
        if kind in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
            q[:, adr] = rng.uniform(-3, 3, B)
        elif kind == int(mujoco.mjtJoint.mjJNT_BALL):
            u = rng.normal(size=(B, 4))
            q[:, adr : adr + 4] = u / np.linalg.norm(u, axis=1, keepdims=True)
        else:
            q[:, adr : adr + 3] = rng.normal(size=(B, 3))
            u = rng.normal(size=(B, 4))
            q[:, adr + 3 : adr + 7] = u / np.linalg.norm(u, axis=1, keepdims=True)
    return q


def _mujoco_poses(model, qpos):
    d = mujoco.MjData(model)
    out = []
    for q in qpos:
        d.qpos[:] = q
        mujoco.mj_kinematics(model, d)
        out.append((d.xpos.copy(), d.xmat.reshape(-1, 3, 3).copy(), d.geom_xpos.copy(), d.site_xpos.copy()))
    return [np.stack(a) for a in zip(*out)]


@pytest.mark.parametrize("which", ["toy", "ur5e"])
def test_forward_kinematics_matches_mujoco(which, ur5e):
    model = mujoco.MjModel.from_xml_string(TOY) if which == "toy" else ur5e
    qpos = _random_qpos(model, np.random.default_rng(0), 50)
    xpos, xmat, gpos, spos = _mujoco_poses(model, qpos)
    kin = Kinematics(model)
    p, R = kin.bodies(qpos)
    np.testing.assert_allclose(p, xpos, atol=1e-12)
    np.testing.assert_allclose(R, xmat, atol=1e-12)
    # mesh geoms: MuJoCo 4 places them to ~1e-7 m (float32 mesh frames), primitives exactly
    mesh = model.geom_type == int(mujoco.mjtGeom.mjGEOM_MESH)
    G = kin.geom_positions(qpos)
    np.testing.assert_allclose(G[:, ~mesh], gpos[:, ~mesh], atol=1e-12)
    np.testing.assert_allclose(G[:, mesh], gpos[:, mesh], atol=1e-6)
    np.testing.assert_allclose(kin.site_positions(qpos, range(model.nsite)), spos, atol=1e-12)


@pytest.mark.parametrize("which", ["toy", "ur5e"])
def test_joints_at_qpos0_and_geoms_by_id_give_the_same_bits(which, ur5e):
    """Issue 18's shortcuts: a joint at qpos0 in every row skips its turn; ``geoms=`` goes geom by geom.

    Oracle: the same rows computed beside one row that moves every joint (no
    shortcut), and every geom's centre from the batched path: equal to the last bit.
    """
    model = mujoco.MjModel.from_xml_string(TOY) if which == "toy" else ur5e
    rng = np.random.default_rng(3)
    moving = _random_qpos(model, rng, 40)
    hinge_or_slide = [int(model.jnt_qposadr[j]) for j in range(model.njnt)
                      if int(model.jnt_type[j]) in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))]
    kin = Kinematics(model)
    for still in (hinge_or_slide[1::2], hinge_or_slide[len(hinge_or_slide) // 2 :]):
        q = moving.copy()
        q[:, still] = model.qpos0[still]
        fast = kin.bodies(q)
        full = kin.bodies(np.vstack([q, moving[:1]]))
        for a, b in zip(fast, full):
            assert np.array_equal(a.view(np.int64), b[:-1].view(np.int64))
        geoms = np.arange(0, model.ngeom, 2)
        some = kin.geom_positions(frames=fast, geoms=geoms)
        every = kin.geom_positions(frames=fast)
        assert np.array_equal(some[:, geoms].view(np.int64), every[:, geoms].view(np.int64))
        assert np.isnan(np.delete(some, geoms, axis=1)).all()


def test_site_chain_pose_and_jacobian_match_mujoco(ur5e):
    m = ur5e
    site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "attachment_site")
    joints = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in ARM_JOINTS]
    chain = SiteChain(m, site, joints)
    Q = np.random.default_rng(1).uniform(-3, 3, (40, 6))
    pose = chain.pose(Q, jacobian=True)
    d = mujoco.MjData(m)
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    vadr = m.jnt_dofadr[joints]
    for i, q in enumerate(Q):
        d.qpos[m.jnt_qposadr[joints]] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_jacSite(m, d, jacp, jacr, site)
        np.testing.assert_allclose(pose.position[i], d.site_xpos[site], atol=1e-12)
        np.testing.assert_allclose(pose.rotation[i], d.site_xmat[site].reshape(3, 3), atol=1e-12)
        np.testing.assert_allclose(pose.jacobian[i], np.vstack([jacp, jacr])[:, vadr], atol=1e-12)


def test_site_chain_with_an_anchor_and_a_column_order():
    m = mujoco.MjModel.from_xml_string("""
    <mujoco><worldbody>
      <body pos="0.1 0 0.2" euler="0 30 0"><joint name="j1" axis="0 0 1" pos="0.1 0.1 0" ref="0.3"/><geom size="0.1"/>
        <body pos="0 0.4 0"><joint name="j2" axis="1 0 0" pos="0 -0.1 0.05"/><geom size="0.1"/>
          <site name="s" pos="0 0.3 0.1" euler="10 0 0"/></body></body>
    </worldbody></mujoco>""")
    chain = SiteChain(m, 0, [1, 0])  # columns: j2 first
    Q = np.random.default_rng(2).uniform(-2, 2, (10, 2))
    pose = chain.pose(Q, jacobian=True)
    d = mujoco.MjData(m)
    jacp, jacr = np.zeros((3, 2)), np.zeros((3, 2))
    for i, q in enumerate(Q):
        d.qpos[:] = q[::-1]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_jacSite(m, d, jacp, jacr, 0)
        np.testing.assert_allclose(pose.position[i], d.site_xpos[0], atol=1e-12)
        np.testing.assert_allclose(pose.jacobian[i], np.vstack([jacp, jacr])[:, ::-1], atol=1e-12)


def test_site_chain_refuses_a_joint_outside_the_chain():
    m = mujoco.MjModel.from_xml_string(TOY)
    with pytest.raises(ValueError, match="joint 's' on body 'b' is not one of them"):
        SiteChain(m, 0, [0])


def test_rotation_error_is_the_axis_angle_of_mujoco():
    rng = np.random.default_rng(3)
    for _ in range(50):
        a, b = rng.normal(size=4), rng.normal(size=4)
        a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
        Ra, Rb = np.zeros(9), np.zeros(9)
        mujoco.mju_quat2Mat(Ra, a)
        mujoco.mju_quat2Mat(Rb, b)
        nb, err, v = np.zeros(4), np.zeros(4), np.zeros(3)
        mujoco.mju_negQuat(nb, b)
        mujoco.mju_mulQuat(err, a, nb)
        mujoco.mju_quat2Vel(v, err, 1.0)
        np.testing.assert_allclose(rotation_error(Ra.reshape(3, 3), Rb.reshape(3, 3)), v, atol=1e-9)


def test_dls_step_solves_the_damped_normal_equations_and_caps_the_step():
    rng = np.random.default_rng(4)
    J = rng.normal(size=(5, 6, 6))
    e = rng.normal(size=(5, 6)) * 1e-3
    dq = dls_step(J, e, 1e-3, 10.0)
    for Ji, ei, di in zip(J, e, dq):
        # the DLS step minimises |J dq - e|^2 + lambda^2 |dq|^2
        ref = np.linalg.solve(Ji.T @ Ji + 1e-6 * np.eye(6), Ji.T @ ei)
        np.testing.assert_allclose(di, ref, rtol=1e-6, atol=1e-12)
    big = dls_step(J, e * 1e6, 1e-3, 0.3)
    assert np.allclose(np.abs(big).max(axis=1), 0.3)
