"""Shared one-step-episode logic of the PI^BB-TL environments (SPEC sections 5, 9).

An episode of a DMP environment is a single step: the action is the DMP
parameter vector ``theta``, :meth:`DMPEnvBase.step` generates the DMP
trajectory, executes it (subclass hook :meth:`DMPEnvBase._execute`: the
kinematic point simply follows it, the UR5e tracks it in MuJoCo), evaluates the
task's formula on the executed trajectory and terminates::

    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(theta)
    # reward = -cost, terminated = True, truncated = False

``info`` (every environment):

=====================  =======================================================
``robustness``         exact robustness of the executed trajectory (m)
``smooth_robustness``  smoothed robustness ``rho~`` (task's ``k1``, ``k2``) (m)
``cost``               ``cost_robustness + cost_path + cost_goal`` (``reward = -cost``)
``cost_robustness``    ``max(0, -rho~)`` ("satisfy") or ``max(0, m - rho~)``
                       ("margin m"), the task's cost mode
``cost_path``          ``task.path_weight`` x path length
``cost_goal``          ``task.goal_weight`` x distance of the last point to the goal
``satisfied``          ``robustness > 0`` (with a robot's implicit conjuncts:
                       ``min(formula, info["implicit_robustness"])``)
``trajectory``         ``(T, D)`` executed trajectory in task coordinates (m)
``planned_trajectory`` ``(T, D)`` the DMP's output (m)
=====================  =======================================================

plus what :meth:`DMPEnvBase._execute` adds (the UR5e's tracker figures).

**Action space**: ``Box(-theta_max, theta_max, (task.n_params,), float64)``,
``theta_max`` a constructor keyword (default :data:`THETA_MAX` = 1000, far
beyond any useful DMP weight: the task files' trajectories use weights of
order 10-100; at most :data:`THETA_LIMIT` = 1e6). An action outside the box
is **rejected**, not clipped: :meth:`DMPEnvBase.check_action` raises
:class:`ActionError` (a ``ValueError``) naming the entry, as it does for NaN,
inf or a wrong shape, so that an optimizer's samples are never silently
altered and no action can overflow the trajectory or the cost (an action of
1e300 is an error, not a reward of ``-inf``). The bound and the task file's
limits (docs/reliability.md) keep every cost finite; a cost that is not
finite all the same raises :class:`ActionError` too.

**Observation space**: the task's context, constant over an episode, as a
float64 vector (names in :attr:`DMPEnvBase.observation_names`)::

    [start (D), goal (D), centre of region 1 (D), ..., centre of region K (D)]

regions (obstacles included) in sorted name order, every coordinate in
metres; bounds ``[-obs_bound, obs_bound]`` with ``obs_bound = max(1000,
2 * max |coordinate|)``.

**Rendering**: ``render_mode="rgb_array"`` returns the current frame (after a
step: the final state with the executed path drawn as a trail);
``"rgb_array_list"`` returns the frames of the whole last episode, sampled at
``metadata["render_fps"]`` frames per second of simulated time (after a reset:
the initial frame alone). ``"human"`` (the UR5e only: MuJoCo's viewer,
:mod:`pibb_tl.envs.viewer`) shows the state in a window after ``reset`` and
``step`` by itself; :meth:`~DMPEnvBase.render` returns None.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, SupportsFloat, TypedDict

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pibb_tl import validate as _validate
from pibb_tl.errors import PibbTlError
from pibb_tl.task import Task, load_task

__all__ = ["THETA_LIMIT", "THETA_MAX", "ActionError", "DMPEnvBase", "EnvOptions", "TaskLike"]

#: Default bound of the action space (DMP weights).
THETA_MAX = 1e3
#: Largest accepted ``theta_max``: with the task file's limits on lengths and
#: weights, a trajectory and its cost stay far from overflow.
THETA_LIMIT = 1e6
#: Largest frame side (pixels) of a render.
MAX_FRAME = 8192


class ActionError(PibbTlError):
    """An action the environment refuses: wrong shape, NaN/inf, or outside the action space."""
#: Default bound of the observation space (metres).
OBS_BOUND = 1e3

TaskLike = str | Path | Task


class EnvOptions(TypedDict, total=False):
    """The keywords every DMP environment takes, as :class:`DMPEnvBase` documents them.

    A subclass passes them on (``**options: Unpack[EnvOptions]``), so that
    they, their types and their defaults are written once.
    """

    theta_max: float
    render_mode: str | None
    width: int
    height: int
    render_fps: int


class DMPEnvBase(gym.Env[np.ndarray, np.ndarray]):
    """One step = one DMP episode on a PI^BB-TL task (see the module docstring).

    Parameters
    ----------
    task : str, pathlib.Path or pibb_tl.task.Task, optional
        A built-in task name, a path to a task file, or a task (default
        :attr:`default_task`).
    theta_max : float, default THETA_MAX
        Bound of the action space (DMP weights; see the module docstring),
        positive and at most :data:`THETA_LIMIT`.
    render_mode : {None, "rgb_array", "rgb_array_list"} or "human"
        What :meth:`render` returns (``"human"`` where ``metadata["render_modes"]``
        lists it: a window).
    width, height : int, default 640, 480
        Frame size in pixels, 1 to :data:`MAX_FRAME` (a subclass may allow
        less).
    render_fps : int, default 30
        Frames per second of simulated time in ``"rgb_array_list"`` mode
        (also ``metadata["render_fps"]``).

    Raises
    ------
    ValueError
        An unknown ``render_mode``.
    pibb_tl.validate.InvalidValue
        A value of the wrong type or out of its range (a ``ValueError``,
        like every :class:`~pibb_tl.errors.PibbTlError`).
    pibb_tl.errors.PibbTlError
        A task that does not load.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array", "rgb_array_list"], "render_fps": 30}
    default_task: str = "case2-prefer-b"

    def __init__(
        self,
        task: TaskLike | None = None,
        *,
        theta_max: float = THETA_MAX,
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
        render_fps: int = 30,
    ) -> None:
        self.task: Task = load_task(self.default_task if task is None else task)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        theta_max = _validate.number(theta_max, "theta_max", positive=True, maximum=THETA_LIMIT)
        render_fps = _validate.integer(render_fps, "render_fps", minimum=1)
        self.render_mode = render_mode
        self.width = _validate.integer(width, "width", minimum=1, maximum=MAX_FRAME)
        self.height = _validate.integer(height, "height", minimum=1, maximum=MAX_FRAME)
        self.metadata = {**type(self).metadata, "render_fps": render_fps}
        self.theta_max = theta_max
        self.dt = float(self.task.dt)
        self.n_params = int(self.task.n_params)
        self.action_space = spaces.Box(-self.theta_max, self.theta_max, (self.n_params,), np.float64)

        names, obs = self._context()
        self.observation_names: tuple[str, ...] = names
        self._obs = obs
        bound = max(OBS_BOUND, 2.0 * float(np.abs(obs).max(initial=0.0)))
        self.observation_space = spaces.Box(-bound, bound, obs.shape, np.float64)

        self._frames: list[np.ndarray] = []
        self._last_info: dict[str, Any] | None = None

    # ------------------------------------------------------------------ hooks
    def _execute(self, planned: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        """Run the planned trajectory (the subclass's hook).

        Called by :meth:`step`; subclasses render the frames of the episode
        here when ``render_mode == "rgb_array_list"``.

        Parameters
        ----------
        planned : numpy.ndarray, shape (T, D)
            The DMP's output (m).

        Returns
        -------
        executed : numpy.ndarray, shape (T, D)
            The executed trajectory in task coordinates (m).
        extra : dict
            Keys added to ``info`` (``clearances``: obstacle name -> ``(T,)``
            signed distances of the robot, used by the robustness).
        """
        raise NotImplementedError

    def _reset_state(self) -> None:
        """Restore the whole simulation state (called by :meth:`reset`)."""

    def _render_current(self) -> np.ndarray:
        """The frame of the current state, ``(height, width, 3)`` uint8."""
        raise NotImplementedError

    def _render_human(self) -> None:
        """Show the current state in a window (``render_mode="human"``, a subclass that lists it)."""
        raise NotImplementedError

    # -------------------------------------------------------------- context
    def _context(self) -> tuple[tuple[str, ...], np.ndarray]:
        task = self.task
        axes = "xyz"[: task.dimension]
        names: list[str] = []
        parts: list[np.ndarray] = []
        for label, point in (("start", task.start), ("goal", task.goal)):
            names += [f"{label}.{a}" for a in axes]
            parts.append(np.asarray(point, float))
        for rname in sorted(task.regions):
            center = np.asarray(task.regions[rname].to_dict()["center"], float)
            names += [f"{rname}.center.{a}" for a in axes]
            parts.append(center[: task.dimension])
        return tuple(names), np.concatenate(parts).astype(np.float64)

    def _get_obs(self) -> np.ndarray:
        return self._obs.copy()

    # ------------------------------------------------------------------- API
    def check_action(self, action: Any) -> np.ndarray:
        """The action as a float64 ``(n_params,)`` vector.

        Parameters
        ----------
        action : array_like
            What was passed to :meth:`step`.

        Returns
        -------
        numpy.ndarray, shape (n_params,)

        Raises
        ------
        ActionError
            Not numeric, complex, the wrong shape, NaN/inf, or an entry outside
            ``[-theta_max, theta_max]`` (see the module docstring: rejected,
            never clipped).
        """
        try:
            raw = np.asarray(action)
            # numpy would drop a complex action's imaginary part (with a warning only): refused instead.
            theta = None if raw.dtype.kind == "c" else np.asarray(raw, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ActionError(f"action must be a numeric array of shape ({self.n_params},): {exc}") from None
        if theta is None:
            raise ActionError(f"action must be real numbers, got a complex array (dtype {raw.dtype}); its imaginary "
                              "part would be dropped")
        if theta.shape != (self.n_params,):
            raise ActionError(
                f"action must be the DMP parameter vector of shape ({self.n_params},) "
                f"for task {self.task.name!r}, got shape {theta.shape}"
            )
        if not np.all(np.isfinite(theta)):
            bad = np.flatnonzero(~np.isfinite(theta))
            raise ActionError(f"action contains NaN or inf at indices {bad.tolist()}")
        outside = np.flatnonzero(np.abs(theta) > self.theta_max)
        if outside.size:
            i = int(outside[np.argmax(np.abs(theta[outside]))])
            raise ActionError(
                f"action entry {i} is {theta[i]:g}, outside the action space [-{self.theta_max:g}, "
                f"{self.theta_max:g}] ({outside.size} entries outside); actions are rejected, not clipped "
                f"(a larger bound: theta_max=..., at most {THETA_LIMIT:g})"
            )
        return theta

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode: restores the whole state.

        The environment has no randomness of its own (the task is fixed); the
        seed only seeds :attr:`np_random` (Gymnasium's convention).

        Parameters
        ----------
        seed : int, optional
            Seed of :attr:`np_random`.
        options : dict, optional
            Unused.

        Returns
        -------
        observation : numpy.ndarray
            The task's context (see the module docstring).
        info : dict
            Empty.
        """
        super().reset(seed=seed)
        self._reset_state()
        self._last_info = None
        self._frames = []
        if self.render_mode == "rgb_array_list":
            self._frames.append(self._render_current())
        elif self.render_mode == "human":
            self._render_human()
        return self._get_obs(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Run one whole episode with DMP parameters ``action``; always terminates.

        Parameters
        ----------
        action : numpy.ndarray, shape (n_params,)
            The DMP parameters ``theta``, checked by :meth:`check_action`.

        Returns
        -------
        observation : numpy.ndarray
            The task's context, unchanged.
        reward : float
            ``-info["cost"]``.
        terminated : bool
            Always True.
        truncated : bool
            Always False.
        info : dict
            See the module docstring.

        Raises
        ------
        ActionError
            A refused action, or a cost that is not finite.
        """
        theta = self.check_action(action)
        planned = np.asarray(self.task.dmp.positions(theta), dtype=np.float64)
        self._frames = []
        executed, extra = self._execute(planned)
        info = self._score(planned, executed, extra)
        self._last_info = info
        if self.render_mode == "human":
            self._render_human()
        return self._get_obs(), -info["cost"], True, False, info

    def step_batch(self, actions: np.ndarray) -> tuple[np.ndarray, list[dict[str, Any]]]:
        """Run one episode per row of ``actions``.

        Each episode is exactly the one :meth:`step` runs for that row (after a
        :meth:`reset`); a subclass may simulate them together
        (:meth:`_execute_batch`). Used by PI^BB for the samples of an update.
        Renders nothing; the state afterwards is that of the last episode.

        Parameters
        ----------
        actions : numpy.ndarray, shape (M, n_params)
            One action a row.

        Returns
        -------
        rewards : numpy.ndarray, shape (M,)
        infos : list of dict
            The ``info`` of each episode.

        Raises
        ------
        ValueError
            ``actions`` not two-dimensional.
        ActionError
            A refused row, or a cost that is not finite.
        """
        arr = np.asarray(actions, dtype=np.float64)
        if arr.ndim != 2:
            raise ValueError(f"actions must have shape (M, {self.n_params}), got {arr.shape}")
        # Row by row, as step() does: a batched matrix product rounds differently.
        planned = [np.asarray(self.task.dmp.positions(self.check_action(a)), dtype=np.float64) for a in arr]
        infos = self._score_batch(planned, self._execute_batch(planned))
        if infos:
            self._last_info = infos[-1]
        return np.array([-i["cost"] for i in infos], dtype=float), infos

    def _execute_batch(self, planned: list[np.ndarray]) -> list[tuple[np.ndarray, dict[str, Any]]]:
        """Run planned trajectories (each ``(T, D)``) from the reset state; default one by one."""
        out = []
        for p in planned:
            self._reset_state()
            out.append(self._execute(p))
        return out

    def _score_batch(self, planned: list[np.ndarray],
                     executed: list[tuple[np.ndarray, dict[str, Any]]]) -> list[dict[str, Any]]:
        """The ``info`` of each episode of a batch (:meth:`_score`).

        Episodes of one length with clearances of the same obstacles (the
        UR5e's, every fidelity) get their robustness in one evaluation of the
        formula: it is computed row by row, so each equals its episode's alone
        (``tests/test_determinism.py``), for the price of one.
        """
        shapes = {e.shape for e, _ in executed}
        names = {tuple(sorted(x.get("clearances") or ())) for _, x in executed}
        if len(executed) < 2 or len(shapes) > 1 or len(names) > 1:
            return [self._score(p, e, x) for p, (e, x) in zip(planned, executed)]
        Y = np.stack([e for e, _ in executed])
        near = {n: np.stack([x["clearances"][n] for _, x in executed]) for n in names.pop()} or None
        rho = self.task.robustness(Y, clearances=near)
        rho_s = self.task.robustness(Y, smooth=True, clearances=near)
        return [self._score(p, e, x, robustness=(float(r), float(r_s)))
                for p, (e, x), r, r_s in zip(planned, executed, rho, rho_s)]

    def _score(self, planned: np.ndarray, executed: np.ndarray, extra: dict[str, Any],
               robustness: tuple[float, float] | None = None) -> dict[str, Any]:
        """The ``info`` of an episode (robustness, costs...) from its trajectories.

        ``robustness``: the formula's exact and smoothed robustness of
        ``executed`` (m), where the caller computed them already (a batch).
        """
        task = self.task
        # A robot's execution reports its clearances from the obstacles: the
        # whole robot, not only the end effector, must keep the formula.
        clearances = extra.get("clearances")
        if robustness is None:
            rho = float(task.robustness(executed, clearances=clearances))
            rho_s = float(task.robustness(executed, smooth=True, clearances=clearances))
        else:
            rho, rho_s = robustness
        # A robot's implicit conjuncts (the UR5e: the table top, the joint speed
        # limits), in metres: a hard min, so the smoothed value stays a sound
        # under-approximation of the exact one.
        implicit = extra.get("implicit_robustness")
        if implicit is not None:
            rho, rho_s = min(rho, float(implicit)), min(rho_s, float(implicit))
        # The one function of the episode cost, the one training uses too.
        terms = task.episode_cost(rho_s, executed)
        cost_robustness, cost_path, cost_goal, cost = (float(t) for t in terms)
        if not np.isfinite(cost):
            # Unreachable within the action bound and the task file's limits; a
            # task built by hand may still overflow, and -inf is no reward.
            raise ActionError(f"the episode's cost overflowed (robustness term {cost_robustness!r}, path "
                              f"{cost_path!r}, goal {cost_goal!r}) for task {task.name!r}")
        info: dict[str, Any] = {
            "robustness": rho,
            "smooth_robustness": rho_s,
            "cost": cost,
            "cost_robustness": cost_robustness,
            "cost_path": cost_path,
            "cost_goal": cost_goal,
            "satisfied": bool(rho > 0.0),
            "trajectory": executed,
            "planned_trajectory": planned,
        }
        info.update(extra)
        return info

    def render(self) -> np.ndarray | list[np.ndarray] | None:  # type: ignore[override]
        """See the module docstring; None when ``render_mode`` is None."""
        if self.render_mode is None:
            gym.logger.warn("render() called with render_mode=None; pass render_mode= to the constructor")
            return None
        if self.render_mode == "rgb_array":
            return self._render_current()
        if self.render_mode == "human":
            self._render_human()
            return None
        if not self._frames:
            self._frames.append(self._render_current())
        return list(self._frames)

    # --------------------------------------------------------------- helpers
    def frame_steps(self, n_steps: int) -> np.ndarray:
        """Control-step indices of the frames of an episode.

        Frame ``k`` shows simulated time ``k / render_fps``, i.e. the sample
        nearest to it; the last sample is always included.

        Parameters
        ----------
        n_steps : int
            The episode's samples.

        Returns
        -------
        numpy.ndarray of int
            Increasing indices into the episode's samples.
        """
        duration = (n_steps - 1) * self.dt
        fps = self.metadata["render_fps"]
        times = np.arange(0.0, duration + 1e-9, 1.0 / fps)
        idx = np.unique(np.minimum(np.rint(times / self.dt).astype(int), n_steps - 1))
        if idx[-1] != n_steps - 1:
            idx = np.append(idx, n_steps - 1)
        return idx
