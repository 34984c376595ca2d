"""A Gymnasium ``VectorEnv`` over :meth:`DMPEnvBase.step_batch` (installed as ``pibb_tl.envs.vector``).

Both ids register it as their ``vector_entry_point``, so::

    envs = gym.make_vec("pibb_tl/UR5eDMP-v0", num_envs=20, vectorization_mode="vector_entry_point",
                        task="ur5e-reagent")
    obs, infos = envs.reset(seed=0)
    obs, rewards, terminations, truncations, infos = envs.step(thetas)   # thetas (20, n_params)

runs the 20 episodes as one :meth:`~pibb_tl.envs.base.DMPEnvBase.step_batch`
of a single environment (the UR5e's physics in one multi-threaded
``mujoco.rollout``): the rewards and infos are bit for bit those of
``step_batch``, and of a ``SyncVectorEnv`` of the same environments (which
steps them one by one, 2-3 times slower on the UR5e). ``gym.make_vec`` with
no ``vectorization_mode`` picks this entry point too.

**Autoreset** (``metadata["autoreset_mode"]``, the keyword ``autoreset_mode``):
every step ends every sub-environment's episode (``terminations`` all True).

* ``NEXT_STEP`` (the default, Gymnasium's and ``SyncVectorEnv``'s): the step
  after an episode resets that sub-environment and ignores its action
  (reward 0, not terminated, empty info), so an episode takes two calls;
* ``SAME_STEP``: a sub-environment resets within the step that ended its
  episode, so every step runs ``num_envs`` episodes; the info of each is
  also under ``infos["final_info"]`` and its observation under
  ``infos["final_obs"]`` (Gymnasium's convention). The observation, the
  task's context, is the same before and after a reset;
* ``DISABLED``: stepping an ended sub-environment before
  ``reset(options={"reset_mask": ...})`` resets it is an error.

``infos`` is Gymnasium's dict of batched values with their ``_key`` masks
(:meth:`gymnasium.vector.VectorEnv._add_info`, as ``SyncVectorEnv`` builds
it); a value whose type differs between sub-environments (the UR5e's
``bottle_tilt_max``: a float, or None when no grasp ran) is kept in an
object array instead of failing. Renders nothing: ``render_mode`` must be
None (``step_batch`` renders nothing; record with a single environment and
:class:`~pibb_tl.envs.record.RecordEpisodeVideo`).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from pibb_tl.envs.base import DMPEnvBase

__all__ = ["DMPVectorEnv", "point_vector_env", "ur5e_vector_env"]


class DMPVectorEnv(VectorEnv):
    """``num_envs`` sub-environments stepped by one environment's ``step_batch`` (module docstring).

    Parameters
    ----------
    env : DMPEnvBase
        The environment that runs every episode (:attr:`env`); closed by :meth:`close`.
    num_envs : int
        Sub-environments, at least 1.
    autoreset_mode : gymnasium.vector.AutoresetMode or str, default NEXT_STEP
        See the module docstring.
    """

    def __init__(self, env: DMPEnvBase, num_envs: int,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP) -> None:
        if not isinstance(env, DMPEnvBase):
            raise TypeError(f"DMPVectorEnv needs a DMPEnvBase, got {type(env).__name__}")
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if env.render_mode is not None:
            raise ValueError(f"DMPVectorEnv renders nothing (step_batch does not): render_mode must be None, "
                             f"got {env.render_mode!r}")
        self.env = env
        self.num_envs = int(num_envs)
        self.autoreset_mode = _autoreset_mode(autoreset_mode)
        self.metadata = {**env.metadata, "render_modes": [], "autoreset_mode": self.autoreset_mode}
        self.render_mode = None
        self.single_action_space = env.action_space
        self.single_observation_space = env.observation_space
        self.action_space = batch_space(env.action_space, self.num_envs)
        self.observation_space = batch_space(env.observation_space, self.num_envs)
        self._ended = np.zeros(self.num_envs, dtype=bool)
        self._obs: np.ndarray | None = None

    def reset(self, *, seed: int | list[int | None] | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every sub-environment, or those of ``options["reset_mask"]``.

        The episodes have no randomness (:meth:`DMPEnvBase.reset`): a seed (an
        int, or a list of one per sub-environment, its first used) seeds
        ``np_random`` only.
        """
        first = seed[0] if isinstance(seed, (list, tuple)) else seed
        if isinstance(seed, (list, tuple)) and len(seed) != self.num_envs:
            raise ValueError(f"seed: expected {self.num_envs} seeds, got {len(seed)}")
        super().reset(seed=first)
        obs, _ = self.env.reset(seed=first)
        mask = None if options is None else options.get("reset_mask")
        if mask is None:
            self._ended[:] = False
        else:
            mask = np.asarray(mask, dtype=bool)
            if mask.shape != (self.num_envs,):
                raise ValueError(f"reset_mask must have shape ({self.num_envs},), got {mask.shape}")
            self._ended[mask] = False
        self._obs = np.tile(obs, (self.num_envs, 1))
        return self._obs.copy(), {}

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One episode per sub-environment that is not resetting (module docstring)."""
        if self._obs is None:
            raise gym.error.ResetNeeded("call reset() before step()")
        actions = np.asarray(actions, dtype=np.float64)
        if actions.shape != (self.num_envs, self.env.n_params):
            raise ValueError(f"actions must have shape ({self.num_envs}, {self.env.n_params}), got {actions.shape}")
        mode = self.autoreset_mode
        if mode == AutoresetMode.DISABLED and self._ended.any():
            raise gym.error.ResetNeeded(f"sub-environments {np.flatnonzero(self._ended).tolist()} ended their "
                                        "episodes; reset them (options={'reset_mask': ...}) before stepping")
        run = ~self._ended if mode == AutoresetMode.NEXT_STEP else np.ones(self.num_envs, dtype=bool)
        rewards = np.zeros(self.num_envs)
        terminations = np.zeros(self.num_envs, dtype=bool)
        truncations = np.zeros(self.num_envs, dtype=bool)
        infos: dict[str, Any] = {}
        rows = np.flatnonzero(run)
        if rows.size:
            batch_rewards, batch_infos = self.env.step_batch(actions[rows])
            rewards[rows] = batch_rewards
            terminations[rows] = True
            for i, info in zip(rows, batch_infos):
                if mode == AutoresetMode.SAME_STEP:
                    infos = self._add_info(infos, {"final_obs": self._obs[i].copy(), "final_info": info}, int(i))
                else:
                    infos = self._add_info(infos, info, int(i))
        if mode == AutoresetMode.NEXT_STEP:
            self._ended = terminations | truncations
        elif mode == AutoresetMode.DISABLED:
            self._ended |= terminations | truncations
        return self._obs.copy(), rewards, terminations, truncations, infos

    def _add_info(self, vector_infos: dict[str, Any], env_info: dict[str, Any], env_num: int) -> dict[str, Any]:
        # Gymnasium's, but a value whose type changes between sub-environments
        # (a float here, None there) goes into an object array instead of failing.
        try:
            return super()._add_info(vector_infos, env_info, env_num)
        except (TypeError, ValueError):
            for key, value in env_info.items():
                if key != "final_obs" and not isinstance(value, dict) and key in vector_infos:
                    current = vector_infos[key]
                    if isinstance(current, np.ndarray) and current.dtype != object:
                        boxed = np.empty(self.num_envs, dtype=object)
                        boxed[:] = list(current)
                        vector_infos[key] = boxed
            return super()._add_info(vector_infos, env_info, env_num)

    def close_extras(self, **kwargs: Any) -> None:
        """Close the environment (none yet where the constructor refused its arguments)."""
        env = getattr(self, "env", None)
        if env is not None:
            env.close()


def _autoreset_mode(value: AutoresetMode | str) -> AutoresetMode:
    """An ``AutoresetMode``, its value (``"SameStep"``) or its name (``"same_step"``)."""
    if isinstance(value, AutoresetMode):
        return value
    try:
        return AutoresetMode(value)
    except ValueError:
        try:
            return AutoresetMode[str(value).upper()]
        except KeyError:
            raise ValueError(f"autoreset_mode must be one of {[m.name.lower() for m in AutoresetMode]}, "
                             f"got {value!r}") from None


def _make(cls: type[DMPEnvBase], num_envs: int, autoreset_mode: AutoresetMode | str, kwargs: dict) -> DMPVectorEnv:
    kwargs.pop("max_episode_steps", None)  # make_vec adds a spec's; one step is one episode
    return DMPVectorEnv(cls(**kwargs), num_envs, autoreset_mode)


def point_vector_env(num_envs: int = 1, autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                     **kwargs: Any) -> DMPVectorEnv:
    """The ``vector_entry_point`` of ``pibb_tl/PointDMP-v0``: ``kwargs`` are :class:`PointDMPEnv`'s."""
    from pibb_tl.envs.point_dmp import PointDMPEnv

    return _make(PointDMPEnv, num_envs, autoreset_mode, kwargs)


def ur5e_vector_env(num_envs: int = 1, autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                    **kwargs: Any) -> DMPVectorEnv:
    """The ``vector_entry_point`` of ``pibb_tl/UR5eDMP-v0``: ``kwargs`` are :class:`UR5eDMPEnv`'s."""
    from pibb_tl.envs.ur5e_dmp import UR5eDMPEnv

    return _make(UR5eDMPEnv, num_envs, autoreset_mode, kwargs)
