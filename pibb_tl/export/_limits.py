"""The UR5e's joint limits and the check of an exported motion against them.

Part of :mod:`pibb_tl.export` (whose docstring says where the figures come
from and why accelerations are checked through torques); every public name
here is importable from there.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from pibb_tl.export._motion import JOINT_NAMES, ExportedTrajectory
from pibb_tl.errors import PibbTlError

__all__ = ["JointLimits", "UR5E_LIMITS", "Violation", "ExportRefused", "check_limits", "peaks"]


@dataclasses.dataclass(frozen=True)
class JointLimits:
    """Symmetric joint limits, one entry per joint of :data:`~pibb_tl.export.JOINT_NAMES`.

    Attributes
    ----------
    position : numpy.ndarray, shape (6,)
        ``|q| <= position`` (rad).
    velocity : numpy.ndarray, shape (6,)
        ``|dq/dt| <= velocity`` (rad/s).
    torque : numpy.ndarray, shape (6,)
        ``|tau| <= torque`` (N m), ``tau`` the joint torques the motion needs.
    acceleration : numpy.ndarray, shape (6,), optional
        ``|d2q/dt2| <= acceleration`` (rad/s^2); None: no plain bound.
    source : str
        Where the figures come from.
    """

    position: np.ndarray
    velocity: np.ndarray
    torque: np.ndarray
    acceleration: np.ndarray | None = None
    source: str = ""

    def with_acceleration(self, bound: float | None) -> JointLimits:
        """These limits with a plain acceleration bound.

        Parameters
        ----------
        bound : float, optional
            The bound of every joint (rad/s^2); None: none.

        Returns
        -------
        JointLimits
        """
        return dataclasses.replace(self, acceleration=None if bound is None else np.full(6, float(bound)))

    def to_dict(self) -> dict[str, Any]:
        """The limits as JSON-ready lists, units in the keys."""
        return {"position_rad": self.position.tolist(), "velocity_rad_per_s": self.velocity.tolist(),
                "torque_N_m": self.torque.tolist(),
                "acceleration_rad_per_s2": None if self.acceleration is None else self.acceleration.tolist(),
                "source": self.source}


#: The UR5e's published joint limits (no acceleration limit is published: see :mod:`pibb_tl.export`).
UR5E_LIMITS = JointLimits(
    position=np.full(6, math.radians(360.0)),
    velocity=np.full(6, math.radians(180.0)),
    torque=np.array([150.0, 150.0, 150.0, 28.0, 28.0, 28.0]),
    source="position +-360 deg, speed 180 deg/s: UR5e User Manual (e-Series), technical specifications; "
    "torque 150 N m (base, shoulder, elbow) / 28 N m (wrists): UR support article 'Max. joint torques'; both "
    "as in Universal_Robots_ROS2_Description config/ur5e/joint_limits.yaml, which notes that UR publishes no "
    "acceleration limit",
)

# kind, unit of the value, unit of the second figure in messages (None: no second figure)
_KINDS = (("position", "rad", "deg"), ("velocity", "rad/s", "deg/s"), ("acceleration", "rad/s^2", "deg/s^2"),
          ("torque", "N m", None))


@dataclasses.dataclass(frozen=True)
class Violation:
    """The samples of one joint over one limit.

    Attributes
    ----------
    kind : str
        ``"position"``, ``"velocity"``, ``"acceleration"`` or ``"torque"``.
    joint : str
        The joint's name.
    time : float
        Time of the worst sample (s).
    value : float
        The worst sample's value (unit :attr:`unit`).
    limit : float
        The limit it is over (unit :attr:`unit`).
    samples : int
        How many samples are over the limit.
    """

    kind: str
    joint: str
    time: float
    value: float
    limit: float
    samples: int

    @property
    def unit(self) -> str:
        """The unit of :attr:`value` and :attr:`limit` (``rad``, ``rad/s``, ``rad/s^2``, ``N m``)."""
        return {k: u for k, u, _ in _KINDS}[self.kind]

    def message(self) -> str:
        """The violation in one line.

        Returns
        -------
        str
            E.g. ``elbow_joint velocity -3.52 rad/s (-201.7 deg/s) at t = 1.240 s,
            over the limit 3.142 rad/s (180 deg/s), 27 samples over it``.
        """
        deg = {k: d for k, _, d in _KINDS}[self.kind]
        value = f"{self.value:+.4g} {self.unit}" + (f" ({math.degrees(self.value):+.1f} {deg})" if deg else "")
        limit = f"{self.limit:.4g} {self.unit}" + (f" ({math.degrees(self.limit):.0f} {deg})" if deg else "")
        return (f"{self.joint} {self.kind} {value} at t = {self.time:.3f} s, over the limit {limit}"
                + (f", {self.samples} samples over it" if self.samples > 1 else ""))

    def to_dict(self) -> dict[str, Any]:
        """The fields and the unit as a JSON-ready dict."""
        return {**dataclasses.asdict(self), "unit": self.unit}


class ExportRefused(PibbTlError):
    """The motion breaks a UR5e limit (or touched an obstacle in simulation): nothing was written.

    Parameters
    ----------
    problems : list of str
        Everything that was wrong, one phrase each, the limit violations first.
    violations : list of Violation
        The limits broken, worst first.

    Attributes
    ----------
    problems : list of str
    violations : list of Violation
    """

    def __init__(self, problems: list[str], violations: list[Violation]) -> None:
        self.problems = problems
        self.violations = violations
        # The worst problem in full, the others by name only (all of them are in .problems).
        others = [f"{v.joint} {v.kind}" for v in violations[1:]] + problems[len(violations):] if violations \
            else problems[1:]
        more = f" (and {len(others)} more: {', '.join(others)})" if others else ""
        super().__init__(f"refusing to export: {problems[0]}{more}; nothing written (--force writes it anyway)")


def check_limits(traj: ExportedTrajectory, limits: JointLimits = UR5E_LIMITS) -> list[Violation]:
    """Every joint and kind of limit that ``traj`` exceeds, worst first.

    Parameters
    ----------
    traj : ExportedTrajectory
        The motion (its torques are checked when it has them).
    limits : JointLimits
        Default :data:`UR5E_LIMITS`.

    Returns
    -------
    list of Violation
        One per (kind, joint) over its limit, naming the sample with the
        largest ``|value|``; sorted by how far over the limit
        (``|value| / limit``), worst first. Empty when the motion is within
        limits.
    """
    out: list[tuple[float, Violation]] = []
    arrays = {"position": traj.positions, "velocity": traj.velocities, "acceleration": traj.accelerations,
              "torque": traj.torques}
    for kind, _, _ in _KINDS:
        values, bound = arrays[kind], getattr(limits, kind)
        if values is None or bound is None:
            continue
        over = np.abs(values) > bound
        for j in np.flatnonzero(over.any(axis=0)):
            t = int(np.argmax(np.abs(values[:, j])))
            v = Violation(kind, JOINT_NAMES[j], float(traj.times[t]), float(values[t, j]), float(bound[j]),
                          int(over[:, j].sum()))
            out.append((abs(v.value) / v.limit, v))
    return [v for _, v in sorted(out, key=lambda p: -p[0])]


def peaks(traj: ExportedTrajectory) -> dict[str, list[float]]:
    """The largest ``|value|`` of each joint.

    Parameters
    ----------
    traj : ExportedTrajectory

    Returns
    -------
    dict
        ``position_rad``, ``velocity_rad_per_s``, ``acceleration_rad_per_s2``
        and, when ``traj`` has torques, ``torque_N_m``: six values each.
    """
    out = {"position_rad": np.abs(traj.positions).max(axis=0).tolist(),
           "velocity_rad_per_s": np.abs(traj.velocities).max(axis=0).tolist(),
           "acceleration_rad_per_s2": np.abs(traj.accelerations).max(axis=0).tolist()}
    if traj.torques is not None:
        out["torque_N_m"] = np.abs(traj.torques).max(axis=0).tolist()
    return out
