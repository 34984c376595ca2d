"""Gymnasium environments of PI^BB-TL (installed as ``pibb_tl.envs``).

Importing this package (``import pibb_tl`` does) registers:

* ``pibb_tl/PointDMP-v0``: :class:`pibb_tl.envs.point_dmp.PointDMPEnv`, the
  kinematic point (the DMP output is the trajectory), default task
  ``case2-prefer-b``;
* ``pibb_tl/UR5eDMP-v0``: :class:`pibb_tl.envs.ur5e_dmp.UR5eDMPEnv`, the
  simulated UR5e tracking the DMP trajectory, default task ``ur5e-reagent``.

One step is one episode: the environment terminates by itself, so no
``TimeLimit`` is registered (it would also flag the step as truncated). In a process that did not
import ``pibb_tl`` (a ``spawn`` worker), ``gym.make("pibb_tl.envs:pibb_tl/UR5eDMP-v0")``
imports this module first.

Both ids have a ``vector_entry_point`` (:mod:`pibb_tl.envs.vector`):
``gym.make_vec(id, num_envs=N, task=...)`` runs the ``N`` episodes of a
step as one :meth:`~pibb_tl.envs.base.DMPEnvBase.step_batch`, bit for bit
what a ``SyncVectorEnv`` gives, faster.

:class:`~pibb_tl.envs.record.RecordEpisodeVideo` records whole episodes as
videos (Gymnasium's ``RecordVideo`` keeps one frame per step, and an episode
here is one step).
"""

from __future__ import annotations

import gymnasium as gym

from pibb_tl.envs.record import RecordEpisodeVideo
from pibb_tl.envs.robots import DEFAULT_ROBOT, POINT, ROBOTS, UR5E, robot_for

__all__ = ["POINT_ENV_ID", "UR5E_ENV_ID", "RecordEpisodeVideo", "env_id_for"]

#: The environments' ids: the robot registry's (:mod:`pibb_tl.envs.robots`).
POINT_ENV_ID = POINT.env_id
UR5E_ENV_ID = UR5E.env_id


def env_id_for(task) -> str:
    """The Gymnasium id of the environment that executes ``task`` (the registry's, by its ``robot`` key).

    Parameters
    ----------
    task : Task
        Any object with a ``robot`` attribute (a registry name, or ``None``
        for the default robot).

    Returns
    -------
    str
        ``robot_for(task.robot).env_id``: :data:`UR5E_ENV_ID` for a UR5e task.
    """
    return robot_for(getattr(task, "robot", None) or DEFAULT_ROBOT).env_id


def _register() -> None:
    registry = gym.envs.registration.registry
    for robot in ROBOTS.values():
        if robot.env_id not in registry:
            gym.register(id=robot.env_id, entry_point=robot.entry_point,
                         vector_entry_point=robot.vector_entry_point)


_register()
