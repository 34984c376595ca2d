r"""Export a learned UR5e motion for a real robot: joint trajectory and end-effector poses.

:func:`export` runs ``theta`` once in the simulated UR5e
(:class:`pibb_tl.envs.ur5e_dmp.UR5eDMPEnv`, exactly the episode training
measured) and writes the **executed** motion at the task's control rate
(``task.dt``):

* time (s), the 6 joint positions (rad), velocities (rad/s) and
  accelerations (rad/s^2), in the order of
  :data:`pibb_tl.envs.arm.ARM_JOINTS` (base to wrist 3, the order of
  UR's controller and of ``ur_rtde``'s ``getActualQ``);
* the end-effector (flange, ``attachment_site``) pose: position (m), unit
  quaternion ``(w, x, y, z)`` and rotation vector ``(rx, ry, rz)`` (rad; the
  pose format of UR's controller).

A learned DMP may end still moving; the exported motion goes on with
:func:`settling_tail` (the DMP's spring, its forcing off) until the arm rests
at the goal, planned and executed with the learned part as one path.

**Positions** are the simulated arm's joint angles at the control steps.
**Velocities and accelerations** are finite differences of those positions
(:func:`joint_derivatives`, second-order accurate at every sample, the ends
included), not the simulator's ``qvel``/``qacc``:
a robot streamed these positions (``servoJ``) moves at the speeds they imply,
whatever the simulator's servos did between two samples.

**Frames.** The simulator's world frame is the UR5e's base frame (UR's DH base
frame, the frame of the controller's TCP pose), and ``attachment_site`` is DH
frame 6, the flange (``tool0``) with a zero TCP offset
(``assets/ur5e/ur5e.xml``). The model's link lengths are Menagerie's (rounded
to the millimetre), so the exported pose differs from the real controller's
forward kinematics of the same joints by at most 1.5 mm (measured on 200
random poses; ``tests/test_export.py`` checks 2 mm).

**Limits** (:data:`UR5E_LIMITS`, checked by :func:`check_limits`): joint
positions +-360 deg and speeds 180 deg/s for every joint (UR5e User Manual,
e-Series, technical specifications; the same figures as UR's own ROS 2
description, ``Universal_Robots_ROS2_Description/config/ur5e/joint_limits.yaml``).
UR publishes **no joint acceleration limit** (that file says so; the robot
limits joint torques, not accelerations). So accelerations are checked through
what they cost: the joint torques the motion needs (:func:`joint_torques`,
inverse dynamics of the simulated arm with its gravity, Coriolis and inertial
terms, no payload) must stay within UR's published maximum joint torques,
150 N m for the base, shoulder and elbow, 28 N m for the wrists (UR's "Max.
joint torques" article, the ``max_effort`` of the same file). A plain
acceleration bound can be added (``max_acceleration``, e.g. the 180 deg/s^2
that file sets for MoveIt's time parameterization). A motion over any limit,
with an arm-obstacle contact or an unreachable target in the simulation, or
that ends moving, is refused (:class:`ExportRefused`) unless ``force=True``. ``docs/export.md``
says what to check on the robot before running a motion.

The module is in three parts, re-exported here: the executed motion
(:mod:`pibb_tl.export`: the episode, the derivatives, the torques,
the settling tail, the replay), the limits and their check
(:mod:`pibb_tl.export`) and the files (:mod:`pibb_tl.export`);
this module runs them in order and slows a too-fast motion down
(:data:`RETIME_FACTORS`).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np

from pibb_tl.export._files import CSV_NAME, JSON_NAME, write_export
from pibb_tl.export._limits import UR5E_LIMITS, ExportRefused, JointLimits, Violation, check_limits, peaks
from pibb_tl.export._motion import SETTLE_MAX_S, ExportedTrajectory, executed_trajectory, replay_ee_positions
from pibb_tl.files import folder_lock, refuse_link
from pibb_tl.errors import PibbTlError
from pibb_tl.training import check_out_dir

__all__ = [
    "export",
    "RESTING_SPEED",
    "RETIME_FACTORS",
    "ExportReport",
]

#: A motion whose last sample moves faster than this (rad/s, any joint) does not end at rest.
RESTING_SPEED = 0.01


@dataclasses.dataclass
class ExportReport:
    """What :func:`export` did.

    Attributes
    ----------
    trajectory : ExportedTrajectory
        The motion written (re-timed, if it was).
    violations : list of Violation
        The limits it breaks (empty unless forced).
    problems : list of str
        Every problem found, one phrase each (empty unless forced).
    paths : dict
        ``{"csv": path, "json": path}``.
    info : dict
        The episode's ``info`` (:func:`executed_trajectory`) and ``retimed``.
    replay_error_max_m : float
        Largest distance between the executed flange path and the replay of
        the written CSV's joints (m).
    """

    trajectory: ExportedTrajectory
    violations: list[Violation]
    problems: list[str]
    paths: dict[str, Path]
    info: dict[str, Any]
    replay_error_max_m: float


#: Slow-downs :func:`export` tries, in order, for a motion too fast for the arm's limits.
RETIME_FACTORS = (1.25, 1.5, 1.75, 2.0, 2.5, 3.0, 4.0)


def _retimed(task: Any, theta: np.ndarray, factor: float, settle: float | None, limits: JointLimits,
             info0: dict[str, Any]) -> tuple[Any, ExportedTrajectory, dict[str, Any]] | None:
    """``task`` with its duration times ``factor`` (whole control steps), if the motion then passes.

    The DMP's path is a function of its phase, so the same ``theta`` traces the
    same path in the longer time; the grasp and place primitives keep their own
    timing. The re-timed episode is simulated again and must keep what the
    original kept (the formula, and for a task with objects the bottle placed)
    and pass ``limits``.

    Returns
    -------
    tuple or None
        ``(slower task, its trajectory, its info)``, or None when the
        re-timed motion fails.
    """
    steps = max(1, round(task.duration * factor / task.dt))
    slower = task.replace(duration=steps * task.dt)
    traj, info = executed_trajectory(slower, theta, settle=settle)
    if check_limits(traj, limits):
        return None
    if info0.get("satisfied") and not info.get("satisfied"):
        return None
    if info0.get("solved") and not info.get("solved"):
        return None
    return slower, traj, info


def export(task: Any, theta: np.ndarray, out_dir: str | Path, *, force: bool = False,
           limits: JointLimits = UR5E_LIMITS, settle: float | None = None,
           meta: dict[str, Any] | None = None, retime: bool = True) -> ExportReport:
    """Run ``theta`` on ``task``'s UR5e, check the motion and write it (:func:`write_export`).

    Parameters
    ----------
    task : pibb_tl.task.Task
        A UR5e task (``robot = "ur5e"``), in the parameterization ``theta``
        was trained in.
    theta : numpy.ndarray, shape (task.n_params,)
        The DMP parameters.
    out_dir : str or pathlib.Path
        The folder of ``trajectory.csv`` and ``trajectory.json``.
    force : bool
        Write even a motion that breaks a limit, touched an obstacle or
        missed a target in simulation (the problems go into the JSON).
    limits : JointLimits
        Default :data:`UR5E_LIMITS`.
    settle : float, optional
        The settling tail after the learned motion (:func:`executed_trajectory`):
        None until at rest (at most :data:`SETTLE_MAX_S`), a number of seconds
        from 0 (none) to :data:`SETTLE_MAX_S`.
    meta : dict, optional
        Extra entries of the JSON.
    retime : bool, default True
        A motion that breaks only the joint speed, acceleration or torque
        limits is slowed down: the task's duration is multiplied by the first
        of :data:`RETIME_FACTORS` whose re-simulated motion passes and keeps
        the formula (and, with objects, the placed bottle). The JSON and the
        report say so (``retimed``). Training knows nothing about joint
        speeds, so a learned motion may need it; ``retime=False`` refuses it.

    Returns
    -------
    ExportReport

    Raises
    ------
    PibbTlError
        A task that is not a UR5e task, a ``settle`` out of its bounds, an
        ``out_dir`` that cannot be written (checked before the simulation).
    FolderBusyError
        Another process writes into ``out_dir`` (its lock,
        :func:`pibb_tl.files.folder_lock`, is held for the whole export).
    ExportRefused
        Any problem, unless ``force``; nothing is written then, and a
        previous export in ``out_dir`` stays as it was (:func:`write_export`).
    """
    if not task.robot_spec.simulated:  # the registry's word: a MuJoCo arm with joints to export
        raise PibbTlError(f"task {task.name}: export is for UR5e tasks (robot = \"ur5e\"), this one is "
                          f"robot = {task.robot!r}")
    if settle is not None and not (isinstance(settle, (int, float)) and math.isfinite(settle)
                                   and 0.0 <= settle <= SETTLE_MAX_S):
        raise PibbTlError(f"--settle must be a number of seconds from 0 to {SETTLE_MAX_S:g} (the longest settling "
                          f"tail), got {settle!r}")
    # The folder first, before minutes of simulation: writable, no link, and this process its one writer.
    existed = Path(out_dir).is_dir()
    out = check_out_dir(out_dir, option="--out")
    for name in (CSV_NAME, JSON_NAME):
        refuse_link(out / name)
    with folder_lock(out, option="--out", discard_on_error=not existed):
        return _export(task, theta, out, force=force, limits=limits, settle=settle, meta=meta, retime=retime)


def _export(task: Any, theta: np.ndarray, out_dir: Path, *, force: bool, limits: JointLimits,
            settle: float | None, meta: dict[str, Any] | None, retime: bool) -> ExportReport:
    """:func:`export` once its arguments and folder are checked and locked."""
    traj, info = executed_trajectory(task, theta, settle=settle)
    violations = check_limits(traj, limits)
    retimed = None
    if violations and retime and not force:
        for factor in RETIME_FACTORS:
            found = _retimed(task, theta, factor, settle, limits, info)
            if found is not None:
                retimed = {"from_duration_s": float(task.duration), "to_duration_s": float(found[0].duration),
                           "factor": factor, "first_violation": violations[0].message()}
                task, traj, info = found
                violations = []
                break
    problems = [v.message() for v in violations]
    contacts = max(int(info.get("contacts", 0)), info["export_contacts"])
    if contacts:
        problems.append(f"the simulated arm touched an obstacle ({contacts} contacts)")
    if info["export_table_contacts"]:
        problems.append(f"the simulated robot was in the table top at {info['export_table_contacts']} samples")
    if info["export_ik_failures"]:
        problems.append(f"{info['export_ik_failures']} targets were out of the arm's reach in simulation")
    end_speed = float(np.abs(traj.velocities[-1]).max())
    if end_speed > RESTING_SPEED:
        problems.append(f"the motion ends moving ({end_speed:.3g} rad/s at t = {traj.times[-1]:.3f} s; "
                        "export it with its settling tail)")
    if problems and not force:
        raise ExportRefused(problems, violations)
    summary = {
        "task": task.name,
        "satisfied": bool(info["satisfied"]),
        "robustness": float(info["robustness"]),
        **{k: info[k] for k in ("solved", "grasped", "placed", "disturbed") if k in info},
        "tracking_error_max_m": float(info["export_tracking_error_max"]),
        "contacts": contacts,
        "table_contacts": int(info["export_table_contacts"]),
        "motion_end_s": (info["motion_samples"] - 1) * task.dt,
        "settle_s": info["settle_s"],
        "settle_max_distance_from_goal_m": info["settle_max_distance_from_goal_m"],
        "settle": "after motion_end_s the DMP's transformation system continues without its forcing term "
                  "(pibb_tl.export.settling_tail) until the arm rests at the goal",
        "phases_s": {k: [a * task.dt, (b - 1) * task.dt] for k, (a, b) in info["phases"].items()},
        "tcp_offset_m": info["tcp_offset_m"],
        "retimed": retimed,
        "limit_check": {"passed": not violations, "forced": bool(problems and force), "problems": problems,
                        "violations": [v.to_dict() for v in violations], "limits": limits.to_dict(),
                        "peak_abs": peaks(traj)},
    }
    replay: dict[str, float] = {}

    def replayed(written: ExportedTrajectory) -> dict[str, float]:
        # Replay the file as written (12 digits), not the arrays in memory.
        error = np.linalg.norm(replay_ee_positions(task, written.positions) - traj.ee_positions, axis=1).max()
        replay["error"] = float(error)
        return {"replay_error_max_m": replay["error"]}

    paths = write_export(traj, out_dir, {**summary, **(meta or {})}, read_back=replayed)
    info["retimed"] = retimed
    return ExportReport(traj, violations, problems, paths, info, replay["error"])
