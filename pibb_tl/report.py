"""The run report: ``report.html`` beside ``result.json``, and the training log in the usual formats.

:func:`write_report` (``pibb-tl train`` calls it after
:func:`~pibb_tl.training.save_result`) writes into the run folder

* ``report.html``: one page a person would rather look at than read: the
  verdict (satisfied / solved, robustness, route, budget), what binds and
  where (:mod:`pibb_tl.diagnosis`), the robot's figures, the learning curve,
  the trajectory with the planned and the executed paths, the video
  (``video.mp4`` when ``--video`` made one) and the files. Every picture is a
  file of the folder named relatively, so the folder can be moved or zipped
  whole; a small script marks on ``<body data-loaded=...>`` whether each
  image and the video loaded (``tests/test_report.py`` opens the page in a
  headless Chromium and reads it);
* ``paths.png``: the planned path (the DMP's output, thin) and the executed
  one (thick) over the task's regions; for the kinematic point they are one;
* ``training_log.csv``: one row per update of every restart (``restart``,
  ``seed``, ``route``, ``update``, ``mean_cost``, ``chosen``), for pandas,
  spreadsheets or any plotting tool;
* ``tensorboard/restart-K/``: the same curves as TensorBoard event files
  (scalar ``cost/mean``, step = update), when a TensorBoard writer is
  installed (``tensorboardX``, or PyTorch's ``torch.utils.tensorboard``);
  ``tensorboard --logdir runs/`` then shows every run side by side.
"""

from __future__ import annotations

import csv
import html
import io
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pibb_tl import plots
from pibb_tl.files import atomic_write, refuse_link, remove_stale_temporaries

__all__ = ["LOG_NAME", "PATHS_NAME", "REPORT_NAME", "tensorboard_writer", "write_report", "write_training_log"]

REPORT_NAME = "report.html"
PATHS_NAME = "paths.png"
LOG_NAME = "training_log.csv"
LOG_COLUMNS = ("restart", "seed", "route", "update", "mean_cost", "chosen")

_STYLE = """
body { font: 15px/1.45 system-ui, sans-serif; max-width: 60rem; margin: 2rem auto; padding: 0 1rem; color: #222; }
h1 { font-size: 1.5rem; margin-bottom: .2rem; } h2 { font-size: 1.1rem; margin-top: 2rem; }
.ok { color: #1b7a3a; } .bad { color: #b3261e; }
code { background: #f3f3f3; padding: .1rem .3rem; border-radius: 3px; }
table { border-collapse: collapse; } td, th { text-align: left; padding: .15rem 1rem .15rem 0; }
th { font-weight: 600; color: #555; } img, video { max-width: 100%; border: 1px solid #ddd; }
figcaption { color: #555; font-size: .9rem; } li { margin: .2rem 0; }
"""

# Marks on <body data-loaded=...> whether every image and the video loaded
# (a headless browser reads it off the DOM; a person never sees it).
_CHECK = """
window.addEventListener("load", function () {
  var media = Array.prototype.slice.call(document.querySelectorAll("video"));
  var report = function () {
    var out = Array.prototype.map.call(document.images, function (i) {
      return {src: i.getAttribute("src"), ok: i.complete && i.naturalWidth > 0};
    });
    media.forEach(function (v) { out.push({src: v.getAttribute("src"), ok: v.readyState >= 2}); });
    document.body.setAttribute("data-loaded", JSON.stringify(out));
  };
  var waiting = media.filter(function (v) { return v.readyState < 2; });
  if (!waiting.length) { report(); return; }
  var left = waiting.length;
  var done = function () { if (--left === 0) report(); };
  waiting.forEach(function (v) {
    v.addEventListener("loadeddata", done, {once: true});
    v.addEventListener("error", done, {once: true});
  });
  setTimeout(report, 10000);
});
"""


def write_training_log(result: Any, out: str | os.PathLike[str]) -> Path:
    """``training_log.csv``: one row per update of every restart of ``result`` (a TrainResult).

    Returns
    -------
    Path
        The file written (atomically).
    """
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(LOG_COLUMNS)
    for k, r in enumerate(result.restarts):
        for u, cost in enumerate(r.curve, start=1):
            w.writerow([k, r.seed, r.branch or "-".join(result.route), u, repr(float(cost)),
                        int(k == result.best_restart)])
    text = buf.getvalue().encode()
    return atomic_write(refuse_link(Path(out) / LOG_NAME), lambda fh: fh.write(text))


def tensorboard_writer():
    """A TensorBoard ``SummaryWriter`` class (tensorboardX's, else PyTorch's), or None when neither is installed."""
    try:
        from tensorboardX import SummaryWriter
    except ImportError:
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:
            return None
    return SummaryWriter


def _write_tensorboard(result: Any, out: Path) -> Path | None:
    writer_class = tensorboard_writer()
    if writer_class is None:
        return None
    root = refuse_link(out / "tensorboard")
    for k, r in enumerate(result.restarts):
        writer = writer_class(str(root / f"restart-{k}"))
        try:
            for u, cost in enumerate(r.curve, start=1):
                writer.add_scalar("cost/mean", float(cost), u)
        finally:
            writer.close()
    return root


def _paths_figure(result: Any, out: Path) -> Path:
    task = result.task
    planned = np.asarray(task.dmp.positions(result.theta), dtype=float)
    executed = np.asarray(result.trajectory, dtype=float)
    return plots.plot_trajectories(task, [planned, executed], refuse_link(out / PATHS_NAME), highlight=1,
                                   findings=result.findings,
                                   title=f"{task.name}: planned (thin) and executed (thick) paths")


def _row(name: str, value: Any) -> str:
    return f"<tr><th>{html.escape(name)}</th><td>{html.escape(str(value))}</td></tr>"


def _figure(src: str, caption: str) -> str:
    return (f'<figure><img src="{html.escape(src)}" alt="{html.escape(caption)}">'
            f"<figcaption>{html.escape(caption)}</figcaption></figure>")


def write_report(result: Any, out: str | os.PathLike[str], *, video: str | os.PathLike[str] | None = None) -> dict[str, Path]:
    """Write ``report.html``, ``paths.png``, ``training_log.csv`` (and TensorBoard events) into ``out``.

    Parameters
    ----------
    result : pibb_tl.training.TrainResult
        What :func:`pibb_tl.training.train` returned; ``out`` already holds
        what :func:`~pibb_tl.training.save_result` wrote.
    out : path
        The run folder.
    video : path, optional
        The episode's video, shown in the report (a file of ``out``).

    Returns
    -------
    dict of str to Path
        ``report``, ``paths``, ``training_log`` (and ``tensorboard``).
    """
    out = Path(out)
    # a run killed while it wrote these left temporaries; its rerun (holding the folder's lock) ends them
    remove_stale_temporaries(out, (REPORT_NAME, PATHS_NAME, LOG_NAME))
    task = result.task
    paths = {"paths": _paths_figure(result, out), "training_log": write_training_log(result, out)}
    board = _write_tensorboard(result, out)
    if board is not None:
        paths["tensorboard"] = board
    outcome: Mapping[str, Any] = result.outcome
    solved = result.solved
    verdict = ("solved" if solved and "placed" in outcome else "satisfied") if result.satisfied else "NOT satisfied"
    if result.satisfied and not solved:
        verdict += ", not solved"
    best = result.restarts[result.best_restart]
    rows = [
        _row("robustness", f"{result.robustness:+.4f} m (smoothed {result.smooth_robustness:+.4f})"),
        _row("route", "-".join(result.route) or "-"),
        _row("budget", f"{result.updates} updates, {result.rollouts} rollouts, {result.wall_time_s:.1f} s"),
        _row("restarts", f"{len(result.restarts)}, the chosen one #{result.best_restart} (seed {best.seed})"),
        _row("method", f"{result.settings.method}, seed {result.settings.seed}"),
    ]
    for key in ("grasped", "placed", "dropped", "disturbed", "contacts", "table_contacts", "joint_speed_violations"):
        if key in outcome:
            value = outcome[key]
            rows.append(_row(key.replace("_", " "), ", ".join(value) or "none" if isinstance(value, list) else value))
    findings = result.findings
    why = ("<ul>" + "".join(f"<li>{html.escape(f.message)}</li>" for f in findings) + "</ul>" if findings
           else "<p>Nothing binds: every part of the formula holds with the robustness above.</p>")
    parts = [
        "<!doctype html>", '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>pibb-tl: {html.escape(task.name)} ({html.escape(verdict)})</title>",
        f"<style>{_STYLE}</style></head><body>",
        f'<h1>{html.escape(task.name)}: <span class="{"ok" if solved else "bad"}">{html.escape(verdict)}</span></h1>',
        f"<p><code>{html.escape(task.formula_text)}</code></p>",
        f"<table>{''.join(rows)}</table>",
        "<h2>Why it fails</h2>" if not result.satisfied else "<h2>Where it binds</h2>", why,
        "<h2>Learning curve</h2>", _figure("learning_curve.png", "cost of the mean theta per update, every restart"),
        "<h2>Trajectory</h2>",
        _figure(PATHS_NAME, "the planned path (the DMP's output, thin) and the executed one (thick), with S, G "
                "and the regions" + ("" if task.robot_spec.simulated else "; the kinematic point executes the plan: "
                                     "they are one")),
    ]
    if video is not None:
        name = html.escape(Path(video).name)
        parts += ["<h2>Video</h2>",
                  f'<video src="{name}" controls muted preload="auto" playsinline>'
                  f'<a href="{name}">{name}</a></video>']
    files = ["result.json", "theta.npy", LOG_NAME, "trajectory.png"]
    parts += ["<h2>Files</h2><ul>"
              + "".join(f'<li><a href="{html.escape(f)}">{html.escape(f)}</a></li>' for f in files) + "</ul>",
              f"<script>{_CHECK}</script>", "</body></html>"]
    text = "\n".join(parts).encode()
    paths["report"] = atomic_write(refuse_link(out / REPORT_NAME), lambda fh: fh.write(text))
    return paths
