"""Sweeps: one training run per combination of tasks, seeds, settings and weights, on Ray.

A sweep is the product of

* the tasks (built-in names or task files),
* the values of each ``--set KEY=V1,V2`` (a task-file key, ``pibb.lambda_init``,
  ``cost.margin``, ``regions.A.radius``...),
* the values of each ``--weights A=1,2,3`` (the weight of the operand that
  names ``A`` in every weighted ``&``/``|`` of the formula),
* the seeds ``0..N-1``.

Every combination is one :func:`pibb_tl.training.train` call executed as a
Ray task; each writes the folder ``pibb-tl train`` writes
(:func:`pibb_tl.training.save_result`) under ``DIR/runs/``. Ray is an
optional extra (``pip install 'pibb-tl[sweep]'``): a local Ray by default, a
cluster when ``address`` (or ``RAY_ADDRESS``) names one. ``docs/sweeps.md``
has the commands.

A sweep is resumable: a combination whose folder holds a complete result
(``result.json``, ``theta.npy`` and both plots, of the same run identity as
``pibb-tl train`` records: the whole task and the settings) is not run again; a run interrupted on the driver's machine resumes
from its checkpoints. A run that fails is reported in the table with its
error and does not stop the others. The table (``results.csv``,
``summary.csv``, ``results.md``) and the figures are written into ``DIR``,
each atomically.

One sweep writes into ``DIR`` at a time (:func:`pibb_tl.files.folder_lock`,
held for the whole sweep; a second is refused in one line), and each run
holds its own folder's lock while it trains, as ``pibb-tl train`` does.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
import time
import traceback
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from itertools import product
from pathlib import Path
from typing import Any

from pibb_tl.sweep._args import SweepError, parse_set, parse_weights, reweight, set_key
from pibb_tl.sweep._ray import (
    check_cpus_per_run, connect, node_id, ray_target, remote_function, require_ray, runtime_env_of,
)
from pibb_tl.sweep._report import write_report, write_tables
from pibb_tl.files import atomic_write, folder_lock, refuse_link
from pibb_tl.sweep._worker import Runner, execute_job, one_line, ray_error, train_and_save, write_shipped
from pibb_tl.errors import PibbTlError
from pibb_tl.training import check_out_dir
from pibb_tl.task import Task, TaskFileError, load_task

__all__ = [
    "Combination",
    "RunRecord",
    "plan",
    "run_sweep",
    "completed",
]

#: Most runs of one sweep (every combination is planned in memory before any runs).
MAX_RUNS = 100_000
#: Longest readable part of a run's folder name (characters): with its tag and seed well under the
#: 255 bytes of a file name.
MAX_FOLDER_NAME = 120
#: Files of a finished ``pibb-tl train`` folder (``result.json`` is checked for content too).
_RESULT_FILES = ("result.json", "theta.npy", "learning_curve.png", "trajectory.png")
_SAFE_CHARS = re.compile(r"[^A-Za-z0-9._=@+-]+")


# ----------------------------------------------------------------------------- planning

@dataclasses.dataclass(frozen=True)
class Combination:
    """One training run of a sweep.

    Attributes
    ----------
    task : Task
        The task with the combination's settings and weights applied.
    base : str
        The task as the user named it (built-in name or file).
    seed : int
    method : str
    settings : tuple of (key, text) pairs
        The ``--set`` values of this combination, as given.
    weights : tuple of (name, text) pairs
        The ``--weights`` values of this combination, as given.
    folder : str
        Its folder name under ``DIR/runs/``.
    """

    task: Task
    base: str
    seed: int
    method: str
    settings: tuple[tuple[str, str], ...]
    weights: tuple[tuple[str, str], ...]
    folder: str

    @property
    def group(self) -> str:
        """Everything but the seed, as one label: the row of the summary table."""
        parts = [self.task.name]
        parts += [f"{k}={v}" for k, v in self.settings]
        parts += [f"{n}@{w}" for n, w in self.weights]
        return " ".join(parts)


def plan(
    tasks: Sequence[str | Path],
    seeds: int | Sequence[int],
    *,
    sets: Sequence[str] = (),
    weights: Sequence[str] = (),
    method: str = "reliable",
) -> list[Combination]:
    """Every combination of a sweep, validated, in a stable order.

    Parameters
    ----------
    tasks : sequence of str or Path
        Built-in task names or task files.
    seeds : int or sequence of int
        ``N`` means seeds ``0..N-1``.
    sets : sequence of str
        ``KEY=V1[,V2...]`` (see :func:`parse_set`); KEY is a task-file key.
    weights : sequence of str
        ``NAME=W1[,W2...]`` (see :func:`parse_weights`).
    method : {"reliable", "paper"}

    Raises
    ------
    SweepError, TaskFileError
        For a malformed or unknown ``--set`` key or value (the task file's
        own validation says which), a weight on a name that no weighted
        operator of a task's formula names, no tasks or no seeds.
    """
    from pibb_tl.training import METHODS

    if method not in METHODS:
        raise SweepError(f"--method {method!r}: choose one of {', '.join(METHODS)}")
    if isinstance(seeds, bool) or (isinstance(seeds, int) and not 1 <= seeds <= MAX_RUNS):
        raise SweepError(f"--seeds must be at least 1 and at most {MAX_RUNS} (seeds are 0..N-1), got {seeds}")
    if not isinstance(seeds, int) and len(seeds) > MAX_RUNS:
        raise SweepError(f"at most {MAX_RUNS} seeds, got {len(seeds)}")
    seed_list = list(range(seeds)) if isinstance(seeds, int) else [int(s) for s in seeds]
    if not seed_list or any(s < 0 for s in seed_list):
        raise SweepError(f"--seeds must be at least 1 (seeds are 0..N-1), got {seeds}")
    if not tasks:
        raise SweepError("no tasks given")
    given = [str(t) for t in tasks]
    twice = sorted({t for t in given if given.count(t) > 1})
    if twice:
        raise SweepError(f"task {twice[0]} is given twice; seeds come from --seeds")
    set_axes = [parse_set(s) for s in sets]
    weight_axes = [parse_weights(w) for w in weights]
    for what, axes in (("--set", set_axes), ("--weights", weight_axes)):
        keys = [k for k, _ in axes]
        dupes = sorted({k for k in keys if keys.count(k) > 1})
        if dupes:
            raise SweepError(f"{what} {dupes[0]} is given twice; list its values once: {dupes[0]}=V1,V2")

    runs = len(tasks) * len(seed_list) * math.prod(len(v) for _, v in set_axes + weight_axes)
    if runs > MAX_RUNS:
        raise SweepError(f"this sweep has {runs} runs ({len(tasks)} tasks x {len(seed_list)} seeds x the --set and "
                         f"--weights values), more than {MAX_RUNS}: split it into several sweeps")
    combos: list[Combination] = []
    for name in tasks:
        base = load_task(name)
        for set_values in product(*[[(k, raw, v) for raw, v in values] for k, values in set_axes]):
            task = _with_settings(base, set_values)
            for weight_values in product(*[[(n, raw, w) for raw, w in values] for n, values in weight_axes]):
                weighted = _with_weights(task, weight_values)
                for seed in seed_list:
                    combos.append(Combination(
                        task=weighted, base=str(name), seed=seed, method=method,
                        settings=tuple((k, raw) for k, raw, _ in set_values),
                        weights=tuple((n, raw) for n, raw, _ in weight_values), folder=""))
    return _name_folders(combos)


def _with_settings(task: Task, values: Iterable[tuple[str, str, Any]]) -> Task:
    values = list(values)
    if not values:
        return task
    data = task.to_dict()
    for key, _, value in values:
        set_key(data, key, value, task)
    try:
        return Task.from_dict(data, source=task.source)
    except TaskFileError as exc:
        given = ", ".join(f"{k}={raw}" for k, raw, _ in values)
        raise SweepError(f"--set {given}: {exc}") from None


def _with_weights(task: Task, values: Iterable[tuple[str, str, float]]) -> Task:
    values = list(values)
    if not values:
        return task
    formula = task.formula
    for name, _, w in values:
        formula, changed = reweight(formula, name, w)
        if not changed:
            raise SweepError(
                f"--weights {name}: the formula of task {task.name} has no weighted '&' or '|' operand that "
                f"names {name} ({task.formula_text}); weights are written 'F A @2 | F B @1'")
    return task.replace(formula=str(formula))


def _name_folders(combos: list[Combination]) -> list[Combination]:
    """Readable, unique folder names: ``case1-seed0``, ``case2-prefer-a_A@3-seed1``, ...

    Like ``pibb-tl train``'s default ``TASK-seedN``, with the combination's
    values appended; where sanitising or a repeated task name would make two
    names equal, a short hash of the combination tells them apart. A name
    longer than :data:`MAX_FOLDER_NAME` (plus its tag) is cut there and
    tagged the same way, so that no run fails on a name its file system
    cannot hold.
    """
    def readable(c: Combination) -> str:
        parts = [c.task.name] + [f"{k}={v}" for k, v in c.settings] + [f"{n}@{w}" for n, w in c.weights]
        if c.method != "reliable":
            parts.append(c.method)
        return _SAFE_CHARS.sub("-", "_".join(parts)).strip(".-") or "task"

    def tagged(c: Combination) -> str:
        ident = json.dumps([c.base, c.settings, c.weights, c.method], sort_keys=True)
        return f"{readable(c)[:MAX_FOLDER_NAME]}-{hashlib.sha1(ident.encode()).hexdigest()[:8]}-seed{c.seed}"

    names = [f"{readable(c)}-seed{c.seed}" for c in combos]
    counts = Counter(names)
    out = []
    for c, n in zip(combos, names):
        # A name the file system cannot hold (255 bytes) is cut, and tagged to stay unique.
        if counts[n] > 1 or len(n.encode()) > MAX_FOLDER_NAME + 20:
            n = tagged(c)
        out.append(dataclasses.replace(c, folder=n))
    if len({c.folder for c in out}) != len(out):  # two runs must never share a folder
        raise SweepError("two combinations of this sweep would share an output folder; give each task once")
    return out


# ----------------------------------------------------------------------------- running

@dataclasses.dataclass
class RunRecord:
    """What became of one combination."""

    combination: Combination
    status: str  # "ok", "reused" or "failed"
    summary: dict[str, Any] | None = None
    error: str = ""

    def row(self) -> dict[str, Any]:
        """The combination's row of ``results.csv``."""
        c, s = self.combination, self.summary or {}
        return {
            "task": c.task.name, "settings": " ".join(f"{k}={v}" for k, v in c.settings),
            "weights": " ".join(f"{n}@{w}" for n, w in c.weights), "method": c.method, "seed": c.seed,
            "status": self.status, "satisfied": s.get("satisfied", ""),
            "robustness": s.get("robustness", ""), "route": "-".join(s.get("route", [])) if s else "",
            "updates": s.get("updates", ""), "rollouts": s.get("rollouts", ""),
            "wall_time_s": s.get("wall_time_s", ""), "folder": f"runs/{c.folder}", "error": self.error,
        }


def _expected_settings(c: Combination) -> dict[str, Any]:
    from pibb_tl.training import method_task, settings_for

    settings = settings_for(method_task(c.task, c.method), c.method, seed=c.seed)
    return json.loads(json.dumps(settings.record(), default=_json_default))


def run_digest(c: Combination) -> str:
    """The identity digest ``pibb-tl train`` records for this combination's run (``checkpoints/run.json``).

    The same record :func:`pibb_tl.training.train` makes of its arguments
    (:func:`pibb_tl.training.run_identity` of the task, in the method's
    parameterization and with the settings' cost, and the settings): every
    key of the task, its regions and formula included, not only its name.
    """
    from pibb_tl.training import run_identity
    from pibb_tl.training import resolve

    task, settings = resolve(c.task, c.method, seed=c.seed)
    return run_identity(task.to_dict(), settings.record())[1]


def _stored_digest(folder: Path) -> str | None:
    from pibb_tl.training import run_identity

    path = folder / "checkpoints" / "run.json"
    if path.is_symlink():
        return None
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict) or not isinstance(record.get("task"), dict) \
            or not isinstance(record.get("settings"), dict):
        return None
    return run_identity(record["task"], record["settings"])[1]


def completed(c: Combination, folder: Path) -> dict[str, Any] | None:
    """The stored summary when ``folder`` holds this combination's finished run, else None.

    Finished: ``checkpoints/run.json`` records the run identity ``train``
    would record for this combination (:func:`run_digest`: the whole task
    and the settings, so an edited task file is not finished), ``result.json``
    parses and names the same task, seed and settings, and ``theta.npy`` and
    both plots are there and not empty. ``save_result`` writes
    ``result.json`` before the plots, so a run killed while plotting is not
    taken for finished.
    """
    try:
        summary = json.loads((folder / "result.json").read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(summary, dict) or summary.get("task") != c.task.name or summary.get("seed") != c.seed:
        return None
    if "settings" in summary and summary["settings"] != _expected_settings(c):
        return None
    if not all((folder / f).is_file() and (folder / f).stat().st_size > 0 for f in _RESULT_FILES):
        return None
    if _stored_digest(folder) != run_digest(c):
        return None
    return summary


def run_sweep(
    combinations: Sequence[Combination],
    out_dir: str | Path,
    *,
    address: str | None = None,
    num_cpus: int | None = None,
    cpus_per_run: float = 1.0,
    runtime_env: Mapping[str, Any] | str | None = None,
    echo: Callable[[str], None] | None = print,
    runner: Runner = train_and_save,
) -> list[RunRecord]:
    """Run the combinations that have no finished result in ``out_dir`` on Ray; write the table.

    Parameters
    ----------
    combinations : sequence of Combination
        From :func:`plan`.
    out_dir : path
        ``out_dir/runs/<folder>/`` per combination (``pibb-tl train``'s
        layout); ``results.csv``, ``summary.csv``, ``results.md`` and the
        figures in ``out_dir``.
    address : str, optional
        A Ray cluster (``ray://host:10001`` or ``host:6379``); default
        ``RAY_ADDRESS``, else a local Ray. An initialised Ray is used as is.
    num_cpus : int, optional
        CPUs of the local Ray (default: all of the machine).
    cpus_per_run : float
        CPUs Ray reserves for each run; its physics threads follow them
        (:mod:`pibb_tl.sweep`).
    runtime_env : mapping, JSON text or file, optional
        The job's Ray ``runtime_env``: how a cluster gets the code
        (``{"py_modules": ["dist/pibb_tl-0.1.0-py3-none-any.whl"]}``;
        docs/sweeps.md).
    echo : callable or None
        Receives one line per finished run (``None``: silent).
    runner : callable
        ``runner(task, method, seed, folder)`` produces one combination's
        folder (default :func:`train_and_save`); pickled to the workers (Ray's
        cloudpickle), so a closure will do.

    Returns
    -------
    list of RunRecord
        In the order of ``combinations``; ``status`` is ``"reused"`` for a
        result found on disk, ``"ok"`` for one run now, ``"failed"`` with the
        error otherwise.
    """
    ray_target(address, num_cpus)  # a bad option is an error even when nothing is left to run
    cpus_per_run = check_cpus_per_run(cpus_per_run, address, num_cpus)
    runtime_env = runtime_env_of(runtime_env)
    out = check_out_dir(Path(out_dir).resolve(), option="--out")
    # One sweep per folder: a second one into it is refused at once, for the whole sweep.
    with folder_lock(out, option="--out"):
        return _run_sweep(combinations, out, address=address, num_cpus=num_cpus, cpus_per_run=cpus_per_run,
                          runtime_env=runtime_env, echo=echo, runner=runner)


def _run_sweep(combinations: Sequence[Combination], out: Path, *, address: str | None, num_cpus: int | None,
               cpus_per_run: float, runtime_env: dict[str, Any] | None, echo: Callable[[str], None] | None,
               runner: Runner) -> list[RunRecord]:
    """:func:`run_sweep` in its checked and locked folder."""
    say = echo or (lambda _: None)
    runs = refuse_link(out / "runs")
    try:
        runs.mkdir(exist_ok=True)
    except OSError as exc:
        raise SweepError(f"--out {out}: cannot create {runs} ({exc.strerror or exc})") from None
    records: list[RunRecord | None] = [None] * len(combinations)
    todo = []
    for i, c in enumerate(combinations):
        summary = completed(c, out / "runs" / c.folder)
        if summary is not None:
            records[i] = RunRecord(c, "reused", summary)
        else:
            todo.append(i)
    for i in todo:  # every folder the runs need, before Ray starts: a name the file system refuses is one line
        folder = refuse_link(runs / combinations[i].folder)
        try:
            folder.mkdir(exist_ok=True)
        except OSError as exc:
            raise SweepError(f"cannot create the run folder {folder} ({exc.strerror or exc})") from None
    ray = require_ray() if todo else None  # before any output: the one line says how to install it
    say(f"sweep: {len(combinations)} runs, {len(combinations) - len(todo)} already finished in {out}, "
        f"{len(todo)} to run")
    start = time.perf_counter()
    if todo:
        started = connect(address, num_cpus, runtime_env)
        try:
            remote = remote_function(execute_job, cpus_per_run)
            driver = node_id()
            pending = {}
            for i in todo:
                c = combinations[i]
                job = {"task": c.task.to_dict(), "source": c.task.source, "method": c.method, "seed": c.seed,
                       "folder": str(out / "runs" / c.folder), "driver_node": driver}
                pending[remote.remote(job, runner)] = i
            done_count = 0
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1)
                i = pending.pop(ready[0])
                records[i] = _collect(ray, ready[0], combinations[i], out)
                done_count += 1
                say(f"[{done_count}/{len(todo)}] {_describe(records[i])}")
                write_tables([r for r in records if r is not None], out)
        finally:
            if started:
                ray.shutdown()
    final = [r for r in records if r is not None]
    write_report(final, out, time.perf_counter() - start)
    failed = sum(r.status == "failed" for r in final)
    say(f"sweep: {sum(r.status == 'ok' for r in final)} run now, {sum(r.status == 'reused' for r in final)} reused, "
        f"{failed} failed; table {out / 'results.md'}")
    return final


def _collect(ray, ref, c: Combination, out: Path) -> RunRecord:
    folder = out / "runs" / c.folder
    try:
        reply = ray.get(ref)
    except Exception as exc:  # noqa: BLE001 - a worker that died, or could not import pibb_tl, is one failed run
        reply = {"ok": False, "error": ray_error(exc), "traceback": traceback.format_exc()}
    error_file = folder / "error.txt"
    try:
        if not reply["ok"]:
            folder.mkdir(parents=True, exist_ok=True)
            text = f"host {reply.get('host', '?')}\n{reply.get('traceback', '')}"
            atomic_write(error_file, lambda fh: fh.write(text.encode()))
            return RunRecord(c, "failed", error=reply["error"])
        if reply["files"] is not None:
            with folder_lock(folder, option="run folder"):
                write_shipped(folder, reply["files"])
        refuse_link(error_file).unlink(missing_ok=True)
    except (OSError, PibbTlError) as exc:  # a full disk, a link, another writer: this run failed, not the sweep
        return RunRecord(c, "failed", error=one_line(exc))
    return RunRecord(c, "ok", reply["summary"])


def _describe(r: RunRecord) -> str:
    c = r.combination
    head = f"{c.group} seed {c.seed}:"
    if r.status == "failed":
        return f"{head} FAILED: {r.error}"
    s = r.summary or {}
    verdict = "satisfied" if s.get("satisfied") else "NOT satisfied"
    return (f"{head} {verdict}, route {'-'.join(s.get('route', [])) or '-'}, {s.get('updates')} updates, "
            f"{s.get('rollouts')} rollouts, {float(s.get('wall_time_s', 0.0)):.2f} s")


def _json_default(value: Any) -> Any:
    import numpy as np

    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")
