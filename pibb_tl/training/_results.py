"""Training results: what a run found (:class:`TrainResult`) and on disk: the output folder, the run's
identity, ``result.json`` and ``theta.npy``.

An output folder belongs to one run. ``checkpoints/run.json`` records the
task and the settings (written atomically), every checkpoint carries the
digest of that record (:func:`run_identity`), and a folder or a checkpoint of
another run is refused (:class:`RunMismatchError`, exit code 2 in the CLI)
with the way out: ``--fresh`` (``train(..., fresh=True)``), which deletes the
run's files and starts again. Links inside the folder are refused, never
followed; temporaries left by a killed write are deleted
(:mod:`pibb_tl.files`).

The default folder, :func:`default_out_dir`, is ``runs/<sanitised name>-seedN``:
the task file's ``name`` picks a single folder under ``runs/`` and cannot
point anywhere else. ``--out`` is the only way to write elsewhere.

``result.json`` is standard JSON: a number that is not finite (a robustness
of ``inf`` for a formula that holds everywhere, a tracking error that
overflowed) is written as ``null``.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import io
import json
import math
import os
import re
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from pibb_tl.errors import PibbTlError
from pibb_tl.files import OutputPathError, atomic_write, refuse_link, remove_stale_temporaries
from pibb_tl.task import Task
from pibb_tl.training._figures import RunFigures
from pibb_tl.training._settings import TrainSettings

__all__ = [
    "OBJECT_KEYS",
    "RestartSummary",
    "TrainResult",
    "RunMismatchError",
    "RUNS_ROOT",
    "check_out_dir",
    "claim_checkpoints",
    "default_out_dir",
    "json_safe",
    "run_identity",
    "save_result",
    "start_afresh",
    "write_json",
]

#: Where runs go without ``--out``.
RUNS_ROOT = Path("runs")
#: Longest folder name :func:`default_out_dir` derives from a task name.
MAX_NAME = 64
#: The files a run writes into its output folder (``checkpoints/`` holds the others).
RESULT_FILES = ("result.json", "theta.npy", "learning_curve.png", "trajectory.png")
CHECKPOINT_FILES = ("run.json", "restart-*.npz")

FRESH_HINT = "add --fresh (train(..., fresh=True)) to start afresh, or choose another output folder"
_ERR_RUN_MISMATCH = (
    "{folder} holds checkpoints of a different run ({what} differs: {old!r} there, {new!r} now); "
    "resume with the same task and settings, or " + FRESH_HINT
)
_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")


class RunMismatchError(PibbTlError):
    """An output folder's checkpoints belong to another run, or cannot be read."""


def default_out_dir(task_name: str, seed: int, root: str | os.PathLike[str] = RUNS_ROOT) -> Path:
    """``root/<name>-seed<seed>``, ``name`` reduced to one safe folder name.

    Every character outside ``A-Z a-z 0-9 . _ -`` becomes ``_``; leading and
    trailing dots, dashes and underscores go; at most :data:`MAX_NAME`
    characters are kept; an empty result is ``task``. So ``"../../x"`` gives
    ``runs/x-seed0`` and ``"/etc"`` gives ``runs/etc-seed0``.
    """
    safe = _UNSAFE.sub("_", str(task_name)).strip("._-")[:MAX_NAME].strip("._-") or "task"
    return Path(root) / f"{safe}-seed{int(seed)}"


def check_out_dir(path: str | os.PathLike[str], *, option: str = "--out") -> Path:
    """Create ``path`` if needed and make sure files can be written in it.

    Raises
    ------
    OutputPathError
        ``path`` exists and is not a folder (a file, ``/dev/null``), cannot
        be created, or is not writable. One line, naming ``option``.
    """
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise OutputPathError(f"{option} {out}: exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputPathError(f"{option} {out}: cannot create the folder ({exc.strerror or exc})") from None
    try:
        # A real write, not os.access: a read-only mount or a root-owned
        # folder answers the same way for every user.
        fd, probe = tempfile.mkstemp(prefix=".pibb-tl-probe.", dir=out)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise OutputPathError(f"{option} {out}: cannot write in this folder ({exc.strerror or exc})") from None
    return out


def json_safe(value: Any) -> Any:
    """``value`` with numpy types as Python ones and every non-finite float as ``None``."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_json(path: str | os.PathLike[str], data: Any) -> Path:
    """Write ``data`` as indented standard JSON (non-finite numbers as ``null``), atomically."""
    text = json.dumps(json_safe(data), indent=2, allow_nan=False) + "\n"
    return atomic_write(path, lambda fh: fh.write(text.encode()))


def run_identity(task_record: dict[str, Any], settings_record: dict[str, Any]) -> tuple[dict[str, Any], str]:
    """The identity record of a run and its digest (SHA-256 of the canonical JSON)."""
    record = json_safe({"task": task_record, "settings": settings_record})
    digest = hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()
    return record, digest


def start_afresh(out_dir: str | os.PathLike[str]) -> list[Path]:
    """Delete a run's files from ``out_dir`` (results, ``checkpoints/``' files); others stay.

    Returns the paths deleted.
    """
    out = Path(out_dir)
    removed = []
    for folder, names in ((out / "checkpoints", CHECKPOINT_FILES), (out, RESULT_FILES)):
        if not folder.is_dir() or folder.is_symlink():
            continue
        for name in names:
            for path in folder.glob(name):
                if path.is_file() or path.is_symlink():
                    path.unlink()
                    removed.append(path)
        removed += remove_stale_temporaries(folder, names)
    return removed


def claim_checkpoints(folder: str | os.PathLike[str], record: dict[str, Any], digest: str) -> None:
    """Record which run the checkpoints in ``folder`` belong to, or refuse a different one.

    Resuming another run's checkpoints would silently mix two experiments, so
    the identity ``record`` is written to ``folder/run.json`` and compared on
    resume; each checkpoint carries its ``digest`` too (:mod:`pibb_tl.optim`),
    so a folder whose ``run.json`` was deleted is still checked. Stale
    temporaries are removed; links are refused.

    Raises
    ------
    RunMismatchError
        ``run.json`` names another run or cannot be read.
    OutputPathError
        ``folder`` or ``run.json`` is a link, or ``folder`` is not a folder.
    """
    ckpt = refuse_link(folder)
    if ckpt.exists() and not ckpt.is_dir():
        raise OutputPathError(f"{ckpt} exists and is not a folder")
    ckpt.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(ckpt, CHECKPOINT_FILES)
    for path in ckpt.glob("restart-*.npz"):
        refuse_link(path)
    path = refuse_link(ckpt / "run.json")
    if path.exists():
        try:
            previous = json.loads(path.read_text())
            if not isinstance(previous, dict):
                raise ValueError("not a JSON object")
        except (OSError, ValueError) as exc:
            raise RunMismatchError(f"{path} cannot be read ({exc}); {FRESH_HINT}") from None
        for section in ("task", "settings"):
            old_section = previous.get(section)
            old_section = old_section if isinstance(old_section, dict) else {}
            for key in sorted(set(old_section) | set(record[section])):
                old, new = old_section.get(key), record[section].get(key)
                if old != new:
                    raise RunMismatchError(_ERR_RUN_MISMATCH.format(
                        folder=ckpt.parent, what=f"{section}.{key}", old=old, new=new))
        return
    write_json(path, record)


#: ``info`` keys of an episode with objects that a result keeps (pibb_tl.envs.grasp).
OBJECT_KEYS = ("grasped", "placed", "dropped", "disturbed", "solved")
@dataclasses.dataclass
class RestartSummary(RunFigures):
    """One PI^BB run of a training job (the figures of :class:`~pibb_tl.training.RunFigures`, and these)."""

    seed: int
    theta: np.ndarray
    cost: float
    robustness: float
    smooth_robustness: float
    satisfied: bool
    branch: str = ""
    preference: tuple[float, ...] = ()
    stop_reason: str = ""
    tracking: dict[str, Any] = dataclasses.field(default_factory=dict)
    last_sample_costs: np.ndarray | None = None
    #: How the restart was trained and the gap of its first result: ``training``
    #: (the fidelity its updates began in), ``went_on`` (the fidelities it went on
    #: in), ``first_result`` (that fidelity's robustness of its first result and
    #: the physics', m).
    fidelity: dict[str, Any] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass
class TrainResult:
    """What :func:`train` found; :func:`save_result` writes it to a folder."""

    task: Task
    settings: TrainSettings
    theta: np.ndarray
    trajectory: np.ndarray
    robustness: float
    smooth_robustness: float
    cost: float
    satisfied: bool
    route: list[str]
    updates: int
    rollouts: int
    wall_time_s: float
    best_restart: int
    restarts: list[RestartSummary]

    @property
    def outcome(self) -> dict[str, Any]:
        """The chosen restart's robot figures: arm-obstacle ``contacts``, ``table_contacts``,
        ``self_contacts``, ``joint_limit_hits``, ``joint_speed_violations``, ``solved`` and,
        for a task with objects (the reagent tasks), ``grasped``, ``placed``, ``dropped``."""
        tracking = self.restarts[self.best_restart].tracking
        return {k: tracking[k] for k in ("contacts", "table_contacts", "self_contacts", "joint_limit_hits",
                                         "joint_speed_violations", *OBJECT_KEYS) if k in tracking}

    @property
    def solved(self) -> bool:
        """The task's success: the formula satisfied, and for a task with objects the bottle
        placed and no other bottle disturbed (the env's ``info["solved"]``)."""
        return bool(self.satisfied and self.outcome.get("solved", True))

    @functools.cached_property
    def findings(self) -> list:
        """Why the result holds or fails, where it binds (:func:`pibb_tl.diagnosis.diagnose`).

        Computed once: ``result.json``, the trajectory plot and the CLI's verdict all read it, and a
        failed run's diagnosis plans a path round the obstacles (the ``resolution`` finding)."""
        from pibb_tl.diagnosis import diagnose

        chosen = self.restarts[self.best_restart]
        return diagnose(self.task, self.trajectory, chosen.tracking or None, chosen.last_sample_costs)

    def summary(self) -> dict[str, Any]:
        """The JSON-ready summary written to ``result.json``."""
        return {
            "task": self.task.name,
            "method": self.settings.method,
            "cost_mode": self.settings.cost.mode,
            "margin": self.settings.cost.margin if self.settings.cost.mode == "margin" else None,
            "seed": self.settings.seed,
            "satisfied": self.satisfied,
            **({"solved": self.solved} if "solved" in self.outcome else {}),
            **({"tracking_error_max": self.restarts[self.best_restart].tracking["tracking_error_max"]}
               if "tracking_error_max" in self.restarts[self.best_restart].tracking else {}),
            **self.outcome,
            "robustness": self.robustness,
            "smooth_robustness": self.smooth_robustness,
            "cost": self.cost,
            "route": self.route,
            "updates": self.updates,
            "rollouts": self.rollouts,
            "wall_time_s": self.wall_time_s,
            "best_restart": self.best_restart,
            "diagnosis": [f.message for f in self.findings],
            "theta": "theta.npy",
            "restarts": [
                {
                    "seed": r.seed, "satisfied": r.satisfied, "robustness": r.robustness,
                    "smooth_robustness": r.smooth_robustness, "cost": r.cost, "updates": r.updates,
                    "rollouts": r.rollouts, "wall_time_s": r.wall_time_s,
                    "first_satisfied_update": r.first_satisfied_update,
                    "branch": r.branch, "preference": list(r.preference), "stop_reason": r.stop_reason,
                    "fidelity": r.fidelity,
                }
                for r in self.restarts
            ],
            "settings": self.settings.record(),
        }


def save_result(result: TrainResult, out_dir: str | os.PathLike[str]) -> dict[str, Path]:
    """Write ``theta.npy``, ``result.json``, ``learning_curve.png`` and ``trajectory.png``, in that order.

    Each file is written atomically and none through a link. ``result.json``
    holds only what the run stored (the wall times too), so saving a finished
    run again writes the same bytes.
    """
    from pibb_tl import plots

    out = refuse_link(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for name in RESULT_FILES:  # all refused before any is written
        refuse_link(out / name)
    remove_stale_temporaries(out, RESULT_FILES)
    paths = {"theta": out / "theta.npy", "result": out / "result.json"}
    buffer = io.BytesIO()
    np.save(buffer, np.asarray(result.theta, dtype=float))
    atomic_write(paths["theta"], lambda fh: fh.write(buffer.getvalue()))
    write_json(paths["result"], result.summary())
    curves = {f"restart {i + 1}" + (" (best)" if i == result.best_restart else ""): r.curve
              for i, r in enumerate(result.restarts)}
    paths["learning_curve"] = plots.plot_learning_curves(
        curves, out / "learning_curve.png",
        title=f"{result.task.name}: cost of the mean ({result.settings.cost.mode})",
    )
    paths["trajectory"] = plots.plot_trajectories(
        result.task, result.trajectory, out / "trajectory.png", findings=result.findings,
        title=f"{result.task.name}: robustness {result.robustness:+.4f} "
        f"({'satisfied' if result.satisfied else 'NOT satisfied'})",
    )
    return paths
