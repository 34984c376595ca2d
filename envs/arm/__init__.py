"""The UR5e's arm controller: forward kinematics (``_kinematics``), the closed-form and the
damped-least-squares IK (``_analytic_ik``, ``_ik``), the position servos (``_servo``), the physics
episodes (``_physics``), the clearances (``_clearance``) and the Cartesian tracker that runs them in
order (``_tracker``). The reach checked when a task loads is the robot registry's (:mod:`pibb_tl.envs.robots`).
"""

from __future__ import annotations

from ._analytic_ik import (
    AnalyticIK, COS_TOL, DHParameters, MODEL_DH, SINGULAR_TOL, START_CLEARANCE, UR5E_DH, dh_from_model, forward,
    joint_origins, solutions,
)
from ._clearance import ArmObstacles, SelfClearance
from ._ik import ArmIK, IKPlan, IK_STRIDE
from ._kinematics import Kinematics, SiteChain, SitePose, dls_step, mat_to_quat, quat_to_mat, rotation_error
from ._physics import EpisodePhysics
from ._servo import ARM_ACTUATORS, ArmServos
from ._tracker import ARM_JOINTS, CartesianTracker, DOWN, TrackingResult

__all__ = [
    "ARM_ACTUATORS",
    "ARM_JOINTS",
    "AnalyticIK",
    "ArmIK",
    "ArmObstacles",
    "ArmServos",
    "COS_TOL",
    "CartesianTracker",
    "DHParameters",
    "DOWN",
    "EpisodePhysics",
    "IKPlan",
    "IK_STRIDE",
    "Kinematics",
    "MODEL_DH",
    "SINGULAR_TOL",
    "START_CLEARANCE",
    "SelfClearance",
    "SiteChain",
    "SitePose",
    "TrackingResult",
    "UR5E_DH",
    "dh_from_model",
    "dls_step",
    "forward",
    "joint_origins",
    "mat_to_quat",
    "quat_to_mat",
    "rotation_error",
    "solutions",
]
