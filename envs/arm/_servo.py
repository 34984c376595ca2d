"""The UR5e's position servos, and the targets that make them follow a joint path.

The UR5e's actuators are position servos ``force = kp (ctrl - q) - kv qdot``.
To make them track a moving reference, :class:`ArmServos` sends::

    ctrl = q_ref + (kv / kp) qdot_ref + (qfrc_bias + M qddot_ref) / kp

i.e. velocity feedforward, gravity/Coriolis compensation and inertial
feedforward, the last two by inverse dynamics of the reference
(:func:`mujoco.mj_rne` at ``q_ref, qdot_ref, qddot_ref`` plus the joints'
armature), averaged over each control interval. The joint reference between
two control steps is the straight line between their IK solutions, sampled at
every physics sub-step (``n_substeps = control_dt / model.opt.timestep``);
``qdot_ref``/``qddot_ref`` are central finite differences of the IK
solutions. The feedforward comes from the plan, not from the measured state,
so the servo targets of a whole path are known before the first physics step
(the tracker runs the physics in one :mod:`mujoco.rollout` call), and the
servos' own PD law closes the loop.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

__all__ = ["ARM_ACTUATORS", "ArmServos"]

#: The UR5e's position-servo actuators, base to wrist (the order of the tracker's ``ARM_JOINTS``).
ARM_ACTUATORS: tuple[str, ...] = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")


class ArmServos:
    """The position servos of the arm joints and their open-loop targets.

    Parameters
    ----------
    model : mujoco.MjModel
        The model holding the actuators.
    qadr, vadr : numpy.ndarray of int
        ``qpos`` and ``qvel`` addresses of the arm joints, base to wrist.
    control_dt : float
        Seconds between two control steps; a multiple of ``model.opt.timestep``.
    actuators : sequence of str
        The position-servo actuators of those joints, in the same order.
    feedforward : bool
        Add velocity, gravity and inertial feedforward to the targets (False:
        plain position targets, for comparison only).

    Raises
    ------
    ValueError
        An actuator the model lacks, one that is not a position servo
        (``kp <= 0``), or a ``control_dt`` that is no multiple of the timestep.
    """

    def __init__(self, model: mujoco.MjModel, qadr: np.ndarray, vadr: np.ndarray, control_dt: float,
                 actuators: Sequence[str] = ARM_ACTUATORS, feedforward: bool = True) -> None:
        self.model = model
        self.qadr, self.vadr = qadr, vadr
        aids = []
        for name in actuators:
            a = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
            if a < 0:
                raise ValueError(f"the model has no actuator {name!r}")
            aids.append(a)
        self.actuator_ids = np.array(aids)
        self.kp = model.actuator_gainprm[self.actuator_ids, 0].copy()
        self.kv = -model.actuator_biasprm[self.actuator_ids, 2].copy()
        if np.any(self.kp <= 0):
            raise ValueError("the arm actuators must be position servos with kp > 0")
        self.n = len(aids)

        steps = control_dt / model.opt.timestep
        self.n_substeps = max(1, int(round(steps)))
        if abs(steps - self.n_substeps) > 1e-6 * max(1.0, steps):
            raise ValueError(
                f"control_dt={control_dt} s is not a multiple of the physics "
                f"timestep {model.opt.timestep} s"
            )
        self.control_dt = float(control_dt)
        self.feedforward = bool(feedforward)
        # private data for the inverse dynamics: the physics state is never touched
        self._fk = mujoco.MjData(model)
        self._res = np.zeros(model.nv)

    def inverse_dynamics(self, Q: np.ndarray, Qd: np.ndarray, Qdd: np.ndarray) -> np.ndarray:
        """``M(q) qdd + qfrc_bias(q, qd)`` of the arm joints at every row.

        Recursive Newton-Euler (:func:`mujoco.mj_rne`) plus the joints'
        armature (which ``mj_rne`` leaves out of ``M``): the generalized force
        that makes the arm follow the reference exactly, gravity and Coriolis
        forces included. Other joints stay at ``model.qpos0``, at rest.

        Parameters
        ----------
        Q, Qd, Qdd : numpy.ndarray, shape (T, n)
            Joint positions (rad), velocities (rad/s), accelerations (rad/s^2).

        Returns
        -------
        numpy.ndarray, shape (T, n)
        """
        m, d = self.model, self._fk
        vadr, qadr = self.vadr, self.qadr
        d.qpos[:] = m.qpos0
        d.qvel[:] = 0.0
        d.qacc[:] = 0.0
        res = self._res
        out = np.empty(Q.shape)
        kin, compos, comvel, rne = mujoco.mj_kinematics, mujoco.mj_comPos, mujoco.mj_comVel, mujoco.mj_rne
        # mj_rne, not mj_inverse: mj_inverse runs the whole position stage
        # (collision included) per row, 2.7x the cost, and adds the constraint
        # forces of whatever the reference pose touches, which a servo
        # feedforward must not cancel
        for t in range(Q.shape[0]):
            d.qpos[qadr] = Q[t]
            d.qvel[vadr] = Qd[t]
            d.qacc[vadr] = Qdd[t]
            kin(m, d)
            compos(m, d)
            comvel(m, d)
            rne(m, d, 1, res)
            out[t] = res[vadr]
        out += m.dof_armature[vadr] * Qdd
        return out

    def controls(self, Q: np.ndarray) -> np.ndarray:
        """Servo targets at every physics step.

        Row ``k`` is the ``ctrl`` applied during physics step ``k``: the
        straight-line joint reference at the end of that step plus, with
        ``feedforward``, ``(kv/kp) qdot_ref`` (interpolated the same way) and
        the dynamic feedforward ``(M qddot_ref + qfrc_bias) / kp`` of
        :meth:`inverse_dynamics`, the mean of its values at the interval's
        two control steps, held over the interval. Open loop: the whole
        episode's controls are known before the first physics step.

        Parameters
        ----------
        Q : numpy.ndarray, shape (T, n)
            Joint references at the control steps (the IK solutions, rad).

        Returns
        -------
        numpy.ndarray, shape ((T - 1) * n_substeps, n)
        """
        T = Q.shape[0]
        n = self.n_substeps
        if T < 2:
            return np.empty((0, self.n))
        dt = self.control_dt
        frac = ((np.arange(n) + 1.0) / n)[None, :, None]
        ref = Q[:-1, None, :] + frac * (Q[1:] - Q[:-1])[:, None, :]
        if self.feedforward:
            Qd = np.gradient(Q, dt, axis=0)
            Qd[0] = 0.0
            Qd[-1] = 0.0
            Qdd = np.gradient(Qd, dt, axis=0)
            K = (self.kv / self.kp) * Qd
            ref += K[:-1, None, :] + frac * (K[1:] - K[:-1])[:, None, :]
            F = self.inverse_dynamics(Q, Qd, Qdd)
            F /= self.kp
            ref += (0.5 * (F[:-1] + F[1:]))[:, None, :]
        return ref.reshape((T - 1) * n, self.n)

    def holding(self, q: np.ndarray, qfrc_bias: np.ndarray) -> np.ndarray:
        """Targets that hold the arm at rest at ``q`` (rad) against ``qfrc_bias`` (the whole model's, nv).

        Returns
        -------
        numpy.ndarray, shape (n,)
            ``q + qfrc_bias / kp`` of the arm joints (``q`` without ``feedforward``).
        """
        return q + (qfrc_bias[self.vadr] / self.kp if self.feedforward else 0.0)
