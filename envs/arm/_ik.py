"""Inverse kinematics of an arm's end-effector site, batched over paths (SPEC section 8).

For every target point the 6-D error (position error in metres, orientation
error as a rotation vector in radians) between the target pose and the site
is driven to zero by damped least squares (:func:`pibb_tl.envs.arm.dls_step`)::

    dq = J^T (J J^T + damping^2 I)^-1 e

with the Jacobian and pose of :class:`pibb_tl.envs.arm.SiteChain`. The
orientation is held fixed. Joint limits are enforced by clipping after every
iteration. A target the solver cannot bring within ``unreachable_tol`` counts
as an IK failure and the best (closest) solution is used: nothing raises.
"""

from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np

from pibb_tl.envs.arm._kinematics import SiteChain, dls_step, rotation_error

__all__ = ["ArmIK", "IKPlan", "IK_STRIDE"]

#: Step 2 of :meth:`ArmIK.plan_batch` solves every IK_STRIDE-th point of a path in order.
IK_STRIDE = 8


class IKPlan(NamedTuple):
    """The inverse kinematics of one path (:meth:`ArmIK.plan_batch`)."""

    joint_positions: np.ndarray
    """(T, n) joint solutions (rad)."""
    errors: np.ndarray
    """(T,) remaining position error of each solution (m)."""
    limit_hits: int
    """solutions on a joint limit."""
    failures: int
    """points whose error stays above ``unreachable_tol``."""
    error_max: float
    """max of :attr:`errors` (m)."""


class ArmIK:
    """Damped-least-squares IK of a site held at a fixed orientation.

    Parameters
    ----------
    model : mujoco.MjModel
        The MuJoCo model.
    site_id : int
        The site that follows the targets.
    joint_ids : numpy.ndarray
        The arm's hinge joints (the columns of every joint array).
    orientation : numpy.ndarray
        (3, 3) rotation the site is held at.
    q_home : numpy.ndarray
        (n,) joint angles (rad) a path's first point is solved from.
    damping : float
        DLS damping ``lambda`` (m and rad).
    max_iters : int
        Iterations per point at most (``10 * max_iters`` from home).
    tol : float
        Convergence tolerance on the position (m) and rotation (rad) errors.
    unreachable_tol : float
        Remaining position error (m) above which a target counts as
        unreachable.
    max_step : float
        Largest joint step (rad, infinity norm) of one iteration.
    """

    def __init__(self, model: mujoco.MjModel, site_id: int, joint_ids: np.ndarray, *,
                 orientation: np.ndarray, q_home: np.ndarray, damping: float, max_iters: int,
                 tol: float, unreachable_tol: float, max_step: float) -> None:
        self.chain = SiteChain(model, site_id, joint_ids)
        self.n = len(joint_ids)
        limited = model.jnt_limited[joint_ids].astype(bool)
        rng = model.jnt_range[joint_ids]
        self.q_low = np.where(limited, rng[:, 0], -np.inf)
        self.q_high = np.where(limited, rng[:, 1], np.inf)
        self.orientation = np.array(orientation, dtype=float)
        self.q_home = np.array(q_home, dtype=float)
        self.damping = float(damping)
        self.max_iters = int(max_iters)
        self.tol = float(tol)
        self.unreachable_tol = float(unreachable_tol)
        self.max_step = float(max_step)
        self._q_warm: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the warm start (the next solve starts from the home pose)."""
        self._q_warm = None

    def _pose_error(self, targets: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """6-D errors (M, 6) ``[target - position; rotation vector]`` and Jacobians (M, 6, n) at ``q``."""
        pose = self.chain.pose(q, jacobian=True)
        e = np.empty((q.shape[0], 6))
        e[:, :3] = targets - pose.position
        e[:, 3:] = rotation_error(self.orientation, pose.rotation)
        return e, pose.jacobian

    def _solve(self, targets: np.ndarray, q0: np.ndarray, max_iters: int) -> tuple[np.ndarray, np.ndarray]:
        """Iterative DLS for a batch: targets (M, 3), start (M, n) -> (q (M, n), position errors (M,) m).

        Each row iterates until its position and rotation errors are both
        below ``tol`` or ``max_iters`` steps are spent, independently of the
        others (converged rows stop moving). A row that wandered away from a
        better point keeps the better one.
        """
        q = np.clip(np.array(q0, dtype=float), self.q_low, self.q_high)
        e, J = self._pose_error(targets, q)
        err = np.linalg.norm(e[:, :3], axis=1)
        active = (err > self.tol) | (np.abs(e[:, 3:]).max(axis=1) > self.tol)
        best_q, best_err = q.copy(), err.copy()
        for _ in range(max_iters):
            rows = np.flatnonzero(active)
            if rows.size == 0:
                break
            q[rows] = np.clip(q[rows] + dls_step(J[rows], e[rows], self.damping, self.max_step), self.q_low, self.q_high)
            e[rows], J[rows] = self._pose_error(targets[rows], q[rows])
            err[rows] = np.linalg.norm(e[rows, :3], axis=1)
            better = err < best_err
            best_err[better], best_q[better] = err[better], q[better]
            active[rows] = (err[rows] > self.tol) | (np.abs(e[rows, 3:]).max(axis=1) > self.tol)
        worse = err > best_err
        q[worse], err[worse] = best_q[worse], best_err[worse]
        return q, err

    def _solve_from_home(self, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_solve` of targets (M, 3) from the home pose, ``10 * max_iters`` steps at most.

        From the home pose alone, a target far round the base can send the
        clipped DLS the long way round the shoulder pan, into its limit, and
        report a reachable point unreachable (tests/test_ik_oracle.py found such
        targets). So where home does not converge, the solve is repeated from
        home turned about the base's vertical axis to face the target: the pan
        joint turned by the azimuth between the home end effector and the
        target, the last joint turned back by the same angle so that the tool
        keeps its heading. The better of the two solutions is kept.
        """
        M = targets.shape[0]
        q, err = self._solve(targets, np.tile(self.q_home, (M, 1)), 10 * self.max_iters)
        missed = np.flatnonzero(err > self.unreachable_tol)
        if missed.size:
            home = self.chain.pose(self.q_home[None]).position[0]
            turn = np.arctan2(targets[missed, 1], targets[missed, 0]) - np.arctan2(home[1], home[0])
            turn = (turn + np.pi) % (2.0 * np.pi) - np.pi
            seeds = np.tile(self.q_home, (missed.size, 1))
            # the pan turns the tool about the world z axis; the last joint's axis is the tool z,
            # pointing down when held at DOWN, so the same angle about it undoes the heading change
            seeds[:, 0] += turn
            seeds[:, -1] += turn if self.orientation[2, 2] < 0 else -turn
            q2, err2 = self._solve(targets[missed], seeds, 10 * self.max_iters)
            better = err2 < err[missed]
            q[missed[better]], err[missed[better]] = q2[better], err2[better]
        return q, err

    def solve_ik(self, target: np.ndarray, q_init: np.ndarray | None = None) -> tuple[np.ndarray, float, bool]:
        """Joint angles (rad) putting the site at ``target`` (3,) with the held orientation.

        Warm-started from the previous :meth:`solve_ik` solution (``q_init``
        overrides; after :meth:`reset` the home pose).  Returns ``(q (6,),
        remaining position error in m, converged)``; ``converged`` is False
        when the error stays above ``unreachable_tol``.  Never raises for
        unreachable targets.
        """
        target = np.asarray(target, dtype=float).reshape(1, 3)
        if q_init is not None:
            q0, iters = np.asarray(q_init, dtype=float).reshape(self.n), 10 * self.max_iters
        elif self._q_warm is not None:
            q0, iters = self._q_warm, self.max_iters
        else:
            q, err = self._solve_from_home(target)
            self._q_warm = q[0]
            return q[0], float(err[0]), bool(err[0] <= self.unreachable_tol)
        q, err = self._solve(target, q0[None], iters)
        self._q_warm = q[0]
        return q[0], float(err[0]), bool(err[0] <= self.unreachable_tol)

    def site_position(self, q: np.ndarray) -> np.ndarray:
        """Forward kinematics: the site position (3,) at arm joints ``q`` (other joints at ``qpos0``)."""
        return self.chain.pose(np.asarray(q, dtype=float).reshape(1, self.n)).position[0]

    def site_rotation(self, q: np.ndarray) -> np.ndarray:
        """Forward kinematics: the site rotation matrix (3, 3) at arm joints ``q``."""
        return self.chain.pose(np.asarray(q, dtype=float).reshape(1, self.n)).rotation[0]

    def plan(self, points: np.ndarray) -> IKPlan:
        """IK of one path ``points`` (T, 3) (m); see :meth:`plan_batch`."""
        return self.plan_batch(np.asarray(points, dtype=float)[None])[0]

    def plan_batch(self, paths: np.ndarray) -> list[IKPlan]:
        """IK of M paths of equal length at once, ``paths`` (M, T, 3) (m, world frame).

        The paths are solved side by side in numpy (:class:`SiteChain`,
        :func:`dls_step`), each exactly as it would be alone:

        1. the first point from the home pose (``10 * max_iters`` steps at most);
        2. every ``stride``-th point (``stride = IK_STRIDE``), in order, from the
           quadratic extrapolation of the previous three such solutions, which
           keeps the arm on one branch of its IK along a smooth path;
        3. the points in between from the straight line in joint space between
           their neighbours of step 2; then all of them together, iterated to
           ``tol`` (``max_iters`` steps at most).

        Every returned solution has met ``tol`` (position in m and rotation in
        rad), or is the best point found within the step budget.

        Returns
        -------
        list of IKPlan
            One per path: joint solutions (T, 6) rad, remaining position
            errors (T,) m, joint-limit hits, IK failures and the largest error.
        """
        P = np.asarray(paths, dtype=float)
        M, T = P.shape[:2]
        n = self.n
        Q = np.empty((M, T, n))
        errs = np.zeros((M, T))
        if T:
            coarse = np.unique(np.r_[np.arange(0, T, IK_STRIDE), T - 1])
            Q[:, 0], errs[:, 0] = self._solve_from_home(P[:, 0])
            for i in range(1, coarse.size):
                prev = Q[:, coarse[max(i - 3, 0) : i]]
                if prev.shape[1] == 3:
                    guess = 3.0 * prev[:, 2] - 3.0 * prev[:, 1] + prev[:, 0]
                elif prev.shape[1] == 2:
                    guess = 2.0 * prev[:, 1] - prev[:, 0]
                else:
                    guess = prev[:, 0]
                t = coarse[i]
                Q[:, t], errs[:, t] = self._solve(P[:, t], guess, self.max_iters)
            rest = np.setdiff1d(np.arange(T), coarse)
            if rest.size:
                hi = np.searchsorted(coarse, rest)
                t0, t1 = coarse[hi - 1], coarse[hi]
                w = ((rest - t0) / (t1 - t0))[None, :, None]
                guess = (1.0 - w) * Q[:, t0] + w * Q[:, t1]
                q, err = self._solve(P[:, rest].reshape(-1, 3), guess.reshape(-1, n), self.max_iters)
                Q[:, rest] = q.reshape(M, rest.size, n)
                errs[:, rest] = err.reshape(M, rest.size)
            self._q_warm = Q[-1, -1].copy()
        plans = []
        for Qi, ei in zip(Q, errs):
            hits = int(np.count_nonzero(np.any((Qi <= self.q_low) | (Qi >= self.q_high), axis=1)))
            plans.append(IKPlan(Qi, ei, hits, int(np.count_nonzero(ei > self.unreachable_tol)),
                                float(ei.max()) if T else 0.0))
        return plans
