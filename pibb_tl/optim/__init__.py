"""Black-box optimisation: PI^BB's settings and update (``_update``), its ask/tell state (``_pibb``),
the loop shared with CMA-ES (``_driver``), the checkpoint file (``_checkpoint``) and the paper's
baselines (``_baselines``: the conventional cost, CMA-ES).
"""

from __future__ import annotations

from ._baselines import SignedDistance, conventional_cost, optimize_cmaes
from ._checkpoint import CheckpointError, FORMAT, PIBBState, VERSION, check_resumable, read, write
from ._driver import (
    AskTell, CostFunction, CostFunctionError, PIBBHistory, PIBBResult, StopRules, drive, evaluate_costs,
    trailing_below,
)
from ._pibb import PIBB
from ._update import PIBBConfig, boundcovar, pibb_update, pibb_weights

__all__ = [
    "AskTell",
    "CheckpointError",
    "CostFunction",
    "CostFunctionError",
    "FORMAT",
    "PIBB",
    "PIBBConfig",
    "PIBBHistory",
    "PIBBResult",
    "PIBBState",
    "SignedDistance",
    "StopRules",
    "VERSION",
    "boundcovar",
    "check_resumable",
    "conventional_cost",
    "drive",
    "evaluate_costs",
    "optimize_cmaes",
    "pibb_update",
    "pibb_weights",
    "read",
    "trailing_below",
    "write",
]
