"""The closed-form IK of the UR5e (pibb_tl.envs.arm) against MuJoCo, ur-analytic-ik and ArmIK.

* **MuJoCo** (``mj_kinematics`` of the project's model): the DH forward
  kinematics agree to 1e-12; from the pose of a random configuration every
  valid solution gives the pose back to 1e-9 (measured about 1e-14) and the
  configuration itself is among them (mod 2 pi, measured 5e-12 rad).
* **ur-analytic-ik** (PyPI, C++ of the same closed form, optional): it has UR's
  published UR5e lengths, which the project's model rounds to the millimetre
  (Menagerie's frames, see the comment in ``ur5e.xml``), and DH frame 0 as its
  base frame; so the solution sets are compared with ``UR5E_DH``, the same
  table, on random poses (measured 4e-12 rad).
* **The branch rule** of ``plan_batch`` against a plain loop over the points
  written here (each joint's 2 pi multiple searched one by one), on paths that
  make the vectorised planner fall back on its step-by-step rule: a circle
  round the base winding a joint into its +-2 pi limit, a path out of reach,
  joint limits, a wrist singularity.
* **ArmIK** (the damped least squares the tracker uses today) on the hand-drawn
  path of every UR5e task of ``benchmarks/suite``: the same joints to
  ``ARMIK_TOL`` (DLS converges to 1e-6 m and 1e-6 rad: measured 3e-6 rad),
  i.e. the same arm configuration.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from pathlib import Path

import mujoco
import numpy as np
import pytest

from pibb_tl.envs.arm import (
    MODEL_DH, START_CLEARANCE, UR5E_DH, AnalyticIK, dh_from_model, forward, joint_origins, solutions,
)
from pibb_tl.envs.arm._analytic_ik import _positions
from pibb_tl.envs.scene import build_model
from pibb_tl.envs.arm import ARM_JOINTS, DOWN, CartesianTracker

ROOT = Path(__file__).resolve().parent.parent
#: Pose agreement of a solution (m, and rotation matrix entries).
POSE_TOL = 1e-9
#: Joint agreement with ArmIK where its DLS converged (rad).
ARMIK_TOL = 2e-5


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return build_model()


@pytest.fixture(scope="module")
def tracker(model) -> CartesianTracker:
    return CartesianTracker(model, mujoco.MjData(model), control_dt=0.01)


@pytest.fixture(scope="module")
def ik(model, tracker) -> AnalyticIK:
    return AnalyticIK(model, tracker.site_id, tracker.joint_ids, orientation=tracker.orientation,
                      q_home=tracker.q_home)


def mujoco_poses(model, site_id, qadr, Q):
    """MuJoCo's site rotation (N, 3, 3) and position (N, 3) at arm joints Q (N, 6)."""
    d = mujoco.MjData(model)
    R, p = np.empty((len(Q), 3, 3)), np.empty((len(Q), 3))
    for i, q in enumerate(Q):
        d.qpos[:] = model.qpos0
        d.qpos[qadr] = q
        mujoco.mj_kinematics(model, d)
        R[i], p[i] = d.site_xmat[site_id].reshape(3, 3), d.site_xpos[site_id]
    return R, p


# ------------------------------------------------------------------ the model and FK
def test_lengths_are_read_from_the_model(ik) -> None:
    np.testing.assert_allclose(ik.dh.lengths, MODEL_DH.lengths, atol=1e-12)
    np.testing.assert_allclose(ik.dh.base_rotation, np.eye(3), atol=1e-12)  # the two pi turns cancel
    np.testing.assert_allclose(ik.dh.base_position, 0.0, atol=1e-12)


def test_forward_kinematics_agrees_with_mujoco(model, tracker, ik) -> None:
    Q = np.random.default_rng(0).uniform(-2 * np.pi, 2 * np.pi, (300, 6))
    R, p = mujoco_poses(model, tracker.site_id, tracker.qadr, Q)
    R2, p2 = ik.forward(Q)
    assert np.abs(R2 - R).max() < 1e-12 and np.abs(p2 - p).max() < 1e-12
    assert np.abs(_positions(Q, ik.dh) - p).max() < 1e-12
    assert np.abs(forward(Q)[1] - p).max() < 1e-12  # MODEL_DH is the model


def test_the_joint_origins_lie_on_mujocos_joint_axes(model, tracker) -> None:
    """DH origin i lies on joint i + 1's axis (MuJoCo's anchor and direction); origin 6 is the flange."""
    Q = np.random.default_rng(8).uniform(-2 * np.pi, 2 * np.pi, (50, 6))
    O = joint_origins(Q)
    d = mujoco.MjData(model)
    for q, origins in zip(Q, O):
        d.qpos[:] = model.qpos0
        d.qpos[tracker.qadr] = q
        mujoco.mj_kinematics(model, d)
        mujoco.mj_comPos(model, d)
        for i, j in enumerate(tracker.joint_ids[1:]):  # origins 1..5 on the axes of joints 2..6
            off = origins[i] - d.xanchor[j]
            assert np.linalg.norm(off - np.dot(off, d.xaxis[j]) * d.xaxis[j]) < 1e-9
        np.testing.assert_allclose(origins[5], d.site_xpos[tracker.site_id], atol=1e-12)


def test_a_start_the_nearest_solution_reaches_into_the_table_from_gets_the_arm_above_it(ik) -> None:
    """(0.30, -0.40, 0.25): the solution nearest home reaches down with the upper arm, its elbow under the table
    top; the first posture is the nearest with the elbow and the wrists clear above it."""
    start = np.array([0.30, -0.40, 0.25])
    S, V = ik.solutions(ik.orientation, start, q6_ref=ik.q_home[5])
    nearest, _ = _nearest(ik, S, V, ik.q_home)
    # the old rule's posture: the elbow's axis 5 mm above the table top, so the upper arm (about 6 cm
    # across its axis) is in it (every step of its physics episode touched the table)
    assert joint_origins(nearest)[1, 2] < 0.01
    q = ik.plan(np.stack([start, start + [0.0, 0.01, 0.0]])).joint_positions[0]
    assert joint_origins(q)[1:5, 2].min() >= START_CLEARANCE
    np.testing.assert_allclose(ik.forward(q)[1], start, atol=POSE_TOL)


def test_a_task_starting_there_runs_clear_of_the_table(tmp_path: Path) -> None:
    from pibb_tl.envs.ur5e_dmp import UR5eDMPEnv
    from pibb_tl.task import load_task

    path = tmp_path / "low-start.toml"
    path.write_text('name = "low-start"\ndimension = 3\nrobot = "ur5e"\nstart = [0.30, -0.40, 0.25]\n'
                    'goal = [0.45, 0.25, 0.20]\nduration = 3.0\ndt = 0.02\nformula = "F G"\n\n'
                    '[regions.G]\nshape = "sphere"\ncenter = [0.45, 0.25, 0.20]\nradius = 0.05\n')
    task = load_task(path)
    env = UR5eDMPEnv(task=task)
    try:
        env.reset(seed=0)
        info = env.step(np.zeros(task.dmp.n_params))[-1]
    finally:
        env.close()
    assert info["table_contacts"] == 0 and info["solved"]


# ------------------------------------------------------------------------ solutions
def test_every_solution_gives_the_pose_back_and_the_configuration_is_among_them(model, tracker, ik) -> None:
    Q = np.random.default_rng(1).uniform(-np.pi, np.pi, (1000, 6))
    R, p = mujoco_poses(model, tracker.site_id, tracker.qadr, Q)
    S, V = ik.solutions(R, p)
    assert S.shape == (1000, 8, 6) and V.shape == (1000, 8) and np.isfinite(S).all()
    assert V.sum(axis=1).min() >= 2 and np.all(V.sum(axis=1) % 2 == 0)
    R2, p2 = mujoco_poses(model, tracker.site_id, tracker.qadr, S[V])
    rows = np.nonzero(V)[0]
    assert np.abs(p2 - p[rows]).max() < POSE_TOL
    assert np.abs(R2 - R[rows]).max() < POSE_TOL
    gap = np.where(V, np.abs(wrap(S - Q[:, None])).max(axis=-1), np.inf).min(axis=1)
    assert gap.max() < 1e-6


def test_solutions_broadcast_over_any_batch_shape(ik) -> None:
    Q = np.random.default_rng(2).uniform(-np.pi, np.pi, (3, 4, 6))
    R, p = ik.forward(Q)
    S, V = ik.solutions(R, p)
    assert S.shape == (3, 4, 8, 6) and V.shape == (3, 4, 8)
    S1, V1 = ik.solutions(R[1, 2], p[1, 2])
    assert S1.shape == (8, 6) and np.array_equal(V1, V[1, 2]) and np.abs(S1 - S[1, 2]).max() < 1e-15
    # one rotation for many positions (the tracker's case)
    S2, V2 = ik.solutions(DOWN, np.array([[0.4, 0.0, 0.3], [0.3, 0.2, 0.2]]))
    assert S2.shape == (2, 8, 6) and V2.all()
    np.testing.assert_allclose(ik.forward(S2)[1], np.repeat([[0.4, 0.0, 0.3], [0.3, 0.2, 0.2]], 8, 0).reshape(2, 8, 3),
                               atol=POSE_TOL)


def test_against_ur_analytic_ik() -> None:
    ur = pytest.importorskip("ur_analytic_ik")
    rng = np.random.default_rng(3)
    for _ in range(300):
        q = rng.uniform(-np.pi, np.pi, 6)
        T = np.asarray(ur.ur5e.forward_kinematics(*q))
        R, p = forward(q, UR5E_DH)
        assert np.abs(T[:3, :3] - R).max() < 1e-12 and np.abs(T[:3, 3] - p).max() < 1e-12
        theirs = np.array(ur.ur5e.inverse_kinematics(np.ascontiguousarray(T)))
        S, V = solutions(R, p, UR5E_DH)
        mine = S[V]
        d = np.abs(wrap(theirs[:, None] - mine[None])).max(axis=-1)
        assert d.min(axis=1).max() < 1e-8, "a solution of ur-analytic-ik is missing"
        assert d.min(axis=0).max() < 1e-8, "a solution ur-analytic-ik does not have"


def test_unreachable_poses_are_not_valid(ik) -> None:
    S, V = ik.solutions(DOWN, np.array([[2.0, 0.0, 0.3], [0.0, 0.0, 0.5], [0.05, 0.0, 1.2]]))
    assert not V.any() and np.isfinite(S).all()  # 2 m away; on the base axis (r < d4); straight above, too far


def test_shoulder_singularity(ik) -> None:
    # the wrist centre on the cylinder r = d4 round the base axis: the two shoulder branches coincide
    q = np.array([0.4, -np.pi / 2, 0.1, 0.0, 0.8, 0.3])
    d1, a2, a3, d4, d5, d6 = ik.dh.lengths
    q[3] = np.arcsin(-(a2 * np.cos(q[1]) + a3 * np.cos(q[1] + q[2])) / d5) - q[1] - q[2]
    R, p = ik.forward(q)
    p5 = p - d6 * R[:, 2]
    assert abs(np.hypot(p5[0], p5[1]) - d4) < 1e-12
    S, V = ik.solutions(R, p)
    assert V.sum() >= 4
    np.testing.assert_allclose(wrap(S[:4, 0] - S[4:, 0]), 0.0, atol=1e-6)
    assert np.abs(ik.forward(S[V])[1] - p).max() < POSE_TOL and np.abs(ik.forward(S[V])[0] - R).max() < POSE_TOL
    assert np.abs(wrap(S[V] - q)).max(axis=1).min() < 1e-6


def test_wrist_singularity_takes_the_reference_q6(ik) -> None:
    q = np.array([0.3, -1.2, 1.5, -0.6, 0.0, 0.9])  # q5 = 0: axes 2, 3, 4 and 6 parallel
    R, p = ik.forward(q)
    S, V = ik.solutions(R, p, q6_ref=-2.0)
    singular = np.abs(np.sin(S[:, 4])) < 1e-9
    assert singular.sum() == 4 and V.all()
    np.testing.assert_allclose(S[singular, 5], -2.0, atol=1e-12)
    R2, p2 = ik.forward(S)
    assert np.abs(p2 - p).max() < POSE_TOL and np.abs(R2 - R).max() < POSE_TOL


# ------------------------------------------------------------------------- planning
def reference_plan(ik: AnalyticIK, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """plan_batch's rule, point by point: (joints (T, 6), found (T,))."""
    prev = ik.q_home.copy()
    Q, found = [], []
    for t, pt in enumerate(points):
        S, V = ik.solutions(ik.orientation, pt, q6_ref=prev[5])
        best, best_d = _nearest(ik, S, V & (joint_origins(S, ik.dh)[:, 1:5, 2].min(axis=-1) >= START_CLEARANCE)
                                if t == 0 else V, prev)
        if t == 0 and best_d == np.inf:  # no first posture with the arm clear of the table: any
            best, best_d = _nearest(ik, S, V, prev)
        Q.append(best)
        found.append(best_d < np.inf)
        prev = best
    return np.array(Q), np.array(found)


def _nearest(ik: AnalyticIK, S: np.ndarray, V: np.ndarray, prev: np.ndarray) -> tuple[np.ndarray, float]:
    """The rule's step: the valid in-range solution nearest ``prev`` and its squared distance, else the best effort
    and inf."""
    lo, hi = ik.q_low, ik.q_high
    best, best_d, reps = None, np.inf, []
    for s, ok in zip(S, V):
        rep = np.empty(6)
        for j in range(6):  # the in-range multiple of 2 pi nearest to the previous value
            cands = [s[j] + 2 * np.pi * m for m in range(-4, 5)]
            cands = [c for c in cands if lo[j] <= c <= hi[j]]
            rep[j] = min(cands, key=lambda c: abs(c - prev[j])) if cands else np.nan
        nearest = prev + wrap(s - prev)
        reps.append(np.clip(np.where(np.isnan(rep), nearest, rep), lo, hi))
        if ok and not np.isnan(rep).any() and np.sum((rep - prev) ** 2) < best_d:
            best, best_d = rep, np.sum((rep - prev) ** 2)
    if best is None:  # the best effort: the nearest once clipped
        best = min(reps, key=lambda r: np.sum((r - prev) ** 2))
    return best, best_d


def check_plan(ik, plan, points, Q_ref, found_ref) -> None:
    assert plan.joint_positions.shape == points.shape[:1] + (6,)
    np.testing.assert_allclose(plan.joint_positions, Q_ref, atol=1e-9)
    assert plan.failures == int(np.count_nonzero(~found_ref))
    Q = plan.joint_positions
    assert np.all((Q >= ik.q_low) & (Q <= ik.q_high))
    hits = np.count_nonzero(np.any((Q <= ik.q_low) | (Q >= ik.q_high), axis=1))
    assert plan.limit_hits == hits
    errors = np.linalg.norm(ik.site_position(Q) - points, axis=1)
    np.testing.assert_allclose(plan.errors, errors, atol=1e-12)
    assert plan.error_max == pytest.approx(errors.max(), abs=1e-12)
    assert errors[found_ref].max(initial=0.0) < POSE_TOL


def circle_round_the_base(turns: float, T: int) -> np.ndarray:
    a = np.linspace(0.0, 2 * np.pi * turns, T) - np.pi / 2
    return np.stack([0.45 * np.cos(a), 0.45 * np.sin(a), 0.25 + 0.05 * np.sin(3 * a)], axis=1)


def test_plan_follows_the_rule_on_smooth_paths(ik) -> None:
    rng = np.random.default_rng(4)
    t = np.linspace(0.0, 1.0, 150)[:, None]
    paths = []
    for _ in range(6):  # random smooth paths in the work area
        c = rng.uniform([0.25, -0.3, 0.1], [0.55, 0.3, 0.45])
        amp = rng.uniform(-0.12, 0.12, (3, 3))
        paths.append(c + sum(amp[k] * np.sin((k + 1) * np.pi * t + k) for k in range(3)))
    paths = np.stack(paths)
    plans = ik.plan_batch(paths)
    for P, plan in zip(paths, plans):
        check_plan(ik, plan, P, *reference_plan(ik, P))
        assert plan.failures == 0 and plan.limit_hits == 0 and plan.error_max < POSE_TOL
        assert np.abs(np.diff(plan.joint_positions, axis=0)).max() < 0.2  # one branch, no jump
    # each path alone is planned as in the batch
    np.testing.assert_array_equal(ik.plan(paths[2]).joint_positions, plans[2].joint_positions)


def test_plan_winds_into_a_joint_limit(ik) -> None:
    # 1.6 turns round the base: the pan (and wrist 3, which keeps the tool's heading) pass 2 pi
    P = circle_round_the_base(1.6, 400)
    Q_ref, found = reference_plan(ik, P)
    assert np.abs(Q_ref[:, 0]).max() > ik.q_high[0] - 0.1  # it did wind up to the pan's limit (2 pi)
    plan = ik.plan(P)
    check_plan(ik, plan, P, Q_ref, found)
    assert plan.failures == 0


def test_unreachable_point_is_a_counted_failure(ik, tracker) -> None:
    a, b = np.array([0.3, -0.2, 0.3]), np.array([0.45, 0.25, 0.2])
    P = a + (b - a) * np.linspace(0.0, 1.0, 60)[:, None]
    P[30] = [2.0, 0.0, 0.3]  # 2 m away
    plan = ik.plan(P)
    check_plan(ik, plan, P, *reference_plan(ik, P))
    assert plan.failures == 1 and plan.errors[30] > 1.0
    assert np.delete(plan.errors, 30).max() < POSE_TOL
    assert tracker.plan(P).failures == 1  # ArmIK counts it too


def test_joint_limits() -> None:
    m = build_model()
    j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, ARM_JOINTS[0])
    m.jnt_range[j] = [-1.75, -1.45]  # shoulder pan limited around home (-pi/2), as tests/test_tracker.py
    tr = CartesianTracker(m, mujoco.MjData(m), control_dt=0.01)
    ik = AnalyticIK(m, tr.site_id, tr.joint_ids, orientation=tr.orientation, q_home=tr.q_home)
    a, b = np.array([-0.13, 0.5, 0.25]), np.array([0.4, 0.3, 0.25])  # needs pan beyond -1.45
    P = a + (b - a) * np.linspace(0, 1, 101)[:, None]
    plan = ik.plan(P)
    Q_ref, found = reference_plan(ik, P)
    check_plan(ik, plan, P, Q_ref, found)
    dls = tr.plan(P)
    assert plan.limit_hits > 0 and plan.failures > 0 and dls.limit_hits > 0 and dls.failures > 0
    assert np.all(plan.joint_positions[:, 0] <= -1.45 + 1e-12)
    # a point fails here when no solution is in range; ArmIK's failures (> 1 mm off) are among them
    assert set(np.flatnonzero(dls.errors > 1e-3)) <= set(np.flatnonzero(~found))
    # where a solution is in range, it is exact
    assert plan.errors[found].max() < POSE_TOL


def test_wrist_singularity_on_a_path(model, tracker) -> None:
    q_s = np.array([-1.4, -1.9, 1.7, -0.7, 0.0, 0.4])  # q5 = 0
    R, p = forward(q_s)
    ik = AnalyticIK(model, tracker.site_id, tracker.joint_ids, orientation=R, q_home=q_s + 0.05)
    P = p + np.linspace(-1.0, 1.0, 41)[:, None] * np.array([0.0, 0.03, 0.01])  # through the singular point
    plan = ik.plan(P)
    check_plan(ik, plan, P, *reference_plan(ik, P))
    assert plan.failures == 0 and plan.error_max < POSE_TOL
    Q = plan.joint_positions
    assert abs(np.sin(Q[20, 4])) < 1e-9  # the path crossed the singularity on the home pose's branch
    assert Q[20, 5] == pytest.approx(Q[19, 5], abs=1e-12)  # q6 kept from the point before
    R2 = ik.site_rotation(Q)
    assert np.abs(R2 - R).max() < POSE_TOL


def test_empty_and_malformed_paths(ik) -> None:
    plans = ik.plan_batch(np.zeros((2, 0, 3)))
    assert len(plans) == 2 and plans[0].joint_positions.shape == (0, 6) and plans[0].error_max == 0.0
    with pytest.raises(ValueError):
        ik.plan_batch(np.zeros((5, 3)))


def _suite_ur5e_tasks() -> list[Path]:
    import pibb_tl

    return [f for f in sorted((ROOT / "benchmarks" / "suite").glob("*/*.toml"))
            if pibb_tl.load_task(f).robot == "ur5e"]


@pytest.mark.parametrize("toml", _suite_ur5e_tasks(), ids=lambda f: f.stem)
def test_suite_paths_agree_with_mujoco_and_armik(toml: Path) -> None:
    """The hand-drawn path of a suite task as the env runs it: exact, and ArmIK's branch."""
    import pibb_tl
    from pibb_tl.envs.ur5e_dmp import UR5eDMPEnv

    task = pibb_tl.load_task(toml)
    env = UR5eDMPEnv(task=task)
    try:
        data = np.loadtxt(toml.with_suffix(".path.csv"), delimiter=",", skiprows=1, ndmin=2)
        theta = task.dmp.fit(data[:, 1:], times=data[:, 0])
        targets = env._schedule(np.asarray(task.dmp.positions(theta), dtype=float))[0]
        tr = env.tracker
        ik = AnalyticIK(env.model, tr.site_id, tr.joint_ids, orientation=tr.orientation, q_home=tr.q_home)
        plan, dls = ik.plan(targets), tr.plan(targets)
        R, p = mujoco_poses(env.model, tr.site_id, tr.qadr, plan.joint_positions)
    finally:
        env.close()
    assert plan.failures == 0 and plan.limit_hits == 0
    assert np.abs(p - targets).max() < POSE_TOL
    assert np.abs(R - tr.orientation).max() < POSE_TOL
    converged = dls.errors < 1e-6
    assert converged.mean() > 0.9
    assert np.abs(plan.joint_positions[converged] - dls.joint_positions[converged]).max() < ARMIK_TOL


# ------------------------------------------------------------------ refusing a model
def test_a_changed_length_is_read_from_the_model() -> None:
    m = build_model()
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "forearm_link")
    m.body_pos[b, 2] = 0.45  # a2 = -0.45
    tr = CartesianTracker(m, mujoco.MjData(m), control_dt=0.01)
    ik = AnalyticIK(m, tr.site_id, tr.joint_ids, orientation=tr.orientation, q_home=tr.q_home)
    assert ik.dh.a2 == pytest.approx(-0.45, abs=1e-12)
    plan = ik.plan(np.array([[0.4, 0.0, 0.3], [0.35, 0.1, 0.25]]))
    assert plan.error_max < POSE_TOL and plan.failures == 0


def test_refuses_a_model_that_is_not_the_ur_chain() -> None:
    m = build_model()
    tr = CartesianTracker(m, mujoco.MjData(m), control_dt=0.01)
    with pytest.raises(ValueError, match="UR DH chain"):
        dh_from_model(m, tr.site_id, tr.joint_ids[::-1])  # joints out of order
    with pytest.raises(ValueError, match="six hinge joints"):
        dh_from_model(m, tr.site_id, tr.joint_ids[:5])
    j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "wrist_2_joint")
    m.jnt_axis[j] = [0.0, 1.0, 0.0]  # wrist 2 no longer perpendicular to wrist 1
    with pytest.raises(ValueError, match="UR DH chain"):
        AnalyticIK(m, tr.site_id, tr.joint_ids, orientation=DOWN, q_home=tr.q_home)
    m = build_model()
    b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "wrist_2_link")
    m.body_pos[b, 0] = 0.01  # an offset the DH table has no entry for
    with pytest.raises(ValueError, match="UR DH chain"):
        AnalyticIK(m, tr.site_id, tr.joint_ids, orientation=DOWN, q_home=tr.q_home)


def test_checks_its_arguments(model, tracker) -> None:
    with pytest.raises(ValueError, match="rotation"):
        AnalyticIK(model, tracker.site_id, tracker.joint_ids, orientation=np.eye(3) * 2, q_home=tracker.q_home)
    with pytest.raises(ValueError, match="q_home"):
        AnalyticIK(model, tracker.site_id, tracker.joint_ids, orientation=DOWN, q_home=np.zeros(5))
    with pytest.raises(ValueError, match="shape"):
        solutions(np.eye(3), np.zeros(2))
