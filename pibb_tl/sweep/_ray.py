"""Ray for the sweeps (``pibb_tl.sweep``): connecting, and mapping calls onto Ray tasks.

Ray is an optional extra (``pip install 'pibb-tl[sweep]'``); everything here
imports it lazily and says how to install it when it is missing.

Every run is a Ray task made by :func:`remote_function`: it reserves the
run's CPUs (``--cpus-per-run``, default 1), keeps Ray's default retries of
system failures (a worker process that died, a node that was lost: Ray runs
the task again, and a run on the driver's node resumes from its
checkpoints) and retries no exception (``retry_exceptions=False``: a run
that raised raises again; it is reported as failed), and it sets the run's
physics threads to those CPUs (``PIBB_TL_NTHREAD``, the UR5e environment's
``nthread``), so that 64 runs on a 64-core node start 64 threads, not 64 x 64.
A ``runtime_env`` (``--runtime-env``) is the job's: it is how a cluster gets
the code (docs/sweeps.md).
"""

from __future__ import annotations

import json
import logging
import math
import os
import socket
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from pibb_tl.sweep._args import SweepError

__all__ = ["RAY_MISSING", "check_cpus_per_run", "connect", "node_id", "ray_map", "ray_target", "remote_function",
           "require_ray", "runtime_env_of", "run_threads"]

RAY_MISSING = "Ray is not installed; sweeps need the optional extra: pip install 'pibb-tl[sweep]'"


def require_ray():
    """The ``ray`` module, or a :class:`SweepError` that says how to install it."""
    try:
        import ray
    except ImportError:
        raise SweepError(RAY_MISSING) from None
    return ray


def connect(address: str | None, num_cpus: int | None, runtime_env: Mapping[str, Any] | None = None) -> bool:
    """Attach to Ray; returns whether this call started the connection (and must end it).

    An already initialised Ray (a test's, a notebook's) is used as it is (a
    ``runtime_env`` cannot be given to it then). Else ``address``, then
    ``RAY_ADDRESS``, name a cluster; with neither, a local Ray of this process
    alone (``"local"``: never a stray ``ray start`` of the same machine by
    accident). ``runtime_env`` becomes the job's (``ray.init(runtime_env=...)``).
    """
    ray = require_ray()
    if ray.is_initialized():
        if runtime_env:
            raise SweepError("--runtime-env: Ray is already initialised in this process; give the runtime_env to "
                             "its ray.init instead")
        return False
    target = ray_target(address, num_cpus)
    where = "--address" if address else "RAY_ADDRESS"
    kwargs: dict[str, Any] = {"logging_level": logging.WARNING, "log_to_driver": True}
    if runtime_env:
        kwargs["runtime_env"] = dict(runtime_env)
    if target == "local":
        kwargs.update(num_cpus=num_cpus, include_dashboard=False)
    else:
        _check_reachable(target, where)
    try:
        ray.init(address=target, **kwargs)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise SweepError(f"{where} {target}: cannot connect to a Ray cluster there ({first})") from None
    return True


def ray_target(address: str | None, num_cpus: int | None) -> str:
    """Where Ray runs (``"local"`` or a cluster address), the CPUs checked: all before Ray starts."""
    if num_cpus is not None and (isinstance(num_cpus, bool) or not isinstance(num_cpus, int) or num_cpus < 1):
        # 0 would leave every task waiting for a CPU for ever (Ray's autoscaler waits).
        raise SweepError(f"--cpus must be an integer >= 1 (CPUs of the local Ray), got {num_cpus!r}")
    target = address or os.environ.get("RAY_ADDRESS") or "local"
    if target != "local" and num_cpus is not None:
        raise SweepError("--cpus is for a local Ray only; a cluster's size is what `ray start --num-cpus` gave it")
    return target


def _check_reachable(target: str, where: str) -> None:
    """Fail in seconds, not minutes, when nothing listens at ``host:port``.

    Ray itself retries an unreachable cluster for about two minutes before it
    gives up; a typo in an address deserves a quick answer. ``auto`` and
    addresses without a port are left to Ray.
    """
    host, sep, port = target.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit():
        return
    try:
        socket.create_connection((host or "127.0.0.1", int(port)), timeout=5).close()
    except OSError as exc:
        raise SweepError(f"{where} {target}: no Ray cluster answers there ({exc.strerror or exc}); start one "
                         "with `ray start --head` (docs/sweeps.md)") from None


def node_id() -> str:
    """The Ray node this process runs on (the driver compares it with a worker's)."""
    return require_ray().get_runtime_context().get_node_id()


def run_threads(cpus: float) -> int:
    """The physics threads of a run that Ray gave ``cpus`` CPUs (a fraction counts as one)."""
    return max(1, math.floor(cpus))


def check_cpus_per_run(cpus: float, address: str | None, num_cpus: int | None, option: str = "--cpus-per-run") -> float:
    """``cpus`` as a float: positive, finite and, for a local Ray, at most its CPUs (else no run could start).

    Raises
    ------
    SweepError
        Otherwise, in one line.
    """
    try:
        value = float(cpus)
    except (TypeError, ValueError):
        value = float("nan")
    if isinstance(cpus, bool) or not (math.isfinite(value) and value > 0):
        raise SweepError(f"{option} must be a positive number of CPUs, got {cpus!r}")
    if (address or os.environ.get("RAY_ADDRESS") or "local") == "local":
        have = num_cpus if num_cpus is not None else (os.cpu_count() or 1)
        if value > have:
            raise SweepError(f"{option} {value:g} is more than the {have} CPUs of the local Ray: no run could start")
    return value


def runtime_env_of(value: Mapping[str, Any] | str | Path | None) -> dict[str, Any] | None:
    """A Ray ``runtime_env``: a mapping, a JSON object, or the path of a file holding one.

    Raises
    ------
    SweepError
        Not JSON, not an object, or a file that does not read.
    """
    if value is None or isinstance(value, Mapping):
        return None if value is None else dict(value)
    text = str(value).strip()
    where = "--runtime-env"
    if not text.startswith(("{", "[")):
        path = Path(text).expanduser()
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise SweepError(f"{where} {value}: neither a JSON object nor a readable JSON file "
                             f"({getattr(exc, 'strerror', None) or exc})") from None
        where = f"--runtime-env {path}"
    try:
        env = json.loads(text)
    except json.JSONDecodeError as exc:
        raise SweepError(f"{where}: not JSON ({exc.msg} at line {exc.lineno} column {exc.colno})") from None
    if not isinstance(env, dict):
        raise SweepError(f"{where}: a runtime_env is a JSON object ({{\"py_modules\": [...], ...}}), "
                         f"got {type(env).__name__}")
    return env


def remote_function(fn: Callable[..., Any], cpus: float) -> Any:
    """``fn`` as a Ray remote function of the sweeps' options (see the module docstring).

    Parameters
    ----------
    fn : callable
        What runs in the Ray worker (pickled by Ray's cloudpickle).
    cpus : float
        CPUs Ray reserves for each call; the physics threads follow them
        (:func:`run_threads`).
    """
    from pibb_tl.envs.ur5e_dmp import NTHREAD_ENV

    ray = require_ray()
    threads = str(run_threads(cpus))

    def run(*args: Any, **kwargs: Any) -> Any:  # in the Ray worker
        os.environ[NTHREAD_ENV] = threads
        return fn(*args, **kwargs)

    run.__name__ = run.__qualname__ = getattr(fn, "__name__", "run")
    # Ray's default max_retries (3) reruns a task whose worker or node died; exceptions are not retried.
    return ray.remote(num_cpus=cpus, retry_exceptions=False)(run)


def ray_map(calls: Sequence[Callable[[], Any]], *, address: str | None = None, num_cpus: int | None = None,
            cpus_per_call: float = 1.0, runtime_env: Mapping[str, Any] | str | None = None) -> list[Any]:
    """Run zero-argument callables as Ray tasks; their results in the order of ``calls``.

    The engine of :func:`run_sweep` for jobs that are not one ``train`` call
    each (``pibb-tl reproduce --ray``). The callables are pickled with Ray's
    cloudpickle (closures and lambdas included); an exception in one is
    raised here.

    Parameters
    ----------
    calls : sequence of callables
    address : str, optional
        A Ray cluster (default ``RAY_ADDRESS``, else a local Ray).
    num_cpus : int, optional
        CPUs of the local Ray (default: all).
    cpus_per_call : float
        CPUs Ray reserves for each call (and its physics threads).
    runtime_env : mapping, JSON text or file, optional
        The job's Ray ``runtime_env`` (:func:`runtime_env_of`).
    """
    ray = require_ray()
    cpus_per_call = check_cpus_per_run(cpus_per_call, address, num_cpus, option="cpus_per_call")
    started = connect(address, num_cpus, runtime_env_of(runtime_env))
    try:
        remote = remote_function(_call, cpus_per_call)
        return ray.get([remote.remote(c) for c in calls])
    finally:
        if started:
            ray.shutdown()


def _call(fn: Callable[[], Any]) -> Any:
    return fn()
