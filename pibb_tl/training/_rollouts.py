"""Rollouts and costs: what a parameter vector does on a task, and what it costs.

The optimizer never sees the task: it gets a function from a batch of
parameter vectors ``(M, P)`` to costs ``(M,)`` (:func:`make_cost_function`).
For kinematic tasks that function is a DMP rollout (one matrix product) plus
the compiled robustness; for the UR5e it runs the Gymnasium environment
(all samples of an update in one batched step, or through a vector env).
:func:`evaluate` runs one parameter vector and reports robustness, cost and
trajectory; :func:`regions_visited` and :func:`first_satisfied_update` read
trajectories and histories.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from pibb_tl.envs import env_id_for
from pibb_tl.task import Task

__all__ = [
    "FIDELITIES",
    "CostFunction",
    "Episodes",
    "Evaluator",
    "evaluate",
    "first_satisfied_update",
    "make_cost_function",
    "regions_visited",
]

CostFunction = Callable[[np.ndarray], np.ndarray]


def regions_visited(task: Task, trajectory: np.ndarray) -> list[str]:
    """Names of the task's (non-obstacle) regions that ``trajectory`` enters, in order of first entry."""
    Y = np.asarray(trajectory, dtype=float)
    entries = []
    for name, region in task.regions.items():
        if name in task.obstacles:
            continue
        inside = np.flatnonzero(region.signed_distance(Y) <= 0.0)
        if inside.size:
            entries.append((int(inside[0]), name))
    return [name for _, name in sorted(entries)]


class Episodes:
    """The environments of one task's training: one per fidelity, built on first use, shared.

    A :func:`pibb_tl.training.train` call steps one environment of each
    fidelity for everything: the judges of every restart (:class:`Evaluator`)
    and the in-process cost functions of every route
    (:func:`make_cost_function`). A route's task differs from the task in its
    formula only; the environment's scene, robot and objects come from the
    regions and objects, and its score from the task it holds at each step
    (:func:`_scoring`). Close it when the training is done.
    """

    def __init__(self, task: Task) -> None:
        self.task = task
        self._envs: dict[str, Any] = {}

    def env(self, fidelity: str):
        """The Gymnasium environment of ``fidelity`` (``gym.make`` of the task's id), built on first use."""
        if fidelity not in self._envs:
            import gymnasium as gym

            import pibb_tl.envs  # noqa: F401 - registers the environments

            self._envs[fidelity] = gym.make(env_id_for(self.task), task=self.task,
                                            **_fidelity_kwargs(self.task, fidelity))
        return self._envs[fidelity]

    def close(self) -> None:
        for env in self._envs.values():
            env.close()
        self._envs.clear()


@contextmanager
def _scoring(env, task: Task) -> Iterator[None]:
    """``env`` scoring its episodes with ``task`` (a route of the task it was built for), then as before."""
    base = env.unwrapped
    held = base.task
    base.task = task
    try:
        yield
    finally:
        base.task = held


class _EnvCost:
    """Cost of a batch of parameter vectors, measured by running a Gymnasium env.

    With 0 or 1 worker the environment's :meth:`step_batch` runs all samples
    of an update at once (the UR5e simulates them in one multi-threaded
    rollout, bit-identical to one by one). With more, an ``AsyncVectorEnv``
    of ``workers`` copies (the ``spawn`` context: forked workers hang when
    the parent already holds a GL context).
    """

    def __init__(self, task: Task, env_id: str, workers: int, seed: int, fidelity: str = "physics",
                 episodes: Episodes | None = None) -> None:
        import gymnasium as gym

        self.task = task
        # the plan fidelity's episodes cost less than a worker's round trip: always in process
        self.vector = workers > 1 and fidelity != "plan"
        # the shared environment of the training (in process only: the vector env's copies are its own)
        self.shared = episodes is not None and not self.vector
        kwargs = _fidelity_kwargs(task, fidelity)
        if self.vector:
            self.envs = gym.make_vec(
                env_id, num_envs=workers, vectorization_mode="async",
                vector_kwargs={"context": "spawn"}, task=task, **kwargs,
            )
        elif self.shared:
            self.envs = episodes.env(fidelity)
        else:
            self.envs = gym.make(env_id, task=task, **kwargs)
        self.n = max(1, workers)
        self.seed = seed
        self.calls = 0

    def __call__(self, thetas: np.ndarray) -> np.ndarray:
        thetas = np.atleast_2d(thetas)
        if not self.vector:
            self.envs.reset(seed=self.seed + self.calls)
            self.calls += 1
            with _scoring(self.envs, self.task):
                rewards, _ = self.envs.unwrapped.step_batch(thetas)
            return -rewards
        costs = np.empty(len(thetas))
        for lo in range(0, len(thetas), self.n):
            chunk = thetas[lo : lo + self.n]
            actions = np.zeros((self.n, thetas.shape[1]), dtype=self.envs.single_action_space.dtype)
            actions[: len(chunk)] = chunk
            # Every episode is a single step; an explicit reset before each batch
            # keeps the vector env's autoreset bookkeeping out of the picture.
            self.envs.reset(seed=self.seed + self.calls)
            self.calls += 1
            _, reward, _, _, _ = self.envs.step(actions)
            costs[lo : lo + len(chunk)] = -np.asarray(reward[: len(chunk)], dtype=float)
        return costs

    def close(self) -> None:
        if not self.shared:  # a shared one is closed by its Episodes
            self.envs.close()


class _KinematicCost:
    """Cost of a batch for a kinematic task: DMP rollout + compiled robustness."""

    def __init__(self, task: Task) -> None:
        self.task = task

    def __call__(self, thetas: np.ndarray) -> np.ndarray:
        return np.asarray(self.task.cost(self.task.dmp.positions(np.atleast_2d(thetas))), dtype=float)

    def close(self) -> None:
        pass


#: The UR5e episode fidelities a cost or an evaluation can ask for (:mod:`pibb_tl.envs.ur5e_dmp`).
FIDELITIES = ("physics", "kinematic", "plan")


def _fidelity_kwargs(task: Task, fidelity: str) -> dict[str, Any]:
    """The environment keywords of ``fidelity``: only the UR5e has more than one."""
    if fidelity not in FIDELITIES:
        raise ValueError(f"unknown fidelity {fidelity!r}; choose {' or '.join(FIDELITIES)}")
    return {"fidelity": fidelity} if task.robot_spec.simulated else {}


def make_cost_function(task: Task, *, backend: str = "auto", workers: int = 0, seed: int = 0,
                       fidelity: str = "physics", episodes: Episodes | None = None):
    """A batch cost function ``(M, P) -> (M,)`` for ``task``, with a ``close()``.

    Parameters
    ----------
    backend : {"auto", "kinematic", "env"}
        ``auto`` uses the kinematic shortcut for point tasks and the
        environment for the UR5e.
    workers : int
        Environment copies for the ``env`` backend (0 or 1: one, in process).
    fidelity : {"physics", "kinematic", "plan"}
        The UR5e's episodes (:mod:`pibb_tl.envs.ur5e_dmp`); other robots have one.
    episodes : Episodes, optional
        The training's environments: the ``env`` backend in process steps
        the one of ``fidelity`` (``task`` a route of their task) instead of
        building its own.
    """
    if backend == "auto":
        backend = "env" if task.robot_spec.simulated else "kinematic"
    if backend == "kinematic":
        return _KinematicCost(task)
    if backend == "env":
        import pibb_tl.envs  # noqa: F401 - registers the environments

        return _EnvCost(task, env_id_for(task), workers, seed, fidelity, episodes)
    raise ValueError(f"unknown cost backend {backend!r}; choose auto, kinematic or env")


class Evaluator:
    """Runs parameter vectors once each on a task and reports what :func:`evaluate` reports.

    For the UR5e it keeps one environment of the requested fidelity, built on
    the first call, so that a training judges every restart's result without
    building a model per judgement. Close it (or use it as a context manager).

    Parameters
    ----------
    task : Task
    backend : {"auto", "kinematic", "env"}
        As :func:`make_cost_function`.
    fidelity : {"physics", "kinematic", "plan"}
        The UR5e's episodes.
    episodes : Episodes, optional
        The training's environments, of this task: the one of ``fidelity`` is
        used (and left open) instead of one of its own.
    """

    def __init__(self, task: Task, *, backend: str = "auto", fidelity: str = "physics",
                 episodes: Episodes | None = None) -> None:
        self.task = task
        self.backend = ("env" if task.robot_spec.simulated else "kinematic") if backend == "auto" else backend
        self.kwargs = _fidelity_kwargs(task, fidelity)
        self.fidelity = fidelity
        self.episodes = episodes
        self._env = None

    def __call__(self, theta: np.ndarray) -> dict[str, Any]:
        """One episode of ``theta`` (P,): robustness, cost, trajectory (and the UR5e's figures)."""
        task = self.task
        theta = np.asarray(theta, dtype=float)
        if self.backend == "kinematic":
            Y = task.dmp.positions(theta)
            rho, rho_s = task.robustness(Y), task.robustness(Y, smooth=True)
            return {"trajectory": Y, "robustness": rho, "smooth_robustness": rho_s,
                    "cost": float(task.cost(Y)), "satisfied": rho > 0}
        if self._env is None:
            if self.episodes is not None:
                self._env = self.episodes.env(self.fidelity)
            else:
                import gymnasium as gym

                import pibb_tl.envs  # noqa: F401

                self._env = gym.make(env_id_for(task), task=task, **self.kwargs)
        self._env.reset(seed=0)
        with _scoring(self._env, task):
            _, _, _, _, info = self._env.step(theta.astype(self._env.action_space.dtype))
        info = dict(info)
        info["satisfied"] = bool(info["satisfied"])
        return info

    def close(self) -> None:
        if self._env is not None and self.episodes is None:  # a shared one is closed by its Episodes
            self._env.close()
        self._env = None

    def __enter__(self) -> Evaluator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def evaluate(task: Task, theta: np.ndarray, *, backend: str = "auto", fidelity: str = "physics") -> dict[str, Any]:
    """Run ``theta`` once and report robustness, cost and the trajectory (:class:`Evaluator`).

    For the UR5e the numbers are computed on the achieved end-effector path,
    of the physics unless ``fidelity="kinematic"``.
    """
    with Evaluator(task, backend=backend, fidelity=fidelity) as run:
        return run(theta)


def first_satisfied_update(task: Task, mean_thetas) -> int | None:
    """First update (1-based) whose mean trajectory satisfies the formula exactly.

    Computed on the planned (kinematic) trajectory of each update's mean: for
    the UR5e this is a cheap proxy; the final result is always re-measured on
    the achieved path.
    """
    thetas = np.asarray(mean_thetas, dtype=float)
    if thetas.size == 0:
        return None
    rho = np.atleast_1d(task.robustness(task.dmp.positions(thetas)))
    hits = np.flatnonzero(rho > 0)
    return int(hits[0]) + 1 if hits.size else None
