"""The task-file schema: its keys, choices and defaults, and the error a malformed file raises.

Shared by the reader (:mod:`pibb_tl.task`, which checks a file
against it) and the :class:`~pibb_tl.task.Task` dataclass (whose
``to_dict`` writes it back); :mod:`pibb_tl.task` re-exports the public names.
"""

from __future__ import annotations

from pibb_tl.errors import PibbTlError

__all__ = [
    "COST_MODES",
    "DEFAULT_COST_MODE",
    "DEFAULT_GOAL_WEIGHT",
    "DEFAULT_MARGIN",
    "DEFAULT_PATH_WEIGHT",
    "DEFAULT_SCALING",
    "MEASURED_ON",
    "PIBB_KEYS",
    "ROBOTS",
    "TaskFileError",
]

COST_MODES = ("satisfy", "margin")
#: What an obstacle of a robot task is measured on (task file ``measured_on``).
MEASURED_ON = ("robot", "end_effector")
ROBOTS = ("point", "ur5e")

#: Default cost mode. The paper's ``satisfy`` stops improving at the first
#: satisfying trajectory, which leaves the route of a weighted ``or`` to chance;
#: ``margin`` keeps improving (see docs/training.md for the measurements).
DEFAULT_COST_MODE = "margin"
#: Margin of a :class:`~pibb_tl.task.Task` built directly (a task file derives its own from
#: the task's scales, :mod:`pibb_tl.task`), in metres.
DEFAULT_MARGIN = 0.1
#: Default DMP parameterization of a task: a unit weight is one metre of
#: displacement (:mod:`pibb_tl.dmp`). ``--method paper`` uses ``"g-y0"``.
DEFAULT_SCALING = "length"
#: Default cost per metre of path (dimensionless: metres of robustness per
#: metre of path). It keeps PI^BB from wandering once the formula is
#: satisfied; ``--method paper`` uses 0 (docs/training.md).
DEFAULT_PATH_WEIGHT = 0.02
#: Default cost per metre between the trajectory's last point and the goal.
#: In the length parameterization a late basis function moves the end of the
#: path as much as an early one moves its middle, so without this term the
#: end drifts once the formula is satisfied; ``--method paper`` uses 0.
DEFAULT_GOAL_WEIGHT = 1.0

# Keys of a task file and of its tables. Anything else is a typo or a key from
# a newer version; both deserve an error rather than being silently ignored.
TOP_KEYS = {
    "name", "description", "dimension", "start", "goal", "duration", "dt",
    "formula", "robot", "plane_height", "regions", "obstacles",
    "human_workspace", "dmp", "smoothing", "cost", "pibb", "objects",
}
#: ``[objects]`` keys: the regions holding reagent bottles, and the rack's (pibb_tl.envs.grasp).
OBJECT_KEYS = {"bottles", "rack"}
REQUIRED_KEYS = ("name", "dimension", "start", "goal", "duration", "dt", "formula")
DMP_KEYS = {"basis", "alpha_z", "beta_z", "scaling", "amplitude", "init"}
SMOOTHING_KEYS = {"k1", "k2"}
COST_KEYS = {"mode", "margin", "path_length", "goal"}
#: Settings of the method rather than of the task: defaults a method may pick.
METHOD_KEYS = {"dmp.scaling", "smoothing.k1", "smoothing.k2", "cost.mode", "cost.margin", "cost.path_length",
               "cost.goal"}
#: ``[pibb]`` keys: the optimizer's own settings, its budget, and training's.
PIBB_KEYS = {
    "lambda_init", "lambda_min", "lambda_max", "samples", "eliteness",
    "max_updates", "max_rollouts", "converge_updates", "seed", "restarts", "patience",
}
PIBB_INTEGERS = {"samples", "max_updates", "max_rollouts", "converge_updates", "seed", "restarts", "patience"}


class TaskFileError(PibbTlError):
    """A task file (or task dictionary) is malformed.

    Attributes
    ----------
    source : str
        The file (or ``<dict>``) the problem is in.
    key : str or None
        The dotted key at fault, e.g. ``"regions.A.radius"``.
    """

    def __init__(self, source: str, key: str | None, message: str) -> None:
        self.source = source
        self.key = key
        self.reason = message
        where = f"{_shown(source)}: key '{_shown(key)}'" if key else _shown(source)
        super().__init__(f"{where}: {message}")


def _shown(text: str) -> str:
    """A file name or key as shown in a message: printable, and cut in the middle when long."""
    text = "".join(c if c.isprintable() else "?" for c in text)
    return text if len(text) <= 100 else f"{text[:45]}...{text[-45:]} ({len(text)} characters)"
