"""The worker side of a sweep (``pibb_tl.sweep``): one combination run inside a Ray task.

:func:`execute_job` runs one combination and reports it as a value (never an
exception); :func:`write_shipped` writes the files a run on another node
sends back. Ray's cloudpickle sends a module-level function of an importable
module by name, so the workers import this small module instead of receiving code.
"""

from __future__ import annotations

import json
import re
import shutil
import socket
import tempfile
import traceback
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from pibb_tl.sweep._ray import node_id
from pibb_tl.task import Task

__all__ = ["Runner", "execute_job", "one_line", "ray_error", "train_and_save", "write_shipped"]

_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def train_and_save(task: Task, method: str, seed: int, folder: Path) -> None:
    """The default runner of a sweep: what ``pibb-tl train TASK --seed SEED --out FOLDER --quiet`` does."""
    from pibb_tl.files import folder_lock
    from pibb_tl.training import save_result, train

    with folder_lock(folder, option="run folder"):  # one writer per folder, as `pibb-tl train`
        save_result(train(task, method=method, seed=seed, out_dir=folder, progress=False), folder)


Runner = Callable[[Task, str, int, Path], None]


def execute_job(job: dict[str, Any], runner: Runner = train_and_save) -> dict[str, Any]:
    """One combination, inside a Ray worker: run, report.

    On the driver's node the run writes straight into its folder (so a killed
    run resumes from its checkpoints); on another node it writes into a
    temporary folder whose files travel back with the result, so a cluster
    needs no shared file system. Errors come back as values: one failed run
    must not stop a sweep.
    """
    local = job["driver_node"] == node_id()
    folder = Path(job["folder"]) if local else Path(tempfile.mkdtemp(prefix="pibb-tl-sweep-"))
    try:
        task = Task.from_dict(job["task"], source=job["source"])
        runner(task, job["method"], job["seed"], folder)
        summary = json.loads((folder / "result.json").read_text())
        files = None
        if not local:
            files = {p.relative_to(folder).as_posix(): p.read_bytes()
                     for p in sorted(folder.rglob("*")) if p.is_file()}
        return {"ok": True, "summary": summary, "files": files, "host": socket.gethostname()}
    except Exception as exc:  # noqa: BLE001 - reported in the table, the sweep goes on
        return {"ok": False, "error": one_line(exc), "traceback": traceback.format_exc(),
                "host": socket.gethostname()}
    finally:
        if not local:
            shutil.rmtree(folder, ignore_errors=True)


def one_line(exc: BaseException) -> str:
    """``Type: message`` of ``exc`` on one line (the table's error column)."""
    text = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def ray_error(exc: BaseException) -> str:
    """One line for an error Ray raised: its innermost ``Type: message`` line, without colours."""
    lines = [line.strip() for line in _ANSI.sub("", str(exc)).splitlines() if line.strip()]
    return f"Ray: {lines[-1]}" if lines else one_line(exc)


def write_shipped(folder: Path, files: Mapping[str, bytes]) -> None:
    """Write the files a run on another node sent back (``{relative path: bytes}``) into ``folder``."""
    # result.json last: a driver killed while writing leaves a folder that
    # `completed` does not take for finished.
    from pibb_tl.files import atomic_write, refuse_link

    order = sorted(files, key=lambda name: name == "result.json")
    for name in order:
        path = folder / name
        if name.startswith("/") or ".." in Path(name).parts:
            raise ValueError(f"a shipped file outside its run folder: {name!r}")
        refuse_link(path.parent).mkdir(parents=True, exist_ok=True)
        data = files[name]
        atomic_write(path, lambda fh, data=data: fh.write(data))
