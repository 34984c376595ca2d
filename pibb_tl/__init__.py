"""pibb-tl: temporal-logic guided motion primitives learned with PI^BB.

A task written in weighted truncated linear temporal logic (wTLTL) becomes a
robot motion: a dynamic movement primitive (DMP) generates the trajectory, the
formula's smoothed robustness is the cost and the black-box optimizer PI^BB
learns the DMP's shape parameters; a simulated UR5e in MuJoCo executes the
trajectory (Gymnasium environments ``pibb_tl/PointDMP-v0`` and
``pibb_tl/UR5eDMP-v0``, registered on import).

>>> import pibb_tl
>>> phi = pibb_tl.parse("G (x > 0) & F (y < 1)")
>>> task = pibb_tl.load_task("case1")
"""

import os as _os
import sys as _sys

# MuJoCo picks its OpenGL backend when it is first imported; headless nodes
# (clusters, CI) have no display, so EGL is the default here unless the user
# chose a backend. It has to happen before anything below imports mujoco.
if _sys.platform.startswith("linux"):
    _os.environ.setdefault("MUJOCO_GL", "egl")

from pibb_tl import regions  # noqa: E402
from pibb_tl.errors import PibbTlError  # noqa: E402
from pibb_tl.dmp import DMP, DMPRollout, ImmobileDimensionWarning  # noqa: E402
from pibb_tl.logic.robustness import DEFAULT_K1, DEFAULT_K2
from pibb_tl.logic import Formula
from pibb_tl.logic.parser import FormulaSyntaxError, parse  # noqa: E402
from pibb_tl.optim import PIBB, PIBBConfig, PIBBResult, boundcovar  # noqa: E402
from pibb_tl.regions import Box, Cylinder, Sphere  # noqa: E402
from pibb_tl.task import Task, TaskFileError, builtin_tasks, load_task  # noqa: E402
from pibb_tl.training import TrainResult, train  # noqa: E402

from pibb_tl import envs  # noqa: E402,F401  (registers the Gymnasium environments)

__version__ = "0.1.0"

__all__ = [
    "PibbTlError",
    "parse", "Formula", "FormulaSyntaxError", "DEFAULT_K1", "DEFAULT_K2",
    "regions", "Sphere", "Box", "Cylinder",
    "DMP", "DMPRollout", "ImmobileDimensionWarning",
    "PIBB", "PIBBConfig", "PIBBResult", "boundcovar",
    "Task", "TaskFileError", "load_task", "builtin_tasks",
    "train", "TrainResult",
]
