"""The tracker's inverse kinematics against dm_control's, an independent oracle.

``CartesianTracker.solve_ik`` (pibb_tl.envs.arm) solves for the
``attachment_site`` at a target position with the tool held at the tracker's
orientation (:data:`~pibb_tl.envs.arm.DOWN`: tool z along -world z, tool
x along world x). ``dm_control.utils.inverse_kinematics.qpos_from_site_pose``
solves the same problem (``target_pos`` plus the ``target_quat`` of ``DOWN``,
the six arm joints) on a ``dm_control.mujoco.Physics`` over the very
``MjModel`` the tracker uses.

Targets are reachable by construction: forward kinematics of random joint
configurations around the ``ready`` keyframe (shoulder pan +-0.7 rad,
shoulder lift +-0.35 rad, elbow -0.5/+0.4 rad; the wrist joints chosen so
that the tool points straight down with the tracker's yaw), i.e. points
x 0.22-0.53 m, y -0.33-0.27 m, z 0.12-0.52 m (world frame, table top at
z = 0): the task area of the UR5e tasks and more.

Tolerances (documented), with what 60 targets measured:

* both end-effector poses reach the target: position within ``POS_TOL``
  (tracker <= 9e-7 m, its own tolerance being 1e-6 m; dm_control <= 1e-14 m),
  orientation within ``ROT_TOL`` (angle of the remaining rotation: tracker
  <= 5e-7 rad, dm_control <= 5e-15 rad);
* from the same seed configuration within 0.2 rad of a solution both solvers
  converge to that solution: joints within ``JOINT_TOL`` (measured 3e-6 rad).
  From the home pose (the tracker's own start) the poses are compared, not
  the joints, since an IK solution of the UR5e is not unique (elbow, wrist and
  shoulder branches); here they happen to agree to 3e-6 rad as well.

dm_control found one defect: seeded with the home pose alone, the tracker
missed targets that dm_control solves. The tracker's start of a path now
retries such a target from home turned to face it
(``CartesianTracker._solve_from_home``), and reaches all of them.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np
import pytest
from dm_control import mujoco as dm_mujoco
from dm_control.mujoco import wrapper
from dm_control.utils import inverse_kinematics

from pibb_tl.envs.scene import build_model
from pibb_tl.envs.arm import ARM_JOINTS, DOWN, CartesianTracker

#: Position agreement with the target (m): the tracker iterates to 1e-6 m.
POS_TOL = 1e-5
#: Orientation agreement with DOWN (rad): the tracker iterates to 1e-6 rad.
ROT_TOL = 1e-5
#: Joint agreement of the two solutions from the same seed (rad): 1e-6 m of
#: remaining position error at a lever arm of about 0.5 m is ~2e-6 rad.
JOINT_TOL = 1e-5
N_TARGETS = 60


@pytest.fixture(scope="module")
def tracker() -> CartesianTracker:
    model = build_model()
    # the env's tracker settings (pibb_tl.envs.ur5e_dmp) for the IK: the defaults
    return CartesianTracker(model, mujoco.MjData(model), control_dt=0.01)


@pytest.fixture(scope="module")
def physics(tracker: CartesianTracker) -> dm_mujoco.Physics:
    # the same compiled model (not a copy): dm_control gets its own MjData
    return dm_mujoco.Physics.from_model(wrapper.MjModel(tracker.model))


def _down_quat() -> np.ndarray:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, DOWN.reshape(9))
    return quat


def _rotation_error(R: np.ndarray) -> float:
    """Angle (rad) of the rotation from ``R`` to DOWN (log map: precise near 0)."""
    q, qd, dq = np.zeros(4), _down_quat(), np.zeros(3)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).reshape(9))
    mujoco.mju_subQuat(dq, qd, q)
    return float(np.linalg.norm(dq))


def _pointing_down(tracker: CartesianTracker, rng: np.random.Generator) -> np.ndarray:
    """Random arm joints around ``ready`` whose flange pose is exactly DOWN."""
    q = tracker.model.key("ready").qpos[tracker.qadr].copy()
    q[0] += rng.uniform(-0.7, 0.7)
    q[1] += rng.uniform(-0.35, 0.35)
    q[2] += rng.uniform(-0.5, 0.4)
    # the three parallel axes sum to -pi/2 and wrist 2 at -pi/2: tool z down
    q[3] = -np.pi / 2 - q[1] - q[2]
    q[4] = -np.pi / 2
    q[5] = 0.0
    M = tracker.site_rotation(q) @ DOWN.T  # a rotation about world z by the yaw
    yaw = np.arctan2(M[1, 0], M[0, 0])
    for sign in (1.0, -1.0):  # wrist 3 turns the tool about -world z
        q[5] = sign * yaw
        if np.abs(tracker.site_rotation(q) - DOWN).max() < 1e-9:
            return q
    raise AssertionError("could not align the tool yaw with DOWN")


def _dm_control_ik(physics: dm_mujoco.Physics, tracker: CartesianTracker, target: np.ndarray, seed: np.ndarray):
    physics.data.qpos[:] = tracker.model.qpos0
    physics.data.qpos[tracker.qadr] = seed
    # dm_control's defaults otherwise (tol 1e-14, max_steps 100); it copies the data
    res = inverse_kinematics.qpos_from_site_pose(
        physics, tracker.site, target_pos=target, target_quat=_down_quat(), joint_names=ARM_JOINTS
    )
    return res.qpos[tracker.qadr].copy(), bool(res.success)


@pytest.fixture(scope="module")
def targets(tracker: CartesianTracker) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(0)
    out = []
    for _ in range(N_TARGETS):
        q = _pointing_down(tracker, rng)
        out.append((q, tracker.site_position(q)))
    return out


def test_targets_span_the_workspace(targets) -> None:
    P = np.array([p for _, p in targets])
    assert P[:, 0].min() < 0.3 and P[:, 0].max() > 0.45
    assert P[:, 1].min() < -0.2 and P[:, 1].max() > 0.2
    assert P[:, 2].min() < 0.2 and P[:, 2].max() > 0.4


def _check_poses(tracker, physics, targets, seed_of) -> tuple[float, list[np.ndarray]]:
    """Solve every target with both; check the poses of the converged ones.

    Returns the largest joint difference of the two solutions and the targets
    that dm_control solved and the tracker did not.
    """
    worst = {"tracker": [0.0, 0.0], "dm_control": [0.0, 0.0]}
    worst_joint = 0.0
    missed = []
    for q_true, target in targets:
        seed = seed_of(q_true)
        if seed is None:  # the tracker's own start of a path: home, see CartesianTracker._solve_from_home
            tracker.reset()
            q_ours, _, converged = tracker.solve_ik(target)
            seed = tracker.q_home.copy()
        else:
            q_ours, _, converged = tracker.solve_ik(target, q_init=seed)
        q_dm, success = _dm_control_ik(physics, tracker, target, seed)
        assert success, f"dm_control did not solve the reachable target {target}"
        if not converged:
            missed.append(target)
            continue
        for name, q in (("tracker", q_ours), ("dm_control", q_dm)):
            worst[name][0] = max(worst[name][0], float(np.linalg.norm(tracker.site_position(q) - target)))
            worst[name][1] = max(worst[name][1], _rotation_error(tracker.site_rotation(q)))
        worst_joint = max(worst_joint, float(np.abs(q_ours - q_dm).max()))
    for name, (pos, rot) in worst.items():
        assert pos < POS_TOL, f"{name}: position {pos:.3g} m from the target"
        assert rot < ROT_TOL, f"{name}: orientation {rot:.3g} rad from DOWN"
    return worst_joint, missed


def test_same_seed_same_solution(tracker, physics, targets) -> None:
    """Seeded within 0.2 rad of a solution, both converge to it."""
    rng = np.random.default_rng(1)
    worst_joint, missed = _check_poses(
        tracker, physics, targets, lambda q: q + rng.uniform(-0.2, 0.2, 6)
    )
    assert not missed, f"the tracker missed {len(missed)} targets"
    assert worst_joint < JOINT_TOL, f"the two solutions differ by {worst_joint:.3g} rad"


def test_from_home_the_poses_agree(tracker, physics, targets) -> None:
    """From the home pose (how the tracker starts a path) the reached poses agree."""
    _, missed = _check_poses(tracker, physics, targets, lambda q: None)
    assert not missed, f"the tracker missed {len(missed)} targets: {np.round(missed, 3).tolist()}"


def test_from_home_pose_alone_the_clipped_dls_can_miss(tracker, physics, targets) -> None:
    """Why the tracker's start turns home towards the target when home alone fails.

    Seeded with the home pose itself, the clipped DLS runs the shoulder pan into
    its -2 pi limit for a target at y < -0.15 m that dm_control solves (1 of
    these 60; 5 of a 153-point grid at z = 0.25 m). ``solve_ik`` after
    ``reset`` (the start of every path) reaches all of them (the test above).
    """
    _, missed = _check_poses(tracker, physics, targets, lambda q: tracker.q_home.copy())
    assert 1 <= len(missed) <= 2, missed


def test_both_flag_unreachable_targets(tracker, physics) -> None:
    # the UR5e reaches 0.85 m from the shoulder: these are beyond it
    for target in ([1.3, 0.0, 0.3], [0.0, -1.2, 0.5], [0.4, 0.3, 1.4]):
        target = np.asarray(target)
        _, err, converged = tracker.solve_ik(target, q_init=tracker.q_home)
        _, success = _dm_control_ik(physics, tracker, target, tracker.q_home)
        assert not converged and not success
        assert err > 0.1
