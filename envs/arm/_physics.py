"""Episodes of a MuJoCo model run open loop, several at once, through :mod:`mujoco.rollout`.

An episode is an initial state and the controls of every physics step, both
known before the first step (the tracker computes its servo targets from the
plan). :class:`EpisodePhysics` runs a batch of them on a few threads and
reads the recorded full-physics states back.

**Deterministic by construction.** Every episode runs on an ``MjData`` that
``mj_resetData`` has just reset, with a zero solver warm start, so nothing
of what a thread simulated before reaches it. Reusing a thread's ``MjData``
as :mod:`mujoco.rollout`'s own thread pool does is not enough: the full
physics state (``mjSTATE_FULLPHYSICS``) holds neither the solver's warm start
(``qacc_warmstart``) nor which bodies sleep (``mjENBL_SLEEP``, the reagent
scenes), so an episode started from whatever its thread ran before, and
batches of the same episodes gave results that differed by the batch's order
and by which thread took which episode (up to 0.26 in cost on ur5e-reagent,
issue 19). Here the threads are a Python pool (the rollout releases the GIL),
each episode one single-threaded rollout call on a freshly reset data: a
batch is bit-identical to its episodes run one by one, whatever the batch
holds, its order, the thread count and the process.
"""

from __future__ import annotations

import queue
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

__all__ = ["EpisodePhysics"]


class EpisodePhysics:
    """Batched open-loop physics of one model, and its state vectors.

    Parameters
    ----------
    model : mujoco.MjModel
        The model every episode runs on.

    Attributes
    ----------
    spec : int
        The state layout, ``mjSTATE_FULLPHYSICS`` (the controls are not part
        of it: they are inputs).
    nstate : int
        Length of one state vector.
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.spec = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
        self.nstate = mujoco.mj_stateSize(model, self.spec)
        self._qpos_offset = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_TIME.value)
        # created on first use: the worker slots (one MjData and one single-threaded
        # rollout runner each) and the thread pool that runs them
        self._slots: queue.SimpleQueue[tuple[mujoco.MjData, mj_rollout.Rollout]] = queue.SimpleQueue()
        self._n_slots = 0
        self._pool: ThreadPoolExecutor | None = None
        self._pool_threads = 0

    def __getstate__(self) -> dict:
        # the slots and the pool are caches of this process; a copy makes its own
        return {"model": self.model}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["model"])

    def get_state(self, data: mujoco.MjData) -> np.ndarray:
        """The state vector (nstate,) of ``data``."""
        state = np.empty(self.nstate)
        mujoco.mj_getState(self.model, data, state, self.spec)
        return state

    def set_state(self, data: mujoco.MjData, state: np.ndarray, ctrl: np.ndarray | None = None) -> None:
        """Put ``data`` in ``state`` (and, given, the controls ``ctrl`` (nu,)), derived quantities included."""
        mujoco.mj_setState(self.model, data, state, self.spec)
        if ctrl is not None:
            data.ctrl[:] = ctrl
        mujoco.mj_forward(self.model, data)

    def qpos(self, states: np.ndarray) -> np.ndarray:
        """The ``qpos`` part (..., nq) of state vectors (..., nstate), a view."""
        return states[..., self._qpos_offset : self._qpos_offset + self.model.nq]

    def _episode(self, state0: np.ndarray, controls: np.ndarray) -> np.ndarray:
        """One episode on a freshly reset worker slot: the states (N, nstate) after every step."""
        m = self.model
        N = controls.shape[0]
        states = np.empty((1, N, self.nstate))
        if N == 0:
            return states[0]
        data, runner = self._slots.get()
        try:
            mujoco.mj_resetData(m, data)
            # skip_checks=True needs every buffer given; the scenes have no sensors,
            # so the sensordata one holds nothing (the end-effector path is read off
            # the recorded states, envs/arm/_kinematics.py)
            runner.rollout([m], [data], np.ascontiguousarray(state0[None]), np.ascontiguousarray(controls[None]),
                           control_spec=mujoco.mjtState.mjSTATE_CTRL.value, skip_checks=True, nstep=N,
                           initial_warmstart=np.zeros((1, m.nv)), state=states,
                           sensordata=np.empty((1, N, m.nsensordata)))
        finally:
            self._slots.put((data, runner))
        return states[0]

    def simulate(self, states0: Sequence[np.ndarray], controls: Sequence[np.ndarray], nthread: int) -> list[np.ndarray]:
        """Physics of a batch of episodes, each exactly as it runs alone.

        Parameters
        ----------
        states0 : sequence of numpy.ndarray, shape (nstate,)
            Initial state of each episode.
        controls : sequence of numpy.ndarray, shape (N_i, nu)
            The controls of every physics step of each episode (the lengths
            may differ).
        nthread : int
            Threads (at most one per episode); 1 runs them in this thread.

        Returns
        -------
        list of numpy.ndarray, shape (N_i, nstate)
            Per episode, the state after every physics step.
        """
        B = len(controls)
        nthread = max(1, min(int(nthread), B))
        while self._n_slots < nthread:
            self._slots.put((mujoco.MjData(self.model), mj_rollout.Rollout(nthread=0)))
            self._n_slots += 1
        if nthread == 1:
            return [self._episode(s, c) for s, c in zip(states0, controls)]
        if self._pool is None or self._pool_threads != nthread:
            if self._pool is not None:
                self._pool.shutdown()
            self._pool, self._pool_threads = ThreadPoolExecutor(nthread, thread_name_prefix="physics"), nthread
        return list(self._pool.map(self._episode, states0, controls))

    @staticmethod
    def every(state0: np.ndarray, states: np.ndarray, n: int) -> np.ndarray:
        """``state0`` and every ``n``-th of one episode's ``states`` (N, nstate): the control steps (T, nstate)."""
        return np.concatenate([state0[None], states[n - 1 :: n]]) if states.shape[0] else state0[None]
