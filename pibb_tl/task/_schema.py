"""The task-file schema: every key, its kind, its default and what it means, declared once.

:data:`KEYS` is the one declaration the rest derives from:

* the reader (:class:`~pibb_tl.task.TaskReader`) takes the allowed keys of
  each table, the required keys and the defaults from it (:func:`default`);
* :meth:`~pibb_tl.task.Task.to_dict` writes each key's field back
  (:attr:`Key.field`), the method settings only where the file set them;
* the defaults of a task file are the :attr:`Key.default` values (a few are
  derived from the task's scales, :attr:`Key.derived`);
* the docs table of task-file keys (README, "Task files") is
  :func:`keys_table`, checked by ``tests/test_task_schema.py``.

The DMP's defaults stay the DMP's own (:class:`pibb_tl.dmp.DMP`): the schema
reads them from its signature. The cost settings' defaults are
:class:`CostSettings`'s.
"""

from __future__ import annotations

import dataclasses
import inspect
from typing import Any

from pibb_tl.dmp import DMP, SCALINGS
from pibb_tl.envs.robots import DEFAULT_ROBOT, robot_names
from pibb_tl.errors import PibbTlError

__all__ = [
    "COST_MODES",
    "CostSettings",
    "DEFAULT_COST_MODE",
    "DEFAULT_GOAL_WEIGHT",
    "DEFAULT_MARGIN",
    "DEFAULT_PATH_WEIGHT",
    "DEFAULT_SCALING",
    "DMP_DEFAULTS",
    "KEYS",
    "Key",
    "MEASURED_ON",
    "PIBB_KEYS",
    "REQUIRED",
    "ROBOTS",
    "TaskFileError",
    "default",
    "keys_table",
    "section_keys",
]

COST_MODES = ("satisfy", "margin")
#: What an obstacle of a robot task is measured on (task file ``measured_on``).
MEASURED_ON = ("robot", "end_effector")
#: The robots a task file may name: the robot registry's (:mod:`pibb_tl.envs.robots`).
ROBOTS = robot_names()

#: Default cost mode. The paper's ``satisfy`` stops improving at the first
#: satisfying trajectory, which leaves the route of a weighted ``or`` to chance;
#: ``margin`` keeps improving (see docs/training.md for the measurements).
DEFAULT_COST_MODE = "margin"
#: Margin of a :class:`~pibb_tl.task.Task` built directly (a task file derives its own from
#: the task's scales, :mod:`pibb_tl.task`), in metres.
DEFAULT_MARGIN = 0.1
#: Default DMP parameterization of a task file: a unit weight is one metre of
#: displacement (:mod:`pibb_tl.dmp`). ``--method paper`` uses ``"g-y0"``, the DMP's own.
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

#: The DMP's own defaults (:class:`pibb_tl.dmp.DMP`), by parameter name: their one home.
DMP_DEFAULTS: dict[str, Any] = {
    name: p.default for name, p in inspect.signature(DMP).parameters.items() if p.default is not p.empty
}


@dataclasses.dataclass(frozen=True)
class CostSettings:
    """The episode cost's settings (task file ``[cost]``; SPEC section 5).

    Parameters
    ----------
    mode : {"margin", "satisfy"}
        ``max(0, margin - rho~)`` or the paper's ``max(0, -rho~)``.
    margin : float
        Margin of the ``margin`` mode (m).
    path_length : float
        Cost per metre of path (dimensionless).
    goal : float
        Cost per metre between the path's last point and the goal.

    The defaults are those of a task file, but the margin, which a task file
    derives from the task's scales (:data:`DEFAULT_MARGIN` here).
    """

    mode: str = DEFAULT_COST_MODE
    margin: float = DEFAULT_MARGIN
    path_length: float = DEFAULT_PATH_WEIGHT
    goal: float = DEFAULT_GOAL_WEIGHT


#: A key without a default: the file must give it.
REQUIRED = object()


@dataclasses.dataclass(frozen=True)
class Key:
    """One key of a task file.

    Attributes
    ----------
    key : str
        Dotted: ``"dmp.basis"``; ``"regions.<name>"`` for a table of named tables.
    kind : str
        What the value is, as the docs table shows it.
    default : Any
        :data:`REQUIRED`, or the value a file without the key gets.
    doc : str
        One line: what the key means, with its unit.
    field : str or None
        The :class:`~pibb_tl.task.Task` field it fills (None: none of its own).
    method : bool
        A setting of the method rather than of the task: a training method may
        pick its own default (``--method paper``); :attr:`Task.explicit`
        records the ones a file set.
    derived : str
        For a default derived from the task (its scales): how, for the docs.
    """

    key: str
    kind: str
    default: Any
    doc: str
    field: str | None = None
    method: bool = False
    derived: str = ""

    @property
    def section(self) -> str:
        """The table the key is in (``""``: the top level)."""
        return self.key.partition(".")[0] if "." in self.key else ""

    @property
    def name(self) -> str:
        """The key within its table."""
        return self.key.rpartition(".")[2]

    def shown_default(self) -> str:
        """The default as the docs table shows it."""
        if self.default is REQUIRED:
            return "required"
        if self.derived:
            return self.derived
        if self.default is None:
            return "none"
        return f"`{_toml(self.default)}`"


def _toml(value: Any) -> str:
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, dict):
        return "{}"
    return repr(value)


def _choices(values: tuple[str, ...]) -> str:
    return " \\| ".join(f'"{v}"' for v in values)


_M = "m, world frame"
#: ``[pibb]`` keys: the optimizer's own settings, its budget, and training's.
PIBB_KEYS = {
    "lambda_init", "lambda_min", "lambda_max", "samples", "eliteness",
    "max_updates", "max_rollouts", "converge_updates", "seed", "restarts", "patience", "stall_updates",
}
PIBB_INTEGERS = {"samples", "max_updates", "max_rollouts", "converge_updates", "seed", "restarts", "patience",
                 "stall_updates"}

#: Every key of a task file, in the order the docs table lists them.
KEYS: tuple[Key, ...] = (
    Key("name", "string", REQUIRED, "Identifier, used in messages and output folders (one line).", "name"),
    Key("description", "string", "", "Free text.", "description"),
    Key("dimension", "2 \\| 3", REQUIRED, "Planar or 3-D.", "dimension"),
    Key("start", "vector", REQUIRED, f"DMP start point ({_M}).", "start"),
    Key("goal", "vector", REQUIRED, f"DMP goal ({_M}).", "goal"),
    Key("duration", "number", REQUIRED, "Movement duration (s).", "duration"),
    Key("dt", "number", REQUIRED, "Sample period (s); `duration / dt + 1` samples.", "dt"),
    Key("formula", "string", REQUIRED, "The wTLTL formula (docs/grammar.md).", "formula_text"),
    Key("robot", _choices(ROBOTS), DEFAULT_ROBOT, "Which environment executes the task.", "robot"),
    Key("plane_height", "number", 0.0, "2-D UR5e: z of the end-effector plane (m); 2-D tasks only.",
        "plane_height"),
    Key("regions.<name>", "region table", {}, "A region the formula names: `shape`, `center` and the "
        "shape's sizes (m).", "regions"),
    Key("obstacles.<name>", "region table", {}, "An obstacle (a collision body); same fields, and "
        f"`measured_on` ({_choices(MEASURED_ON)}, default \"robot\").", "obstacles"),
    Key("human_workspace", "region table", None, "Shaded area drawn in the scene (never a predicate).",
        "human_workspace"),
    Key("dmp.basis", "integer", DMP_DEFAULTS["n_basis"], "Basis functions per dimension.", "n_basis"),
    Key("dmp.alpha_z", "number", DMP_DEFAULTS["alpha_z"], "Spring gain (1/s).", "alpha_z"),
    Key("dmp.beta_z", "number", DMP_DEFAULTS["beta_z"], "Damper gain (1/s).", "beta_z", derived="`alpha_z / 4`"),
    Key("dmp.scaling", _choices(SCALINGS), DEFAULT_SCALING, "Parameterization: \"length\", a unit weight is "
        "1 m; \"g-y0\", the paper's.", "scaling", method=True),
    Key("dmp.amplitude", "vector", DMP_DEFAULTS["amplitude"], "Forcing amplitude per dimension "
        "(scaling \"amplitude\" only, then required).", "amplitude"),
    Key("dmp.init", "path", None, "Demonstration CSV (t, x, y[, z]) training starts from, relative to the "
        "task file.", "init"),
    Key("smoothing.k1", "number", None, "Soft-min sharpness (1/m).", "k1", method=True,
        derived="`1.6 ln(T) / r`, r the smallest region the formula names"),
    Key("smoothing.k2", "number", None, "Soft-max sharpness (1/m).", "k2", method=True, derived="as `k1`"),
    Key("cost.mode", _choices(COST_MODES), CostSettings.mode, "`max(0, margin - rho~)` or the paper's "
        "`max(0, -rho~)`.", "cost_mode", method=True),
    Key("cost.margin", "number", None, "Margin of the margin mode (m).", "margin", method=True,
        derived="r, as `k1`"),
    Key("cost.path_length", "number", CostSettings.path_length, "Cost per metre of path.", "path_weight",
        method=True),
    Key("cost.goal", "number", CostSettings.goal, "Cost per metre between the last point and the goal.",
        "goal_weight", method=True),
    Key("pibb.<key>", "number", None, "PI^BB and training: " + ", ".join(sorted(PIBB_KEYS)) + ".", "pibb",
        derived="the training method's"),
    Key("objects.bottles", "list of region names", None, "Regions where a reagent bottle stands (planar "
        "UR5e).", "objects"),
    Key("objects.rack", "region name", None, "The region holding the rack.", "objects"),
)

_BY_KEY = {k.key: k for k in KEYS}
#: Keys of the top level: anything else is a typo or a key from a newer version,
#: which deserves an error rather than being silently ignored.
TOP_KEYS = {k.key.partition(".")[0] for k in KEYS}
REQUIRED_KEYS = tuple(k.key for k in KEYS if k.default is REQUIRED)
#: Settings of the method rather than of the task: defaults a method may pick.
METHOD_KEYS = {k.key for k in KEYS if k.method}


def section_keys(section: str) -> set[str]:
    """The keys allowed in table ``section`` (``"dmp"``, ``"cost"``...)."""
    if section == "pibb":
        return set(PIBB_KEYS)
    return {k.name for k in KEYS if k.section == section}


def default(key: str) -> Any:
    """The default of dotted ``key`` (:data:`REQUIRED` for a required key; None where derived)."""
    return _BY_KEY[key].default


def keys_table() -> str:
    """The docs table of task-file keys (Markdown), as the README shows it."""
    rows = ["| key | value | default | meaning |", "|---|---|---|---|"]
    rows += [f"| `{k.key}` | {k.kind} | {k.shown_default()} | {k.doc} |" for k in KEYS]
    return "\n".join(rows) + "\n"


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
