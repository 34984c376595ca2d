"""What became of the bottles in an episode: grasped, dropped, placed, disturbed.

Read off the recorded states of the executed control steps (:func:`outcome`);
the tolerances are this module's constants (see :mod:`pibb_tl.envs.grasp`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple

import mujoco
import numpy as np

from pibb_tl.envs.arm import Kinematics, mat_to_quat, quat_to_mat
from pibb_tl.envs.grasp._objects import BOTTLE_HEIGHT, BOTTLE_PREFIX, PINCH_SITE, Objects, rack_slot_floor
from pibb_tl.envs.grasp._primitives import Schedule

__all__ = [
    "DISTURB_TILT_DEG",
    "DISTURB_TOLERANCE",
    "HOLD_TOLERANCE",
    "PLACE_HEIGHT_TOLERANCE",
    "PLACE_TILT_DEG",
    "PLACE_TOLERANCE",
    "Executed",
    "Outcome",
    "carry",
    "outcome",
]

#: A held bottle that moves more than this (m) relative to the pads is dropped.
HOLD_TOLERANCE = 0.02
#: Placed: horizontal distance (m) of the bottle's axis from the slot centre at most.
PLACE_TOLERANCE = 0.02
#: Placed: height (m) of the bottle's bottom above the slot's floor at most.
PLACE_HEIGHT_TOLERANCE = 0.01
#: Placed: tilt of the bottle's axis from vertical below this (degrees).
PLACE_TILT_DEG = 15.0
#: A bottle that is not fetched is disturbed when it moves more than this (m)
#: from where it stood, or tilts more than :data:`DISTURB_TILT_DEG`.
DISTURB_TOLERANCE = 0.005
#: Disturbed: tilt (degrees) of a bottle that is not fetched above this.
DISTURB_TILT_DEG = 5.0
# A grasped bottle's bottom is off the table by at least this much after the lift (m).
_LIFTED = 0.01


class Executed(NamedTuple):
    """Every executed control step of an episode with objects (``info["executed"]``)."""

    ee_positions: np.ndarray
    """(N, 3) the flange's positions (m)."""
    joint_positions: np.ndarray
    """(N, 6) the arm's joint angles (rad)."""
    targets: np.ndarray
    """(N, 3) the tracked targets (m)."""
    gripper: np.ndarray
    """(N,) gripper commands (:data:`OPEN` .. :data:`CLOSED`)."""
    phases: Mapping[str, tuple[int, int]]
    """primitive phase -> (first, last + 1) steps, as :attr:`Schedule.phases`."""
    samples: np.ndarray
    """(T,) the step of each DMP sample."""


class Outcome(NamedTuple):
    """What became of the bottles in an episode (see the module docstring)."""

    grasped: str | None
    placed: bool
    dropped: bool
    bottle_tilt_max: float | None
    bottle_slip_max: float | None
    disturbed: tuple[str, ...] = ()


def _tilt_deg(quat: np.ndarray) -> np.ndarray:
    """Angle (deg) between a body's z axis and world z, for quaternions (..., 4) (w, x, y, z)."""
    w, x, y, z = np.moveaxis(quat, -1, 0)
    zz = 1.0 - 2.0 * (x * x + y * y)  # R[2, 2]
    return np.degrees(np.arccos(np.clip(zz, -1.0, 1.0)))


def outcome(model: mujoco.MjModel, qpos: np.ndarray, sched: Schedule, objects: Objects,
            kinematics: Kinematics | None = None, frames: tuple[np.ndarray, np.ndarray] | None = None) -> Outcome:
    """The bottles' fate from the recorded ``qpos`` (N, nq) of the executed control steps.

    ``kinematics``: the model's :class:`~pibb_tl.envs.arm.Kinematics`
    (built here when not given); ``frames``: its body frames of ``qpos``, if
    already computed.
    """
    qpos = np.asarray(qpos, dtype=float)
    poses = {}
    for name in objects.bottles:
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, BOTTLE_PREFIX + name)
        adr = int(model.jnt_qposadr[j])
        poses[name] = qpos[:, adr : adr + 7]
    floor = rack_slot_floor()
    half = BOTTLE_HEIGHT / 2

    def in_slot(pose: np.ndarray) -> bool:
        axis = _axis(pose[3:])
        bottom = pose[:3] - half * axis
        off = np.hypot(pose[0] - objects.slot[0], pose[1] - objects.slot[1])
        return bool(off <= PLACE_TOLERANCE and abs(bottom[2] - floor) <= PLACE_HEIGHT_TOLERANCE
                    and _tilt_deg(pose[3:]) < PLACE_TILT_DEG)

    bottle = sched.bottle
    # every bottle but the one fetched must still stand where it stood
    disturbed = tuple(sorted(name for name, p in poses.items() if name != bottle and (
        np.linalg.norm(p[:, :3] - p[0, :3], axis=1).max() > DISTURB_TOLERANCE
        or _tilt_deg(p[:, 3:]).max() > DISTURB_TILT_DEG)))
    if bottle is None:
        return Outcome(None, False, False, None, None, disturbed)
    pose = poses[bottle]
    kin = Kinematics(model) if kinematics is None else kinematics
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, PINCH_SITE)
    close_end = sched.phases["grasp.close"][1] - 1
    lift_end = sched.phases["grasp.lift"][1] - 1
    release = sched.phases["place.open"][0] if "place.open" in sched.phases else qpos.shape[0] - 1
    held_steps = np.arange(close_end, release + 1)
    # the bottle's centre in the pinch frame at every held step
    rows = np.r_[held_steps, qpos.shape[0] - 1]
    site_pos, site_mat = (kin.site_frame(qpos[rows], site) if frames is None
                          else kin.site_frame(None, site, frames=(frames[0][rows], frames[1][rows])))
    rel = np.einsum("kji,kj->ki", site_mat[:-1], pose[held_steps, :3] - site_pos[:-1])
    slip = np.linalg.norm(rel - rel[0], axis=1)
    lifted = pose[lift_end, 2] - half * _axis(pose[lift_end, 3:])[2] > _LIFTED
    grasped = bottle if slip[lift_end - close_end] <= HOLD_TOLERANCE and lifted else None
    tilt = float(_tilt_deg(pose[:, 3:]).max())
    if grasped is None:
        return Outcome(None, False, False, tilt, float(slip.max()), disturbed)
    dropped = bool(np.any(slip > HOLD_TOLERANCE))
    top = pose[-1, :3] + half * _axis(pose[-1, 3:])
    released = site_pos[-1, 2] > top[2] + 0.01  # the pads are above the bottle: it stands alone
    placed = bool("place.open" in sched.phases and not dropped and released and in_slot(pose[-1]))
    return Outcome(grasped, placed, dropped, tilt, float(slip.max()), disturbed)


def carry(model: mujoco.MjModel, qpos: np.ndarray, sched: Schedule, objects: Objects,
          kinematics: Kinematics, frames: tuple[np.ndarray, np.ndarray] | None = None) -> None:
    """The kinematic fidelity's bottle: it rides rigidly with the pads from the grasp to the release.

    Edits the poses ``qpos`` (N, nq) of the executed control steps in place:
    the fetched bottle keeps, from the end of ``grasp.close`` to the start of
    ``place.open`` (the last step when no place runs), the pose relative to
    the pinch site that it had when the pads closed, and after the release it
    stays where it was let go. The other bottles stay where they stand. The
    physics decides slips and drops; here none happen, and :func:`outcome`
    judges ``placed`` from this geometry. ``kinematics`` is the model's
    :class:`~pibb_tl.envs.arm.Kinematics`; ``frames``, its
    :meth:`~pibb_tl.envs.arm.Kinematics.bodies` of ``qpos`` if
    already computed, are brought up to date for the bottle too.
    """
    bottle = sched.bottle
    if bottle is None:
        return
    j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, BOTTLE_PREFIX + bottle)
    adr = int(model.jnt_qposadr[j])
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, PINCH_SITE)
    close_end = sched.phases["grasp.close"][1] - 1
    release = sched.phases["place.open"][0] if "place.open" in sched.phases else qpos.shape[0] - 1
    steps = np.arange(close_end, release + 1)
    if frames is None:
        pos, mat = kinematics.site_frame(qpos[steps], site)
    else:
        pos, mat = kinematics.site_frame(None, site, frames=(frames[0][steps], frames[1][steps]))
    rel_pos = mat[0].T @ (qpos[close_end, adr : adr + 3] - pos[0])
    rel_mat = mat[0].T @ quat_to_mat(qpos[close_end, adr + 3 : adr + 7])
    held = mat @ rel_mat
    qpos[steps, adr : adr + 3] = pos + mat @ rel_pos
    qpos[steps, adr + 3 : adr + 7] = mat_to_quat(held)
    qpos[release + 1 :, adr : adr + 7] = qpos[release, adr : adr + 7]
    if frames is not None:
        # a free body's frame is its qpos
        body = model.jnt_bodyid[j]
        frames[0][close_end:, body] = qpos[close_end:, adr : adr + 3]
        frames[1][close_end:, body] = quat_to_mat(qpos[close_end:, adr + 3 : adr + 7])


def _axis(quat: np.ndarray) -> np.ndarray:
    """A body's z axis in the world from its quaternion (w, x, y, z)."""
    w, x, y, z = quat
    return np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])
