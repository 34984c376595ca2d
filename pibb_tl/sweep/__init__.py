"""Sweeps of tasks x settings x weights x seeds (``pibb-tl sweep``): the plan and the run (``_sweep``),
the argument parsing (``_args``), Ray (``_ray``, optional extra ``[sweep]``), one run inside a
worker (``_worker``) and the report (``_report``).
"""

from __future__ import annotations

from ._args import SweepError, parse_set, parse_weights, reweight
from ._ray import RAY_MISSING, check_cpus_per_run, ray_map, remote_function, require_ray, run_threads, runtime_env_of
from ._report import summarise, write_report, write_tables
from ._sweep import Combination, RunRecord, completed, plan, run_sweep
from ._worker import Runner, train_and_save

__all__ = [
    "Combination",
    "RAY_MISSING",
    "RunRecord",
    "Runner",
    "SweepError",
    "check_cpus_per_run",
    "completed",
    "parse_set",
    "parse_weights",
    "plan",
    "ray_map",
    "remote_function",
    "require_ray",
    "reweight",
    "run_sweep",
    "run_threads",
    "runtime_env_of",
    "summarise",
    "train_and_save",
    "write_report",
    "write_tables",
]
