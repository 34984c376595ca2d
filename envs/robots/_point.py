"""The kinematic point: the DMP's output is the trajectory; nothing to check beyond the task file."""

from __future__ import annotations

from pibb_tl.envs.robots._robot import Robot

__all__ = ["POINT"]

#: The registry's entry for ``robot = "point"`` (the default).
POINT = Robot(
    name="point",
    env_id="pibb_tl/PointDMP-v0",
    entry_point="pibb_tl.envs.point_dmp:PointDMPEnv",
    vector_entry_point="pibb_tl.envs.vector:point_vector_env",
)
