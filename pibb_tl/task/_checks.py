"""What the task loader checks beyond single values: the file, the sizes, the names, the robot.

:mod:`pibb_tl.task` validates each key with :mod:`pibb_tl.validate`; this
module holds the rest of "validation at the door" (docs/reliability.md, "Bad
task files"):

* the task file itself: readable, at most :data:`MAX_FILE_BYTES`, UTF-8 text
  without NUL bytes, TOML that ``tomllib`` can parse (nesting included);
* the documented size limits (:data:`MAX_STEPS`, :data:`MAX_BASIS`,
  :data:`MAX_SAMPLES`, :data:`MAX_REGIONS`) and the memory one PI^BB update
  needs (:func:`memory_estimate` against :data:`MAX_MEMORY`);
* region names that a formula can actually use (:func:`referenceable`);
* no time window in a task with objects (:func:`objects_problems`);
* time windows that hold a sample and look at the trace (:func:`window_problems`).

What a robot checks (the UR5e: the table, the reach, the layout of its
objects) is the robot registry's, :mod:`pibb_tl.envs.robots`.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path
from typing import Any

from pibb_tl.task._schema import DMP_DEFAULTS

__all__ = [
    "DEFAULT_SAMPLES",
    "ERR_WINDOW_WITH_OBJECTS",
    "MAX_BASIS",
    "MAX_DESCRIPTION",
    "MAX_FILE_BYTES",
    "MAX_LENGTH",
    "MAX_MEMORY",
    "MAX_NAME",
    "MAX_REGIONS",
    "MAX_REGION_NAME",
    "MAX_SAMPLES",
    "MAX_STEPS",
    "MAX_WEIGHT",
    "Unreadable",
    "memory_estimate",
    "objects_problems",
    "parse_toml",
    "read_text",
    "referenceable",
    "window_problems",
]

#: Largest task file read (bytes); a task file is a few hundred.
MAX_FILE_BYTES = 1 << 20
#: Longest task name (characters): it names the output folder and every message.
MAX_NAME = 100
#: Longest description (characters).
MAX_DESCRIPTION = 10_000
#: Longest region name (characters).
MAX_REGION_NAME = 64
#: Most regions and obstacles together (each is a MuJoCo geom and an observation entry).
MAX_REGIONS = 256
#: Largest absolute coordinate and largest size (m). The robustness clips every
#: predicate value to ``rho_max = 1e3`` m (docs/grammar.md), so a task larger
#: than that could not tell its points apart.
MAX_LENGTH = 1e3
#: Largest cost weight (``[cost] path_length``, ``goal``), forcing amplitude and
#: PI^BB variance: with the lengths bounded, every cost stays far from overflow.
MAX_WEIGHT = 1e6
#: Most samples per trajectory, ``round(duration / dt) + 1``.
MAX_STEPS = 20_000
#: Most DMP basis functions per dimension.
MAX_BASIS = 1_000
#: Most PI^BB samples per update.
MAX_SAMPLES = 10_000
#: Largest memory estimate of one PI^BB update (bytes), :func:`memory_estimate`.
MAX_MEMORY = 2 * 2**30
#: PI^BB's samples per update when ``[pibb] samples`` is not set (SPEC section 6).
DEFAULT_SAMPLES = 20
#: A time window in a task with bottles and a rack. The grasp and place
#: primitives stop the path's clock (the formula is evaluated on the DMP's
#: samples, pibb_tl.envs.grasp), so "within 3 s" would count the DMP's seconds,
#: not the executed motion's, and a satisfied result would not mean what it says.
ERR_WINDOW_WITH_OBJECTS = (
    "has a time window, which a task with [objects] cannot keep as written: during the grasp and place "
    "primitives the path's clock stops (1.3 s each), so the window would count the DMP's seconds, not the "
    "executed motion's; remove the window, or the [objects] table"
)

# The formula contexts a region name must read as that region in.
_CONTEXTS = ("{n}", "F {n}", "G !{n}", "{n} U {n}", "{n} & !{n}", "dist({n}) < 1")
# Forcing samples per output step of the DMP's response: the DMP's own default.
_SUBSTEPS = DMP_DEFAULTS["substeps"]
# (M, T, T) arrays alive at once in a smoothed windowed operator: the window,
# its exponentials and running sums (pibb_tl.logic._smooth). Measured: a peak of
# 5.0 M T^2 floats for F (A U B) at T = 250, 500 and 1000 (tracemalloc).
_WINDOW_COPIES = 6


class Unreadable(Exception):
    """A task file that cannot be read as TOML text; ``str()`` says why."""


def read_text(path: Path) -> str:
    """The text of a task file: readable, small, UTF-8, no NUL bytes.

    Raises
    ------
    Unreadable
        With a one-line reason.
    """
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise Unreadable(f"cannot read the task file: {exc.strerror or type(exc).__name__}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise Unreadable(f"is larger than {MAX_FILE_BYTES // 1024} KiB: not a task file")
    nul = raw.find(b"\0")
    if nul >= 0:
        # An executable, an image, random bytes: TOML text never holds NUL.
        raise Unreadable(f"is a binary file (NUL byte at offset {nul}), not a TOML task file")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise Unreadable(
            f"is not UTF-8 text (byte 0x{raw[exc.start]:02x} at line {line}); "
            "TOML files are UTF-8: re-save it as UTF-8"
        ) from None


def parse_toml(text: str) -> dict[str, Any]:
    """``tomllib.loads`` with one-line errors, nesting too deep for its parser included.

    Raises
    ------
    Unreadable
        Invalid TOML.
    """
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise Unreadable(f"not valid TOML: {exc}") from None
    except RecursionError:
        # tomllib parses nested arrays and inline tables recursively.
        raise Unreadable("not valid TOML here: arrays or inline tables nested too deeply") from None


@lru_cache(maxsize=1024)
def referenceable(name: str) -> bool:
    """Whether the formula grammar reads ``name`` as that region wherever a region may stand.

    The logic's own rule first (:func:`pibb_tl.logic.is_valid_name`: ASCII,
    not a reserved word such as ``true``, ``x``, ``dist``, ``not``), then the
    parser itself on :data:`_CONTEXTS`: ``U``, ``T``, ``R`` and ``D`` pass the
    rule but ``F U`` reads as the region ``F`` until..., so they cannot name a
    region; ``G`` can (``F G``).
    """
    from pibb_tl.logic import is_valid_name
    from pibb_tl.logic.parser import parse

    if not is_valid_name(name):
        return False
    for context in _CONTEXTS:
        try:
            formula = parse(context.format(n=name), names=(name,))
        except Exception:  # noqa: BLE001 - any refusal of the parser means "not usable"
            return False
        if formula.names != frozenset((name,)):
            return False
    return True


def _windows_below_temporal(formula: Any) -> bool:
    """Whether a windowed operator (U, T, R, D) sits under a temporal operator.

    Such an operator needs its whole signal: the smoothed closed form then
    holds an ``(M, T, T)`` window (SPEC section 4).
    """
    from pibb_tl import logic

    windowed = (logic.Until, logic.Release, logic.Then, logic.ThenDual)
    temporal = windowed + (logic.Eventually, logic.Always)
    stack = [(formula, False)]
    while stack:
        node, below = stack.pop()
        if below and isinstance(node, windowed):
            return True
        stack.extend((child, below or isinstance(node, temporal)) for child in node.children)
    return False


def _count_nodes(formula: Any) -> int:
    count, stack = 0, [formula]
    while stack:
        node = stack.pop()
        count += 1
        stack.extend(node.children)
    return count


def memory_estimate(
    n_steps: int, dimension: int, n_basis: int, samples: int, formula: Any | None = None
) -> tuple[int, str]:
    """Bytes one PI^BB update needs at its peak, and what they are made of.

    The terms, 8 bytes per float:

    * the DMP's response: positions, velocities and accelerations of every
      basis function (``3 P T D``, twice while they are built, ``P = D n_basis``)
      and the forcing samples (``2 T substeps (D + n_basis)``);
    * the samples' trajectories and one ``(M, T)`` signal per formula node
      (``M T (D + nodes)``);
    * with a windowed operator below a temporal one, the smoothed window
      ``(M, T, T)`` and its temporaries;
    * the covariance and its eigendecomposition (``4 P^2``).

    Parameters
    ----------
    n_steps, dimension, n_basis, samples : int
        ``T``, ``D``, basis functions per dimension, ``M``.
    formula : Formula, optional
        The task's formula (its size and nesting).

    Returns
    -------
    (int, str)
        The estimate in bytes and a short account of it for messages.
    """
    T, D, K, M = int(n_steps), int(dimension), int(n_basis), int(samples)
    P = D * K
    nodes = _count_nodes(formula) if formula is not None else 1
    dmp = 8 * (6 * P * T * D + 2 * T * _SUBSTEPS * (D + K))
    update = 8 * M * T * (D + nodes)
    window = 8 * _WINDOW_COPIES * M * T * T if formula is not None and _windows_below_temporal(formula) else 0
    covariance = 8 * 4 * P * P
    total = dmp + update + window + covariance
    account = f"{M} samples x {T} steps x {D} dimensions, {K} basis functions per dimension"
    if window:
        account += f", and a nested U/T/R/D window of {M} x {T} x {T}"
    return total, account


def window_problems(formula: Any, dt: float, n_steps: int) -> list[tuple[str, str]]:
    """The ``(key, message)`` problems of a formula's time windows with the task's samples.

    Refused, with the operator named:

    * a window that holds no sample at ``dt`` (``F[0.001,0.009]`` at
      ``dt = 0.01``): the robustness could not be computed;
    * a window that lies wholly past the trace even where its operator is
      first evaluated (``F[2,3] A`` in a 1 s task; nested windows add up,
      ``F[0.6,1] F[0.6,1] A`` too): it reads no sample, so its operator is the
      same constant for every path (``F``, ``U``, ``T`` false, ``G``, ``R``,
      ``D`` true) and training could only spend its budget.

    A window partly past the trace is cut at its end (docs/grammar.md).

    Parameters
    ----------
    formula : pibb_tl.logic.Formula
        The task's parsed formula.
    dt : float
        The sample period (s).
    n_steps : int
        Samples per trajectory, ``round(duration / dt) + 1``.

    Returns
    -------
    list of (str, str)
        Empty when there is no problem; else ``("formula", message)``.
    """
    from pibb_tl.errors import PibbTlError

    last = int(n_steps) - 1
    stack = [(formula, 0)]  # a node and the first sample it is evaluated at
    while stack:
        node, first = stack.pop()
        interval = getattr(node, "interval", None)
        if interval is None:
            stack.extend((child, first) for child in node.children)
            continue
        try:
            lo, _ = interval.steps(dt)
        except PibbTlError as exc:
            return [("formula", f"'{node}': {exc}")]
        if first + lo > last:
            return [("formula", (
                f"the window of '{node}' lies past the end of the trace: its first sample is at "
                f"{(first + lo) * dt:g} s at the earliest, the last sample at {last * dt:g} s (the duration), so it "
                "reads no sample and holds the same for every path; shorten the window or lengthen the duration"))]
        children = node.children
        # F/G: the operand from t + lo; U/R/T/D: the left operand from t, the right one from t + lo.
        stack.extend([(children[0], first + lo)] if len(children) == 1 else
                     [(children[0], first), (children[1], first + lo)])
    return []


def objects_problems(objects: Mapping[str, Any], formula: Any) -> list[tuple[str, str]]:
    """The ``(key, message)`` problems of a task's objects with its formula.

    A time window in a task with objects is one (:data:`ERR_WINDOW_WITH_OBJECTS`).
    The task loader asks; :meth:`~pibb_tl.task.Task.load_problems` asks again
    only for a task built without the loader.

    Parameters
    ----------
    objects : mapping
        The task's ``[objects]`` (empty: none).
    formula : pibb_tl.logic.Formula
        The task's parsed formula.

    Returns
    -------
    list of (str, str)
        Empty when there is no problem.
    """
    return [("formula", ERR_WINDOW_WITH_OBJECTS)] if objects and formula.timed else []
