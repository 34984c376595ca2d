"""A task: the :class:`Task` with its robustness and cost (``_task``), the task-file schema
(``_schema``: every key, its default and the docs table), the reader that checks a file against
it, one rule per function (``_reader``), the checks beyond single keys (``_checks``), its length
scales (``_scales``) and demonstrations (``_demo``). What a robot checks is the robot registry's
(:mod:`pibb_tl.envs.robots`).
"""

from __future__ import annotations

from . import _checks
from ._checks import *  # noqa: F403 - its __all__, listed there once
from ._demo import (
    DemoFileError, DemoTask, Demonstration, MAX_DEMO_BYTES, MAX_DEMO_SAMPLES, check_demo_times, fit_demo,
    read_demo, with_demo, write_demo,
)
from ._reader import RULES, Rule, TaskReader, builtin_tasks, read_task_file
from ._scales import (
    EXPLORATION_FLOOR_FRACTION, EXPLORATION_FRACTION, PLATEAU_FRACTION, SMOOTHING_GAIN, TaskScales, task_scales,
)
from ._schema import (
    COST_MODES, CostSettings, DEFAULT_COST_MODE, DEFAULT_GOAL_WEIGHT, DEFAULT_MARGIN, DEFAULT_PATH_WEIGHT,
    DEFAULT_SCALING, DMP_DEFAULTS, KEYS, Key, MEASURED_ON, PIBB_KEYS, REQUIRED, ROBOTS, TaskFileError,
    default, keys_table, section_keys,
)
from ._task import DIRECT_COST, CostTerms, Task, load_task
from ._detour import detour_path, detour_theta

__all__ = [
    *_checks.__all__,
    "COST_MODES",
    "EXPLORATION_FLOOR_FRACTION",
    "detour_path",
    "detour_theta",
    "CostSettings",
    "CostTerms",
    "DEFAULT_COST_MODE",
    "DEFAULT_GOAL_WEIGHT",
    "DEFAULT_MARGIN",
    "DEFAULT_PATH_WEIGHT",
    "DEFAULT_SCALING",
    "DIRECT_COST",
    "DMP_DEFAULTS",
    "DemoFileError",
    "DemoTask",
    "Demonstration",
    "EXPLORATION_FRACTION",
    "KEYS",
    "Key",
    "MAX_DEMO_BYTES",
    "MAX_DEMO_SAMPLES",
    "MEASURED_ON",
    "PIBB_KEYS",
    "PLATEAU_FRACTION",
    "REQUIRED",
    "ROBOTS",
    "RULES",
    "Rule",
    "SMOOTHING_GAIN",
    "Task",
    "TaskFileError",
    "TaskReader",
    "TaskScales",
    "builtin_tasks",
    "check_demo_times",
    "default",
    "fit_demo",
    "keys_table",
    "load_task",
    "read_demo",
    "read_task_file",
    "section_keys",
    "task_scales",
    "with_demo",
    "write_demo",
]
