"""The small validators of the library, in one place.

Every constructor that takes a number, an integer, a choice or a vector from a
user checks it here, so that the same mistake gives the same message
everywhere (``"alpha_z must be a positive number at most 1e+04; got 1e+300"``)
and the rules (what counts as an integer, how close ``duration / dt`` must be
to a whole number) exist once.

Each validator returns the value in its canonical type and raises
:class:`InvalidValue`, a :class:`~pibb_tl.errors.PibbTlError` (hence a
``ValueError``) that keeps the parameter's ``name`` and the ``reason`` apart:
the task loader puts the reason behind the task file's key, a constructor
shows ``str(exc) == f"{name} {reason}"``.

Type rules: a *number* is an ``int``/``float`` or a numpy real scalar, never a
``bool`` or a string; an *integer* is an ``int`` or numpy integer, never a
float that happens to be whole (``2.0``) nor a ``bool``.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np

from pibb_tl.errors import PibbTlError

__all__ = [
    "InvalidValue",
    "STEP_RTOL",
    "choice",
    "integer",
    "number",
    "shorten",
    "steps",
    "vector",
]

#: Relative tolerance of "a whole number of steps" (``duration / dt``, a
#: control period over the physics step): decimal periods such as
#: ``0.3 / 0.1 = 2.9999999999999996`` pass, ``1.0 / 0.01000000005`` does not.
STEP_RTOL = 1e-9

# Longest rendering of a user's value inside a message: the message stays one
# short line even for a 5000-character name.
_SHOWN = 80


class InvalidValue(PibbTlError):
    """A value of the wrong type or outside its documented range.

    Attributes
    ----------
    name : str
        The parameter, e.g. ``"alpha_z"``.
    reason : str
        What is wrong, without the name: ``"must be a positive number; got -1"``.
    message : str, optional
        The whole message, where ``f"{name} {reason}"`` would not read well.
    """

    def __init__(self, name: str, reason: str, message: str | None = None) -> None:
        self.name = name
        self.reason = reason
        super().__init__(message or f"{name} {reason}")


def shorten(value: Any, limit: int = _SHOWN) -> str:
    """``repr(value)`` on one line, cut in the middle beyond ``limit`` characters."""
    text = repr(value)
    if len(text) <= limit:
        return text
    keep = (limit - 5) // 2
    return f"{text[:keep]} ... {text[-keep:]} ({len(text)} characters)"


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def _bounds(minimum: float | None, maximum: float | None) -> str:
    parts = []
    if minimum is not None:
        parts.append(f">= {minimum:g}")
    if maximum is not None:
        parts.append(f"at most {maximum:g}")
    return (" " + " and ".join(parts)) if parts else ""


def number(
    value: Any,
    name: str,
    *,
    positive: bool = False,
    minimum: float | None = None,
    maximum: float | None = None,
    finite: bool = True,
) -> float:
    """A finite real number (or, with ``finite=False``, any but NaN), as a float.

    Parameters
    ----------
    value : Any
        The user's value.
    name : str
        Its name in the message.
    positive : bool
        Require ``value > 0``.
    minimum, maximum : float, optional
        Inclusive bounds.
    finite : bool
        Refuse ``inf`` and ``-inf`` (default); NaN is always refused.

    Raises
    ------
    InvalidValue
        A non-number (bools and strings included), NaN, inf, or out of bounds.
    """
    if finite:
        kind = "a positive number" if positive else ("a number" if minimum is not None else "a finite number")
    else:
        kind = ("a positive number" if positive else "a number") + " (inf allowed, not NaN)"
    reason = f"must be {kind}{_bounds(minimum, maximum)}; got {shorten(value)}"
    if not _is_number(value):
        raise InvalidValue(name, reason)
    out = float(value)
    if (
        math.isnan(out)
        or (finite and math.isinf(out))
        or (positive and out <= 0.0)
        or (minimum is not None and out < minimum)
        or (maximum is not None and out > maximum)
    ):
        raise InvalidValue(name, reason)
    return out


def integer(value: Any, name: str, *, minimum: int | None = None, maximum: int | None = None) -> int:
    """An integer (``int`` or numpy integer; not a bool, not ``2.0``), as an int.

    Raises
    ------
    InvalidValue
        A non-integer or one out of the inclusive bounds.
    """
    if minimum == 1:
        kind = "a positive integer" + _bounds(None, maximum)
    elif minimum == 0:
        kind = "a non-negative integer" + _bounds(None, maximum)
    else:
        kind = "an integer" + _bounds(minimum, maximum)
    reason = f"must be {kind}; got {shorten(value)}"
    if not isinstance(value, (int, np.integer)) or isinstance(value, (bool, np.bool_)):
        raise InvalidValue(name, reason)
    out = int(value)
    if (minimum is not None and out < minimum) or (maximum is not None and out > maximum):
        raise InvalidValue(name, reason)
    return out


def choice(value: Any, name: str, choices: Sequence[str]) -> str:
    """One of ``choices`` (compared as given; a non-string never matches)."""
    if not isinstance(value, str) or value not in choices:
        raise InvalidValue(name, f"must be one of {', '.join(choices)}; got {shorten(value)}")
    return value


def vector(value: Any, name: str, *, length: int | None = None, bound: float | None = None) -> np.ndarray:
    """A flat list of finite numbers (``|x| <= bound`` each), as a float array.

    Parameters
    ----------
    value : Any
        A list, tuple or 1-D array of numbers.
    name : str
        Its name in the message.
    length : int, optional
        The required number of entries.
    bound : float, optional
        Largest accepted absolute value of an entry.

    Raises
    ------
    InvalidValue
        Not a flat sequence of numbers, NaN/inf, wrong length, or an entry
        beyond ``bound``.
    """
    what = f"a list of {length} numbers" if length is not None else "finite numbers in a flat list"
    if bound is not None:
        what += f" (each at most {bound:g} in absolute value)"
    reason = f"must be {what}; got {shorten(value)}"
    if isinstance(value, np.ndarray):
        items = value.tolist() if value.ndim == 1 else None
    elif isinstance(value, Sequence) and not isinstance(value, (str, bytes)):
        items = list(value)
    else:
        items = None
    if items is None or not items or (length is not None and len(items) != length):
        raise InvalidValue(name, reason)
    if not all(_is_number(v) and math.isfinite(v) and (bound is None or abs(v) <= bound) for v in items):
        raise InvalidValue(name, reason)
    return np.asarray(items, dtype=float)


def steps(total: float, step: float, *, total_name: str = "duration", step_name: str = "dt") -> int:
    """The whole number ``n`` of ``step`` in ``total``: the one rule for ``duration / dt``.

    ``total / step`` must lie within :data:`STEP_RTOL` (relative) of an
    integer ``n >= 1``. The same rule decides whether a control period is a
    multiple of the physics step.

    Raises
    ------
    InvalidValue
        Blaming ``step_name`` when the ratio is not whole (or below 1).
    """
    ratio = total / step
    n = round(ratio)
    if n < 1 or abs(ratio - n) > STEP_RTOL * ratio:
        raise InvalidValue(
            step_name,
            f"must divide {total_name} ({total!r}) into a whole number of steps "
            f"({total_name} must be an integer multiple of {step_name}, to a relative {STEP_RTOL:g}); "
            f"got {step!r} ({total_name} / {step_name} = {ratio!r})",
        )
    return int(n)
