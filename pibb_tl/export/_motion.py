"""The executed UR5e motion of an export: joints, their derivatives and torques, the flange poses.

Part of :mod:`pibb_tl.export` (whose docstring says what is exported and
why); every public name here is importable from there.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

__all__ = ["JOINT_NAMES", "SETTLE_TOL", "SETTLE_MAX_S", "ExportedTrajectory", "joint_derivatives",
           "joint_torques", "settling_tail", "executed_trajectory", "replay_ee_positions"]

#: The arm joints, base to wrist 3 (the column order of every joint array).
JOINT_NAMES: tuple[str, ...] = (
    "shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint",
)
#: Settling tail (:func:`settling_tail`): run until this close to the goal and to rest (m, m/s) ...
SETTLE_TOL = 1e-4
#: ... or for at most this long (s).
SETTLE_MAX_S = 10.0


@dataclasses.dataclass(frozen=True)
class ExportedTrajectory:
    """An executed UR5e motion at the control rate (:data:`JOINT_NAMES` column order).

    Attributes
    ----------
    times : numpy.ndarray, shape (T,)
        Time of each sample (s).
    positions, velocities, accelerations : numpy.ndarray, shape (T, 6)
        Joint positions (rad), velocities (rad/s), accelerations (rad/s^2).
    ee_positions : numpy.ndarray, shape (T, 3)
        Flange position in the base frame (m).
    ee_quaternions : numpy.ndarray, shape (T, 4)
        Flange orientation, unit quaternion ``(w, x, y, z)``.
    ee_rotvecs : numpy.ndarray, shape (T, 3)
        Flange orientation as a rotation vector (rad; UR's pose format).
    torques : numpy.ndarray, shape (T, 6), optional
        The joint torques the motion needs (N m, :func:`joint_torques`).
    gripper : numpy.ndarray, shape (T,), optional
        The gripper command (Robotiq 2F-85: 0 open .. 255 closed) of a task
        with one.
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    ee_positions: np.ndarray
    ee_quaternions: np.ndarray
    ee_rotvecs: np.ndarray
    torques: np.ndarray | None = None
    gripper: np.ndarray | None = None

    @property
    def dt(self) -> float:
        """The sample period (s); 0 for a single sample."""
        return float(self.times[1] - self.times[0]) if self.times.size > 1 else 0.0


def joint_derivatives(q: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Velocities and accelerations of joint positions sampled every ``dt`` seconds.

    Second-order accurate finite differences at every sample: velocities
    ``numpy.gradient`` (central inside, one-sided at the ends), accelerations
    the three-point central difference inside and the four-point one-sided
    ``(2 q0 - 5 q1 + 4 q2 - q3) / dt^2`` at the ends (differencing the
    velocities again would be only first-order accurate there). Exact for
    quadratics.

    Parameters
    ----------
    q : numpy.ndarray, shape (T, n)
        Positions, ``T >= 4``.
    dt : float
        Sample period (s).

    Returns
    -------
    qd, qdd : numpy.ndarray, shape (T, n)
        Velocities (per s) and accelerations (per s^2).

    Raises
    ------
    ValueError
        ``q`` not two-dimensional or with fewer than 4 samples.
    """
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[0] < 4:
        raise ValueError(f"need joint positions of shape (T >= 4, n), got {q.shape}")
    qd = np.gradient(q, dt, axis=0, edge_order=2)
    qdd = np.empty_like(q)
    qdd[1:-1] = q[2:] - 2.0 * q[1:-1] + q[:-2]
    qdd[0] = 2.0 * q[0] - 5.0 * q[1] + 4.0 * q[2] - q[3]
    qdd[-1] = 2.0 * q[-1] - 5.0 * q[-2] + 4.0 * q[-3] - q[-4]
    return qd, qdd / (dt * dt)


def joint_torques(model: Any, qadr: np.ndarray, vadr: np.ndarray, q: np.ndarray, qd: np.ndarray,
                  qdd: np.ndarray) -> np.ndarray:
    """Joint torques that an arm motion needs, by ``mujoco.mj_inverse``.

    Gravity, Coriolis and inertial terms of ``model`` (the joints' armature
    and whatever the arm carries in the model, a gripper included); every
    other degree of freedom at ``model.qpos0``, at rest; contacts off, so that
    an object at its initial place never pushes on the arm's joints.

    Parameters
    ----------
    model : mujoco.MjModel
        The scene; its contact flag is restored on return.
    qadr, vadr : numpy.ndarray of int, shape (6,)
        The arm joints' addresses in ``qpos`` and ``qvel``.
    q, qd, qdd : numpy.ndarray, shape (T, 6)
        Joint positions (rad), velocities (rad/s), accelerations (rad/s^2).

    Returns
    -------
    numpy.ndarray, shape (T, 6)
        Joint torques (N m).
    """
    import mujoco

    data = mujoco.MjData(model)
    out = np.empty_like(np.asarray(q, dtype=float))
    flags = model.opt.disableflags
    model.opt.disableflags = flags | mujoco.mjtDisableBit.mjDSBL_CONTACT
    try:
        for t in range(out.shape[0]):
            data.qpos[:] = model.qpos0
            data.qvel[:] = 0.0
            data.qacc[:] = 0.0
            data.qpos[qadr], data.qvel[vadr], data.qacc[vadr] = q[t], qd[t], qdd[t]
            mujoco.mj_inverse(model, data)
            out[t] = data.qfrc_inverse[vadr]
    finally:
        model.opt.disableflags = flags
    return out


def settling_tail(dmp: Any, theta: np.ndarray, *, tol: float = SETTLE_TOL, max_time: float = SETTLE_MAX_S,
                  seconds: float | None = None) -> np.ndarray:
    r"""What the DMP does after ``t = duration`` with its forcing term off.

    A learned DMP may end still moving (the cost asks for the end point, not
    for rest). Past its duration the transformation system is continued
    without forcing, ``tau de/dt = z``, ``tau dz/dt = -alpha_z (beta_z e + z)``
    (``e = y - g``), from the rollout's last position and velocity, discretised
    exactly (matrix exponential): the critically damped spring brings the
    motion to rest at the goal. The one discontinuity is in the acceleration
    at ``t = duration``: the forcing term's last value ``f(T) / tau^2``, of
    the same kind as the DMP's own jump at ``t = 0``.

    Parameters
    ----------
    dmp : pibb_tl.dmp.DMP
        The task's DMP.
    theta : numpy.ndarray, shape (dmp.n_params,)
        Its parameters.
    tol : float
        Stop once every coordinate is within ``tol`` m of the goal and
        ``tol`` m/s of rest ...
    max_time : float
        ... or after ``max_time`` seconds.
    seconds : float, optional
        Run for exactly this long instead (s).

    Returns
    -------
    numpy.ndarray, shape (K, D)
        The positions (m), one per ``dmp.dt`` after the duration.
    """
    from pibb_tl.dmp import expm as _expm

    roll = dmp.rollout(np.asarray(theta, dtype=float))
    tau, dt = dmp.tau, dmp.dt
    A = np.array([[0.0, 1.0 / tau], [-dmp.alpha_z * dmp.beta_z / tau, -dmp.alpha_z / tau]])
    step = _expm(A * dt)
    state = np.stack([roll.positions[-1] - dmp.goal, tau * roll.velocities[-1]])  # (2, D): e, z
    limit = int(round((seconds if seconds is not None else max_time) / dt))
    out = []
    for _ in range(limit):
        state = step @ state
        out.append(dmp.goal + state[0])
        if seconds is None and np.abs(state[0]).max() <= tol and np.abs(state[1] / tau).max() <= tol:
            break
    return np.array(out).reshape(-1, dmp.dimension)


def executed_trajectory(task: Any, theta: np.ndarray, *,
                        settle: float | None = None) -> tuple[ExportedTrajectory, dict[str, Any]]:
    """Run ``theta`` on ``task``'s simulated UR5e: the executed motion and the episode's ``info``.

    The exported motion is the episode's, followed by :func:`settling_tail`
    with the gripper as it was last commanded, planned and executed as one
    path by the environment's tracker, so the arm comes to rest in simulation
    too.

    Parameters
    ----------
    task : pibb_tl.task.Task
        A UR5e task.
    theta : numpy.ndarray, shape (task.n_params,)
        The DMP parameters.
    settle : float, optional
        The settling tail: None until at rest, a number that many seconds,
        0 none.

    Returns
    -------
    traj : ExportedTrajectory
        The executed motion at the control rate.
    info : dict
        The training episode's ``info`` (``UR5eDMPEnv.step``: robustness,
        satisfied, contacts) plus ``motion_samples`` (the control steps of the
        learned motion: the DMP samples and, for a task with objects, the
        grasp and place primitives the environment inserts,
        :func:`pibb_tl.envs.grasp.schedule`), ``settle_s``,
        ``settle_max_distance_from_goal_m``, ``gripper`` (the gripper command
        of every exported step, or None without a gripper), ``phases``,
        ``tcp_offset_m`` and the figures of the whole exported motion
        (``export_contacts``, ``export_table_contacts``, ``export_ik_failures``,
        ``export_tracking_error_max``, ``export_ee_positions``).
    """
    from pibb_tl.envs.ur5e_dmp import UR5eDMPEnv

    theta = np.asarray(theta, dtype=float)
    env = UR5eDMPEnv(task)
    try:
        env.reset(seed=0)
        action = theta.astype(env.action_space.dtype)
        _, _, _, _, info = env.step(action)
        info = dict(info)
        # The environment's own rounding of the action, so the motion is the episode's.
        planned = task.dmp.positions(action.astype(float))
        tail = settling_tail(task.dmp, action.astype(float), seconds=settle) if settle != 0 else \
            np.empty((0, task.dimension))
        targets, gripper, phases, path, extra, tcp = _exported_path(task, env, planned, tail)
        env.reset(seed=0)
        res = env.tracker.track(path, extra_controls=extra)
        q = np.asarray(res.joint_positions, dtype=float)
        quats, rotvecs = _flange_rotations(env.tracker, q)
        qd, qdd = joint_derivatives(q, task.dt)
        tau = joint_torques(env.model, env.tracker.qadr, env.tracker.vadr, q, qd, qdd)
    finally:
        env.close()
    # How far the flange travels from the goal while coming to rest (task coordinates, planned).
    reach = float(np.linalg.norm(tail - task.goal, axis=1).max()) if len(tail) else 0.0
    info.update(motion_samples=int(targets.shape[0]), settle_s=float(tail.shape[0] * task.dt),
                settle_max_distance_from_goal_m=reach, gripper=gripper, phases=phases, tcp_offset_m=float(tcp),
                export_contacts=int(res.contacts), export_ik_failures=int(res.ik_failures),
                export_table_contacts=int(info.get("table_contacts", 0)) + _tail_in_table(res, len(tail)),
                export_tracking_error_max=float(res.tracking_error_max),
                export_ee_positions=np.asarray(res.ee_positions, dtype=float))
    # One hemisphere (w >= 0): q and -q are the same rotation, and a sign flip
    # between samples would look like a jump to anyone interpolating them.
    quats *= np.where(quats[:, :1] < 0, -1.0, 1.0)
    times = np.arange(q.shape[0]) * task.dt
    traj = ExportedTrajectory(times, q, qd, qdd, np.asarray(res.ee_positions, dtype=float), quats, rotvecs, tau,
                              gripper)
    return traj, info


def _exported_path(task: Any, env: Any, planned: np.ndarray, tail: np.ndarray) -> tuple:
    """The flange targets of the exported motion: the episode's, then the settling tail, lifted to 3-D.

    Returns ``targets`` (the episode's: the DMP path with the grasp and place
    primitives the environment inserts), ``gripper`` (the command of every
    step, or None without a gripper), ``phases``, ``path`` (targets and tail),
    the tracker's ``extra`` controls and the TCP offset (m).
    """
    from pibb_tl.envs import grasp

    def lift(Y: np.ndarray) -> np.ndarray:  # the environment's lift of a planar task (UR5eDMPEnv docstring)
        if task.dimension == 3:
            return np.asarray(Y, dtype=float)
        return np.column_stack([Y, np.full(len(Y), task.plane_height)])

    objects = grasp.task_objects(task)
    targets, gripper, phases = lift(planned), None, {}
    if objects is not None:
        sched = grasp.schedule(targets, objects, task.dt, grasp.pinch_offset(env.model))
        targets, gripper, phases = sched.points, sched.gripper, dict(sched.phases)
    path = np.concatenate([targets, lift(tail)])
    extra = None
    if gripper is not None:
        gripper = np.concatenate([gripper, np.full(len(tail), gripper[-1] if len(gripper) else grasp.OPEN)])
        extra = {grasp.GRIPPER_ACTUATOR: gripper}
    tcp = grasp.pinch_offset(env.model) if objects is not None else 0.0
    return targets, gripper, phases, path, extra, tcp


def _flange_rotations(tracker: Any, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The flange's orientation at each joint configuration of ``q`` (N, 6): quaternions (N, 4), rotation
    vectors (N, 3, rad)."""
    import mujoco

    quats = np.empty((q.shape[0], 4))
    rotvecs = np.empty((q.shape[0], 3))
    for t, qt in enumerate(q):
        mujoco.mju_mat2Quat(quats[t], tracker.site_rotation(qt).reshape(9))
        mujoco.mju_quat2Vel(rotvecs[t], quats[t], 1.0)
    return quats, rotvecs


def _tail_in_table(res: Any, n: int) -> int:
    """Steps of the last ``n`` (the settling tail) at which the robot, pads included, is in the table top."""
    if n == 0 or res.table_clearance is None:
        return 0
    low = res.table_clearance[-n:]
    if res.pads_table_clearance is not None:
        low = np.minimum(low, res.pads_table_clearance[-n:])
    return int(np.count_nonzero(low < 0.0))


def replay_ee_positions(task: Any, joint_positions: np.ndarray) -> np.ndarray:
    """Flange positions of arm joints: set ``qpos``, ``mj_kinematics``, read ``attachment_site``.

    On a fresh model of ``task``'s scene, so it checks an exported file
    independently of the episode that produced it.

    Parameters
    ----------
    task : pibb_tl.task.Task
        A UR5e task.
    joint_positions : numpy.ndarray, shape (T, 6)
        Arm joint angles (rad), :data:`JOINT_NAMES` order.

    Returns
    -------
    numpy.ndarray, shape (T, 3)
        Flange positions in the base frame (m).
    """
    import mujoco

    from pibb_tl.envs.scene import build_model

    model = build_model(task)
    data = mujoco.MjData(model)
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "attachment_site")
    qadr = [model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in JOINT_NAMES]
    out = np.empty((len(joint_positions), 3))
    for t, q in enumerate(np.asarray(joint_positions, dtype=float)):
        data.qpos[qadr] = q
        mujoco.mj_kinematics(model, data)
        out[t] = data.site_xpos[site]
    return out
