"""Demonstrations: read a demonstrated path and fit the task's DMP to it.

A demonstration is a CSV file with a header line naming the columns ``t, x, y``
(a 2-D task) or ``t, x, y, z`` (a 3-D task), one sample per line: the time in
seconds of the task's time and the position in metres, in the task's
coordinates. Lines starting with ``#`` and blank lines are skipped. The suite's
hand-drawn paths (``benchmarks/suite/*/NAME.path.csv``) have this format.

The DMP's positions are affine in ``theta`` (``Y = Y0 + theta R``,
:mod:`pibb_tl.dmp`), so the parameters that follow a demonstration best are a
linear least-squares solve (:meth:`pibb_tl.DMP.fit`). The demonstration is
resampled to the task's samples by linear interpolation; it may start after
``t = 0`` or end before the task's duration, and is held at its first and last
point outside its own time span. A demo that does not start at the task's start
or end at its goal is matched in the least-squares sense only: the DMP always
starts at ``start`` and is pulled to ``goal``.

A task uses a demonstration through ``[dmp] init = "demo.csv"`` (relative to
the task file) or ``pibb-tl train TASK --init demo.csv``; PI^BB then starts
from the fitted ``theta`` instead of 0 (docs/training.md, "Starting from a
demonstration").
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from pibb_tl.files import atomic_write
from pibb_tl.task._checks import MAX_LENGTH
from pibb_tl.validate import shorten
from pibb_tl.errors import PibbTlError



class DemoTask(Protocol):
    """What a demonstration reads of a :class:`~pibb_tl.task.Task` (a protocol: the Task's module imports this one)."""

    name: str
    dimension: int
    duration: float

    @property
    def dmp(self) -> Any: ...

    def replace(self, **changes: Any) -> Any: ...

__all__ = ["Demonstration", "DemoFileError", "read_demo", "check_demo_times", "fit_demo", "with_demo",
           "write_demo", "MAX_DEMO_SAMPLES", "MAX_DEMO_BYTES"]

#: Samples a demonstration may have: a minute at 10 kHz. Beyond that the file is
#: not a demonstration of one movement (and reading it would only cost memory).
MAX_DEMO_SAMPLES = 600_000
#: Largest demonstration file read (bytes): 600000 samples of t, x, y, z at 17 significant digits
#: (``write_demo``'s ``repr``) are about 53 MiB. Checked before the file is read.
MAX_DEMO_BYTES = 64 << 20
# Characters of a line or field echoed in a message.
_SHOWN = 80
#: Relative slack on the time span, for decimal times (3.0000000001 s).
_TIME_RTOL = 1e-9
_AXES = ("x", "y", "z")


class DemoFileError(PibbTlError):
    """A demonstration file is malformed; the message names the file and the line.

    Attributes
    ----------
    source : str
        The file.
    line : int or None
        The 1-based line at fault (None for a problem of the whole file).
    """

    def __init__(self, source: str, line: int | None, message: str) -> None:
        self.source = source
        self.line = line
        self.reason = message
        where = f"{source}: line {line}" if line is not None else source
        super().__init__(f"{where}: {message}")


@dataclasses.dataclass(frozen=True)
class Demonstration:
    """A demonstrated path as read from its file.

    Attributes
    ----------
    times : numpy.ndarray, shape (N,)
        Increasing sample times (s).
    positions : numpy.ndarray, shape (N, D)
        Positions (m), task coordinates.
    lines : numpy.ndarray, shape (N,)
        The file line of each sample (for messages).
    source : str
        The file.
    """

    times: np.ndarray
    positions: np.ndarray
    lines: np.ndarray
    source: str

    @property
    def dimension(self) -> int:
        return int(self.positions.shape[1])


def _header(dimension: int | None) -> str:
    dims = (2, 3) if dimension is None else (dimension,)
    return " or ".join(", ".join(("t",) + _AXES[:d]) for d in dims)


def _demo_text(p: Path, source: str) -> str:
    """The text of a demonstration file: at most :data:`MAX_DEMO_BYTES`, UTF-8 (see :func:`read_demo`)."""
    if not p.is_file():
        raise DemoFileError(source, None, "no such file")
    try:
        # At most MAX_DEMO_BYTES are read: a larger file is refused before it costs memory.
        with open(p, "rb") as fh:
            # The size first (0 for a /proc file: the bounded read decides then).
            raw = b"" if os.fstat(fh.fileno()).st_size > MAX_DEMO_BYTES else fh.read(MAX_DEMO_BYTES + 1)
            too_large = not raw and os.fstat(fh.fileno()).st_size > MAX_DEMO_BYTES or len(raw) > MAX_DEMO_BYTES
    except OSError as exc:
        raise DemoFileError(source, None, f"cannot be read ({exc.strerror or exc})") from None
    if too_large:
        raise DemoFileError(source, None, f"larger than {MAX_DEMO_BYTES >> 20} MiB, not a demonstration "
                            f"(at most {MAX_DEMO_SAMPLES} samples)")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise DemoFileError(source, None, f"not UTF-8 text ({exc.reason} at byte {exc.start})") from None

    return text


def read_demo(path: str | Path, dimension: int | None = None) -> Demonstration:
    """Read a demonstration CSV (``t, x, y[, z]`` with a header line).

    Parameters
    ----------
    path : str or Path
        The file.
    dimension : {2, 3}, optional
        The task's dimension; the header must then name exactly its columns.

    Returns
    -------
    Demonstration

    Raises
    ------
    DemoFileError
        A missing or unreadable file, one larger than :data:`MAX_DEMO_BYTES`
        (checked before it is read) or that is not CSV (a field over the csv
        module's limit), a missing or wrong header (echoed cut short), a row
        with the wrong number of values, a value that is not a finite number,
        a coordinate beyond the task files' bound on lengths
        (:data:`pibb_tl.task.MAX_LENGTH`), times that do not
        increase, fewer than 2 or more than :data:`MAX_DEMO_SAMPLES` samples.
        The message names the file and the line.
    """
    source = str(path)
    text = _demo_text(Path(path), source)
    lines_of_text = text.splitlines()
    rows = csv.reader(lines_of_text)
    columns: list[str] | None = None
    times: list[float] = []
    points: list[list[float]] = []
    lines: list[int] = []
    number = 0
    while True:
        try:
            row = next(rows)
        except StopIteration:
            break
        except csv.Error as exc:  # a field over the csv module's limit, a NUL byte, a quote left open
            raise DemoFileError(source, rows.line_num or None, f"not a CSV demonstration ({exc})") from None
        number = rows.line_num
        fields = [f.strip() for f in row]
        if not any(fields) or fields[0].startswith("#"):
            continue
        if columns is None:
            names = [f.lower() for f in fields]
            allowed = [("t",) + _AXES[:d] for d in ((2, 3) if dimension is None else (dimension,))]
            if tuple(names) not in allowed:
                # Echo the line cut short: it may be anything (a binary, /proc/self/environ).
                raise DemoFileError(source, number, f"the header must name the columns {_header(dimension)}"
                                    + (f" (the task is {dimension}-D)" if dimension else "")
                                    + f", got {shorten(', '.join(fields), _SHOWN)}")
            columns = names
            continue
        if len(fields) != len(columns):
            raise DemoFileError(source, number, f"{len(fields)} values, expected {len(columns)} "
                                f"({', '.join(columns)})")
        values = _row_values(source, number, columns, fields)
        if times and values[0] <= times[-1]:
            raise DemoFileError(source, number, f"t = {values[0]:g} s does not come after the previous "
                                f"sample's t = {times[-1]:g} s (times must increase)")
        if len(times) >= MAX_DEMO_SAMPLES:
            raise DemoFileError(source, number, f"more than {MAX_DEMO_SAMPLES} samples")
        times.append(values[0])
        points.append(values[1:])
        lines.append(number)
    if columns is None:
        raise DemoFileError(source, None, f"empty: expected a header line ({_header(dimension)}) and samples")
    if len(times) < 2:
        raise DemoFileError(source, None, f"needs at least 2 samples, got {len(times)}")
    return Demonstration(np.array(times), np.array(points, dtype=float), np.array(lines), source)


def _row_values(source: str, number: int, columns: list[str], fields: list[str]) -> list[float]:
    """The numbers of one sample row (line ``number``): finite, the coordinates within the lengths' bound."""
    values = []
    for name, field in zip(columns, fields):
        try:
            value = float(field)
        except ValueError:
            raise DemoFileError(source, number, f"column {name}: {shorten(field, _SHOWN)} is not a "
                                "number") from None
        if not math.isfinite(value):
            shown = field if len(field) <= _SHOWN else shorten(field, _SHOWN)
            raise DemoFileError(source, number, f"column {name}: {shown} is not a finite number")
        if name != "t" and abs(value) > MAX_LENGTH:
            # The task file's own bound on lengths (pibb_tl.task.MAX_LENGTH).
            raise DemoFileError(source, number, f"column {name}: {value:g} m is beyond the task files' bound "
                                f"on lengths ({MAX_LENGTH:g} m)")
        values.append(value)
    return values


def check_demo_times(demo: Demonstration, duration: float) -> None:
    """Require the demonstration's times to lie within ``[0, duration]`` seconds.

    Raises
    ------
    DemoFileError
        Naming the first sample outside, with its line.
    """
    slack = _TIME_RTOL * max(1.0, duration)
    if demo.times[0] < -slack:
        raise DemoFileError(demo.source, int(demo.lines[0]),
                            f"t = {demo.times[0]:g} s is before the task's start (t = 0)")
    late = np.flatnonzero(demo.times > duration + slack)
    if late.size:
        i = int(late[0])
        raise DemoFileError(demo.source, int(demo.lines[i]),
                            f"t = {demo.times[i]:g} s is after the task's duration ({duration:g} s)")


def fit_demo(task: DemoTask, demo: Demonstration | str | Path, *, ridge: float = 1e-8) -> np.ndarray:
    """The ``theta`` of ``task``'s DMP that follows ``demo`` best (least squares).

    Parameters
    ----------
    task : Task
        Its DMP (parameterization included) is the one fitted.
    demo : Demonstration or path
        A demonstration, or a file :func:`read_demo` reads.
    ridge : float, default 1e-8
        Relative Tikhonov weight of :meth:`pibb_tl.DMP.fit`.

    Returns
    -------
    numpy.ndarray, shape (task.n_params,)

    Raises
    ------
    DemoFileError
        A malformed file, the wrong number of coordinates, or times outside
        the task's ``[0, duration]``.
    """
    if not isinstance(demo, Demonstration):
        demo = read_demo(demo, task.dimension)
    if demo.dimension != task.dimension:
        raise DemoFileError(demo.source, None, f"has {demo.dimension} coordinates, the task "
                            f"{task.name} has {task.dimension}")
    check_demo_times(demo, task.duration)
    return task.dmp.fit(demo.positions, times=demo.times, ridge=ridge)


def with_demo(task: DemoTask, path: str | Path) -> Any:
    """``task`` starting from the demonstration in ``path`` (relative to the working directory).

    The same as ``[dmp] init = PATH`` in the task file; the file is checked now.

    Raises
    ------
    DemoFileError
        As :func:`fit_demo`.
    """
    demo = read_demo(path, task.dimension)
    check_demo_times(demo, task.duration)
    return task.replace(**{"dmp.init": str(Path(path).resolve())})


def write_demo(path: str | Path, times: np.ndarray, positions: np.ndarray) -> Path:
    """Write a demonstration CSV that :func:`read_demo` reads back exactly."""
    t = np.asarray(times, dtype=float)
    Y = np.asarray(positions, dtype=float)
    if Y.ndim != 2 or Y.shape[1] not in (2, 3) or t.shape != (Y.shape[0],):
        raise ValueError(f"need times (N,) and positions (N, 2 or 3), got {t.shape} and {Y.shape}")
    out = Path(path)
    header = ",".join(("t",) + _AXES[: Y.shape[1]])
    body = "\n".join(",".join(repr(float(v)) for v in (ti, *yi)) for ti, yi in zip(t, Y))
    text = (header + "\n" + body + "\n").encode("utf-8")
    atomic_write(out, lambda fh: fh.write(text))  # atomically, through no link
    return out
