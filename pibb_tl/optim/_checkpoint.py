"""The PI^BB checkpoint file: one ``.npz`` (arrays and one JSON string, no pickle).

Version 2 holds, besides the optimiser's state (mean, covariance, the
generator's ``bit_generator`` state, counts, best-so-far, history and
hyperparameters):

``stop``
    ``{"reason": ..., "rules": {...}}`` once the run has stopped: why
    (``converged``, ``max_updates``, ``max_rollouts``, ``plateau``...) and the
    stopping rules it stopped under. A finished checkpoint is never extended.
``identity``
    An opaque string naming the run the checkpoint belongs to (``null`` for a
    bare :class:`pibb_tl.optim.PIBB` run). Training compares it on resume and
    refuses another run's file.

Version 1 files (no ``stop``, no ``identity``) still load. Files are written
with :func:`pibb_tl.files.atomic_write`; anything unreadable, truncated or
inconsistent raises :class:`CheckpointError`, one line naming the file.
"""

from __future__ import annotations

import dataclasses
import json
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from pibb_tl.files import atomic_write, refuse_link
from pibb_tl.optim._driver import PIBBHistory
from pibb_tl.errors import PibbTlError

__all__ = ["CheckpointError", "PIBBState", "FORMAT", "VERSION", "check_resumable", "read", "write"]

FORMAT = "pibb-tl/pibb-checkpoint"
VERSION = 2
_READABLE = (1, 2)
_HYPERPARAMETERS = ("n_params", "lambda_init", "lambda_min", "lambda_max", "samples", "eliteness", "seed")
#: Hyperparameters added since: a checkpoint without one was written under its default.
_LATER_HYPERPARAMETERS = {"stall_updates": None}
_ARRAYS = ("theta_init", "mean", "covariance", "best_theta", "best_cost", "history_mean", "history_eigenvalues",
           "history_sample_costs", "history_sample_counts", "history_mean_cost", "history_best_cost",
           "history_rollouts")

ERR_MISMATCH = "checkpoint {path} was written with {name}={found!r}, but this PIBB has {name}={expected!r}"
ERR_IDENTITY = "checkpoint {path} belongs to another run ({found}; this run is {expected})"
ERR_FINISHED = (
    "checkpoint {path} is a finished run (stopped: {reason}) under {found}, but this call asks for "
    "{expected}; a finished run is never extended"
)
#: How a bare PI^BB run gets past a refused checkpoint (training says ``--fresh``).
DELETE_HINT = "use matching settings or delete the checkpoint to start afresh"


class CheckpointError(PibbTlError):
    """A checkpoint that cannot be used: unreadable, of another format or version, or of another run."""

    def __init__(self, detail: str, path: str | os.PathLike[str] | None = None, hint: str = "") -> None:
        super().__init__(f"{detail}; {hint}" if hint else detail)
        #: The message without the way out, for a caller that knows a better one.
        self.detail = detail
        self.path = None if path is None else Path(path)


@dataclasses.dataclass
class PIBBState:
    """Everything a PI^BB run needs to go on exactly where it was saved."""

    hyperparameters: dict[str, Any]
    theta_init: np.ndarray
    mean: np.ndarray
    covariance: np.ndarray
    rng_state: dict[str, Any]
    updates: int
    rollouts: int
    wall_time_s: float
    best_theta: np.ndarray
    best_cost: float
    history: PIBBHistory
    stop_reason: str = ""
    stop_rules: dict[str, Any] | None = None
    identity: str | None = None


def write(path: str | os.PathLike[str], state: PIBBState) -> Path:
    """Write ``state`` to ``path`` atomically (missing folders are created)."""
    target = Path(path)
    h = state.history
    n = int(state.hyperparameters["n_params"])
    meta = {
        "format": FORMAT,
        "version": VERSION,
        "identity": state.identity,
        "hyperparameters": {k: state.hyperparameters.get(k, d)
                            for k, d in {**dict.fromkeys(_HYPERPARAMETERS), **_LATER_HYPERPARAMETERS}.items()},
        "updates": state.updates,
        "rollouts": state.rollouts,
        "wall_time_s": state.wall_time_s,
        "rng_state": state.rng_state,
        "stop": {"reason": state.stop_reason, "rules": state.stop_rules} if state.stop_reason else None,
    }
    arrays = {
        "meta": np.array(json.dumps(meta)),
        "theta_init": state.theta_init,
        "mean": state.mean,
        "covariance": state.covariance,
        "best_theta": state.best_theta,
        "best_cost": np.array(state.best_cost),
        "history_mean": np.array(h.mean).reshape(len(h), n),
        "history_eigenvalues": np.array(h.eigenvalues).reshape(len(h), n),
        "history_sample_costs": np.concatenate(h.sample_costs) if h.sample_costs else np.zeros(0),
        "history_sample_counts": np.array([c.size for c in h.sample_costs], dtype=np.int64),
        "history_mean_cost": np.array(h.mean_cost, dtype=float),
        "history_best_cost": np.array(h.best_cost, dtype=float),
        "history_rollouts": np.array(h.rollouts, dtype=np.int64),
    }
    target.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write(target, lambda fh: np.savez(fh, **arrays))


def read(path: str | os.PathLike[str]) -> PIBBState:
    """Read a checkpoint written by :func:`write` (version 1 or 2).

    Raises
    ------
    CheckpointError
        The file cannot be read, is not a PI^BB checkpoint, has another
        version, or its contents are inconsistent.
    """
    p = refuse_link(path)
    try:
        with np.load(p, allow_pickle=False) as data:
            files = set(data.files)
            if "meta" not in files:
                raise CheckpointError(f"{p} is not a PI^BB checkpoint (missing 'meta')", p)
            meta = json.loads(str(data["meta"]))
            if not isinstance(meta, dict) or meta.get("format") != FORMAT:
                raise CheckpointError(f"{p} is not a PI^BB checkpoint (missing 'format')", p)
            if meta.get("version") not in _READABLE:
                raise CheckpointError(
                    f"{p} has checkpoint version {meta.get('version')}; this pibb-tl reads version {VERSION}", p)
            missing = [k for k in _ARRAYS if k not in files]
            if missing:
                raise CheckpointError(f"{p} is not a complete PI^BB checkpoint (missing {missing[0]!r})", p)
            arrays = {k: np.asarray(data[k]) for k in _ARRAYS}
        return _state(meta, arrays, p)
    except CheckpointError:
        raise
    except (OSError, EOFError, ValueError, KeyError, TypeError, zipfile.BadZipFile) as exc:
        detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise CheckpointError(f"{p} is not a readable PI^BB checkpoint ({detail})", p) from None


def _state(meta: dict[str, Any], a: dict[str, np.ndarray], p: Path) -> PIBBState:
    def bad(what: str) -> CheckpointError:
        return CheckpointError(f"{p} is a damaged PI^BB checkpoint ({what})", p)

    hp = meta.get("hyperparameters")
    if not isinstance(hp, dict) or any(k not in hp for k in _HYPERPARAMETERS):
        raise bad("hyperparameters")
    n = hp["n_params"]
    if not isinstance(n, int) or n < 1:
        raise bad("n_params")
    updates, rollouts = meta.get("updates"), meta.get("rollouts")
    if not isinstance(updates, int) or not isinstance(rollouts, int) or updates < 0 or rollouts < 0:
        raise bad("update or rollout count")
    counts = a["history_sample_counts"]
    shapes = {
        "theta_init": (n,), "mean": (n,), "covariance": (n, n), "best_theta": (n,), "best_cost": (),
        "history_mean": (updates, n), "history_eigenvalues": (updates, n), "history_sample_counts": (updates,),
        "history_mean_cost": (updates,), "history_best_cost": (updates,), "history_rollouts": (updates,),
        "history_sample_costs": (int(counts.sum()) if counts.ndim == 1 else -1,),
    }
    for key, shape in shapes.items():
        if a[key].shape != shape:
            raise bad(f"{key} has shape {a[key].shape}, expected {shape}")
    for key in ("theta_init", "mean", "covariance", "best_theta", "history_mean", "history_eigenvalues"):
        if not np.isfinite(a[key]).all():
            raise bad(f"{key} is not finite")
    if (counts < 0).any():
        raise bad("history_sample_counts")
    rng = meta.get("rng_state")
    if not isinstance(rng, dict) or rng.get("bit_generator") != "PCG64":
        raise bad("rng_state")
    stop = meta.get("stop")
    if stop is not None and (not isinstance(stop, dict) or not isinstance(stop.get("reason"), str)):
        raise bad("stop")
    identity = meta.get("identity")
    if identity is not None and not isinstance(identity, str):
        raise bad("identity")
    splits = np.cumsum(counts)[:-1]
    history = PIBBHistory(
        mean=list(a["history_mean"].astype(float)),
        eigenvalues=list(a["history_eigenvalues"].astype(float)),
        sample_costs=list(np.split(a["history_sample_costs"].astype(float), splits)) if counts.size else [],
        mean_cost=[float(v) for v in a["history_mean_cost"]],
        best_cost=[float(v) for v in a["history_best_cost"]],
        rollouts=[int(v) for v in a["history_rollouts"]],
    )
    return PIBBState(
        hyperparameters={**{k: hp[k] for k in _HYPERPARAMETERS},
                         **{k: hp.get(k, default) for k, default in _LATER_HYPERPARAMETERS.items()}},
        theta_init=a["theta_init"].astype(float), mean=a["mean"].astype(float),
        covariance=a["covariance"].astype(float), rng_state=rng, updates=updates, rollouts=rollouts,
        wall_time_s=float(meta.get("wall_time_s", 0.0)), best_theta=a["best_theta"].astype(float),
        best_cost=float(a["best_cost"]), history=history,
        stop_reason=stop["reason"] if stop else "", stop_rules=stop.get("rules") if stop else None,
        identity=identity,
    )


def check_resumable(
    state: PIBBState, path: Path, *, hyperparameters: dict[str, Any], found: dict[str, Any],
    identity: str | None, rules: dict[str, Any],
) -> None:
    """Refuse to resume ``state`` under other settings, another run's identity or other stopping rules.

    ``hyperparameters`` are the resuming optimiser's, ``found`` the
    checkpoint's (both as :meth:`pibb_tl.optim.PIBB.hyperparameters`). The
    stopping rules matter only for a finished checkpoint: it is returned as
    it is, so it must have stopped under the rules asked for now.
    """
    if state.identity != identity:
        what = "no run identity" if state.identity is None else f"identity {_short(state.identity)}"
        raise CheckpointError(ERR_IDENTITY.format(path=path, found=what, expected=_short(identity)), path,
                              DELETE_HINT)
    for name in ("n_params", "samples", "eliteness", "lambda_init", "lambda_min", "lambda_max", "stall_updates",
                 "seed", "theta_init"):
        # a checkpoint written before a hyperparameter existed holds its default (stall_updates: None)
        if hyperparameters.get(name) != found.get(name):
            raise CheckpointError(
                ERR_MISMATCH.format(path=path, name=name, found=found.get(name), expected=hyperparameters.get(name)),
                path,
                DELETE_HINT)
    if state.stop_reason and state.stop_rules != rules:
        raise CheckpointError(
            ERR_FINISHED.format(path=path, reason=state.stop_reason, found=state.stop_rules, expected=rules), path,
            DELETE_HINT)


def _short(identity: str | None) -> str:
    """An identity as it reads in a message: a digest's first 12 hex digits are plenty to tell runs apart."""
    if identity is None:
        return "none"
    head, sep, tail = identity.partition("/")
    return (head[:12] + "..." if len(head) > 16 else head) + sep + tail
