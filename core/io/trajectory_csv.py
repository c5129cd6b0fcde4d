"""Joint-angle trajectory CSV: ``time`` (seconds) then one column per joint (degrees).

This is what ``python -m core angles INPUT -o OUT.csv`` writes::

    time,r_shoulder_pitch,r_shoulder_roll,r_elbow
    0,12.5,3.25,40
    0.0333333333,12.75,,41.5

* Plain comma-separated text, UTF-8 (a byte-order mark is accepted), one
  header line. A file whose header has no comma but semicolons (or tabs) is
  read with that separator and a decimal comma accepted (``0,5``): what
  LibreOffice and Excel save as CSV in locales with a decimal comma, so an
  exported file edited in a spreadsheet reads back. Files are always written
  with commas. Lines starting with ``#`` *before* the header are comments;
  ``# key=value`` comments are kept in ``JointTrajectory.meta``. Blank lines
  are ignored.
* ``time`` must be the first column, finite and strictly increasing.
* An empty cell means "no valid angle here" (lost frame, angle the skeleton
  cannot give): it reads back as NaN with ``valid`` False.
* Joint names are non-empty, unique, made of letters, digits, spaces and ``_ . : -``.
  ``read_trajectory_csv(path, joints=...)`` also rejects names outside a
  known list (e.g. a robot profile's joints).
* Errors (wrong cell count, non-numeric text, ``nan``/``inf`` text, unknown or
  duplicate joint, missing or non-increasing time) raise
  :class:`~core.errors.InputFormatError` naming the file and line; nothing is
  returned half-read.

The ``repaired`` flags of a trajectory are not stored (the format is the
plain table other tools read).
"""

from __future__ import annotations

import csv
import io
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from core.errors import InputFormatError
from core.io.atomic import atomic_write_text
from core.io.input_limits import MAX_CSV_BYTES, decode_text, read_bytes_limited
from core.trajectory import JointTrajectory
from core.upg.limits import MAX_ABS_ANGLE_DEG as MAX_ANGLE_DEG

#: Column names: what trackers and BVH tools call joints ("LeftArm", "mixamorig:LeftArm", "Bip01 L UpperArm").
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_.:\- ]*$")


@dataclass
class CsvTable:
    """A parsed numeric CSV table (shared by the trajectory and skeleton formats).

    Attributes
    ----------
    comments : dict of str to str
        ``# key=value`` lines before the header.
    columns : list of str
        Header names after ``time``.
    times : ndarray, shape (n_rows,)
    values : ndarray, shape (n_rows, n_columns)
        NaN where a cell was empty.
    lines : ndarray of int, shape (n_rows,)
        1-based file line of each row, for error messages.
    header_line : int
    """

    comments: dict[str, str]
    columns: list[str]
    times: np.ndarray
    values: np.ndarray
    lines: np.ndarray
    header_line: int


def _parse_cell(cell: str, path: Path, line: int, column: str) -> float:
    cell = cell.strip()
    if not cell:
        return math.nan
    try:
        value = float(cell)
    except ValueError:
        raise InputFormatError(f"column {column!r}: non-numeric value {cell!r}", path, line) from None
    if not math.isfinite(value):
        # 'nan' or 'inf' written out is a producer bug, not a missing value (that is an empty cell).
        raise InputFormatError(f"column {column!r}: non-finite value {cell!r} (leave the cell empty for "
                               "'no value')", path, line)
    return value


def _parse_row(cells: list[str], names: list[str], path: Path, line: int) -> list[float]:
    # Fast path: numbers never contain an 'n' (that would be 'nan' or 'inf' text, which the
    # careful per-cell parse rejects with a message), and float() accepts surrounding spaces.
    if "n" not in "".join(cells).lower():
        try:
            return [float(c) if c and not c.isspace() else math.nan for c in cells]
        except ValueError:
            pass
    return [_parse_cell(c, path, line, name) for c, name in zip(cells, names)]


def _separator(text: str) -> str:
    """The cell separator: ``,`` unless the header line has none and has ``;`` or a tab (spreadsheet CSV)."""
    for raw in text.splitlines():
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if "," not in line:
            for sep in (";", "\t"):
                if sep in line:
                    return sep
        return ","
    return ","


def read_csv_table(path: str | Path, text: str | None = None, header_only: bool = False) -> CsvTable:
    """Parse a ``time,...`` CSV file into a :class:`CsvTable`.

    Parameters
    ----------
    path : str or Path
        The file (also used in messages).
    text : str, optional
        The file's content when already read.
    header_only : bool
        Stop after the header (comments and columns; no rows): what a file is, not its numbers.

    Raises
    ------
    InputFormatError
        Any malformed header, cell or time, naming file and line.
    """
    path = Path(path)
    if text is None:
        text = decode_text(read_bytes_limited(path, MAX_CSV_BYTES, "CSV file"), path, "CSV file")
    elif text.startswith("\ufeff"):
        text = text[1:]
    comments: dict[str, str] = {}
    header: list[str] | None = None
    header_line = 0
    times: list[float] = []
    rows: list[list[float]] = []
    lines: list[int] = []
    sep = _separator(text)
    reader = csv.reader(io.StringIO(text, newline=""), delimiter=sep)
    line = 0
    while True:
        try:
            cells = next(reader)
        except StopIteration:
            break
        except csv.Error as exc:
            raise InputFormatError(f"CSV syntax: {exc}", path, reader.line_num) from None
        line = reader.line_num
        if not cells or all(not c.strip() for c in cells):
            continue
        if header is None:
            first = cells[0].strip()
            if first.startswith("#"):
                body = sep.join(cells).lstrip("#").strip()
                if "=" in body:
                    key, _, value = body.partition("=")
                    comments[key.strip()] = value.strip()
                continue
            header = [c.strip() for c in cells]
            header_line = line
            _check_header(header, path, line)
            if header_only:
                break
            continue
        if len(cells) != len(header):
            raise InputFormatError(f"expected {len(header)} cells (as in the header), found {len(cells)}", path, line)
        if sep != ",":
            cells = [c.replace(",", ".") for c in cells]      # a spreadsheet's decimal comma
        t = _parse_cell(cells[0], path, line, "time")
        if math.isnan(t):
            raise InputFormatError("empty time cell", path, line)
        if times and not t > times[-1]:
            raise InputFormatError(f"time {t:g} does not increase (previous row: {times[-1]:g})", path, line)
        times.append(t)
        rows.append(_parse_row(cells[1:], header[1:], path, line))
        lines.append(line)
    if header is None:
        raise InputFormatError("no header line (expected 'time,...')", path, max(line, 1))
    if not rows and not header_only:
        raise InputFormatError("no data rows after the header", path, header_line)
    return CsvTable(comments=comments, columns=header[1:], times=np.asarray(times),
                    values=np.asarray(rows, dtype=np.float64).reshape(len(rows), len(header) - 1),
                    lines=np.asarray(lines), header_line=header_line)


def _check_header(header: list[str], path: Path, line: int) -> None:
    if header[0].lower() != "time":
        raise InputFormatError(f"first column must be 'time' (seconds), found {header[0]!r}", path, line)
    if len(header) < 2:
        raise InputFormatError("header has no data columns after 'time'", path, line)
    seen: set[str] = set()
    for name in header[1:]:
        if not _NAME.match(name):
            raise InputFormatError(f"bad column name {name!r} (letters, digits, spaces, '_', '.', ':', '-')",
                                   path, line)
        if name in seen:
            raise InputFormatError(f"duplicate column {name!r}", path, line)
        seen.add(name)


def format_number(value: float) -> str:
    """Compact text for a finite float (10 significant digits), '' for NaN."""
    if not math.isfinite(value):
        return ""
    text = f"{value:.10g}"
    return "0" if text == "-0" else text


def write_csv_text(header: Sequence[str], times: np.ndarray, values: np.ndarray,
                   comments: Iterable[str] = ()) -> str:
    """CSV text for ``time`` + columns; NaN values become empty cells.

    Parameters
    ----------
    header : sequence of str, length n_columns
    times : ndarray, shape (n_rows,)
    values : ndarray, shape (n_rows, n_columns)
    comments : iterable of str
        Lines written before the header, each prefixed with ``# ``.
    """
    out = [f"# {c}" for c in comments]
    out.append(",".join(["time", *header]))
    row_format = ",".join(["%.10g"] * (1 + len(header)))
    table = np.column_stack([np.asarray(times, dtype=np.float64), np.asarray(values, dtype=np.float64)])
    for row in table.tolist():
        line = row_format % tuple(row)
        if "n" in line:  # 'nan' or 'inf' somewhere: those cells are written empty
            line = ",".join(format_number(v) for v in row)
        out.append(line)
    return "\n".join(out) + "\n"


def is_joint_angle_csv(path: str | Path) -> bool:
    """Whether a file is a joint-angle CSV: a ``.csv`` whose columns are not ``<joint>_x/_y/_z`` position triples
    (those are skeleton CSVs, :mod:`core.io.skeleton_csv`).

    Only the header is read: a malformed header reads False; malformed rows are left to the reader that
    loads the file, which names their line.
    """
    path = Path(path)
    if path.suffix.lower() != ".csv" or not path.is_file():
        return False
    try:
        columns = read_csv_table(path, header_only=True).columns   # the rows are read by whoever loads it
    except InputFormatError:
        return False
    return bool(columns) and not any(c.endswith(("_x", "_y", "_z")) for c in columns)


def read_trajectory_csv(path: str | Path, joints: Sequence[str] | None = None) -> JointTrajectory:
    """Read a joint-angle trajectory CSV.

    Parameters
    ----------
    path : str or Path
    joints : sequence of str, optional
        Allowed joint names; a column outside them is an error.

    Returns
    -------
    JointTrajectory
        ``angles`` shape (n_rows, n_columns) in degrees; NaN and ``valid``
        False where a cell was empty. ``meta`` holds the ``# key=value`` comments.

    Raises
    ------
    InputFormatError
        Malformed file, or an angle of more than ten turns; the message names the file and line.
    """
    table = read_csv_table(path)
    if joints is not None:
        allowed = set(joints)
        for name in table.columns:
            if name not in allowed:
                raise InputFormatError(f"unknown joint {name!r}; expected some of: {', '.join(joints)}",
                                       path, table.header_line)
    with np.errstate(invalid="ignore"):
        wild = np.abs(table.values) > MAX_ANGLE_DEG
    if wild.any():
        # An angle of ten turns or more is a broken export, not a pose: learning it made a motion no
        # player would load (the same bound, core.upg.limits.MAX_ABS_ANGLE_DEG).
        r, c = (int(v[0]) for v in np.nonzero(wild))
        raise InputFormatError(f"column {table.columns[c]!r}: {table.values[r, c]:g} degrees is not a joint angle "
                               f"(at most {MAX_ANGLE_DEG:g} in magnitude)", path, int(table.lines[r]))
    return JointTrajectory(times=table.times, angles=table.values, joints=tuple(table.columns),
                           valid=np.isfinite(table.values), source=str(path),
                           meta={"format": "csv", **table.comments})


def write_trajectory_csv(trajectory: JointTrajectory, path: str | Path) -> None:
    """Write a trajectory as CSV (atomically); invalid angles become empty cells.

    Parameters
    ----------
    trajectory : JointTrajectory
        ``angles`` shape (n_frames, n_joints), degrees.
    path : str or Path
    """
    for name in trajectory.joints:
        if not _NAME.match(name) or name.lower() == "time":
            raise ValueError(f"joint name {name!r} cannot be a CSV column")
    values = np.where(trajectory.valid, trajectory.angles, np.nan)
    atomic_write_text(path, write_csv_text(trajectory.joints, trajectory.times, values))
