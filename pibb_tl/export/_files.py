"""The files of an export: ``trajectory.csv`` and ``trajectory.json``, written and read back.

Part of :mod:`pibb_tl.export`; every public name here is importable from
there. ``docs/export.md`` describes the columns and keys.
"""

from __future__ import annotations

import hashlib
import io
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from pibb_tl.export._motion import JOINT_NAMES, ExportedTrajectory
from pibb_tl.files import atomic_path, refuse_link
from pibb_tl.errors import PibbTlError

__all__ = ["CSV_NAME", "JSON_NAME", "MAX_CSV_BYTES", "GRIPPER_COLUMN", "DERIVATIVES", "write_export",
           "read_export_csv"]

#: The files written into the output folder.
CSV_NAME = "trajectory.csv"
JSON_NAME = "trajectory.json"
#: How the velocities and accelerations were obtained (written into the JSON).
DERIVATIVES = ("second-order finite differences of the executed joint positions at the control rate: velocities "
               "numpy.gradient (central inside, one-sided at the ends), accelerations the 3-point central "
               "difference inside and the 4-point one-sided difference at the ends")
#: Largest trajectory.csv :func:`read_export_csv` reads (an export of the longest task, 20000 samples
#: plus 10 s of settling at 1 kHz, is about 12 MiB).
MAX_CSV_BYTES = 64 << 20
#: The last CSV column of a motion with a gripper: its command (no unit: 0 open .. 255 closed).
GRIPPER_COLUMN = "gripper_cmd"


def _columns(gripper: bool = False) -> list[str]:
    """The CSV header, units in the names."""
    cols = ["t_s"]
    for prefix, unit in (("q", "rad"), ("qd", "rad_per_s"), ("qdd", "rad_per_s2")):
        cols += [f"{prefix}_{j}_{unit}" for j in JOINT_NAMES]
    cols += ["ee_x_m", "ee_y_m", "ee_z_m", "ee_qw", "ee_qx", "ee_qy", "ee_qz", "ee_rx_rad", "ee_ry_rad", "ee_rz_rad"]
    return cols + ([GRIPPER_COLUMN] if gripper else [])


def _matrix(traj: ExportedTrajectory) -> np.ndarray:
    """The CSV rows, in the order of :func:`_columns`."""
    cols = [traj.times, traj.positions, traj.velocities, traj.accelerations, traj.ee_positions, traj.ee_quaternions,
            traj.ee_rotvecs]
    return np.column_stack(cols + ([traj.gripper] if traj.gripper is not None else []))


def _document(traj: ExportedTrajectory, meta: dict[str, Any]) -> dict[str, Any]:
    """The JSON of an export: ``meta``, the arrays by name, their units, frames and derivatives."""
    doc = {
        **meta,
        "joint_names": list(JOINT_NAMES),
        "control_dt_s": traj.dt,
        "samples": int(traj.times.size),
        "units": {"t": "s", "q": "rad", "qd": "rad/s", "qdd": "rad/s^2", "ee_position": "m",
                  "ee_quaternion": "unit quaternion (w, x, y, z)", "ee_rotvec": "rad (rotation vector: axis * angle)"},
        "frames": {"ee_pose": "robot base frame (UR's DH base frame = the simulator's world frame) of the flange "
                   "(attachment_site = DH frame 6 = tool0, zero TCP offset)"},
        "derivatives": DERIVATIVES,
        "t": traj.times.tolist(),
        "q": traj.positions.tolist(),
        "qd": traj.velocities.tolist(),
        "qdd": traj.accelerations.tolist(),
        "ee_position": traj.ee_positions.tolist(),
        "ee_quaternion": traj.ee_quaternions.tolist(),
        "ee_rotvec": traj.ee_rotvecs.tolist(),
    }
    if traj.torques is not None:
        doc["units"]["tau"] = "N m (estimated by inverse dynamics of the simulated arm, no payload)"
        doc["tau"] = traj.torques.tolist()
    if traj.gripper is not None:
        doc["units"]["gripper_cmd"] = ("Robotiq 2F-85 position request, 0 open .. 255 closed (the range of the "
                                       "simulated gripper's actuator)")
        doc["gripper_cmd"] = traj.gripper.tolist()
    return doc


def _csv_bytes(traj: ExportedTrajectory) -> bytes:
    buffer = io.StringIO()
    np.savetxt(buffer, _matrix(traj), delimiter=",", header=",".join(_columns(traj.gripper is not None)),
               comments="", fmt="%.12g")
    return buffer.getvalue().encode("utf-8")


def write_export(traj: ExportedTrajectory, out_dir: str | Path, meta: dict[str, Any],
                 read_back: Callable[[ExportedTrajectory], dict[str, Any]] | None = None) -> dict[str, Path]:
    """Write ``DIR/trajectory.csv`` and ``DIR/trajectory.json``: the same numbers, units in the headers.

    The CSV has one header line of column names that carry their unit
    (``t_s``, ``q_elbow_joint_rad``, ``qd_elbow_joint_rad_per_s``, ...) and
    one row per control step, 12 significant digits. The JSON holds the same
    arrays (by name), the units, the joint order, the frames, how the
    derivatives were obtained, ``meta`` and ``csv_sha256``, the SHA-256 of
    the CSV it goes with.

    **Both or neither.** Both files are composed in memory and written to
    temporaries in ``DIR`` (flushed, ``fsync``-ed) before either replaces
    its old version, the CSV first and the JSON, the record of the pair,
    last, each with ``os.replace`` and through no link
    (:func:`pibb_tl.files.atomic_path`). A failure before the replacements
    (a full disk, an error, a refusal) leaves a previous export as it was,
    both files; only a kill between the two renames can pair a new CSV with
    the old JSON, and then the JSON's ``csv_sha256`` does not match
    (:func:`read_export_csv` refuses such a pair).

    Parameters
    ----------
    traj : ExportedTrajectory
        The motion.
    out_dir : str or pathlib.Path
        The folder, created if missing.
    meta : dict
        Extra JSON entries (task, theta file, the limit check).
    read_back : callable, optional
        Called with the motion as the CSV holds it (parsed back from its 12
        digits); its entries are added to the JSON (the export's replay).

    Returns
    -------
    dict
        ``{"csv": path, "json": path}``.
    """
    out = refuse_link(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv_path, json_path = out / CSV_NAME, out / JSON_NAME
    refuse_link(csv_path)
    refuse_link(json_path)
    csv_bytes = _csv_bytes(traj)
    doc = _document(traj, meta)
    if read_back is not None:
        doc.update(read_back(_parse_csv(csv_bytes.decode("utf-8"), csv_path)))
    doc["csv_sha256"] = hashlib.sha256(csv_bytes).hexdigest()
    json_bytes = (json.dumps(doc, indent=1) + "\n").encode("utf-8")
    # Leaving the block replaces the inner path first: the CSV, then the JSON.
    with atomic_path(json_path) as json_tmp, atomic_path(csv_path) as csv_tmp:
        _fill(csv_tmp, csv_bytes, csv_path)
        _fill(json_tmp, json_bytes, json_path)
    return {"csv": csv_path, "json": json_path}


def _fill(tmp: Path, data: bytes, target: Path) -> None:
    """Write ``data`` into the temporary ``tmp`` of ``target``; a failure (a full disk) names ``target``."""
    try:
        tmp.write_bytes(data)
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror or str(exc), str(target)) from None


def _parse_csv(text: str, source: Path) -> ExportedTrajectory:
    """The motion of an exported CSV's text (``source`` names it in messages)."""
    first, _, _ = text.partition("\n")
    header = first.strip().split(",")
    if header not in (_columns(), _columns(True)):
        raise PibbTlError(f"{source}: line 1: not an exported trajectory (expected the columns "
                          f"{', '.join(_columns())}[, {GRIPPER_COLUMN}])")
    try:
        M = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1, ndmin=2)
    except ValueError as exc:
        raise PibbTlError(f"{source}: {exc}") from None
    if M.shape[1] != len(header) or M.shape[0] < 3 or not np.isfinite(M).all():
        raise PibbTlError(f"{source}: expected at least 3 finite rows of {len(header)} values, got shape {M.shape}")
    return ExportedTrajectory(M[:, 0], M[:, 1:7], M[:, 7:13], M[:, 13:19], M[:, 19:22], M[:, 22:26], M[:, 26:29],
                              gripper=M[:, 29] if M.shape[1] > 29 else None)


def read_export_csv(path: str | Path) -> ExportedTrajectory:
    """Read a ``trajectory.csv`` written by :func:`write_export`.

    Parameters
    ----------
    path : str or pathlib.Path
        The CSV file.

    Returns
    -------
    ExportedTrajectory
        Its motion, without torques (the CSV has none).

    Raises
    ------
    PibbTlError
        A file that is missing, larger than :data:`MAX_CSV_BYTES`, does not
        have the exported columns, or does not match the ``trajectory.json``
        beside it (its ``csv_sha256``: an export interrupted between its two
        files).
    """
    p = Path(path)
    if not p.is_file():
        raise PibbTlError(f"{p}: no such file")
    with p.open("rb") as fh:
        raw = fh.read(MAX_CSV_BYTES + 1)
    if len(raw) > MAX_CSV_BYTES:
        raise PibbTlError(f"{p}: larger than {MAX_CSV_BYTES >> 20} MiB, not an exported trajectory")
    record = p.with_name(JSON_NAME)
    if p.name == CSV_NAME and record.is_file() and not record.is_symlink():
        try:
            expected = json.loads(record.read_text(encoding="utf-8")).get("csv_sha256")
        except (OSError, ValueError, AttributeError):
            expected = None
        if expected is not None and expected != hashlib.sha256(raw).hexdigest():
            raise PibbTlError(f"{p}: does not match {record} (its csv_sha256): the export was interrupted "
                              "between its two files; export again")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise PibbTlError(f"{p}: not UTF-8 text, not an exported trajectory") from None
    return _parse_csv(text, p)
