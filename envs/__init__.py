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

__all__ = ["POINT_ENV_ID", "UR5E_ENV_ID", "RecordEpisodeVideo", "env_id_for"]

POINT_ENV_ID = "pibb_tl/PointDMP-v0"
UR5E_ENV_ID = "pibb_tl/UR5eDMP-v0"


def env_id_for(task) -> str:
    """The Gymnasium id of the environment that executes ``task`` (by its ``robot`` key).

    Parameters
    ----------
    task : Task
        Any object with a ``robot`` attribute (``"ur5e"`` or ``None``).

    Returns
    -------
    str
        :data:`UR5E_ENV_ID` for a UR5e task, :data:`POINT_ENV_ID` otherwise.
    """
    return UR5E_ENV_ID if getattr(task, "robot", None) == "ur5e" else POINT_ENV_ID


def _register() -> None:
    registry = gym.envs.registration.registry
    if POINT_ENV_ID not in registry:
        gym.register(
            id=POINT_ENV_ID,
            entry_point="pibb_tl.envs.point_dmp:PointDMPEnv",
            vector_entry_point="pibb_tl.envs.vector:point_vector_env",
        )
    if UR5E_ENV_ID not in registry:
        gym.register(
            id=UR5E_ENV_ID,
            entry_point="pibb_tl.envs.ur5e_dmp:UR5eDMPEnv",
            vector_entry_point="pibb_tl.envs.vector:ur5e_vector_env",
        )


_register()
