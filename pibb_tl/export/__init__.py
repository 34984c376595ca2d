"""A learned UR5e motion for a real robot: :func:`export` (``_export``) runs the executed motion
(``_motion``), checks it against the published limits (``_limits``) and writes its files (``_files``).
"""

from __future__ import annotations

from ._export import ExportReport, RESTING_SPEED, RETIME_FACTORS, export
from ._files import (
    CSV_NAME, DERIVATIVES, GRIPPER_COLUMN, JSON_NAME, MAX_CSV_BYTES, read_export_csv, write_export,
)
from ._limits import ExportRefused, JointLimits, UR5E_LIMITS, Violation, check_limits, peaks
from ._motion import (
    ExportedTrajectory, JOINT_NAMES, SETTLE_MAX_S, SETTLE_TOL, executed_trajectory, joint_derivatives,
    joint_torques, replay_ee_positions, settling_tail,
)

__all__ = [
    "CSV_NAME",
    "DERIVATIVES",
    "ExportRefused",
    "ExportReport",
    "ExportedTrajectory",
    "GRIPPER_COLUMN",
    "JOINT_NAMES",
    "JSON_NAME",
    "JointLimits",
    "MAX_CSV_BYTES",
    "RESTING_SPEED",
    "RETIME_FACTORS",
    "SETTLE_MAX_S",
    "SETTLE_TOL",
    "UR5E_LIMITS",
    "Violation",
    "check_limits",
    "executed_trajectory",
    "export",
    "joint_derivatives",
    "joint_torques",
    "peaks",
    "read_export_csv",
    "replay_ee_positions",
    "settling_tail",
    "write_export",
]
