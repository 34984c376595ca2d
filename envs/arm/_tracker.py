"""Damped-least-squares Cartesian tracker for the UR5e (SPEC section 8).

The tracker turns a planned end-effector path (one Cartesian point per control
step, metres, world frame) into motion of the simulated arm:

1. **Inverse kinematics** of the ``attachment_site`` by damped least squares
   (:class:`~pibb_tl.envs.arm.ArmIK`, ``envs/arm/_ik.py``; the physics state is
   never disturbed).  The orientation is held fixed (``orientation``, default:
   tool z axis pointing straight down, tool x axis along world x, i.e. the
   rotation ``diag(1, -1, -1)``, the UR5e's ``home`` keyframe orientation).
   The first point of a path is solved from the ``home`` keyframe.  A solution
   clipped to a joint limit (``model.jnt_range``) counts as a *joint-limit
   hit*; a target not reached within ``unreachable_tol`` counts as an *IK
   failure*, sets ``unreachable`` and the closest solution is used: nothing raises.

2. **Control** (at the task's control rate ``control_dt``; ``n_substeps =
   control_dt / model.opt.timestep`` physics steps in between): the servo
   targets of the whole path, with velocity, gravity and inertial feedforward
   (:class:`~pibb_tl.envs.arm.ArmServos`, ``envs/arm/_servo.py``), are computed
   from the plan before the first physics step, so the physics runs in a
   single :mod:`mujoco.rollout` call (no Python per physics step) and the
   servos' own PD law closes the loop.  Measured on a 10 cm circle at
   0.16 m/s (control_dt 0.01 s): median tracking error 0.28 mm.

**Initial configuration** (documented behaviour): :meth:`CartesianTracker.track`
solves the IK of the first point starting from the ``home`` keyframe (or the
model's ``qpos0`` when there is no such keyframe), puts the arm there *at rest*
(``qvel = 0``, controls holding it against gravity) and then runs the path.  A
run therefore never depends on the previous one.

The achieved path is the ``attachment_site`` position at every control step,
including the first, ``(T, 3)`` like the plan.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from typing import NamedTuple

import mujoco
import numpy as np

from pibb_tl.envs.arm._clearance import ArmObstacles, SelfClearance
from pibb_tl.envs.arm._analytic_ik import AnalyticIK
from pibb_tl.envs.arm._ik import IKPlan, ArmIK
from pibb_tl.envs.arm._kinematics import Kinematics
from pibb_tl.envs.arm._physics import EpisodePhysics
from pibb_tl.envs.arm._servo import ARM_ACTUATORS, ArmServos

__all__ = [
    "ARM_JOINTS",
    "CartesianTracker",
    "TrackingResult",
]

#: The UR5e's arm joints, base to wrist (the columns of every joint array here).
ARM_JOINTS: tuple[str, ...] = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                               "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")

#: Distances between two links of the robot are measured up to this (m): a self
#: contact counts, a near miss does not (:class:`~pibb_tl.envs.arm.SelfClearance`).
SELF_CONTACT_CUTOFF = 1e-4

#: Tool pointing down: tool x = world x, tool y = -world y, tool z = -world z.
DOWN = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])


class TrackingResult(NamedTuple):
    """What one :meth:`CartesianTracker.track` call did (lengths in metres, angles in radians).

    Attributes
    ----------
    ee_positions : numpy.ndarray, shape (T, 3)
        Achieved ``attachment_site`` positions, one per control step.
    planned : numpy.ndarray, shape (T, 3)
        The target points that were tracked.
    joint_targets : numpy.ndarray, shape (T, 6)
        IK solutions, :data:`ARM_JOINTS` order.
    joint_positions : numpy.ndarray, shape (T, 6)
        Achieved joint positions at the control steps.
    tracking_errors : numpy.ndarray, shape (T,)
        ``|achieved - planned|`` per control step.
    tracking_error_max, tracking_error_mean : float
        Max and mean of ``tracking_errors``.
    ik_error_max : float
        Largest remaining IK position error over the path.
    joint_limit_hits : int
        Control steps whose IK solution had to be clipped to a joint limit.
    ik_failures : int
        Control steps whose target the IK could not reach (``unreachable_tol``).
    contacts : int
        Arm-obstacle contacts summed over the control steps (geoms ``obstacle/*``).
    clearances : dict of str to numpy.ndarray, shape (T,)
        Per obstacle, the signed distance from the arm's collision geometry
        (every moving link) to the obstacle at each control step, negative
        when they overlap (``mj_geomDistance``), capped at ``clearance_cutoff``.
    unreachable : bool
        True when any target was out of reach (``ik_failures > 0``).
    qpos : numpy.ndarray, shape (T, nq), optional
        The whole model's ``qpos`` at the control steps (free bodies, gripper, arm).
    table_clearance : numpy.ndarray, shape (T,), optional
        The signed distance (m) from the robot's collision geometry (every
        link and the gripper, the finger pads excepted) to the table top at
        each control step, capped at ``table_cutoff``.
    pads_table_clearance : numpy.ndarray, shape (T,), optional
        The same for the gripper's finger pads (None without a gripper):
        they touch the table on purpose when a grasp reaches down, so the
        environment decides when it counts.
    geom_centres : numpy.ndarray, shape (T, ngeom, 3), optional
        Every geom's centre at the control steps (m), for further clearances.
    self_clearance : numpy.ndarray, shape (T,), optional
        The smallest distance (m) between two links of the robot that may
        touch (:class:`~pibb_tl.envs.arm.SelfClearance`), ``inf``
        beyond :data:`SELF_CONTACT_CUTOFF`: only a touch binds.
    body_frames : tuple of numpy.ndarray, optional
        Every body's frame at the control steps, (T, nbody, 3) and
        (T, nbody, 3, 3) (:meth:`Kinematics.bodies <pibb_tl.envs.arm.Kinematics.bodies>`).
    """

    ee_positions: np.ndarray
    planned: np.ndarray
    joint_targets: np.ndarray
    joint_positions: np.ndarray
    tracking_errors: np.ndarray
    tracking_error_max: float
    tracking_error_mean: float
    ik_error_max: float
    joint_limit_hits: int
    ik_failures: int
    contacts: int
    clearances: dict[str, np.ndarray]
    unreachable: bool
    qpos: np.ndarray | None = None
    table_clearance: np.ndarray | None = None
    pads_table_clearance: np.ndarray | None = None
    geom_centres: np.ndarray | None = None
    body_frames: tuple[np.ndarray, np.ndarray] | None = None
    self_clearance: np.ndarray | None = None


class CartesianTracker:
    """Track Cartesian end-effector paths with the UR5e's position servos.

    Parameters
    ----------
    model : mujoco.MjModel
        Must contain ``joints``, their position actuators ``actuators`` and
        the site ``site``.
    data : mujoco.MjData
        The physics data that :meth:`track` steps.
    site : str
        The end-effector site whose position follows the targets.
    control_dt : float
        Seconds between two target points (the task's ``dt``); a multiple of
        ``model.opt.timestep``.
    damping : float
        DLS damping ``lambda`` (the matrix is ``J J^T + lambda^2 I``).
    max_iters : int
        IK iterations per target point at most (the first point of a path,
        solved from the home pose, gets ``10 * max_iters``).
    tol : float
        IK convergence tolerance on the position error (m); the rotation
        error tolerance is ``tol`` rad as well.
    unreachable_tol : float
        Remaining IK position error (m) above which a target counts as
        unreachable.
    max_step : float
        Largest joint step (rad, infinity norm) of one IK iteration.
    orientation : numpy.ndarray, shape (3, 3), optional
        Rotation matrix the site is held at (default :data:`DOWN`, tool z
        axis pointing down).
    home_key : str
        The keyframe the first IK of a path starts from.
    joints, actuators : sequence of str
        The arm's hinge joints and their position servos (default
        :data:`ARM_JOINTS`, :data:`ARM_ACTUATORS`).
    feedforward : bool
        Add velocity, gravity and inertial feedforward to the servo targets
        (False: plain position targets, for comparison only).
    clearance_cutoff : float
        Distances (m) between the arm and an obstacle are measured exactly up
        to this value and reported as this value beyond it
        (``mj_geomDistance``'s ``distmax``; see :attr:`TrackingResult.clearances`).
    table_cutoff : float, optional
        The same for the distance from the table top (default
        ``clearance_cutoff``; :attr:`TrackingResult.table_clearance`).
    ik : {"analytic", "dls"}
        How whole paths are planned: ``"analytic"`` (default), the UR arms'
        closed form (:class:`~pibb_tl.envs.arm.AnalyticIK`, an order of
        magnitude faster, exact to 1e-15 m) where the model's arm is a UR DH
        chain, else the damped least squares; ``"dls"``: always the damped
        least squares (:class:`~pibb_tl.envs.arm.ArmIK`). Single points
        (:meth:`solve_ik`) always use the damped least squares.

    Raises
    ------
    ValueError
        A site, joint or actuator the model lacks, a joint that is no hinge,
        an actuator that is no position servo, a ``control_dt`` that is no
        multiple of the timestep, or an ``orientation`` that is not (3, 3).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        *,
        site: str = "attachment_site",
        control_dt: float = 0.01,
        damping: float = 1e-3,
        max_iters: int = 20,
        tol: float = 1e-6,
        unreachable_tol: float = 1e-3,
        max_step: float = 0.3,
        orientation: np.ndarray | None = None,
        home_key: str = "home",
        joints: Sequence[str] = ARM_JOINTS,
        actuators: Sequence[str] = ARM_ACTUATORS,
        feedforward: bool = True,
        clearance_cutoff: float = 0.1,
        table_cutoff: float | None = None,
        ik: str = "analytic",
    ) -> None:
        self.model = model
        self.data = data
        self.site = site
        self.site_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site)
        if self.site_id < 0:
            raise ValueError(f"the model has no site {site!r}")
        jids = []
        for name in joints:
            j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if j < 0:
                raise ValueError(f"the model has no joint {name!r}")
            if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
                raise ValueError(f"joint {name!r} is not a hinge joint")
            jids.append(j)
        self.joint_ids = np.array(jids)
        self.qadr = model.jnt_qposadr[self.joint_ids].copy()
        self.vadr = model.jnt_dofadr[self.joint_ids].copy()
        self.n = len(jids)
        self.servos = sv = ArmServos(model, self.qadr, self.vadr, control_dt, actuators, feedforward)
        self.actuator_ids, self.kp, self.kv, self.n_substeps = sv.actuator_ids, sv.kp, sv.kv, sv.n_substeps
        self.control_dt = sv.control_dt

        R = DOWN if orientation is None else np.asarray(orientation, dtype=float)
        if R.shape != (3, 3):
            raise ValueError("orientation must be a (3, 3) rotation matrix")
        self.orientation = R.copy()

        key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, home_key)
        self.q_home = (model.key_qpos[key, self.qadr] if key >= 0 else model.qpos0[self.qadr]).copy()

        self.ik = ArmIK(model, self.site_id, self.joint_ids, orientation=self.orientation, q_home=self.q_home,
                        damping=damping, max_iters=max_iters, tol=tol, unreachable_tol=unreachable_tol,
                        max_step=max_step)
        self.q_low, self.q_high = self.ik.q_low, self.ik.q_high
        # whole paths: the closed form where the arm is a UR DH chain (the UR5e), the DLS elsewhere
        self.analytic: AnalyticIK | None = None
        if ik not in ("analytic", "dls"):
            raise ValueError(f"ik must be 'analytic' or 'dls', got {ik!r}")
        if ik == "analytic":
            try:
                self.analytic = AnalyticIK(model, self.site_id, self.joint_ids, orientation=self.orientation,
                                           q_home=self.q_home)
            except ValueError:
                self.analytic = None
        self.obstacles = ArmObstacles(model, clearance_cutoff)
        self.clearance_cutoff = self.obstacles.cutoff
        self.robot_geoms = _robot_geoms(model)
        self.table_cutoff = self.clearance_cutoff if table_cutoff is None else float(table_cutoff)
        self.table, self.pads_table = _table_clearances(model, self.robot_geoms, self.table_cutoff)
        # Only a touch counts: some links sit a constant 1-2 cm apart by construction
        # (the UR5e's wrist 1 and wrist 3), which must not cap every task's robustness.
        self.self_clearance = SelfClearance(model, self.robot_geoms, SELF_CONTACT_CUTOFF)
        #: The geoms whose centres :meth:`measure` computes: those a clearance reads, and the robot's.
        self.measured_geoms = np.union1d(
            np.flatnonzero(self.robot_geoms),
            np.concatenate([a.geoms for a in (self.obstacles, self.table, self.pads_table) if a is not None]))
        # the whole model's kinematics, for reading the executed poses back
        self.kinematics = Kinematics(model)
        self.physics = EpisodePhysics(model)

    @property
    def feedforward(self) -> bool:
        """Whether the servo targets carry the feedforward (set at construction)."""
        return self.servos.feedforward

    # ------------------------------------------------------------------ IK
    def reset(self) -> None:
        """Forget the warm start (the next solve starts from the home pose)."""
        self.ik.reset()

    def solve_ik(self, target: np.ndarray, q_init: np.ndarray | None = None) -> tuple[np.ndarray, float, bool]:
        """:meth:`ArmIK.solve_ik <pibb_tl.envs.arm.ArmIK.solve_ik>`: joints (rad) putting the site at ``target`` (3,)."""
        return self.ik.solve_ik(target, q_init)

    def site_position(self, q: np.ndarray) -> np.ndarray:
        """Forward kinematics: the site position (3,) (m) at arm joints ``q`` (rad)."""
        return self.ik.site_position(q)

    def site_rotation(self, q: np.ndarray) -> np.ndarray:
        """Forward kinematics: the site rotation matrix (3, 3) at arm joints ``q`` (rad)."""
        return self.ik.site_rotation(q)

    def plan(self, points: np.ndarray) -> IKPlan:
        """IK of one path ``points`` (T, 3) (m); see :meth:`plan_batch`."""
        return self.plan_batch(np.asarray(points, dtype=float)[None])[0]

    def plan_batch(self, paths: np.ndarray) -> list[IKPlan]:
        """IK of M paths (M, T, 3) (m) side by side: the closed form (:meth:`AnalyticIK.plan_batch
        <pibb_tl.envs.arm.AnalyticIK.plan_batch>`) or the DLS (:meth:`ArmIK.plan_batch
        <pibb_tl.envs.arm.ArmIK.plan_batch>`), see ``ik``."""
        return (self.analytic or self.ik).plan_batch(paths)

    # ------------------------------------------------------------ tracking
    def controls(self, Q: np.ndarray) -> np.ndarray:
        """Servo targets of the arm actuators at every physics step, ((T-1) n, 6), for joint references ``Q`` (T, 6).

        See :meth:`ArmServos.controls <pibb_tl.envs.arm.ArmServos.controls>`.
        """
        return self.servos.controls(Q)

    @staticmethod
    def _check_points(points: np.ndarray) -> np.ndarray:
        P = np.asarray(points, dtype=float)
        if P.ndim != 2 or P.shape[1] != 3 or P.shape[0] < 1:
            raise ValueError(f"points must have shape (T, 3), got {P.shape}")
        if not np.all(np.isfinite(P)):
            raise ValueError("points contain NaN or inf")
        return P

    def _plan_all(self, paths: Sequence[np.ndarray]) -> list[tuple[np.ndarray, IKPlan]]:
        """Checked paths with their IK, the paths of each length planned in one batch."""
        checked = [self._check_points(p) for p in paths]
        plans: list = [None] * len(checked)
        for T in {p.shape[0] for p in checked}:
            group = [i for i, p in enumerate(checked) if p.shape[0] == T]
            for i, plan in zip(group, self.plan_batch(np.stack([checked[i] for i in group]))):
                plans[i] = plan
        return list(zip(checked, plans))

    def _prepare(self, P: np.ndarray, plan: IKPlan, extra_controls: Mapping[str, np.ndarray] | None = None) -> tuple:
        """One planned path: ``(P, Q, plan figures, state0 (nstate,), controls (N, nu))``.

        ``extra_controls``: actuator name -> (T,) commands of an actuator
        other than the arm's, value ``t`` held from control step ``t - 1`` to
        ``t`` (value 0 is the initial ``ctrl``). Leaves :attr:`data` at the
        episode's initial state.
        """
        m, d = self.model, self.data
        Q, hits, failures, ik_max = plan.joint_positions, plan.limit_hits, plan.failures, plan.error_max
        U = self.controls(Q)
        # initial state: at rest at the first IK solution, the servos holding it
        mujoco.mj_resetData(m, d)
        d.qpos[self.qadr] = Q[0]
        mujoco.mj_forward(m, d)
        act = self.actuator_ids
        d.ctrl[act] = self.servos.holding(Q[0], d.qfrc_bias)
        state0 = self.physics.get_state(d)
        C = np.empty((U.shape[0], m.nu))
        C[:] = d.ctrl
        C[:, act] = U
        for name, values in (extra_controls or {}).items():
            a = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
            values = np.asarray(values, dtype=float)
            if a < 0 or values.shape != (P.shape[0],):
                raise ValueError(f"extra_controls[{name!r}]: needs an actuator of the model and {P.shape[0]} values")
            C[:, a] = np.repeat(values[1:], self.n_substeps)
            d.ctrl[a] = values[0]
        return P, Q, (hits, failures, ik_max), state0, C

    def _finish(self, P: np.ndarray, Q: np.ndarray, figures: tuple, state0: np.ndarray,
                states: np.ndarray) -> tuple[TrackingResult, np.ndarray]:
        """Evaluate the recorded states of one episode: (result, states of the control steps (T, nstate))."""
        S = self.physics.every(state0, states, self.n_substeps)
        return self.measure(P, Q, figures, self.physics.qpos(S)), S

    def measure(self, P: np.ndarray, Q: np.ndarray, figures: tuple, qpos: np.ndarray,
                frames: tuple[np.ndarray, np.ndarray] | None = None) -> TrackingResult:
        """The result of executed poses ``qpos`` (T, nq) of a path ``P`` (T, 3) planned as ``Q`` (T, 6).

        ``figures`` are the plan's ``(limit_hits, failures, error_max)``.
        The physics reads ``qpos`` off its recorded states, the kinematic
        fidelity builds it from the plan (:meth:`planned_qpos`); either way
        the end-effector path, the contacts and the clearances are measured
        here, in one way. ``frames``: the body frames of ``qpos``
        (:meth:`Kinematics.bodies <pibb_tl.envs.arm.Kinematics.bodies>`),
        if already computed.
        """
        return self.measure_stacked([(P, Q, figures)], qpos, frames)[0][0]

    def measure_stacked(self, episodes: Sequence[tuple[np.ndarray, np.ndarray, tuple]], qpos: np.ndarray,
                        frames: tuple[np.ndarray, np.ndarray] | None = None
                        ) -> tuple[list[TrackingResult], np.ndarray]:
        """:meth:`measure` of several episodes at once, their poses stacked one after the other.

        ``episodes``: per episode its ``(P, Q, figures)`` as :meth:`measure`
        takes them, the ``T_i`` rows of ``P`` adding up to the rows of
        ``qpos`` (sum T_i, nq). Every measurement is row by row, so each
        result is bit-identical to :meth:`measure` of its episode alone; the
        numpy and Python overhead is paid once for the whole batch. Returns
        the results and the stacked geom centres (sum T_i, ngeom, 3).
        """
        frames = self.kinematics.bodies(qpos) if frames is None else frames
        ee = self.kinematics.site_positions(None, [self.site_id], frames=frames)[:, 0]
        G = self.kinematics.geom_positions(frames=frames, geoms=self.measured_geoms)
        clearances, contacts = self.obstacles.measure(qpos, G)
        table = self.table.clearances(qpos, G)["table"] if self.table is not None else None
        pads = self.pads_table.clearances(qpos, G)["table"] if self.pads_table is not None else None
        itself = self.self_clearance.clearance(qpos, G)
        out, start = [], 0
        for P, Q, (hits, failures, ik_max) in episodes:
            rows = slice(start, start + P.shape[0])
            start = rows.stop
            errors = np.linalg.norm(ee[rows] - P, axis=1)
            out.append(TrackingResult(
                ee_positions=ee[rows], planned=P.copy(), joint_targets=Q, joint_positions=qpos[rows, self.qadr],
                tracking_errors=errors, tracking_error_max=float(errors.max()), tracking_error_mean=float(errors.mean()),
                ik_error_max=ik_max, joint_limit_hits=int(hits), ik_failures=failures,
                contacts=int(contacts[rows].sum()), unreachable=failures > 0,
                clearances={name: c[rows] for name, c in clearances.items()}, qpos=qpos[rows],
                table_clearance=None if table is None else table[rows],
                pads_table_clearance=None if pads is None else pads[rows], geom_centres=G[rows],
                body_frames=(frames[0][rows], frames[1][rows]), self_clearance=itself[rows]))
        return out, G

    def planned_qpos(self, Q: np.ndarray) -> np.ndarray:
        """The whole model's ``qpos`` (T, nq) with the arm at the planned joints ``Q`` (T, 6).

        Everything else stays where an episode starts it (``model.qpos0``:
        the gripper open, the bottles standing): the kinematic fidelity's
        executed poses, before the environment moves a carried bottle.
        """
        qpos = np.tile(self.model.qpos0, (Q.shape[0], 1))
        qpos[:, self.qadr] = Q
        return qpos

    def track_kinematic_batch(self, paths: Sequence[np.ndarray],
                              adjust: Sequence[Callable[[np.ndarray, tuple], None] | None] | None = None
                              ) -> list[TrackingResult]:
        """The kinematic fidelity of :meth:`track_batch`: the executed motion is the IK plan.

        No physics step runs: each path is planned (the same IK as
        :meth:`track`), the arm is taken to be at the planned joints at every
        control step (:meth:`planned_qpos`; the tracking error is the IK's
        own), and the end-effector path, the obstacle contacts and the
        clearances are measured there exactly as for the physics
        (:meth:`measure`). ``adjust``: per path, a function
        ``adjust(qpos, frames)`` that edits the poses (T, nq) and their body
        frames in place before they are measured (a carried bottle).
        :attr:`data` is not touched.
        """
        return self.track_kinematic_stacked(paths, adjust)[0]

    def track_kinematic_stacked(self, paths: Sequence[np.ndarray],
                                adjust: Sequence[Callable[[np.ndarray, tuple], None] | None] | None = None
                                ) -> tuple[list[TrackingResult], np.ndarray, np.ndarray]:
        """:meth:`track_kinematic_batch`, with every episode's poses (sum T_i, nq) and geom centres (sum T_i, ngeom, 3).

        Stacked one episode after the other, as :meth:`measure_stacked`
        measured them: for further measurements of the whole batch at once.
        """
        adjust = [None] * len(paths) if adjust is None else list(adjust)
        planned = self._plan_all(paths)
        if not planned:
            return [], np.empty((0, self.model.nq)), np.empty((0, self.model.ngeom, 3))
        # every episode's poses stacked: one forward kinematics and one measurement for the batch
        qpos = np.concatenate([self.planned_qpos(plan.joint_positions) for _, plan in planned])
        frames = self.kinematics.bodies(qpos)
        episodes, start = [], 0
        for (P, plan), fix in zip(planned, adjust):
            rows = slice(start, start + P.shape[0])
            start = rows.stop
            if fix is not None:
                fix(qpos[rows], (frames[0][rows], frames[1][rows]))
            episodes.append((P, plan.joint_positions, (plan.limit_hits, plan.failures, plan.error_max)))
        results, G = self.measure_stacked(episodes, qpos, frames)
        return results, qpos, G

    def clearances(self, joint_positions: np.ndarray) -> dict[str, np.ndarray]:
        """Per obstacle, the arm's signed distance (m) to it at arm poses ``joint_positions`` (T, 6).

        The same measurement the episodes report (:attr:`TrackingResult.clearances`):
        the smallest ``mj_geomDistance`` between a moving collision geom and
        the obstacle's geoms, negative when they overlap, capped at
        :attr:`clearance_cutoff`. Other joints stay at ``model.qpos0``.
        """
        Q = np.atleast_2d(np.asarray(joint_positions, dtype=float))
        m = self.model
        qpos = np.tile(m.qpos0, (Q.shape[0], 1))
        qpos[:, self.qadr] = Q
        return self.obstacles.clearances(qpos, self.kinematics.geom_positions(qpos))

    def track(
        self,
        points: np.ndarray,
        callback: Callable[[int, mujoco.MjData], None] | None = None,
        extra_controls: Mapping[str, np.ndarray] | None = None,
    ) -> TrackingResult:
        """Run the arm along ``points``, one per control step.

        The physics ``data`` is reset (arm at rest at the IK of ``points[0]``,
        other state from ``model.qpos0``), then advanced ``T - 1`` control
        steps: the servo targets of every physics step (:meth:`controls`) are
        computed up front and the physics runs in one :mod:`mujoco.rollout`
        call; afterwards ``data`` holds the final state.  The achieved site
        positions and the arm-obstacle contacts are evaluated at the recorded
        state of every control step.

        Parameters
        ----------
        points : numpy.ndarray, shape (T, 3)
            Target site positions (m, world frame).
        callback : callable, optional
            ``callback(t, data)``, called for every control step ``t = 0..T-1``
            with ``data`` set to the state of that step (for rendering), after
            the physics has run.
        extra_controls : mapping of str to numpy.ndarray, shape (T,), optional
            Commands of actuators other than the arm's (e.g. a gripper's), by
            actuator name; see :meth:`_prepare`.

        Returns
        -------
        TrackingResult

        Raises
        ------
        ValueError
            Only for a malformed ``points`` array or ``extra_controls``; an
            unreachable target is reported in the result.
        """
        P, Q, figures, state0, C = self._prepare(*self._plan_all([points])[0], extra_controls)
        states = self.physics.simulate([state0], [C], 1)[0]
        result, S = self._finish(P, Q, figures, state0, states)
        physics, d = self.physics, self.data
        physics.set_state(d, states[-1] if states.shape[0] else state0, C[-1] if C.shape[0] else None)
        if callback is not None:
            final = physics.get_state(d)
            for t in range(P.shape[0]):
                physics.set_state(d, S[t])
                callback(t, d)
            physics.set_state(d, final)
        return result

    def track_batch(self, paths: Sequence[np.ndarray], nthread: int | None = None,
                    extra_controls: Sequence[Mapping[str, np.ndarray] | None] | None = None) -> list[TrackingResult]:
        """:meth:`track` for several paths, the physics of all in one multi-threaded rollout.

        The paths are planned together, then simulated on ``nthread``
        threads (:class:`~pibb_tl.envs.arm.EpisodePhysics`). Each result
        is bit-identical to the one :meth:`track` gives for the same path,
        whatever else the batch holds; afterwards :attr:`data` holds the
        final state of the last path.

        Parameters
        ----------
        paths : sequence of numpy.ndarray, shape (T_i, 3)
            Target paths (m), of any lengths.
        nthread : int, optional
            Rollout threads (default: the machine's CPUs).
        extra_controls : sequence of mapping or None, optional
            Per path, as the ``extra_controls`` of :meth:`track`.

        Returns
        -------
        list of TrackingResult
        """
        if not paths:
            return []
        extra = [None] * len(paths) if extra_controls is None else list(extra_controls)
        prepared = [self._prepare(P, plan, x) for (P, plan), x in zip(self._plan_all(paths), extra)]
        threads = (os.cpu_count() or 1) if nthread is None else nthread
        states = self.physics.simulate([p[3] for p in prepared], [p[4] for p in prepared], threads)
        out = [self._finish(P, Q, fig, s0, st)[0] for (P, Q, fig, s0, _), st in zip(prepared, states)]
        last, (*_, state0, C) = states[-1], prepared[-1]
        self.physics.set_state(self.data, last[-1] if last.shape[0] else state0, C[-1] if C.shape[0] else None)
        return out


def _robot_geoms(model: mujoco.MjModel) -> np.ndarray:
    """(ngeom,) bool: the collision geoms of the arm's moving links and of what it carries on its flange.

    The arm's kinematic tree below its (welded) ``base`` body; the free bottles are not part of it.
    """
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "base")
    body = model.geom_bodyid
    collides = (model.geom_contype | model.geom_conaffinity) != 0
    if base < 0:
        return (model.body_weldid[body] != 0) & collides
    return (model.body_rootid[body] == model.body_rootid[base]) & (model.body_weldid[body] != 0) & collides


def _table_clearances(model: mujoco.MjModel, robot: np.ndarray,
                      cutoff: float) -> tuple[ArmObstacles | None, ArmObstacles | None]:
    """The robot's clearance from the table top: (every robot geom but the pads, the pads), or None.

    The pads are the robot's geoms that may touch the bottles (``contype == 2``,
    :mod:`pibb_tl.envs.grasp`).
    """
    table = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "table_top")
    if table < 0:
        return None, None
    pads = robot & (model.geom_contype == 2)
    groups = {"table": [table]}
    return (ArmObstacles(model, cutoff, groups=groups, moving=robot & ~pads),
            ArmObstacles(model, cutoff, groups=groups, moving=pads) if pads.any() else None)
