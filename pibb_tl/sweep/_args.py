"""The arguments of a sweep: ``--set KEY=V1,V2``, ``--weights NAME=W1,W2``, and reweighting a formula."""

from __future__ import annotations

import math
import tomllib
from typing import Any

from pibb_tl.errors import PibbTlError
from pibb_tl.logic import MAX_WEIGHT, MIN_WEIGHT, Formula
from pibb_tl.logic.syntax import And, Or
from pibb_tl.task import Task

__all__ = ["SweepError", "parse_set", "parse_weights", "reweight", "set_key"]

#: Keys that a sweep sets in its own way, never through ``--set``.
_RESERVED_SET_KEYS = {"pibb.seed": "use --seeds", "name": "a combination keeps its task's name"}


class SweepError(PibbTlError):
    """A sweep's arguments are malformed (a ``--set`` key, a weight, an address)."""


def _split_top_level(text: str) -> list[str]:
    """``"1,[2,3],'a,b'"`` -> ``["1", "[2,3]", "'a,b'"]``: commas inside brackets or quotes stay."""
    parts, depth, quote, current = [], 0, "", []
    for ch in text:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append("".join(current))
            current = []
            continue
        current.append(ch)
    parts.append("".join(current))
    return [p.strip() for p in parts]


def _toml_value(text: str) -> Any:
    # A value is read as TOML (numbers, booleans, strings, arrays); a bare word
    # that is not TOML (`satisfy`, `g-y0`) is the string it spells.
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_set(text: str) -> tuple[str, list[tuple[str, Any]]]:
    """``"pibb.lambda_init=0.01,0.05"`` -> ``("pibb.lambda_init", [("0.01", 0.01), ("0.05", 0.05)])``.

    Values are TOML (``0.1``, ``true``, ``[0.5, 0.5]``, ``"text"``) or a bare
    word; a comma outside brackets and quotes separates values. Each value
    keeps its text (for folder names).

    Raises
    ------
    SweepError
        Without ``=``, with an empty key or an empty value.
    """
    key, sep, values = text.partition("=")
    key = key.strip()
    if not sep or not key or not values.strip():
        raise SweepError(f"--set {text!r}: expected KEY=VALUE[,VALUE...], e.g. pibb.lambda_init=0.01,0.05")
    if key in _RESERVED_SET_KEYS:
        raise SweepError(f"--set {key}: not settable in a sweep ({_RESERVED_SET_KEYS[key]})")
    raw = _split_top_level(values)
    if any(not r for r in raw):
        raise SweepError(f"--set {text!r}: empty value")
    return key, [(r, _toml_value(r)) for r in raw]


def parse_weights(text: str) -> tuple[str, list[tuple[str, float]]]:
    """``"A=1,2,3"`` -> ``("A", [("1", 1.0), ("2", 2.0), ("3", 3.0)])``.

    Raises
    ------
    SweepError
        Without ``=``, for a name that cannot be a region, or for a weight
        outside ``[MIN_WEIGHT, MAX_WEIGHT]`` (the bounds of a formula's ``@w``).
    """
    name, sep, values = text.partition("=")
    name = name.strip()
    if not sep or not name.isidentifier() or not values.strip():
        raise SweepError(f"--weights {text!r}: expected NAME=W1[,W2...], e.g. A=1,2,3")
    out = []
    for raw in (v.strip() for v in values.split(",")):
        try:
            w = float(raw)
        except ValueError:
            w = float("nan")
        if not math.isfinite(w) or not MIN_WEIGHT <= w <= MAX_WEIGHT:
            raise SweepError(f"--weights {name}: weight must be a positive number between {MIN_WEIGHT:g} and "
                             f"{MAX_WEIGHT:g} (as in a formula), got {raw!r}")
        out.append((raw, w))
    return name, out


def reweight(formula: Formula, name: str, weight: float) -> tuple[Formula, int]:
    """Give the operand that names ``name`` the weight ``weight`` in every weighted ``&``/``|``.

    In ``(F A @2 | F B @1) & F G``, ``reweight(f, "A", 3)`` gives
    ``(F A @3 | F B @1) & F G``. Unweighted operators have no weight to
    change and are left alone; weighted ones nested in a reweighted operand
    are reweighted too.

    Returns
    -------
    (Formula, int)
        The new formula and how many weights were changed.

    Raises
    ------
    SweepError
        When one weighted operator has several operands that name ``name``
        (which one's weight is meant is ambiguous).
    """
    changed = 0

    def visit(node: Formula) -> Formula | None:
        nonlocal changed
        if not isinstance(node, (And, Or)) or node.weights is None:
            return None  # not a weighted operator: look inside it
        hits = [i for i, a in enumerate(node.args) if name in a.names]
        if len(hits) > 1:
            raise SweepError(f"--weights {name}: several operands of '{node}' name {name}; which weight is meant "
                             "is ambiguous")
        if not hits:
            return node  # nothing below names it
        weights = list(node.weights)
        weights[hits[0]] = weight
        changed += 1
        return type(node)(tuple(a.replace(visit) for a in node.args), tuple(weights))

    return formula.replace(visit), changed


def set_key(data: dict[str, Any], key: str, value: Any, task: Task) -> None:
    """Set the task-file key ``key`` (dotted: ``pibb.lambda_init``) of the task table ``data`` to ``value``."""
    *sections, last = key.split(".")
    if sections and sections[0] in ("regions", "obstacles") and len(sections) > 1:
        # A --set changes a task; it does not add regions (that is a new task file).
        if sections[1] not in data.get(sections[0], {}):
            known = ", ".join(n for n in task.regions if (n in task.obstacles) == (sections[0] == "obstacles"))
            raise SweepError(f"--set {key}: task {task.name} has no {sections[0][:-1]} {sections[1]!r} "
                             f"(its {sections[0]}: {known or 'none'})")
    table = data
    for i, part in enumerate(sections):
        inner = table.setdefault(part, {})
        if not isinstance(inner, dict):
            raise SweepError(f"--set {key}: '{'.'.join(sections[: i + 1])}' is not a table of the task file")
        table = inner
    table[last] = value
