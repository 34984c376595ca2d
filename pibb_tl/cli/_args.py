"""What the ``pibb-tl`` command accepts: its subcommands' arguments and the checks of their values.

The parser reports a bad option in one line (no usage block) with exit code
:data:`EXIT_BAD_INPUT`, as :func:`pibb_tl.cli.main` does for every other bad
input (:class:`BadInput`, :class:`pibb_tl.errors.PibbTlError`). The exit codes
are documented in :mod:`pibb_tl.cli`, which re-exports them.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from pibb_tl.errors import PibbTlError

EXIT_SATISFIED = 0
EXIT_NOT_SATISFIED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130
EXIT_BROKEN_PIPE = 141

_DESCRIPTION = """\
Temporal-logic guided motion primitives (PI^BB-TL).

  pibb-tl tasks                                   list the built-in tasks
  pibb-tl train TASK [--seed N] [--out DIR] [--video [--camera CAM]] [--init DEMO.csv]
  pibb-tl eval TASK --theta DIR/theta.npy
  pibb-tl explain TASK --theta DIR/theta.npy      why it holds or fails, and where
  pibb-tl render TASK --theta DIR/theta.npy --out video.mp4 [--camera CAM]
  pibb-tl reproduce [--seeds 20] [--out docs/reproduction]
  pibb-tl export TASK --theta DIR/theta.npy --out DIR   a UR5e motion for a real robot (docs/export.md)
  pibb-tl sweep TASK... --seeds N [--set KEY=V1,V2] [--weights A=1,2,3] [--address ADDR] [--out DIR]

TASK is a built-in name (see `pibb-tl tasks`) or a path to a task file (TOML).
Exit codes: 0 satisfied, 1 not satisfied, 2 bad input.
"""


class BadInput(PibbTlError):
    """A user error that the CLI reports in one line with exit code 2."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage block), exit code 2; subcommands inherit it."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


#: Cameras of the UR5e scenes (pibb_tl.envs.scene.CAMERAS; not imported here, MuJoCo is heavy).
_CAMERAS = ("task_cam", "front_cam", "top_cam")


def _integer(low: int):
    """An argparse type: an integer ``>= low``.

    Parameters
    ----------
    low : int
        The smallest value accepted.

    Returns
    -------
    callable
        ``str -> int``, raising ``argparse.ArgumentTypeError`` otherwise.
    """

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be an integer >= {low}, got {value}")
        return value

    parse.__name__ = f"integer >= {low}"
    return parse


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``pibb-tl`` and its subcommands (``args.command`` names the one given)."""
    parser = _Parser(
        prog="pibb-tl", description=_DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sub.add_parser("tasks", help="list the built-in tasks")
    # one function per subcommand, in the order `pibb-tl --help` lists them
    _add_train(sub)
    _add_eval(sub)
    _add_explain(sub)
    _add_render(sub)
    _add_reproduce(sub)
    _add_export(sub)
    _add_sweep(sub)
    return parser


def _add_train(sub) -> None:
    """``pibb-tl train``: learn a task, write the results (and a video)."""
    train = sub.add_parser(
        "train", help="learn DMP parameters for a task and write results, plots (and a video)",
        description="Train TASK with PI^BB. Writes DIR/result.json, DIR/theta.npy, checkpoints, "
        "DIR/learning_curve.png, DIR/trajectory.png and, with --video, DIR/video.mp4. "
        "An interrupted run started again with the same arguments resumes from its checkpoints.",
    )
    train.add_argument("task", metavar="TASK", help="built-in task name or task file")
    train.add_argument("--seed", type=_integer(0), default=0, help="random seed (default 0)")
    train.add_argument("--out", type=Path, default=None,
                       help="output folder (default runs/NAME-seedN, NAME the task's name made safe)")
    train.add_argument("--fresh", action="store_true",
                       help="delete the run files in the output folder and start again instead of resuming "
                       "(also to reuse a folder of another run)")
    train.add_argument("--video", action="store_true", help="also render DIR/video.mp4 of the result")
    train.add_argument("--camera", choices=_CAMERAS, default=None,
                       help="camera of the video (UR5e tasks): task_cam, a 3/4 view (default), front_cam, "
                       "top_cam, straight down")
    train.add_argument(
        "--method", choices=("reliable", "paper"), default="reliable",
        help="reliable (default): margin cost and restarts, the route follows the weights; "
        "paper: the paper's satisfy cost, one run, stop at the first satisfying mean",
    )
    train.add_argument("--restarts", type=_integer(1), default=None, help="independent PI^BB runs (reliable method)")
    train.add_argument("--all-restarts", action="store_true",
                       help="run every restart of a route even once one has satisfied the formula, and keep the "
                       "most robust (default: the rest are skipped)")
    train.add_argument("--max-updates", type=_integer(0), default=None, help="update budget per restart")
    train.add_argument("--fidelity", choices=("plan", "kinematic", "physics"), default=None,
                       help="UR5e episodes the updates begin in: plan (reliable default): the DMP path and its IK, "
                       "the physics judges each result and the kinematic episodes, then the physics, go on where "
                       "they disagree; kinematic: begin with kinematic episodes; physics: every episode simulated "
                       "(the paper's method)")
    train.add_argument("--max-rollouts", type=_integer(0), default=None, help="rollout budget per restart")
    train.add_argument("--workers", type=_integer(0), default=0, help="environment worker processes (UR5e tasks)")
    train.add_argument("--quiet", action="store_true", help="no progress bars")
    train.add_argument("--init", type=Path, default=None, metavar="DEMO.csv",
                       help="start PI^BB from the DMP fitted to this demonstration (CSV t, x, y[, z]; "
                       "the same as [dmp] init in the task file)")


def _add_eval(sub) -> None:
    """``pibb-tl eval``: the robustness of a saved result."""
    ev = sub.add_parser("eval", help="robustness of a saved result",
                        description="Run THETA once on TASK and print its robustness as JSON.")
    ev.add_argument("task", metavar="TASK")
    ev.add_argument("--theta", type=Path, required=True, help="a theta.npy written by train")


def _add_explain(sub) -> None:
    """``pibb-tl explain``: why a saved result fails or only just holds, and where."""
    ex = sub.add_parser("explain", help="say why a saved result fails (or only just holds), and where",
                        description="Run THETA once on TASK, print the binding part of the formula and "
                        "where it binds (and tracking problems of the UR5e), and draw it on a trajectory plot.")
    ex.add_argument("task", metavar="TASK")
    ex.add_argument("--theta", type=Path, required=True, help="a theta.npy written by train")
    ex.add_argument("--out", type=Path, default=None,
                    help="plot to write (default: explain.png beside the theta file)")


def _add_render(sub) -> None:
    """``pibb-tl render``: a video of a saved result."""
    render = sub.add_parser("render", help="render a video of a saved result")
    render.add_argument("task", metavar="TASK")
    render.add_argument("--theta", type=Path, required=True, help="a theta.npy written by train")
    render.add_argument("--out", type=Path, default=Path("video.mp4"), help="mp4 to write (default video.mp4)")
    render.add_argument("--preset", choices=("fast", "pretty"), default="fast", help="rendering quality of the MuJoCo scene (UR5e tasks)")
    render.add_argument("--camera", choices=_CAMERAS, default=None,
                        help="camera (UR5e tasks): task_cam, a 3/4 view (default), front_cam, top_cam, straight down")


def _add_reproduce(sub) -> None:
    """``pibb-tl reproduce``: the paper's 2-D cases over many seeds."""
    rep = sub.add_parser("reproduce", help="reproduce the paper's 2-D cases over many seeds",
                         description="Train case 1 (wTLTL and conventional cost) and both case 2 variants "
                         "(paper and reliable method) with PI^BB and CMA-ES for seeds 0..N-1; write "
                         "DIR/results.md, DIR/runs.json and the figures.")
    rep.add_argument("--seeds", type=int, default=20, help="number of seeds (default 20)")
    rep.add_argument("--out", type=Path, default=Path("docs/reproduction"), help="output folder")
    rep.add_argument("--max-updates", type=_integer(0), default=1000, help="update budget per run")
    rep.add_argument("--quiet", action="store_true", help="no progress bar")
    rep.add_argument("--ray", action="store_true",
                     help="run every experiment and seed as a Ray task (pip install 'pibb-tl[sweep]'; docs/sweeps.md)")
    rep.add_argument("--address", default=None,
                     help="with --ray: a Ray cluster (default RAY_ADDRESS, else a local Ray)")


def _add_export(sub) -> None:
    """``pibb-tl export``: a learned UR5e motion for a real robot."""
    exp = sub.add_parser(
        "export", help="write a learned UR5e motion for a real robot (joints + end-effector poses)",
        # argparse folds the white space of a description
        description="""Run THETA once on the simulated UR5e and write the executed joint trajectory (time,
        6 joint positions, velocities, accelerations) and the flange poses at the control rate to
        DIR/trajectory.csv and DIR/trajectory.json, units in the headers. Refuses (exit 2, nothing
        written) a motion over the UR5e's joint position, speed or torque limits, or that touched an
        obstacle in simulation, unless --force. See docs/export.md before running it on a robot.""",
    )
    exp.add_argument("task", metavar="TASK", help="a UR5e task (built-in name or task file)")
    exp.add_argument("--theta", type=Path, required=True, help="a theta.npy written by train")
    exp.add_argument("--out", type=Path, required=True, help="output folder")
    exp.add_argument("--force", action="store_true", help="write the files even if a check fails")
    exp.add_argument("--no-retime", dest="retime", action="store_false",
                     help="refuse a motion too fast for the UR5e instead of slowing it down (see docs/export.md)")
    exp.add_argument("--max-acceleration", type=float, default=None, metavar="DEG_S2",
                     help="also refuse joint accelerations above this (deg/s^2; UR publishes no limit)")
    exp.add_argument("--settle", type=float, default=None, metavar="SECONDS",
                     help="length of the tail after the learned motion in which the DMP, its forcing off, comes "
                     "to rest at the goal (default: until at rest; 0: none, refused if the motion ends moving)")


def _add_sweep(sub) -> None:
    """``pibb-tl sweep``: every combination of tasks, seeds, settings and weights on Ray."""
    sw = sub.add_parser(
        "sweep", help="train every combination of tasks, seeds, settings and weights on Ray",
        description="One `train` per combination of TASKs, --seeds, --set values and --weights, each a Ray "
        "task (a local Ray, or the cluster --address / RAY_ADDRESS names). Writes DIR/runs/<combination>/ "
        "(the folders of `pibb-tl train`), DIR/results.csv, DIR/summary.csv, DIR/results.md and figures. "
        "Run again, it runs only the combinations without a finished result. Needs pip install "
        "'pibb-tl[sweep]'. Exit 0 when every run finished (satisfied or not), 1 when some failed.",
    )
    sw.add_argument("tasks", nargs="+", metavar="TASK", help="built-in task names or task files")
    sw.add_argument("--seeds", type=_integer(1), default=1, help="seeds 0..N-1 per combination (default 1)")
    sw.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=V1[,V2...]",
                    help="a task-file key and its values, e.g. pibb.lambda_init=0.01,0.05 (repeatable)")
    sw.add_argument("--weights", nargs="+", action="extend", default=[], metavar="NAME=W1[,W2...]",
                    help="weights of the operand naming region NAME in the formula's weighted & / |, e.g. A=1,2,3")
    sw.add_argument("--method", choices=("reliable", "paper"), default="reliable", help="training method")
    sw.add_argument("--address", default=None, help="Ray cluster address (default RAY_ADDRESS, else a local Ray)")
    sw.add_argument("--cpus", type=_integer(1), default=None, help="CPUs of the local Ray (default all)")
    sw.add_argument("--cpus-per-run", type=float, default=1.0, metavar="N",
                    help="CPUs Ray reserves for each run; its physics threads follow them (default 1)")
    sw.add_argument("--runtime-env", default=None, metavar="JSON|FILE",
                    help="the job's Ray runtime_env, a JSON object or a JSON file: how a cluster gets the code, "
                    "e.g. '{\"py_modules\": [\"dist/pibb_tl-0.1.0-py3-none-any.whl\"]}' (docs/sweeps.md)")
    sw.add_argument("--out", type=Path, default=Path("runs") / "sweep", help="output folder (default runs/sweep)")
    sw.add_argument("--quiet", action="store_true", help="no line per finished run")


def _first_line(exc: BaseException) -> str:
    """The first line of an exception's message (its type's name when empty)."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def load_theta(path: Path, n_params: int) -> np.ndarray:
    """The ``--theta`` file: a ``.npy`` vector of ``n_params`` finite numbers.

    Parameters
    ----------
    path : pathlib.Path
        The file given to ``--theta``.
    n_params : int
        The task's number of DMP parameters.

    Returns
    -------
    numpy.ndarray, shape (n_params,)

    Raises
    ------
    BadInput
        A missing file, not a ``.npy`` array (an ``.npz`` archive, say), not
        numbers, the wrong shape, NaN or inf.
    """
    if not path.is_file():
        raise BadInput(f"--theta {path}: no such file")
    with open(path, "rb") as f:
        head = f.read(len(_NPY_MAGIC))
    if head != _NPY_MAGIC and not head.startswith(_ZIP_MAGIC):
        # np.load takes any other file for a pickle and says so, which misleads: it is text, or junk.
        raise BadInput(f"--theta {path}: not a NumPy .npy file (it starts with {head!r}); pass the theta.npy "
                       "written by train, or numpy.save of the parameter vector")
    try:
        theta = np.load(path, allow_pickle=False)
    except Exception as exc:  # numpy raises several types for a bad file
        raise BadInput(f"--theta {path}: not a .npy array ({_first_line(exc)})") from None
    if not isinstance(theta, np.ndarray):
        # np.load opens an .npz archive (a checkpoint, say) as a mapping of arrays.
        theta.close()
        raise BadInput(f"--theta {path}: an .npz archive, not a .npy array; pass the theta.npy written by train")
    try:
        theta = np.asarray(theta, dtype=float)
    except (TypeError, ValueError):
        raise BadInput(f"--theta {path}: not an array of numbers (dtype {theta.dtype})") from None
    if theta.shape != (n_params,):
        raise BadInput(f"--theta {path}: expected {n_params} parameters for this task, got shape {theta.shape}")
    if not np.all(np.isfinite(theta)):
        raise BadInput(f"--theta {path}: contains NaN or inf")
    return theta


#: The first bytes of a ``.npy`` file (format 1.0 and later) and of an ``.npz`` (zip) archive.
_NPY_MAGIC = b"\x93NUMPY"
_ZIP_MAGIC = b"PK\x03\x04"


def video_target(path: Path) -> Path:
    """Check a video path before anything is rendered: an ``.mp4`` in a folder that can be written.

    Parameters
    ----------
    path : pathlib.Path
        The file given to ``--out``.

    Returns
    -------
    pathlib.Path
        ``path``, unchanged.

    Raises
    ------
    BadInput
        Not ending in ``.mp4``, or an existing folder, link or special file.
    pibb_tl.training.OutputPathError
        A folder that cannot be written (:func:`pibb_tl.training.check_out_dir`).
    """
    from pibb_tl.training import check_out_dir

    if path.suffix.lower() != ".mp4":
        raise BadInput(f"--out {path}: a video must end in .mp4 (the only format written)")
    if path.is_dir() or path.is_symlink() or (path.exists() and not path.is_file()):
        raise BadInput(f"--out {path}: exists and is not a regular file")
    check_out_dir(path.parent if str(path.parent) else Path("."), option="--out")
    return path
