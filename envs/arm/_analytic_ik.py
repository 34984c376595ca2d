"""Closed-form inverse kinematics of the UR5e, vectorised in numpy (issue 18).

The UR arms follow one Denavit-Hartenberg chain (standard convention,
``T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``, ``theta_i = q_i``)::

    i        1     2     3     4      5     6
    a_i      0     a2    a3    0      0     0
    d_i      d1    0     0     d4     d5    d6
    alpha_i  pi/2  0     0     pi/2  -pi/2  0

whose last frame is the flange (``attachment_site`` in the project's model).
Joints 2, 3 and 4 are parallel, which makes the inverse kinematics of a full
pose (rotation ``R = [x6 y6 z6]`` and position ``p`` of frame 6, in DH frame 0)
solvable in closed form with up to 8 solutions (Hawkins 2013, who derives the
same equations from ``T_06`` entry by entry):

1. **Shoulder pan.** The wrist centre ``p5 = p - d6 z6`` (origin of frame 5)
   lies at the distance ``d4`` from the plane of the arm, the vertical plane
   through ``z0`` whose normal is the common direction of joints 2-4,
   ``n = z1 = (sin q1, -cos q1, 0)``: ``n . p5 = d4``. With ``p5 = r (cos phi,
   sin phi, *)``::

       q1 = phi + pi/2 +- acos(d4 / r)                        (needs r >= |d4|)

2. **Wrist 2.** ``z6 . n = cos q5`` and, in frame 6, ``n = (s5 c6, -s5 s6,
   c5)``; so with ``u = n . x6``, ``v = n . y6``::

       q5 = atan2(+-sqrt(u^2 + v^2), n . z6)
       q6 = atan2(-v / s5, u / s5)                            (s5 != 0)

3. **Planar 2R of joints 2, 3.** ``R_46 = Rz(q5) Rx(-pi/2) Rz(q6)`` gives
   ``x4 = R (c5 c6, -c5 s6, -s5)`` and ``z4 = R (-s6, -c6, 0)``; the origin of
   frame 4, ``p4 = p5 - d5 z4``, seen in frame 1 (``x1 = (c1, s1, 0)``,
   ``y1 = z0``, origin ``(0, 0, d1)``) is ``X = x1 . p4 = a2 c2 + a3 c23``,
   ``Y = p4_z - d1 = a2 s2 + a3 s23``::

       q3 = +-acos((X^2 + Y^2 - a2^2 - a3^2) / (2 a2 a3))     (needs |.| <= 1)
       q2 = atan2(Y, X) - atan2(a3 s3, a2 + a3 c3)
       q4 = atan2(x4 . y1, x4 . x1) - q2 - q3

Solution ``k = 4 i1 + 2 i5 + i3`` takes the ``+`` sign of step 1, 2, 3 where
``i1``, ``i5``, ``i3`` are 0 and the ``-`` sign where they are 1; every angle
is in ``[-pi, pi]``. The sines and cosines of each step follow from the
previous ones algebraically; the only divisions that can vanish are ``d4 / r``
(``r = 0``: no solution, since ``d4 != 0``) and ``u / s5``, ``v / s5`` (the
wrist singularity below).

Singular poses, documented choices:

* **unreachable** (``r < |d4|`` or the 2R argument outside ``[-1, 1]`` by more
  than :data:`COS_TOL`): the solution is not ``valid``; its angles are those
  of the argument clipped to ``[-1, 1]`` (arm stretched towards the target),
  finite, the best effort :meth:`AnalyticIK.plan_batch` falls back on;
* **shoulder** (``r = |d4|``) and **elbow** (arm straight, ``q3 = 0`` or
  ``pi``): pairs of solutions coincide (both are returned and ``valid``);
* **wrist** (``s5 = sqrt(u^2 + v^2) < SINGULAR_TOL``, axes 2, 3, 4 and 6
  parallel): ``q6`` is free; it takes the reference ``q6_ref`` and ``q2, q3,
  q4`` are solved for it. :meth:`AnalyticIK.plan_batch` passes the previous
  point's ``q6`` (the home pose's at a path's first point), so the wrist does
  not turn there.

Forward kinematics (:func:`forward`) composes the same DH matrices. Frame 0 is
placed in the world by ``base_rotation`` and ``base_position``. In the
project's ``ur5e.xml`` the body frames are DH frame 0 turned by pi about z, and
the base body is turned by pi about z in the world (``quat="0 0 0 -1"``): the
two turns cancel, DH frame 0 is the world frame (``qpos = 0`` stretches the
arm along world -x, ``a2 + a3 < 0``).

The lengths of the project's model are Menagerie's (``d1 = 0.163``,
``a3 = -0.392``, ``d4 = 0.134``, ``d5 = d6 = 0.1``; :data:`MODEL_DH`), not
UR's published table (:data:`UR5E_DH`, up to 0.7 mm apart; see the comment at
the top of ``ur5e.xml``). :class:`AnalyticIK` reads them from the model it is
given (:func:`dh_from_model`) and refuses a model whose site does not follow
the chain.

References
----------
K. P. Hawkins, "Analytic Inverse Kinematics for the Universal Robots UR-5/UR-10
Arms", Georgia Institute of Technology, 2013.
Universal Robots, "DH parameters for calculations of kinematics and dynamics"
(the UR5e's table, :data:`UR5E_DH`).
"""

from __future__ import annotations

from typing import NamedTuple

import mujoco
import numpy as np

from pibb_tl.envs.arm._ik import IKPlan

__all__ = ["AnalyticIK", "DHParameters", "MODEL_DH", "UR5E_DH", "COS_TOL", "SINGULAR_TOL",
           "dh_from_model", "forward", "solutions"]

TWO_PI = 2.0 * np.pi
#: How far (relative) an argument of ``acos`` (``d4 / r``, the 2R cosine) may leave [-1, 1] and the
#: solution still count as valid (it is clipped): the pose is then missed by about 1e-10 m at most.
COS_TOL = 1e-10
#: ``|sin q5|`` below which the wrist is singular and ``q6`` takes its reference value; the pose
#: is then missed by ``|sin q5|`` times a lever arm (< 1 m) at most.
SINGULAR_TOL = 1e-10
#: Residual (m, and entries of the rotation matrix) up to which :func:`dh_from_model` accepts a model's chain.
CHAIN_TOL = 1e-9

_ALPHA = np.array([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0])
_CA, _SA = np.round(np.cos(_ALPHA)), np.round(np.sin(_ALPHA))  # exactly 0 and +-1


class DHParameters(NamedTuple):
    """The lengths of a UR arm's DH chain (m) and the world pose of its frame 0."""

    d1: float
    a2: float
    a3: float
    d4: float
    d5: float
    d6: float
    base_rotation: np.ndarray = np.eye(3)
    """(3, 3) the axes of DH frame 0 in the world frame."""
    base_position: np.ndarray = np.zeros(3)
    """(3,) the origin of DH frame 0 in the world frame (m)."""

    @property
    def lengths(self) -> np.ndarray:
        """``(d1, a2, a3, d4, d5, d6)`` (m)."""
        return np.array([self.d1, self.a2, self.a3, self.d4, self.d5, self.d6])


#: UR's published DH table of the UR5e, DH frame 0 as the world frame.
UR5E_DH = DHParameters(0.1625, -0.425, -0.3922, 0.1333, 0.0997, 0.0996)
#: The project's ``assets/ur5e/ur5e.xml`` (Menagerie's lengths): DH frame 0 is the world frame.
MODEL_DH = DHParameters(0.163, -0.425, -0.392, 0.134, 0.1, 0.1)


def _frames(q: np.ndarray) -> np.ndarray:
    """Rotations (..., 7, 3, 3) of DH frames 0..6 in frame 0 at joints ``q`` (..., 6); they need no length."""
    q = np.asarray(q, dtype=float)
    c, s = np.cos(q), np.sin(q)
    A = np.zeros(q.shape + (3, 3))  # Rz(theta) Rx(alpha), alpha's sines and cosines exactly 0, +-1
    A[..., 0, 0], A[..., 0, 1], A[..., 0, 2] = c, -s * _CA, s * _SA
    A[..., 1, 0], A[..., 1, 1], A[..., 1, 2] = s, c * _CA, -c * _SA
    A[..., 2, 1], A[..., 2, 2] = _SA, _CA
    out = np.empty(q.shape[:-1] + (7, 3, 3))
    out[..., 0, :, :] = np.eye(3)
    for i in range(6):
        out[..., i + 1, :, :] = out[..., i, :, :] @ A[..., i, :, :]
    return out


def _unit_offsets(F: np.ndarray) -> np.ndarray:
    """(..., 3, 6): the displacement per unit of ``d1, a2, a3, d4, d5, d6`` in frame 0.

    A DH frame's origin is ``o_i = o_{i-1} + d_i z_{i-1} + a_i x_i``, so the
    flange's position is linear in the lengths: ``p = sum_l length_l * v_l``
    with ``v = (z0, x2, x3, z3, z4, z5)``.
    """
    return np.stack([F[..., 0, :, 2], F[..., 2, :, 0], F[..., 3, :, 0], F[..., 3, :, 2], F[..., 4, :, 2],
                     F[..., 5, :, 2]], axis=-1)


def forward(q: np.ndarray, dh: DHParameters = MODEL_DH) -> tuple[np.ndarray, np.ndarray]:
    """Pose of DH frame 6 (the flange) in the world at joints ``q`` (..., 6) (rad).

    Returns
    -------
    R : numpy.ndarray, shape (..., 3, 3)
        Rotation (the flange's axes in the world frame).
    p : numpy.ndarray, shape (..., 3)
        Position (m).
    """
    F = _frames(q)
    p0 = _unit_offsets(F) @ dh.lengths
    Rb = np.asarray(dh.base_rotation, dtype=float)
    return Rb @ F[..., 6, :, :], p0 @ Rb.T + np.asarray(dh.base_position, dtype=float)


def joint_origins(q: np.ndarray, dh: DHParameters = MODEL_DH) -> np.ndarray:
    """World positions (..., 6, 3) (m) of DH frames 1..6 at joints ``q`` (..., 6): shoulder, elbow, the three
    wrists, the flange (``o_i = o_{i-1} + d_i z_{i-1} + a_i x_i``, :func:`_unit_offsets`' terms summed in order)."""
    steps = _unit_offsets(_frames(q)) * dh.lengths  # (..., 3, 6): each length's displacement
    Rb = np.asarray(dh.base_rotation, dtype=float)
    return np.cumsum(steps, axis=-1).swapaxes(-1, -2) @ Rb.T + np.asarray(dh.base_position, dtype=float)


#: A path's first posture keeps the elbow and the wrists (DH origins 2-5) at least this high above
#: z = 0, the table top of the project's scenes (m), wherever a solution in the joint ranges does:
#: the solution nearest the home pose can reach down with the upper arm (a start in the table).
START_CLEARANCE = 0.1


def _wrap_inplace(a: np.ndarray) -> np.ndarray:
    """Angles ``a`` wrapped to [-pi, pi) in place (``a - 2 pi floor((a + pi) / 2 pi)``; faster than ``%``).

    A difference of exactly pi (wrist 2 flipping between +-pi/2 with the tool
    held vertical) wraps to -pi: of two multiples of 2 pi equally near, the
    lower is taken.
    """
    k = a + np.pi
    k *= 1.0 / TWO_PI
    np.floor(k, out=k)
    k *= -TWO_PI
    a += k
    return a


def _wrap(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return _wrap_inplace(np.array(a, dtype=float))


def _positions(q: np.ndarray, dh: DHParameters) -> np.ndarray:
    """:func:`forward`'s position only (..., 3), in closed form (the frames of the module's equations).

    With ``x1 = (c1, s1, 0)``, ``n = (s1, -c1, 0)``, ``z0 = (0, 0, 1)`` and
    ``x4 = c234 x1 + s234 z0``, ``z4 = s234 x1 - c234 z0``, ``z5 = -s5 x4 + c5 n``::

        p = (d1 + a2 s2 + a3 s23) z0 + (a2 c2 + a3 c23) x1 + d4 n + d5 z4 + d6 z5
    """
    q = np.asarray(q, dtype=float)
    d1, a2, a3, d4, d5, d6 = (float(v) for v in dh.lengths)
    q1, q2, q5 = q[..., 0], q[..., 1], q[..., 4]
    q23 = q2 + q[..., 2]
    q234 = q23 + q[..., 3]
    c1, s1, c5, s5 = np.cos(q1), np.sin(q1), np.cos(q5), np.sin(q5)
    c234, s234 = np.cos(q234), np.sin(q234)
    along = a2 * np.cos(q2) + a3 * np.cos(q23) + d5 * s234 - d6 * s5 * c234  # along x1
    up = d1 + a2 * np.sin(q2) + a3 * np.sin(q23) - d5 * c234 - d6 * s5 * s234  # along z0
    side = d4 + d6 * c5  # along n
    p0 = np.stack([along * c1 + side * s1, along * s1 - side * c1, up], axis=-1)
    Rb = np.asarray(dh.base_rotation, dtype=float)
    return p0 @ Rb.T + np.asarray(dh.base_position, dtype=float)


def _solve(R: np.ndarray, p: np.ndarray, dh: DHParameters, q6_ref) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 8 solutions (..., 8, 6), their validity (..., 8) and wrist singularity (..., 8); see the module.

    The sines and cosines of each step follow from the previous ones without
    trigonometric functions (one ``atan2`` or ``acos`` per angle), so that the
    cost is a few vector operations per solution.
    """
    R = np.asarray(R, dtype=float)
    p = np.asarray(p, dtype=float)
    if R.shape[-2:] != (3, 3) or p.shape[-1:] != (3,):
        raise ValueError(f"R must have shape (..., 3, 3) and p (..., 3), got {R.shape} and {p.shape}")
    batch = np.broadcast_shapes(R.shape[:-2], p.shape[:-1])
    d1, a2, a3, d4, d5, d6 = (float(v) for v in dh.lengths)
    Rb = np.asarray(dh.base_rotation, dtype=float)
    R0 = Rb.T @ R  # the pose in DH frame 0 (a fixed orientation stays one (3, 3) matrix)
    p0 = (p - np.asarray(dh.base_position, dtype=float)) @ Rb
    # branch axes (i1, i5, i3) last: x6[j] is (..., 1, 1, 1), p5 (..., 1, 1, 1)
    x6, y6, z6 = ([R0[..., j, i][..., None, None, None] for j in range(3)] for i in range(3))
    p5x, p5y, p5z = ((p0[..., j] - d6 * R0[..., j, 2])[..., None, None, None] for j in range(3))
    sign = np.array([1.0, -1.0])

    # 1. shoulder pan: q1 = phi + pi/2 +- alpha, cos(alpha) = d4 / r
    r = np.hypot(p5x, p5y)
    reach = r > 0.0
    r_safe = np.where(reach, r, 1.0)
    ratio = np.where(reach, d4 / r_safe, np.inf)
    ok1 = np.abs(ratio) <= 1.0 + COS_TOL
    ca = np.clip(ratio, -1.0, 1.0)
    sa = sign[:, None, None] * np.sqrt(1.0 - ca * ca)  # (2, 1, 1): +-sin(alpha)
    cp, sp = np.where(reach, p5x / r_safe, 1.0), np.where(reach, p5y / r_safe, 0.0)
    c1 = -(sp * ca + cp * sa)  # cos(phi + pi/2 + a) = -sin(phi + a)
    s1 = cp * ca - sp * sa  # sin(phi + pi/2 + a) = cos(phi + a)

    # 2. wrist 2 and 3 from n = (s1, -c1, 0) in frame 6: (u, v, c5) = (s5 c6, -s5 s6, c5)
    u = s1 * x6[0] - c1 * x6[1]
    v = s1 * y6[0] - c1 * y6[1]
    c5 = s1 * z6[0] - c1 * z6[1]
    h = np.hypot(u, v)
    singular = h < SINGULAR_TOL
    with np.errstate(divide="ignore", invalid="ignore"):  # h = 0 is singular: replaced below
        c6, s6 = sign[:, None] * (u / h), -sign[:, None] * (v / h)
    s5 = sign[:, None] * h  # (..., 2, 2, 1)
    if singular.any():
        ref = np.broadcast_to(np.asarray(q6_ref, dtype=float), batch)[..., None, None, None]
        c6, s6 = np.where(singular, np.cos(ref), c6), np.where(singular, np.sin(ref), s6)

    # 3. frame 4 (R_46 = Rz(q5) Rx(-pi/2) Rz(q6)), then the planar 2R of joints 2 and 3
    x4 = [c5 * (c6 * x6[j] - s6 * y6[j]) - s5 * z6[j] for j in range(3)]
    z4 = [-s6 * x6[j] - c6 * y6[j] for j in range(3)]
    X = c1 * (p5x - d5 * z4[0]) + s1 * (p5y - d5 * z4[1])
    Y = p5z - d5 * z4[2] - d1
    c3 = (X * X + Y * Y - a2 * a2 - a3 * a3) / (2.0 * a2 * a3)
    ok3 = np.abs(c3) <= 1.0 + COS_TOL
    c3 = np.clip(c3, -1.0, 1.0)
    acos3 = np.arccos(c3)  # (..., 2, 2, 1); q3 = +-acos3
    # q2 = atan2(Y, X) - atan2(a3 s3, a2 + a3 c3), the second term odd in q3
    beta = np.arctan2(Y, X)
    gamma = np.arctan2(a3 * np.sqrt(1.0 - c3 * c3), a2 + a3 * c3)
    q234 = np.arctan2(x4[2], c1 * x4[0] + s1 * x4[1])

    # every angle is an atan2 or acos, in [-pi, pi], except q2 and q4: wrapped
    q = np.empty(batch + (2, 2, 2, 6))
    q[..., 0] = np.arctan2(s1, c1)
    q[..., 1] = beta - sign * gamma
    q[..., 2] = sign * acos3
    q[..., 3] = q234 - q[..., 1] - q[..., 2]
    q[..., 4] = np.arctan2(s5, c5)
    q[..., 5] = np.arctan2(s6, c6)
    q = q.reshape(batch + (8, 6))
    _wrap_inplace(q[..., 1])  # views: wrapped in q
    _wrap_inplace(q[..., 3])
    shape = batch + (2, 2, 2)
    valid = np.broadcast_to(ok1 & ok3, shape).reshape(batch + (8,))
    singular = np.broadcast_to(singular, shape).reshape(batch + (8,))
    return q, valid, singular


def solutions(R: np.ndarray, p: np.ndarray, dh: DHParameters = MODEL_DH, *,
              q6_ref: float | np.ndarray = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """All 8 inverse-kinematics solutions of flange poses, vectorised over any batch shape.

    Parameters
    ----------
    R : numpy.ndarray, shape (..., 3, 3)
        Target rotations of the flange (``attachment_site``) in the world frame.
    p : numpy.ndarray, shape (..., 3)
        Target positions (m), world frame; ``R`` and ``p`` broadcast together.
    dh : DHParameters
        The arm (default :data:`MODEL_DH`, the project's model in its world frame).
    q6_ref : float or numpy.ndarray, shape (...)
        ``q6`` (rad) at a wrist singularity, where it is free.

    Returns
    -------
    q : numpy.ndarray, shape (..., 8, 6)
        Joint angles (rad) in ``[-pi, pi]``; solution ``k = 4 i1 + 2 i5 + i3``
        (the signs of the shoulder, wrist and elbow branches, see the module).
        Finite even where not valid (the clipped best effort).
    valid : numpy.ndarray of bool, shape (..., 8)
        Real solutions (the pose is reached to about 1e-10). Joint limits are
        not applied here (:class:`AnalyticIK` applies them).
    """
    q, valid, _ = _solve(R, p, dh, q6_ref)
    return q, valid


def dh_from_model(model: mujoco.MjModel, site_id: int, joint_ids, *, samples: int = 16) -> DHParameters:
    """Read the DH lengths and base pose of a UR arm from a MuJoCo model, checking the chain.

    MuJoCo's own forward kinematics (``mj_kinematics``) poses the site at
    ``samples`` random joint configurations (the model's other joints at
    ``qpos0``). The rotation of frame 0 is ``R_site R_dh(q)^T`` (the DH
    rotations need no length); its origin is the point of joint 1's axis
    nearest to the origin of the body holding that axis; the six lengths are
    the least-squares solution of the site positions, which are linear in them
    (:func:`_unit_offsets`). Every sample must then be reproduced to
    :data:`CHAIN_TOL`.

    Raises
    ------
    ValueError
        Not six hinge joints, or the site does not follow the UR DH chain of
        these joints (another arm, joints out of order, an offset ``qpos0``),
        or a zero link length ``a2`` or ``a3``.
    """
    joint_ids = np.asarray(joint_ids, dtype=int).reshape(-1)
    if joint_ids.size != 6 or any(model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE for j in joint_ids):
        raise ValueError("the closed-form UR IK needs six hinge joints, base to wrist")
    data = mujoco.MjData(model)
    qadr = model.jnt_qposadr[joint_ids]
    Q = np.random.default_rng(0).uniform(-np.pi, np.pi, (samples, 6))
    Rw, pw = np.empty((samples, 3, 3)), np.empty((samples, 3))
    for k, q in enumerate(Q):
        data.qpos[:] = model.qpos0
        data.qpos[qadr] = q
        mujoco.mj_kinematics(model, data)
        Rw[k], pw[k] = data.site_xmat[site_id].reshape(3, 3), data.site_xpos[site_id]
    j1 = joint_ids[0]
    axis, anchor = data.xaxis[j1].copy(), data.xanchor[j1].copy()  # joint 1 is fixed in the world
    origin = data.xpos[model.body_parentid[model.jnt_bodyid[j1]]]
    base_position = anchor + np.dot(origin - anchor, axis) * axis
    F = _frames(Q)
    base_rotation = Rw[0] @ F[0, 6].T
    rot_err = float(np.abs(Rw - base_rotation @ F[:, 6]).max())
    A = np.einsum("ij,kjl->kil", base_rotation, _unit_offsets(F)).reshape(-1, 6)
    lengths = np.linalg.lstsq(A, (pw - base_position).reshape(-1), rcond=None)[0]
    pos_err = float(np.abs(A @ lengths - (pw - base_position).reshape(-1)).max())
    names = [model.joint(j).name for j in joint_ids]
    if not (rot_err <= CHAIN_TOL and pos_err <= CHAIN_TOL):
        raise ValueError(
            f"site {model.site(site_id).name!r} does not follow the UR DH chain of joints {names} "
            f"(residual {pos_err:.2g} m, {rot_err:.2g} in rotation; at most {CHAIN_TOL:g}): not a UR5e-type arm "
            "with theta_i = qpos_i, so the closed-form IK does not apply")
    if min(abs(lengths[1]), abs(lengths[2])) < 1e-6:
        raise ValueError(f"the UR DH chain of joints {names} has a zero link length a2 or a3: {lengths[1:3]}")
    return DHParameters(*(round(float(x), 12) for x in lengths), base_rotation, base_position)


class AnalyticIK:
    """Closed-form IK of a UR arm's flange held at a fixed orientation, for whole paths.

    A drop-in for :class:`pibb_tl.envs.arm.ArmIK`'s :meth:`plan_batch` and
    :meth:`plan` (the same :class:`~pibb_tl.envs.arm.IKPlan`), with the exact
    solutions of :func:`solutions` in place of iterations.

    Parameters
    ----------
    model : mujoco.MjModel
        The model; the DH lengths and base pose are read from it
        (:func:`dh_from_model`), the joint ranges from ``jnt_range``.
    site_id : int
        The flange site (DH frame 6, ``attachment_site``).
    joint_ids : numpy.ndarray
        The six arm joints, base to wrist.
    orientation : numpy.ndarray
        (3, 3) rotation the site is held at (world frame).
    q_home : numpy.ndarray
        (6,) joint angles (rad) a path's first point is chosen nearest to.

    Raises
    ------
    ValueError
        The model's chain is not a UR arm's (:func:`dh_from_model`), or
        ``orientation`` is not a (3, 3) rotation, or ``q_home`` not (6,).
    """

    def __init__(self, model: mujoco.MjModel, site_id: int, joint_ids, *, orientation: np.ndarray,
                 q_home: np.ndarray) -> None:
        self.joint_ids = np.asarray(joint_ids, dtype=int).reshape(-1)
        self.dh = dh_from_model(model, site_id, self.joint_ids)
        self.n = 6
        limited = model.jnt_limited[self.joint_ids].astype(bool)
        rng = model.jnt_range[self.joint_ids]
        self.q_low = np.where(limited, rng[:, 0], -np.inf)
        self.q_high = np.where(limited, rng[:, 1], np.inf)
        R = np.array(orientation, dtype=float)
        if R.shape != (3, 3) or np.abs(R @ R.T - np.eye(3)).max() > 1e-9 or np.linalg.det(R) < 0:
            raise ValueError("orientation must be a (3, 3) rotation matrix")
        self.orientation = R
        self.q_home = np.array(q_home, dtype=float).reshape(-1)
        if self.q_home.shape != (6,):
            raise ValueError(f"q_home must have 6 joint angles, got {self.q_home.shape}")

    # ------------------------------------------------------------ kinematics
    def solutions(self, R: np.ndarray, p: np.ndarray,
                  q6_ref: float | np.ndarray = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """:func:`solutions` of this arm: world-frame poses -> ``(q (..., 8, 6), valid (..., 8))``, no joint limits."""
        return solutions(R, p, self.dh, q6_ref=q6_ref)

    def forward(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:func:`forward` of this arm: joints (..., 6) -> world rotation (..., 3, 3) and position (..., 3)."""
        return forward(q, self.dh)

    def site_position(self, q: np.ndarray) -> np.ndarray:
        """The site position (..., 3) (m) at joints ``q`` (..., 6)."""
        return self.forward(q)[1]

    def site_rotation(self, q: np.ndarray) -> np.ndarray:
        """The site rotation (..., 3, 3) at joints ``q`` (..., 6)."""
        return self.forward(q)[0]

    # --------------------------------------------------------------- planning
    def _step(self, cands: np.ndarray, ok: np.ndarray, prev: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One point of B paths: candidates (B, 8, 6), valid (B, 8), previous joints (B, 6).

        Each candidate's joint takes the 2 pi multiple nearest to the previous
        value, or the next one into the joint range; a candidate with a joint
        out of range is out. Returns ``(index (B,), joints (B, 6), found (B,))``:
        the valid in-range candidate nearest to ``prev`` (Euclidean), or, where
        there is none (``found`` False), the candidate nearest to ``prev`` once
        clipped to the joint ranges (the best effort).
        """
        rep = prev[:, None] + _wrap_inplace(cands - prev[:, None])
        # prev is in range, so rep is within pi of it: one multiple down or up is the only other candidate
        alt = np.where(rep > self.q_high, rep - TWO_PI, np.where(rep < self.q_low, rep + TWO_PI, rep))
        rep = np.where((alt >= self.q_low) & (alt <= self.q_high), alt, rep)
        good = ok & np.all((rep >= self.q_low) & (rep <= self.q_high), axis=-1)
        dist = np.where(good, np.sum((rep - prev[:, None]) ** 2, axis=-1), np.inf)
        k = np.argmin(dist, axis=-1)
        rows = np.arange(k.size)
        found = good[rows, k]
        q = rep[rows, k]
        if not found.all():
            lost = np.flatnonzero(~found)
            clipped = np.clip(rep[lost], self.q_low, self.q_high)
            k2 = np.argmin(np.sum((clipped - prev[lost, None]) ** 2, axis=-1), axis=-1)
            k[lost], q[lost] = k2, clipped[np.arange(lost.size), k2]
        return k, q, found

    def _resolve(self, P: np.ndarray, prev: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The solutions of points P (B, 3) with a wrist singularity's q6 kept from ``prev`` (B, 6)."""
        return _solve(self.orientation, P, self.dh, prev[:, 5])

    def _follow(self, cand: np.ndarray, valid: np.ndarray, singular: np.ndarray, Q: np.ndarray, rows: np.ndarray,
                kr: np.ndarray, sr: np.ndarray, index: np.ndarray) -> np.ndarray:
        """Paths ``rows`` kept on branch ``kr`` after their settled points ``sr``, as far as the rule agrees.

        ``cand``, ``valid``, ``singular`` (M, T, 8, ...): every point's
        solutions; ``Q`` (M, T, 6) holds each path's joints up to ``sr``
        (branch ``kr`` there, up to 2 pi multiples) and receives them from
        ``sr + 1`` to the point before the first where branch ``kr`` is not
        the rule's choice, which is returned (T: none).
        """
        B, T = rows.size, index.size
        after = index > sr[:, None]  # (B, T): the points the check covers
        C = cand if B == cand.shape[0] else cand[rows]
        V = valid if B == valid.shape[0] else valid[rows]
        chain = np.take_along_axis(C, kr[:, None, None, None], axis=2)[:, :, 0]  # (B, T, 6): branch k
        step = _wrap_inplace(C[:, 1:] - chain[:, :-1, None])  # (B, T-1, 8, 6)
        dist = np.where(V[:, 1:], np.sum(step * step, axis=-1), np.inf)
        good = np.zeros((B, T), dtype=bool)
        good[:, 1:] = ((np.argmin(dist, axis=-1) == kr[:, None])
                       & np.take_along_axis(V[:, 1:], kr[:, None, None], axis=2)[:, :, 0]
                       & ~singular[rows, 1:].any(axis=-1))
        dq = np.take_along_axis(step, kr[:, None, None, None], axis=2)[:, :, 0]  # (B, T-1, 6)
        acc = np.zeros((B, T, 6))
        np.cumsum(dq, axis=1, out=acc[:, 1:])
        est = Q[rows, sr][:, None] + acc - acc[np.arange(B), sr][:, None]  # unwrapped from the settled point
        rep = chain + TWO_PI * np.round((est - chain) / TWO_PI)  # exact multiples of 2 pi
        good &= np.all((rep >= self.q_low) & (rep <= self.q_high), axis=-1)
        good |= ~after
        bad = np.where(good.all(axis=1), T, np.argmin(good, axis=1))
        b_i, t_i = np.nonzero(after & (index < bad[:, None]))
        Q[rows[b_i], t_i] = rep[b_i, t_i]
        return bad

    def _walk(self, P: np.ndarray, Q: np.ndarray, found: np.ndarray) -> None:
        """The rule of :meth:`plan_batch` along the paths ``P`` (M, T, 3): fills ``Q`` (M, T, 6) and ``found``.

        Each path is followed on its branch by the fast check
        (:meth:`_follow`) and, where a check fails, one step of the rule is
        taken (:meth:`_step`, a wrist singularity re-solved with the previous
        ``q6``) before the check resumes.
        """
        M, T = P.shape[:2]
        cand, valid, singular = _solve(self.orientation, P, self.dh, self.q_home[5])
        home = np.broadcast_to(self.q_home, (M, 6))
        # the first posture: the nearest to home with the elbow and wrists clear of the table, else the nearest
        high = joint_origins(cand[:, 0], self.dh)[..., 1:5, 2].min(axis=-1) >= START_CLEARANCE
        k, Q[:, 0], found[:, 0] = self._step(cand[:, 0], valid[:, 0] & high, home)
        if not found[:, 0].all():
            low = np.flatnonzero(~found[:, 0])
            k[low], Q[low, 0], found[low, 0] = self._step(cand[low, 0], valid[low, 0], home[low])
        # exact[m]: Q[m, start[m]] is solution k[m] up to 2 pi multiples (the fast check may go on from it)
        exact = found[:, 0].copy()
        start = np.zeros(M, dtype=int)  # each path is settled up to and including point `start`
        rows = np.arange(M)
        index = np.arange(T)
        while rows.size:
            t = start[rows] + 1  # after a best effort or a re-solved point: one step at a time
            fast = np.flatnonzero(exact[rows])
            if fast.size:
                f = rows[fast]
                t[fast] = self._follow(cand, valid, singular, Q, f, k[f], start[f], index)
            # one step of the rule at the first failed check
            more = t < T
            rows, t = rows[more], t[more]
            if not rows.size:
                break
            prev = Q[rows, t - 1]
            cands, oks = cand[rows, t], valid[rows, t]
            sing = singular[rows, t].any(axis=-1)
            if sing.any():  # q6 free at a wrist singularity: kept from the previous point
                cands, oks = cands.copy(), oks.copy()
                cands[sing], oks[sing], _ = self._resolve(P[rows[sing], t[sing]], prev[sing])
            k[rows], Q[rows, t], found[rows, t] = self._step(cands, oks, prev)
            exact[rows] = found[rows, t] & ~sing
            start[rows] = t

    def plan(self, points: np.ndarray) -> IKPlan:
        """IK of one path ``points`` (T, 3) (m); see :meth:`plan_batch`."""
        return self.plan_batch(np.asarray(points, dtype=float)[None])[0]

    def plan_batch(self, paths: np.ndarray) -> list[IKPlan]:
        """IK of M paths of equal length at once, ``paths`` (M, T, 3) (m, world frame).

        The 8 solutions of all ``M T`` points are computed in one pass
        (:func:`solutions`, the orientation held at :attr:`orientation`).
        Then, along each path:

        1. the first point takes the valid solution nearest to :attr:`q_home`
           among those whose elbow and wrists stand :data:`START_CLEARANCE`
           above the table top (z = 0), or among all where none does;
        2. every following point the valid solution nearest to the previous
           point's joints,

        where a solution's joints take the ``2 pi`` multiples nearest to the
        reference (the next into the range where that one is out) and a
        solution with a joint out of range is not valid (:meth:`_step`). A
        point without a valid solution is an IK failure: it takes the
        candidate nearest to the previous joints, clipped to the joint ranges
        (the best effort), and is counted.

        The rule is applied without a Python loop over the points: along a
        smooth path the chosen solution keeps its index ``k`` (the branch
        formulas are continuous away from singularities), so the joints of
        branch ``k`` are unwrapped along the whole path at once and checked to
        be, at every point, valid, in range, free of a wrist singularity and
        nearer to the previous point than any other valid solution (distances
        between angles wrapped to ``[-pi, pi)``: those of the rule whenever
        the nearest multiple is in range). From the first point of a path
        where a check fails, one step of the rule is taken (:meth:`_step`, a
        wrist singularity re-solved with the previous ``q6``) and the check
        resumes from there; the result is the rule's, point by point.

        Two differences from :class:`~pibb_tl.envs.arm.ArmIK`, which follows
        the path locally and clips at a limit: a failure here is a point with
        no exact solution in the joint ranges (ArmIK: a point more than its
        ``unreachable_tol`` off, so a point out of reach by less than that
        counts here and not there); and where the solution being followed
        leaves a joint range, the rule takes the nearest solution still in
        range, another 2 pi multiple or another branch, a jump of up to
        several radians between two points (ArmIK stops at the limit and
        fails), e.g. a circle wound 1.6 times round the base.

        Returns
        -------
        list of IKPlan
            One per path: joints (T, 6) rad, the position error of each (m,
            :func:`forward` against the target), the points on a joint limit
            (``q <= low`` or ``q >= high``, as :class:`~pibb_tl.envs.arm.ArmIK`
            counts them; only a clipped best effort lands there), the IK
            failures and the largest error.
        """
        P = np.asarray(paths, dtype=float)
        if P.ndim != 3 or P.shape[-1] != 3:
            raise ValueError(f"paths must have shape (M, T, 3), got {P.shape}")
        M, T = P.shape[:2]
        Q = np.empty((M, T, 6))
        found = np.ones((M, T), dtype=bool)
        if T and M:
            self._walk(P, Q, found)
        errors = np.linalg.norm(_positions(Q, self.dh) - P, axis=-1) if T else np.zeros((M, 0))
        plans = []
        for Qi, ei, fi in zip(Q, errors, found):
            hits = int(np.count_nonzero(np.any((Qi <= self.q_low) | (Qi >= self.q_high), axis=1)))
            plans.append(IKPlan(Qi, ei, hits, int(np.count_nonzero(~fi)), float(ei.max()) if T else 0.0))
        return plans
