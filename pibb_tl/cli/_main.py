"""The ``pibb-tl`` command: train, evaluate and render tasks, list the built-ins.

Exit codes (the same for every subcommand):

* 0 -- the task is satisfied (exact robustness > 0; for a task with objects,
  the reagent tasks, also the bottle placed in the rack), or the command succeeded;
* 1 -- the task is not satisfied (within the training budget);
* 2 -- bad input: unknown task, malformed task file, bad formula, missing or
  malformed ``theta`` file, a bad option value (a negative budget or seed,
  ``--restarts 0``), an output path that cannot be written (an existing file,
  ``/dev/null``, a read-only folder, a link inside a run folder, a video
  target not ending in ``.mp4``: all checked before any work), an output
  folder of another run (add ``--fresh``) or a damaged checkpoint, a task
  whose cost overflows. One line (plus the caret excerpt of a formula error)
  on stderr, no traceback;
* 130 -- interrupted (Ctrl-C); the same command resumes;
* 141 -- the reader of standard output went away (``pibb-tl tasks | head -1``):
  the command stops quietly, as a program killed by ``SIGPIPE`` would.

JSON on standard output (``eval``) is standard JSON: a number that is not
finite is written as ``null``.

The arguments of every subcommand and the checks of their values are in
:mod:`pibb_tl.cli`; this module runs the commands and maps their
outcome, and every error, to the exit code.
"""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from pibb_tl.cli._args import (
    EXIT_BAD_INPUT, EXIT_BROKEN_PIPE, EXIT_INTERRUPTED, EXIT_NOT_SATISFIED, EXIT_SATISFIED, BadInput,
    build_parser, load_theta, video_target,
)
from pibb_tl.errors import PibbTlError

if TYPE_CHECKING:
    import argparse

    from pibb_tl.task import Task

__all__ = [
    "main",
]


def _load_task(name: str) -> Task:
    """A built-in task by name, or a task file (:func:`pibb_tl.task.load_task`)."""
    from pibb_tl.task import load_task

    return load_task(name)


def _task_for_theta(task: Task, theta_path: Path) -> Task:
    """``task`` in the parameterization its saved ``theta`` was trained in.

    ``train`` writes ``result.json`` beside ``theta.npy``; a theta of the
    paper's method is in the paper's parameterization (``g - y0``). A theta
    whose ``result.json`` names another task is refused: its numbers would
    be read as another task's motion without a word.

    Parameters
    ----------
    task : Task
        The task as loaded.
    theta_path : pathlib.Path
        The ``--theta`` file.

    Returns
    -------
    Task

    Raises
    ------
    BadInput
        The ``result.json`` beside the theta names another task.
    """
    from pibb_tl.training import method_task

    result = theta_path.parent / "result.json"
    summary: object = None
    if result.is_file() and not result.is_symlink():
        try:
            summary = json.loads(result.read_text())
        except (ValueError, OSError):
            summary = None
    summary = summary if isinstance(summary, dict) else {}
    trained_on = summary.get("task")
    if isinstance(trained_on, str) and trained_on != task.name:
        raise BadInput(f"--theta {theta_path}: trained on task {trained_on!r} (its {result.name} says so), not on "
                       f"{task.name!r}; pass that task, or a theta of this one")
    method = summary.get("method", "reliable")
    return method_task(task, method if method in ("reliable", "paper") else "reliable")


def _cmd_tasks(_: argparse.Namespace) -> int:
    """``pibb-tl tasks``: one line per built-in task."""
    from pibb_tl.task import builtin_tasks

    for name in builtin_tasks():
        task = _load_task(name)
        print(f"{name:18s} {task.robot:5s} {task.dimension}-D  {task.description or task.formula_text}")
    return EXIT_SATISFIED


def _cmd_train(args: argparse.Namespace) -> int:
    """``pibb-tl train``: train, write the run folder (and the video); exit 0 when solved."""
    from pibb_tl.files import folder_lock, refuse_link
    from pibb_tl.recording import record_video
    from pibb_tl.report import write_report
    from pibb_tl.training import RUNS_ROOT, check_out_dir, default_out_dir
    from pibb_tl.training import save_result, train

    task = _load_task(args.task)
    if args.init is not None:
        from pibb_tl.task import with_demo

        task = with_demo(task, args.init)
    if args.out is not None:
        out = check_out_dir(args.out, option="--out")
    else:
        # Derived from the task's name, under runs/, and nowhere else: no link may redirect it.
        out = default_out_dir(task.name, args.seed)
        refuse_link(RUNS_ROOT)
        refuse_link(out)
        out = check_out_dir(out, option="output folder")
    if args.video:
        refuse_link(out / "video.mp4")  # before training, not after it
    # One writer per folder, for the whole command: a second `train` into it is refused at once.
    with folder_lock(out, option="--out" if args.out is not None else "output folder"):
        result = train(
            task, method=args.method, seed=args.seed, out_dir=out, workers=args.workers,
            progress=not args.quiet, restarts=args.restarts, max_updates=args.max_updates,
            max_rollouts=args.max_rollouts, fresh=args.fresh, all_restarts=args.all_restarts or None,
            fidelity=args.fidelity,
        )
        paths = save_result(result, out)
        if args.video:
            camera = {"camera": args.camera} if args.camera and task.robot_spec.simulated else {}
            paths["video"] = record_video(task, result.theta, out / "video.mp4", **camera)
        paths.update(write_report(result, out, video=paths.get("video")))  # report.html, training_log.csv
    verdict = "satisfied" if result.satisfied else "NOT satisfied"
    outcome = result.outcome
    if "placed" in outcome:  # a task with objects: solved = satisfied and the bottle placed
        bottle = outcome.get("grasped") or "none"
        verdict += f", bottle {bottle} {'placed' if outcome['placed'] else 'NOT placed'}"
        verdict += " (dropped)" if outcome.get("dropped") else ""
        if outcome.get("disturbed"):
            verdict += f", bottle {', '.join(outcome['disturbed'])} knocked"
    if "contacts" in outcome:
        verdict += f", {outcome['contacts']} arm-obstacle contacts"
    verdict += _robot_problems(result)
    print(
        f"{task.name}: {verdict}, robustness {result.robustness:+.4f} "
        f"(smoothed {result.smooth_robustness:+.4f}), route {'-'.join(result.route) or '-'}, "
        f"{result.updates} updates, {result.rollouts} rollouts, {result.wall_time_s:.2f} s"
    )
    if not result.satisfied:
        for finding in result.findings:
            print(f"  why: {finding.message}")
    for kind, path in paths.items():
        print(f"  {kind:15s} {path}")
    return EXIT_SATISFIED if result.solved else EXIT_NOT_SATISFIED


def _robot_problems(result) -> str:
    """What keeps a UR5e result from a real arm, for the verdict line ("" when nothing does)."""
    from pibb_tl.envs.ur5e_dmp import TRACKING_ERROR_BOUND

    tracking = result.restarts[result.best_restart].tracking
    parts = []
    if tracking.get("table_contacts"):
        parts.append(f"in the table at {tracking['table_contacts']} samples")
    if tracking.get("self_contacts"):
        parts.append(f"the arm touching itself at {tracking['self_contacts']} samples")
    if tracking.get("joint_limit_hits"):
        parts.append(f"a joint on its limit at {tracking['joint_limit_hits']} steps")
    if tracking.get("joint_speed_violations"):
        parts.append(f"a joint over 180 deg/s at {tracking['joint_speed_violations']} steps "
                     f"(peak {math.degrees(tracking['joint_speed_max']):.0f} deg/s)")
    error = tracking.get("tracking_error_max")
    if error is not None and error > TRACKING_ERROR_BOUND:
        parts.append(f"tracking error {error * 1000:.0f} mm (bound {TRACKING_ERROR_BOUND * 1000:.0f} mm)")
    if "solved" in tracking and result.satisfied and not tracking["solved"] and not parts and "placed" not in tracking:
        parts.append("NOT solved")
    return "".join(", " + p for p in parts)


def _cmd_eval(args: argparse.Namespace) -> int:
    """``pibb-tl eval``: one episode of the saved theta, its figures as JSON; exit 0 when solved."""
    from pibb_tl.training import evaluate, regions_visited

    task = _task_for_theta(_load_task(args.task), args.theta)
    theta = load_theta(args.theta, task.n_params)
    info = evaluate(task, theta)
    report = {
        "task": task.name,
        "satisfied": bool(info["satisfied"]),
        "robustness": float(info["robustness"]),
        "smooth_robustness": float(info["smooth_robustness"]),
        "cost": float(info["cost"]),
        "route": regions_visited(task, info["trajectory"]),
    }
    for key in ("tracking_error_max", "tracking_error_mean", "contacts", "ik_failures", "joint_limit_hits"):
        if key in info:
            report[key] = float(info[key])
    for key in ("grasped", "placed", "dropped", "disturbed", "solved"):  # a task with objects (reagent tasks)
        if key in info:
            report[key] = info[key]
    from pibb_tl.training import json_safe

    print(json.dumps(json_safe(report), indent=2, allow_nan=False))
    return EXIT_SATISFIED if report.get("solved", report["satisfied"]) else EXIT_NOT_SATISFIED


def _cmd_render(args: argparse.Namespace) -> int:
    """``pibb-tl render``: the mp4 of one episode of the saved theta."""
    from pibb_tl.recording import record_video

    task = _task_for_theta(_load_task(args.task), args.theta)
    theta = load_theta(args.theta, task.n_params)
    video_target(args.out)
    # Only the MuJoCo scene has quality presets; the point environment draws with numpy.
    env_kwargs = {"render_preset": args.preset} if task.robot_spec.simulated else {}
    if args.camera and task.robot_spec.simulated:
        env_kwargs["camera"] = args.camera
    path = record_video(task, theta, args.out, **env_kwargs)
    print(path)
    return EXIT_SATISFIED


def _cmd_explain(args: argparse.Namespace) -> int:
    """``pibb-tl explain``: why the saved theta holds or fails, and a plot of where."""
    from pibb_tl import plots
    from pibb_tl.diagnosis import diagnose
    from pibb_tl.training import evaluate

    task = _task_for_theta(_load_task(args.task), args.theta)
    theta = load_theta(args.theta, task.n_params)
    info = evaluate(task, theta)
    findings = diagnose(task, info["trajectory"], info)
    verdict = "satisfied" if info["satisfied"] else "NOT satisfied"
    print(f"{task.name}: {verdict}, robustness {float(info['robustness']):+.4f}")
    for finding in findings:
        print(f"  {finding.message}")
    out = args.out if args.out is not None else args.theta.parent / "explain.png"
    robot = {}
    if "planned_trajectory" in info and task.robot_spec.simulated:
        from pibb_tl.envs.ur5e_dmp import TRACKING_ERROR_BOUND

        robot = {"planned": info["planned_trajectory"], "parts": TRACKING_ERROR_BOUND}
    plots.plot_trajectories(task, info["trajectory"], out, findings=findings,
                            title=f"{task.name}: {verdict} ({float(info['robustness']):+.4f})", **robot)
    print(f"  plot            {out}")
    return EXIT_SATISFIED if info["satisfied"] else EXIT_NOT_SATISFIED


def _cmd_sweep(args: argparse.Namespace) -> int:
    """``pibb-tl sweep``: every combination on Ray; exit 1 when some run failed."""
    from pibb_tl import sweep

    combinations = sweep.plan(args.tasks, args.seeds, sets=args.sets, weights=args.weights, method=args.method)
    records = sweep.run_sweep(combinations, args.out, address=args.address, num_cpus=args.cpus,
                              cpus_per_run=args.cpus_per_run, runtime_env=args.runtime_env,
                              echo=None if args.quiet else print)
    return EXIT_NOT_SATISFIED if any(r.status == "failed" for r in records) else EXIT_SATISFIED


def _cmd_export(args: argparse.Namespace) -> int:
    """``pibb-tl export``: the executed UR5e motion for a real robot (:func:`pibb_tl.export.export`)."""
    import math

    from pibb_tl.export import UR5E_LIMITS, export, peaks

    task = _task_for_theta(_load_task(args.task), args.theta)
    theta = load_theta(args.theta, task.n_params)
    if args.max_acceleration is not None and not (math.isfinite(args.max_acceleration) and args.max_acceleration > 0):
        raise BadInput(f"--max-acceleration must be a positive number of deg/s^2, got {args.max_acceleration}")
    bound = None if args.max_acceleration is None else math.radians(args.max_acceleration)
    report = export(task, theta, args.out, force=args.force, limits=UR5E_LIMITS.with_acceleration(bound),
                    settle=args.settle, meta={"theta": str(args.theta)}, retime=args.retime)
    traj, peak = report.trajectory, peaks(report.trajectory)
    if report.info.get("retimed"):
        r = report.info["retimed"]
        print(f"{task.name}: too fast for the UR5e at {r['from_duration_s']:g} s ({r['first_violation']}); "
              f"slowed down to {r['to_duration_s']:g} s, which passes (--no-retime refuses instead)")
    print(f"{task.name}: {traj.times.size} samples at {1.0 / traj.dt:.4g} Hz ({traj.times[-1]:.3f} s: the learned "
          f"motion, then {report.info['settle_s']:.2f} s coming to rest, up to "
          f"{report.info['settle_max_distance_from_goal_m'] * 100:.1f} cm from the goal), "
          f"limit check {'passed' if not report.problems else 'FAILED (forced)'}, replay of the written joints "
          f"within {report.replay_error_max_m * 1e3:.2g} mm of the executed path")
    for label, key, scale, unit in (("speed", "velocity_rad_per_s", math.degrees(1.0), "deg/s"),
                                    ("acceleration", "acceleration_rad_per_s2", math.degrees(1.0), "deg/s^2"),
                                    ("torque", "torque_N_m", 1.0, "N m")):
        values = ", ".join(f"{v * scale:.3g}" for v in peak[key])
        print(f"  peak {label:12s} [{values}] {unit}")
    for problem in report.problems:
        print(f"  warning: {problem}", file=sys.stderr)
    for kind, path in report.paths.items():
        print(f"  {kind:15s} {path}")
    return EXIT_SATISFIED


def _cmd_reproduce(args: argparse.Namespace) -> int:
    """``pibb-tl reproduce``: the paper's 2-D cases over many seeds, the report printed."""
    from pibb_tl.reproduction import reproduce

    if args.seeds < 1:
        raise BadInput(f"--seeds must be at least 1, got {args.seeds}")
    map_fn = None
    if args.ray or args.address:
        from functools import partial

        from pibb_tl.sweep import ray_map, require_ray

        require_ray()
        map_fn = partial(ray_map, address=args.address)
    path = reproduce(args.seeds, args.out, max_updates=args.max_updates, progress=not args.quiet, map_fn=map_fn)
    print(path.read_text())
    return EXIT_SATISFIED


_COMMANDS = {"tasks": _cmd_tasks, "train": _cmd_train, "eval": _cmd_eval, "explain": _cmd_explain,
             "render": _cmd_render,
             "reproduce": _cmd_reproduce, "sweep": _cmd_sweep, "export": _cmd_export}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``pibb-tl``.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments after the program's name (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit code (see the module docstring); bad input, an interrupt
        and a closed pipe give their codes, not a traceback.
    """
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # a bad option (one line already printed), or --help
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    try:
        code = _COMMANDS[args.command](args)
        sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
        return code
    except BrokenPipeError:
        # The reader went away (`| head`): stop quietly. Python would try to
        # flush stdout again at exit and complain, so point it at /dev/null.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except PibbTlError as exc:  # BadInput included
        print(f"pibb-tl {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        # A file the command had to read or write (disk full, permissions): the
        # message names it; a traceback would add nothing for the user.
        where = f" ({exc.filename})" if exc.filename else ""
        print(f"pibb-tl {args.command}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"pibb-tl {args.command}: interrupted; run the same command again to resume", file=sys.stderr)
        return EXIT_INTERRUPTED

