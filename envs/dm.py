"""dm_control's interface to the PI^BB-TL episodes (installed as ``pibb_tl.envs.dm``).

:func:`load` is dm_control's ``suite.load`` for a task: it returns a
``dm_control.rl.control.Environment`` (:class:`DMPEnvironment`) with a
``dm_control.mujoco.Physics`` (``env.physics``) and a
``dm_control.suite.base.Task`` (``env.task``, :class:`DMPTask`), so
dm_control's wrappers and viewer work on it::

    from dm_control.suite.wrappers import action_noise, action_scale, pixels
    from pibb_tl.envs.dm import load

    env = load("ur5e-reagent")               # or any task: a name or a task file
    ts = env.reset()                         # TimeStep FIRST: reward None, discount None
    ts = env.step(theta)                     # TimeStep LAST: one step is one episode
    ts.reward                                # -cost, the Gymnasium env's reward, bit for bit
    env.last_info["robustness"]              # the Gymnasium info of that episode
    env.physics.render(480, 640, camera_id="task_cam")   # the episode's final state

    env = pixels.Wrapper(load("ur5e-reagent"), render_kwargs={"camera_id": "task_cam"})
    env = action_scale.Wrapper(load("ur5e-reagent"), minimum=-1.0, maximum=1.0)
    env = action_noise.Wrapper(load("ur5e-reagent"), scale=0.01)   # noise from env.task.random
    from dm_control import viewer; viewer.launch(load("ur5e-reagent"))   # needs a display

An episode is one step, as in the Gymnasium environments (see
:mod:`pibb_tl.envs.base`): the action is the DMP parameter vector ``theta``;
:meth:`DMPTask.before_step` runs the Gymnasium ``step`` of the environment it
holds (``env.gym_env``), so the robustness, trajectory and reward are those
of the Gymnasium episode bit for bit (``tests/test_dm_env.py``).

**The physics** (``env.physics``): a ``dm_control.mujoco.Physics`` on the
Gymnasium environment's own compiled model (shared, not copied: a change to
``env.physics.model`` changes the episodes) with a ``MjData`` of its own.
After a reset it holds the episode's start state, after a step the episode's
final state: the whole integration state (``mj_getState``) of the simulated
UR5e, gripper and bottles. ``control.Environment`` steps the physics once
after :meth:`DMPTask.before_step` (it always does); :meth:`DMPTask.after_step`
then sets the episode's final state, so that step leaves no trace. A point
task (``PointDMP-v0``, kinematic: no MuJoCo of its own) gets a small model of
its own: the task's regions, obstacles and start as geoms
(:mod:`pibb_tl.envs.task_geoms`, a planar task at z = 0.05) over a floor, and
the point as a mocap sphere (``point``) at the path's last sample, with a
top-down camera ``task_cam``.

**Step types** (dm_env's contract, as dm_control's environments):
:meth:`~DMPEnvironment.reset` returns ``FIRST``; ``step`` returns ``LAST``
with ``reward = -cost`` and ``discount = 0.0`` (a true termination); a
``step`` on a fresh environment or after ``LAST`` starts a new episode and
ignores its action.

**Specs**: ``action_spec()`` is a ``dm_env.specs.BoundedArray`` of shape
``(n_params,)``, float64, bounds ``+-theta_max`` (the Gymnasium action
space's). Like the Gymnasium environment, an action outside them is
**rejected** (:class:`~pibb_tl.envs.base.ActionError`, a ``ValueError``),
never clipped: ``action_noise`` clips its noisy actions to the bounds itself,
``action_scale`` maps its range onto them. ``observation_spec()`` is an
``OrderedDict`` of ``dm_env.specs.Array`` (float64, shape ``(D,)``): the
task's context grouped by the names of the Gymnasium observation
(``observation_names``), in its order::

    start, goal, <region>.center for every region in sorted name order

(metres; constant over an episode). With ``flat_observation=True`` the one key
is ``"observations"`` (dm_control's ``FLAT_OBSERVATION_KEY``) and holds the
Gymnasium observation vector itself.

**Where the info goes**: dm_env observations keep one spec across steps, so
the Gymnasium ``info`` of the last episode (robustness, satisfied,
trajectory, tracking figures...; the keys are listed in
:mod:`pibb_tl.envs.base` and :mod:`pibb_tl.envs.ur5e_dmp`) is
:attr:`DMPEnvironment.last_info`: the dict after a ``LAST`` step, ``None``
after ``FIRST``. The task definition (:class:`pibb_tl.task.Task`) is
``env.pibb_task`` (``env.task`` is dm_control's task object).
"""

from __future__ import annotations

import collections
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.mujoco import wrapper as dm_wrapper
from dm_control.rl import control
from dm_control.suite import base as suite_base
from dm_env import specs

from pibb_tl import palette
from pibb_tl.errors import PibbTlError

from pibb_tl.envs import UR5E_ENV_ID, env_id_for
from pibb_tl.envs.base import DMPEnvBase, TaskLike

__all__ = ["FLAT_OBSERVATION_KEY", "DMPEnvironment", "DMPTask", "load"]

#: The key of the one observation when ``flat_observation=True`` (dm_control's).
FLAT_OBSERVATION_KEY = control.FLAT_OBSERVATION_KEY
#: Height (m) of a planar point task's plane in its small model.
POINT_PLANE = 0.05
_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


def _groups(names: tuple[str, ...]) -> list[tuple[str, slice]]:
    """Observation keys and their slices: ``"A.center.x"`` -> key ``"A.center"``."""
    groups: list[tuple[str, slice]] = []
    start = 0
    for i in range(1, len(names) + 1):
        key = names[start].rsplit(".", 1)[0]
        if i == len(names) or names[i].rsplit(".", 1)[0] != key:
            if any(k == key for k, _ in groups):
                raise PibbTlError(f"observation names: group {key!r} is not contiguous in {names}")
            groups.append((key, slice(start, i)))
            start = i
    return groups


def _point_model(task) -> mujoco.MjModel:
    """A point task's scene: its geoms, a mocap sphere ``point``, a light, the top-down ``task_cam``."""
    from pibb_tl.envs.task_geoms import add_task_geoms, as_region

    spec = mujoco.MjSpec()
    spec.visual.global_.offwidth, spec.visual.global_.offheight = 1280, 960
    world = spec.worldbody
    regions = {n: as_region(r, task.dimension, f"region {n!r}") for n, r in task.regions.items()}
    workspace = None if task.human_workspace is None else as_region(task.human_workspace, task.dimension,
                                                                    "human_workspace")
    add_task_geoms(world, regions, tuple(task.obstacles), workspace, np.asarray(task.start, float),
                   task.dimension, POINT_PLANE)
    lo = np.min([np.subtract(r.center, r.half_extent)[:2] for r in regions.values()]
                + [np.asarray(task.start, float)[:2], np.asarray(task.goal, float)[:2]], axis=0)
    hi = np.max([np.add(r.center, r.half_extent)[:2] for r in regions.values()]
                + [np.asarray(task.start, float)[:2], np.asarray(task.goal, float)[:2]], axis=0)
    centre, span = 0.5 * (lo + hi), float(max(hi - lo)) or 1.0
    world.add_light(pos=[centre[0], centre[1], 3.0 * span], dir=[0, 0, -1],
                    type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    # fovy 45 degrees: a height of 1.45 spans frames the task with a margin
    world.add_camera(name="task_cam", pos=[centre[0], centre[1], 1.45 * span], xyaxes=[1, 0, 0, 0, 1, 0])
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, pos=[centre[0], centre[1], 0.0],
                   size=[span, span, 0.01], rgba=list(palette.BACKGROUND.rgba()), contype=0, conaffinity=0)
    body = world.add_body(name="point", mocap=True, pos=[*np.asarray(task.start, float)[:2], POINT_PLANE])
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.03 * span, 0, 0], rgba=list(palette.POINT.rgba()),
                  contype=0, conaffinity=0)
    return spec.compile()


class DMPTask(suite_base.Task):
    """dm_control's task of one DMP episode (see the module docstring).

    Parameters
    ----------
    env : DMPEnvBase or gymnasium.Env
        The Gymnasium environment that runs the episodes (possibly wrapped).
    random : int or numpy.random.RandomState, optional
        The task's :attr:`random` (dm_control's; ``action_noise`` draws from it).
    """

    def __init__(self, env: gym.Env, random: int | np.random.RandomState | None = None) -> None:
        super().__init__(random=random)
        self.gym_env = env
        self.base: DMPEnvBase = env.unwrapped
        self.groups = _groups(self.base.observation_names)
        self.flat = False  # set by DMPEnvironment
        self.last_info: dict[str, Any] | None = None
        self.seed: int | None = None
        self._reward = 0.0
        self._final: np.ndarray | None = None

    @property
    def pibb_task(self):
        """The :class:`~pibb_tl.task.Task` the episodes run."""
        return self.base.task

    # -------------------------------------------------------- the physics
    def _show(self, physics: dm_mujoco.Physics) -> None:
        """The Gymnasium environment's state (or the point's position) into ``physics``."""
        model = getattr(self.base, "model", None)
        if model is not None:
            state = np.empty(mujoco.mj_stateSize(model, _STATE))
            mujoco.mj_getState(model, self.base.data, state, _STATE)
            mujoco.mj_setState(physics.model.ptr, physics.data.ptr, state, _STATE)
        else:
            path = None if self.last_info is None else self.last_info["trajectory"]
            point = np.asarray(self.pibb_task.start if path is None else path[-1], float)
            physics.data.mocap_pos[0] = [*point[:2], point[2] if point.size == 3 else POINT_PLANE]
        physics.forward()

    # ------------------------------------------------------ dm_control API
    def initialize_episode(self, physics: dm_mujoco.Physics) -> None:
        """The Gymnasium ``reset``; the physics at the start state."""
        self.gym_env.reset(seed=self.seed)
        self.seed = None
        self.last_info = None
        self._show(physics)

    def before_step(self, action: np.ndarray, physics: dm_mujoco.Physics) -> None:
        """The whole episode: the Gymnasium ``step`` of ``action`` (a bad action raises ``ActionError``)."""
        _, reward, _, _, info = self.gym_env.step(action)
        self._reward, self.last_info = float(reward), info

    def after_step(self, physics: dm_mujoco.Physics) -> None:
        """The physics at the episode's final state (over control.Environment's physics step)."""
        self._show(physics)

    def action_spec(self, physics: dm_mujoco.Physics) -> specs.BoundedArray:
        """``BoundedArray((n_params,), float64, -theta_max, theta_max, name="theta")``."""
        b = self.base
        return specs.BoundedArray(shape=(b.n_params,), dtype=np.float64, minimum=-b.theta_max,
                                  maximum=b.theta_max, name="theta")

    def observation_spec(self, physics: dm_mujoco.Physics) -> collections.OrderedDict[str, specs.Array]:
        """An ``OrderedDict`` of ``Array`` specs, one per observation key (or the flat one)."""
        if self.flat:
            shape = self.base.observation_space.shape
            return collections.OrderedDict([(FLAT_OBSERVATION_KEY,
                                             specs.Array(shape, np.float64, FLAT_OBSERVATION_KEY))])
        return collections.OrderedDict((key, specs.Array((sl.stop - sl.start,), np.float64, key))
                                       for key, sl in self.groups)

    def get_observation(self, physics: dm_mujoco.Physics) -> collections.OrderedDict[str, np.ndarray]:
        """The task's context by group (constant over an episode)."""
        obs = self.base._get_obs()
        return collections.OrderedDict((key, obs[sl].copy()) for key, sl in self.groups)

    def get_reward(self, physics: dm_mujoco.Physics) -> float:
        """``-cost`` of the episode just run."""
        return self._reward

    def get_termination(self, physics: dm_mujoco.Physics) -> float:
        """0.0: every step ends its episode."""
        return 0.0


class DMPEnvironment(control.Environment):
    """A ``dm_control.rl.control.Environment`` of one-step DMP episodes (see the module docstring).

    Parameters
    ----------
    env : str or gymnasium.Env, default ``"pibb_tl/UR5eDMP-v0"``
        A registered id of a PI^BB-TL environment (made with
        ``gymnasium.make(env, **make_kwargs)``) or an environment instance
        (possibly wrapped) whose ``unwrapped`` is a
        :class:`~pibb_tl.envs.base.DMPEnvBase`. :meth:`close` closes it.
    flat_observation : bool, default False
        One observation array under :data:`FLAT_OBSERVATION_KEY` instead of
        the named groups.
    random : int or numpy.random.RandomState, optional
        The seed of ``env.task.random`` (dm_control's convention).
    **make_kwargs
        Keywords of the environment's constructor (``task``, ``theta_max``,
        ``tracker_kwargs``...), only with an id.

    Raises
    ------
    PibbTlError
        If ``env`` is not a PI^BB-TL DMP environment, or ``make_kwargs`` come
        with an instance.
    """

    def __init__(self, env: str | gym.Env = UR5E_ENV_ID, *, flat_observation: bool = False,
                 random: int | np.random.RandomState | None = None, **make_kwargs: Any) -> None:
        if isinstance(env, str):
            env = gym.make(env, **make_kwargs)
        elif make_kwargs:
            raise PibbTlError(
                f"DMPEnvironment: keywords {sorted(make_kwargs)} only apply when env is an id, "
                "not an environment instance"
            )
        base = getattr(env, "unwrapped", None)
        if not isinstance(base, DMPEnvBase):
            raise PibbTlError(
                f"DMPEnvironment: env must be a PI^BB-TL DMP environment (a DMPEnvBase), got {type(base).__name__}"
            )
        model = getattr(base, "model", None)
        model = _point_model(base.task) if model is None else model
        physics = dm_mujoco.Physics.from_model(dm_wrapper.MjModel(model))
        task = DMPTask(env, random=random)
        task.flat = bool(flat_observation)
        super().__init__(physics, task, flat_observation=bool(flat_observation), n_sub_steps=1)

    # ------------------------------------------------------------ properties
    @property
    def gym_env(self) -> gym.Env:
        """The Gymnasium environment that runs the episodes."""
        return self.task.gym_env

    @property
    def pibb_task(self):
        """The :class:`~pibb_tl.task.Task` the episodes run (``env.task`` is dm_control's task)."""
        return self.task.pibb_task

    @property
    def last_info(self) -> dict[str, Any] | None:
        """The Gymnasium ``info`` of the last episode (``None`` until a ``LAST`` step)."""
        return self.task.last_info

    # ------------------------------------------------------------- dm_env API
    def reset(self, seed: int | None = None):
        """Start an episode; returns the ``FIRST`` TimeStep.

        Parameters
        ----------
        seed : int, optional
            Passed to the Gymnasium ``reset`` (the episodes have no randomness
            of their own; see :meth:`pibb_tl.envs.base.DMPEnvBase.reset`).
        """
        self.task.seed = seed
        return super().reset()

    def close(self) -> None:
        """Close the Gymnasium environment and free the physics' rendering contexts."""
        self.task.gym_env.close()
        self.physics.free()


def load(task: TaskLike | None = None, *, flat_observation: bool = False,
         random: int | np.random.RandomState | None = None, **env_kwargs: Any) -> DMPEnvironment:
    """dm_control's environment of ``task``: ``suite.load`` for PI^BB-TL.

    Parameters
    ----------
    task : str, pathlib.Path or pibb_tl.task.Task, optional
        A built-in task name, a task file or a task (default
        ``"ur5e-reagent"``); its ``robot`` picks the environment
        (:func:`pibb_tl.envs.env_id_for`).
    flat_observation : bool, default False
        See :class:`DMPEnvironment`.
    random : int or numpy.random.RandomState, optional
        Seed of ``env.task.random``.
    **env_kwargs
        Keywords of the Gymnasium environment (``theta_max``,
        ``tracker_kwargs``, ``nthread``...).

    Returns
    -------
    DMPEnvironment
    """
    from pibb_tl.task import load_task

    task_ = load_task("ur5e-reagent" if task is None else task)
    return DMPEnvironment(env_id_for(task_), flat_observation=flat_observation, random=random,
                          task=task_, **env_kwargs)
