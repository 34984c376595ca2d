"""Training a task: :func:`train` over restarts, routes and fidelities (``_train``), the settings of a
run (``_settings``), rollouts and costs (``_rollouts``), results on disk (``_results``) and the
figures every run reports (``_figures``).
"""

from __future__ import annotations

from ._figures import RunFigures
from ._results import (
    MAX_NAME, RUNS_ROOT, RestartSummary, RunMismatchError, TrainResult, check_out_dir, claim_checkpoints,
    default_out_dir, json_safe, run_identity, save_result, start_afresh, write_json,
)
from ._rollouts import (
    CostFunction, Episodes, Evaluator, FIDELITIES, evaluate, first_satisfied_update, make_cost_function,
    regions_visited,
)
from ._settings import (
    DEFAULT_EXTRA_RESTARTS, DEFAULT_MAX_UPDATES, DEFAULT_PATIENCE, DEFAULT_RESTARTS, METHODS, PAPER_COST,
    PAPER_LAMBDA, TrainSettings, method_task, paper_task, settings_for,
)
from ._train import plateau_rule, resolve, route_of_restart, select_restart, train

__all__ = [
    "CostFunction",
    "DEFAULT_EXTRA_RESTARTS",
    "DEFAULT_MAX_UPDATES",
    "DEFAULT_PATIENCE",
    "DEFAULT_RESTARTS",
    "Episodes",
    "Evaluator",
    "FIDELITIES",
    "MAX_NAME",
    "METHODS",
    "PAPER_COST",
    "PAPER_LAMBDA",
    "RUNS_ROOT",
    "RestartSummary",
    "RunFigures",
    "RunMismatchError",
    "TrainResult",
    "TrainSettings",
    "check_out_dir",
    "claim_checkpoints",
    "default_out_dir",
    "evaluate",
    "first_satisfied_update",
    "json_safe",
    "make_cost_function",
    "method_task",
    "paper_task",
    "plateau_rule",
    "regions_visited",
    "resolve",
    "route_of_restart",
    "run_identity",
    "save_result",
    "select_restart",
    "settings_for",
    "start_afresh",
    "train",
    "write_json",
]
