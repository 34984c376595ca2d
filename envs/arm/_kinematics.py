"""Batched forward kinematics, site Jacobians and the damped-least-squares step, in numpy.

MuJoCo's :func:`mujoco.mj_kinematics` poses one configuration per call. The
tracker needs the pose of thousands: every control step of every sample of a
PI^BB update, for the inverse kinematics and for reading the executed path
back. Calling MuJoCo once per configuration costs a few microseconds of
Python overhead each time; this module evaluates the same kinematic tree for
a whole batch of configurations with a handful of numpy operations per body.

The equations are MuJoCo's (``engine_core_smooth.c``, ``mj_kinematics``): a
body's frame is its parent's frame composed with the constant offset
``(body_pos, body_quat)``, then turned by each of its joints about the joint's
anchor ``jnt_pos``::

    R_b = R_parent C_b,  x_b = x_parent + R_parent p_b
    hinge:  a = x_b + R_b j_pos;  R_b <- R_b Rot(axis, q - qpos0);  x_b = a - R_b j_pos
    slide:  x_b <- x_b + R_b axis (q - qpos0)
    ball / free: the joint's quaternion (and, for free, position) in qpos

and a site or geom sits at a constant offset in its body's frame. The results
agree with MuJoCo's to rounding (tests/test_kinematics.py checks 1e-12 on
random configurations of the UR5e scene).

:class:`SiteChain` is the IK's hot path: only the bodies from the world to one
site, with the site's position, orientation and 6 x n Jacobian
(``mj_jacSite``'s ``[jacp; jacr]`` restricted to the chain's hinge joints).
:func:`dls_step` is the damped-least-squares step on a batch of Jacobians.

References
----------
E. Todorov, T. Erez, Y. Tassa, "MuJoCo: A physics engine for model-based
control", IROS 2012; the MuJoCo documentation, "Computation".
S. R. Buss, "Introduction to inverse kinematics with Jacobian transpose,
pseudoinverse and damped least squares methods", 2004 (the DLS step).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import mujoco
import numpy as np

__all__ = ["Kinematics", "SiteChain", "SitePose", "dls_step", "mat_to_quat", "quat_to_mat", "rotation_error"]

_FREE, _BALL, _SLIDE, _HINGE = (int(mujoco.mjtJoint.mjJNT_FREE), int(mujoco.mjtJoint.mjJNT_BALL),
                                int(mujoco.mjtJoint.mjJNT_SLIDE), int(mujoco.mjtJoint.mjJNT_HINGE))

ERR_NOT_CHAIN = (
    "the site {site!r} must hang from the world through hinge joints of {joints} only; "
    "joint {joint!r} on body {body!r} is not one of them"
)


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4) ``(w, x, y, z)``."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def mat_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) ``(w, x, y, z)``, ``w >= 0``, of rotation matrices (..., 3, 3)."""
    R = np.asarray(R, dtype=float)
    d0, d1, d2 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    q = 0.5 * np.sqrt(np.maximum(0.0, np.stack([1 + d0 + d1 + d2, 1 + d0 - d1 - d2, 1 - d0 + d1 - d2,
                                                   1 - d0 - d1 + d2], -1)))
    q[..., 1] = np.copysign(q[..., 1], R[..., 2, 1] - R[..., 1, 2])
    q[..., 2] = np.copysign(q[..., 2], R[..., 0, 2] - R[..., 2, 0])
    q[..., 3] = np.copysign(q[..., 3], R[..., 1, 0] - R[..., 0, 1])
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def _skew(axis: np.ndarray) -> np.ndarray:
    """(..., 3, 3) cross-product matrices of (..., 3) vectors."""
    x, y, z = np.moveaxis(np.asarray(axis, dtype=float), -1, 0)
    o = np.zeros_like(x)
    return np.stack([np.stack([o, -z, y], -1), np.stack([z, o, -x], -1), np.stack([-y, x, o], -1)], -2)


def _times(R: np.ndarray, C: np.ndarray) -> np.ndarray:
    """``R @ C`` for a stack R (B, 3, 3) and one matrix C (3, 3) (or vector (3,)), as one BLAS product.

    numpy's stacked ``matmul`` loops over tiny matrices; the reshape makes it one (3B, 3) product.
    """
    B = R.shape[0]
    out = np.ascontiguousarray(R).reshape(3 * B, 3) @ C
    return out.reshape((B, 3, 3) if C.ndim == 2 else (B, 3))


def _turn(R: np.ndarray, K: np.ndarray, K2: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """``R Rot(axis, angle)`` for frames R (B, 3, 3), by Rodrigues: ``R + sin(a) R K + (1 - cos(a)) R K^2``.

    ``K`` is the axis' cross-product matrix and ``K2 = K @ K`` (constants), so the
    stacked product is two BLAS products instead of a stacked matmul.
    """
    s = np.sin(angle)[:, None, None]
    c = np.cos(angle)[:, None, None]
    return R + s * _times(R, K) + (1.0 - c) * _times(R, K2)


def rotation_error(R_des: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Rotation vectors (..., 3) (rad) taking orientations ``R`` (..., 3, 3) to ``R_des``.

    The axis-angle vector of ``R_des R^T`` in the world frame, angle in
    ``[0, pi]``: the same quantity as MuJoCo's ``mju_quat2Vel`` of the quaternion
    error ``q_des q^-1`` that ``dm_control``'s IK and the tracker drive to zero.
    """
    E = R_des @ np.swapaxes(R, -1, -2)
    v = 0.5 * np.stack([E[..., 2, 1] - E[..., 1, 2], E[..., 0, 2] - E[..., 2, 0], E[..., 1, 0] - E[..., 0, 1]], -1)
    s = np.linalg.norm(v, axis=-1)
    c = 0.5 * (E[..., 0, 0] + E[..., 1, 1] + E[..., 2, 2] - 1.0)
    angle = np.arctan2(s, c)
    # angle / sin(angle), -> 1 as the angle -> 0 (the tracker's errors are tiny)
    scale = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 1.0)
    return v * scale[..., None]


def dls_step(J: np.ndarray, e: np.ndarray, damping: float, max_step: float) -> np.ndarray:
    r"""Damped-least-squares joint steps for a batch of Jacobians.

    .. math:: \Delta q = J^T (J J^T + \lambda^2 I)^{-1} e

    scaled down, where needed, so that ``max |dq_i| <= max_step``.

    Parameters
    ----------
    J : numpy.ndarray, shape (M, 6, n)
        Jacobians ``[jacp; jacr]`` (m/rad and rad/rad).
    e : numpy.ndarray, shape (M, 6)
        Errors ``[position (m); rotation vector (rad)]``.
    damping : float
        ``lambda`` (same units as the error).
    max_step : float
        Largest joint step (rad) of one iteration.

    Returns
    -------
    numpy.ndarray, shape (M, n)
    """
    H = J @ np.swapaxes(J, -1, -2)
    H += (damping * damping) * np.eye(H.shape[-1])
    x = np.linalg.solve(H, e[..., None])
    dq = (np.swapaxes(J, -1, -2) @ x)[..., 0]
    amax = np.abs(dq).max(axis=-1, keepdims=True)
    return dq * np.where(amax > max_step, max_step / np.maximum(amax, 1e-300), 1.0)


class Kinematics:
    """Forward kinematics of a whole model, batched over configurations.

    Parameters
    ----------
    model : mujoco.MjModel
        Any model; hinge, slide, ball and free joints are supported. Mocap
        bodies sit at their model pose (``body_pos``/``body_quat``).
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.parent = model.body_parentid.copy()
        self.offset_pos = model.body_pos.copy()
        self.offset_mat = quat_to_mat(model.body_quat)
        self.joints = [
            list(range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b]))
            for b in range(model.nbody)
        ]
        self.geom_body = model.geom_bodyid.copy()
        self.geom_pos = model.geom_pos.copy()
        self.site_body = model.site_bodyid.copy()
        self.site_pos = model.site_pos.copy()
        self.site_mat = quat_to_mat(model.site_quat)
        self._K = _skew(model.jnt_axis)
        self._K2 = self._K @ self._K

    def bodies(self, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Body frames at configurations ``qpos`` (B, nq).

        Returns
        -------
        xpos : numpy.ndarray, shape (B, nbody, 3)
            Frame origins (m), world frame (MuJoCo's ``data.xpos``).
        xmat : numpy.ndarray, shape (B, nbody, 3, 3)
            Frame orientations (MuJoCo's ``data.xmat``).
        """
        m = self.model
        qpos = np.atleast_2d(np.asarray(qpos, dtype=float))
        B = qpos.shape[0]
        # the joints at qpos0 in every row (a gripper in the kinematic fidelity) do not turn or slide
        still = np.all(qpos == m.qpos0, axis=0)
        # each body's frames contiguous while the tree is walked (a child's products read them
        # without a copy), stacked once at the end
        xs = [np.zeros((B, 3))]
        Rs = [np.broadcast_to(np.eye(3), (B, 3, 3))]
        for b in range(1, m.nbody):
            p = self.parent[b]
            R = _times(Rs[p], self.offset_mat[b])
            x = xs[p] + _times(Rs[p], self.offset_pos[b])
            for j in self.joints[b]:
                kind, adr = int(m.jnt_type[j]), int(m.jnt_qposadr[j])
                if kind == _FREE:
                    x = qpos[:, adr : adr + 3].copy()
                    R = quat_to_mat(qpos[:, adr + 3 : adr + 7])
                    continue
                lever = _times(R, m.jnt_pos[j])
                anchor = x + lever
                if kind in (_HINGE, _SLIDE) and still[adr]:
                    # a turn or slide by 0 adds exact zeros: only the anchor's rounding is kept
                    x = anchor - lever
                    continue
                if kind == _HINGE:
                    R = _turn(R, self._K[j], self._K2[j], qpos[:, adr] - m.qpos0[adr])
                elif kind == _SLIDE:
                    anchor = anchor + _times(R, m.jnt_axis[j]) * (qpos[:, adr] - m.qpos0[adr])[:, None]
                else:  # ball
                    R = R @ quat_to_mat(qpos[:, adr : adr + 4])
                x = anchor - _times(R, m.jnt_pos[j])
            if m.body_mocapid[b] >= 0:
                x = np.broadcast_to(m.body_pos[b], (B, 3))
                R = np.broadcast_to(self.offset_mat[b], (B, 3, 3))
            xs.append(x)
            Rs.append(R)
        return np.stack(xs, axis=1), np.stack(Rs, axis=1)

    def geom_positions(self, qpos: np.ndarray | None = None, *,
                       frames: tuple[np.ndarray, np.ndarray] | None = None,
                       geoms: np.ndarray | None = None) -> np.ndarray:
        """Geom centres (B, ngeom, 3) (m) at configurations ``qpos`` (B, nq) (``data.geom_xpos``).

        ``frames``: the :meth:`bodies` of those configurations, if already
        computed; ``geoms``: the only geom ids wanted (the others are NaN).
        """
        xpos, xmat = self.bodies(qpos) if frames is None else frames
        if geoms is None:
            g = self.geom_body
            return xpos[:, g] + np.einsum("bgij,gj->bgi", xmat[:, g], self.geom_pos)
        out = np.full((xpos.shape[0], self.model.ngeom, 3), np.nan)
        # geom by geom on views of its body's frames: no (B, geoms, 3, 3) copy of the
        # frames, and the same products and sums as the batched einsum, bit for bit
        for g in np.asarray(geoms).tolist():
            b = self.geom_body[g]
            out[:, g] = xpos[:, b] + np.einsum("bij,j->bi", xmat[:, b], self.geom_pos[g])
        return out

    def site_frame(self, qpos: np.ndarray | None, site: int, *,
                   frames: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Position (B, 3) (m) and rotation (B, 3, 3) of site ``site`` at configurations ``qpos`` (B, nq).

        ``frames``: the :meth:`bodies` of those configurations, if already computed.
        """
        xpos, xmat = self.bodies(qpos) if frames is None else frames
        b = self.site_body[site]
        return xpos[:, b] + _times(xmat[:, b], self.site_pos[site]), _times(xmat[:, b], self.site_mat[site])

    def site_positions(self, qpos: np.ndarray | None, sites: Sequence[int], *,
                       frames: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Positions (B, len(sites), 3) (m) of the given site ids (``data.site_xpos``); ``frames`` as above."""
        xpos, xmat = self.bodies(qpos) if frames is None else frames
        s = np.asarray(sites, dtype=int)
        b = self.site_body[s]
        return xpos[:, b] + np.einsum("bsij,sj->bsi", xmat[:, b], self.site_pos[s])


class SitePose(NamedTuple):
    """A batch of site poses from :meth:`SiteChain.pose`."""

    position: np.ndarray
    """(M, 3) site positions (m), world frame."""
    rotation: np.ndarray
    """(M, 3, 3) site orientations."""
    jacobian: np.ndarray | None
    """(M, 6, n) ``[jacp; jacr]`` over the chain's joints, or None when not asked for."""


class SiteChain:
    """The hinge chain from the world to one site: pose and Jacobian, batched.

    Every joint on the bodies between the world and the site must be one of
    ``joint_ids`` and a hinge (a serial arm); the other joints of the model do
    not move the site and are ignored.

    Parameters
    ----------
    model : mujoco.MjModel
    site_id : int
        The site whose pose is computed.
    joint_ids : sequence of int
        The chain's joints, in the order of the columns of ``q`` and of the
        Jacobian (need not be the tree order).

    Raises
    ------
    ValueError
        A joint between the world and the site that is not in ``joint_ids``
        or not a hinge (:data:`ERR_NOT_CHAIN`).
    """

    def __init__(self, model: mujoco.MjModel, site_id: int, joint_ids: Sequence[int]) -> None:
        joint_ids = [int(j) for j in joint_ids]
        column = {j: c for c, j in enumerate(joint_ids)}
        path = []
        b = int(model.site_bodyid[site_id])
        while b != 0:
            path.append(b)
            b = int(model.body_parentid[b])
        path.reverse()
        site = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SITE, site_id)
        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in joint_ids]
        # Fold the constant offsets of the bodies between two joints into one
        # transform (C, p): the only per-configuration work is one rotation per joint.
        C, p = np.eye(3), np.zeros(3)
        self._steps: list[tuple[np.ndarray, np.ndarray, np.ndarray, int, float]] = []
        for b in path:
            Cb = quat_to_mat(model.body_quat[b])
            p = p + C @ model.body_pos[b]
            C = C @ Cb
            for j in range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b]):
                if j not in column or int(model.jnt_type[j]) != _HINGE:
                    raise ValueError(ERR_NOT_CHAIN.format(
                        site=site, joints=names, joint=mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j),
                        body=mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, b)))
                # the joint turns about its anchor: fold the anchor shift into the offsets
                jp = model.jnt_pos[j]
                self._steps.append((C.copy(), p + C @ jp, model.jnt_axis[j].copy(), column[j],
                                    float(model.qpos0[model.jnt_qposadr[j]])))
                C, p = np.eye(3), -jp
        self._site_mat = C @ quat_to_mat(model.site_quat[site_id])
        self._site_pos = p + C @ model.site_pos[site_id]
        axes = np.array([s[2] for s in self._steps]).reshape(-1, 3)
        self._K = _skew(axes)
        self._K2 = self._K @ self._K
        self._cols = np.array([s[3] for s in self._steps], dtype=int)
        self._identity = [bool(np.array_equal(s[0], np.eye(3))) for s in self._steps]
        self._q0 = np.array([s[4] for s in self._steps])
        self.n = len(joint_ids)

    def pose(self, q: np.ndarray, jacobian: bool = False) -> SitePose:
        """The site's pose (and Jacobian) at joint angles ``q`` (M, n) (rad).

        Returns
        -------
        SitePose
            Position (M, 3), rotation (M, 3, 3), and, when ``jacobian``, the
            (M, 6, n) Jacobian ``[jacp; jacr]``: for hinge ``i`` with world
            axis ``a_i`` through anchor ``x_i``, the columns ``a_i x (x_site -
            x_i)`` and ``a_i`` (joints that do not move the site: zero).
        """
        q = np.atleast_2d(q)
        M = q.shape[0]
        angles = q[:, self._cols] - self._q0
        R = np.broadcast_to(np.eye(3), (M, 3, 3))
        x = np.zeros((M, 3))
        axes = np.empty((M, len(self._steps), 3))
        anchors = np.empty((M, len(self._steps), 3))
        for i, (C, p, axis, _, _) in enumerate(self._steps):
            if i == 0:  # from the world frame: constants
                x = np.broadcast_to(p, (M, 3))
                R = np.broadcast_to(C, (M, 3, 3))
            else:
                x = x + _times(R, p)
                if not self._identity[i]:
                    R = _times(R, C)
            anchors[:, i] = x
            axes[:, i] = _times(R, axis)
            R = _turn(R, self._K[i], self._K2[i], angles[:, i])
        position = x + _times(R, self._site_pos)
        rotation = _times(R, self._site_mat)
        if not jacobian:
            return SitePose(position, rotation, None)
        r = position[:, None, :] - anchors
        a = axes
        J = np.zeros((M, 6, self.n))
        J[:, 0, self._cols] = a[..., 1] * r[..., 2] - a[..., 2] * r[..., 1]
        J[:, 1, self._cols] = a[..., 2] * r[..., 0] - a[..., 0] * r[..., 2]
        J[:, 2, self._cols] = a[..., 0] * r[..., 1] - a[..., 1] * r[..., 0]
        J[:, 3:, self._cols] = np.swapaxes(a, 1, 2)
        return SitePose(position, rotation, J)
