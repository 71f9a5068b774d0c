"""Reading a recording of wrist angles (CSV, or an OpenSim .mot/.sto): what the file
says, checked cell by cell.

``read_recording`` turns a file into a ``RecordedSeries``: one time (seconds since the
first row, exact), RUD, FE and optional d2 per data row, with the file line of every
row and the label of every column, so that the conditioning that follows
(misalign.trajectory.conditioning) can still name the row and column of anything it
rejects. Reading covers the CSV layout (comment lines, byte order mark, any line
endings; OpenSim's header, misalign.trajectory.opensim), the column mapping
(``parse_column_mapping``, with a sign or scale per column), the time formats (seconds,
ISO 8601 date-times, 24- and 12-hour clock times with midnight rollover), degree or
radian angle columns, and fingertip poses turned into angles by the wrist model's
inverse kinematics. Every complaint is a one-line TrajectoryError naming file, row
and column. A large plain CSV is read by the columnar reader (misalign.trajectory.
columnar) first; anything it cannot take, it leaves to the careful reader here, which
finds the row and column to name.
"""

from __future__ import annotations

import csv
import decimal
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from misalign.trajectory.opensim import OPENSIM_SUFFIXES, opensim_default_mapping, read_opensim_rows
from misalign.trajectory.poses import ROTATION_ORTHONORMALITY_TOLERANCE, rotation_defects
from misalign.trajectory.samples import TrajectoryError
from misalign.trajectory.times import (
    _FORMAT_DESCRIPTIONS,
    _HALF_DAY_S,
    _SECONDS_PER_DAY,
    _detect_time_format,
    _parse_time,
)
from misalign.trajectory.units import _DECIMAL_CONTEXT, _radians_from_degrees_decimal
from misalign.util._files import not_a_regular_file
from misalign.wrist import _chain as wrist

__all__ = ["RecordedSeries", "read_recording", "parse_column_mapping", "CANONICAL_COLUMNS",
           "ROTATION_ORTHONORMALITY_TOLERANCE", "rotation_defects"]

_TIME_COLUMN = "time_s"
_ANGLE_COLUMNS = ("rud_deg", "rud_rad", "fe_deg", "fe_rad")
_D2_COLUMN = "d2_mm"
_POSE_COLUMNS = ("x_mm", "y_mm", "z_mm") + tuple(
    f"r{row}{column}" for row in (1, 2, 3) for column in (1, 2, 3))
CANONICAL_COLUMNS = (_TIME_COLUMN,) + _ANGLE_COLUMNS + (_D2_COLUMN,) + _POSE_COLUMNS


# --------------------------------------------------------------------------- columns

def parse_column_mapping(text: str) -> dict[str, str]:
    """Parse ``"time_s=Timestamp,fe_deg=Flexion"`` into {canonical name: file header}."""
    mapping: dict[str, str] = {}
    for pair in str(text).split(","):
        if not pair.strip():
            continue
        canonical, separator, header = pair.partition("=")
        canonical, header = canonical.strip(), header.strip()
        if not separator or not canonical or not header:
            raise TrajectoryError(f"column mapping: malformed pair {pair.strip()!r} "
                                  f"(expected canonical=header)")
        _add_mapping_pair(mapping, canonical, header)
    return mapping


def _add_mapping_pair(mapping: dict[str, str], canonical: str, header: str):
    if canonical not in CANONICAL_COLUMNS:
        raise TrajectoryError(f"column mapping: unknown canonical name {canonical!r} "
                              f"(known: {', '.join(CANONICAL_COLUMNS)})")
    if canonical in mapping:
        raise TrajectoryError(f"column mapping: {canonical!r} is mapped twice")
    if header in mapping.values():
        raise TrajectoryError(f"column mapping: header {header!r} is mapped twice")
    mapping[canonical] = header


def _validated_mapping(columns) -> dict[str, str]:
    if columns is None:
        return {}
    if isinstance(columns, str):
        return parse_column_mapping(columns)
    mapping: dict[str, str] = {}
    for canonical, header in dict(columns).items():
        _add_mapping_pair(mapping, str(canonical).strip(), str(header).strip())
    return mapping


# A mapped column may carry a sign and a factor: "-Yaw", "0.5*Pitch", "-57.3*Roll".
_EXPRESSION_PATTERN = re.compile(
    r"(?P<sign>[+-])?\s*(?:(?P<factor>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)\s*\*\s*)?"
    r"(?P<header>\S.*)")


def _mapped_header(text, positions):
    """(file header, scale) of a mapping's right-hand side: the header itself, or
    ``[-][factor*]header``."""
    if text in positions:
        return text, 1.0
    match = _EXPRESSION_PATTERN.fullmatch(text)
    if match and match.group("header").strip() in positions and (
            match.group("sign") or match.group("factor")):
        scale = float(match.group("factor") or 1.0)
        if not (np.isfinite(scale) and scale != 0):
            return None, None
        return match.group("header").strip(), (-scale if match.group("sign") == "-" else scale)
    return None, None


def _resolve_columns(name, header_cells, mapping):
    """{canonical name: (index in row, label for messages, scale)} for the columns the
    file has."""
    positions: dict[str, list[int]] = {}
    for index, cell in enumerate(header_cells):
        positions.setdefault(cell, []).append(index)
    resolved: dict[str, tuple[int, str, float]] = {}
    sources = {canonical: _mapped_header(text, positions) for canonical, text in mapping.items()}
    missing_mapped = [mapping[canonical] for canonical, (header, _) in sources.items()
                      if header is None]
    if missing_mapped:
        raise TrajectoryError(f"{name}: mapped column(s) {', '.join(map(repr, missing_mapped))} "
                              f"not in the header (a mapping is header, -header or "
                              f"factor*header)")
    mapped_headers = {header for header, _ in sources.values()}
    for canonical in CANONICAL_COLUMNS:
        if canonical in mapping:
            header, scale = sources[canonical]
            label = f"{mapping[canonical]} ({canonical})"
        elif canonical in positions and canonical not in mapped_headers:
            header = label = canonical
            scale = 1.0
        else:
            continue
        if len(positions[header]) > 1:
            raise TrajectoryError(f"{name} row 1 column {header}: header appears "
                                  f"{len(positions[header])} times")
        if canonical == _TIME_COLUMN and scale != 1.0:
            raise TrajectoryError(f"{name}: column mapping time_s={mapping[canonical]}: time "
                                  "takes no sign or factor")
        resolved[canonical] = (positions[header][0], label, scale)
    return resolved


# ------------------------------------------------------------------------------ rows

@dataclass
class _Rows:
    line_numbers: list[int]
    cells: list[list[str]]


def _read_rows(path: Path, name: str):
    """(header cells, rows, OpenSim inDegrees: True/False/None, or "csv")."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as error:
        raise TrajectoryError(f"{name}: cannot read: {error}") from error
    # Split on line endings only (str.splitlines also splits on form feeds and the like,
    # which would shift the row numbers in messages away from an editor's).
    lines = re.split(r"\r\n|\r|\n", text)
    if path.suffix.lower() in OPENSIM_SUFFIXES:
        numbered = [(number, line) for number, line in enumerate(lines, start=1) if line.strip()]
        in_degrees, header_line, header, data = read_opensim_rows(numbered, name)
        rows = _Rows(line_numbers=[number for number, _ in data],
                     cells=[cells for _, cells in data])
        kind = in_degrees
    else:
        numbered_lines = [(number, line) for number, line in enumerate(lines, start=1)
                          if line.strip() and not line.lstrip().startswith("#")]
        if not numbered_lines:
            raise TrajectoryError(f"{name}: no header line (the file is empty or all comments)")
        try:
            parsed = list(csv.reader(line for _, line in numbered_lines))
        except csv.Error as error:
            raise TrajectoryError(f"{name}: not a CSV file: {error}") from error
        if len(parsed) != len(numbered_lines):  # a quoted cell spanning lines
            raise TrajectoryError(f"{name}: quoted cells spanning several lines are not "
                                  "supported")
        header_line, header = numbered_lines[0][0], [cell.strip() for cell in parsed[0]]
        rows = _Rows(line_numbers=[number for number, _ in numbered_lines[1:]],
                     cells=[[cell.strip() for cell in row] for row in parsed[1:]])
        kind = "csv"
    for line_number, row in zip(rows.line_numbers, rows.cells):
        if len(row) != len(header):
            raise TrajectoryError(f"{name} row {line_number}: {len(row)} cells, the header "
                                  f"(row {header_line}) has {len(header)}")
    return header, rows, kind


def _cell_error(name, line_number, label, problem):
    return TrajectoryError(f"{name} row {line_number} column {label}: {problem}")


def _numeric_column(name, rows: _Rows, index, label, scale=1.0, *,
                    degrees=False) -> np.ndarray:
    values = np.empty(len(rows.cells))
    for position, (line_number, row) in enumerate(zip(rows.line_numbers, rows.cells)):
        text = row[index]
        if not text:
            raise _cell_error(name, line_number, label, "empty cell")
        try:
            number = decimal.Decimal(text) if degrees else float(text)
        except (ValueError, decimal.InvalidOperation):
            raise _cell_error(name, line_number, label, f"not a number {text!r}") from None
        finite = number.is_finite() if degrees else np.isfinite(number)
        if not finite:
            raise _cell_error(name, line_number, label, f"not finite {text!r}")
        values[position] = _radians_from_degrees_decimal(number) if degrees else number
    # A mapped sign or factor applies to the value in its unit (radians for degrees:
    # the same product, and a sign flip stays exact).
    return values if scale == 1.0 else values * scale


def _relative_times(name, rows: _Rows, index, label, report_note) -> np.ndarray:
    """Seconds since the first row, exactly (decimal arithmetic, one rounding per row)."""
    first_line = rows.line_numbers[0]
    first_text = rows.cells[0][index]
    time_format = _detect_time_format(first_text)
    if time_format is None:
        if not first_text:
            raise _cell_error(name, first_line, label, "empty cell")
        raise _cell_error(name, first_line, label,
                          f"not a time {first_text!r} (expected seconds, ISO 8601 date-time, "
                          f"or a clock time like 14:05:09.120 or 2:05:09.120 PM)")
    absolute: list[decimal.Decimal] = []
    day_offset_s = 0
    rollovers = []
    for line_number, row in zip(rows.line_numbers, rows.cells):
        text = row[index]
        if not text:
            raise _cell_error(name, line_number, label, "empty cell")
        row_format = _detect_time_format(text)
        if row_format != time_format:
            found = "not a time" if row_format is None else f"a {_FORMAT_DESCRIPTIONS[row_format]}"
            raise _cell_error(name, line_number, label,
                              f"{text!r} is {found}, but the file's time format (from row "
                              f"{first_line}) is {_FORMAT_DESCRIPTIONS[time_format]}")
        try:
            seconds = _parse_time(text, time_format)
        except (ValueError, decimal.InvalidOperation) as error:
            raise _cell_error(name, line_number, label, f"invalid time {text!r}: {error}") from None
        if time_format.startswith("clock"):
            # Clock times carry no date. Policy: a step back of more than 12 h between
            # consecutive rows is the clock passing midnight (one day added); a smaller
            # step back is time running backwards (an error below).
            if absolute and seconds + day_offset_s < absolute[-1] - _HALF_DAY_S:
                day_offset_s += _SECONDS_PER_DAY
                rollovers.append(line_number)
            seconds += day_offset_s
        absolute.append(seconds)
    if rollovers:
        report_note(f"clock time passed midnight at row(s) {_list_rows(rollovers)}: "
                    f"24 h added (a step back of more than 12 h is taken as a day rollover)")
    start = absolute[0]
    return np.array([float(_DECIMAL_CONTEXT.subtract(seconds, start)) for seconds in absolute])


def _list_rows(line_numbers, limit=5):
    shown = ", ".join(str(number) for number in line_numbers[:limit])
    more = len(line_numbers) - limit
    return shown + (f" and {more} more" if more > 0 else "")


def _angles_from_poses(name, rows, resolved, a4_mm, sensor_origin_mm):
    if a4_mm is None:
        raise TrajectoryError(f"{name}: has fingertip pose columns; a4_mm (wrist centre to "
                              f"middle fingertip, mm) is required to invert the wrist model")
    a4_mm = float(a4_mm)
    if not (np.isfinite(a4_mm) and a4_mm > 0):
        raise TrajectoryError(f"{name}: a4_mm must be positive, got {a4_mm!r}")
    pose = {column: rows.numbers(*resolved[column]) for column in _POSE_COLUMNS}
    poses = np.zeros((rows.row_count, 4, 4))
    for axis, column in enumerate(("x_mm", "y_mm", "z_mm")):
        poses[:, axis, 3] = pose[column]
    for row in range(3):
        for column in range(3):
            poses[:, row, column] = pose[f"r{row + 1}{column + 1}"]
    poses[:, 3, 3] = 1.0
    rotations = poses[:, :3, :3]
    orthonormality_error, refused = rotation_defects(rotations)
    bad = np.flatnonzero(refused)
    if bad.size:
        raise _cell_error(name, rows.line_numbers[bad[0]], "r11..r33",
                          f"not a rotation (|R^T R - I| = {orthonormality_error[bad[0]]:.3g}, "
                          f"det = {np.linalg.det(rotations[bad[0]]):.3g})")
    frame_note = "the wrist frame {0}"
    if sensor_origin_mm is not None:
        origin = np.asarray(sensor_origin_mm, dtype=float)
        if origin.shape != (3,) or not np.all(np.isfinite(origin)):
            raise TrajectoryError(f"{name}: sensor_origin_mm must be 3 finite numbers, got "
                                  f"{sensor_origin_mm!r}")
        poses = wrist.sensor_poses_to_wrist(poses, origin)
        frame_note = f"the sensor frame {{L}} with origin {origin.tolist()} mm in {{0}}"
    d2_mm, rud_rad, fe_rad = wrist.inverse_kinematics(poses, a4_mm)
    note = (f"angles and d2 from middle-fingertip poses in {frame_note} by "
            f"misalign.wrist._chain.inverse_kinematics with a4 = {a4_mm:g} mm")
    return rud_rad, fe_rad, d2_mm, note


# ------------------------------------------------------------------------- recording

@dataclass
class RecordedSeries:
    """A recording as read, before conditioning: one entry per data row of the file.

    ``time_s`` is seconds since the first row (not yet checked for order, duplicates or
    gaps); ``line_numbers`` the file line of each row and the ``*_label``s the column
    names messages use (``d2_label`` is None without d2). ``pose_note`` says how the
    angles came from fingertip poses (None for an angle file); the loader reports it
    once the angles have passed the range checks.
    """

    name: str
    line_numbers: list[int]
    time_s: np.ndarray
    time_label: str
    rud_rad: np.ndarray
    rud_label: str
    fe_rad: np.ndarray
    fe_label: str
    d2_mm: np.ndarray | None
    d2_label: str | None
    pose_note: str | None


class CarefulColumns:
    """Cell-by-cell access to a recording's columns (every complaint names row and
    column); misalign.trajectory.columnar offers the same interface, fast."""

    def __init__(self, name, rows: _Rows):
        self.name, self.rows = name, rows
        self.line_numbers = rows.line_numbers
        self.row_count = len(rows.cells)

    def times(self, index, label, report_note):
        return _relative_times(self.name, self.rows, index, label, report_note)

    def numbers(self, index, label, scale=1.0, *, degrees=False):
        return _numeric_column(self.name, self.rows, index, label, scale, degrees=degrees)


# Below this size the careful reader is faster than importing pyarrow (the shipped 40 s
# trial, 180 kB: 21 ms against 118 ms); the two give the same numbers bit for bit.
COLUMNAR_MIN_BYTES = 1 << 20


def columnar_candidate(path) -> bool:
    """Whether the columnar reader is tried first: a CSV (not an OpenSim file) of at
    least ``COLUMNAR_MIN_BYTES``."""
    path = Path(path)
    if path.suffix.lower() in OPENSIM_SUFFIXES:
        return False
    try:
        return path.stat().st_size >= COLUMNAR_MIN_BYTES
    except OSError:
        return False  # the careful reader names the problem


def read_recording(path: Path, name: str, *, columns, a4_mm, sensor_origin_mm,
                   report_note) -> RecordedSeries:
    """Read and check every cell of the recording at ``path`` (``name`` in messages):
    a CSV, or an OpenSim .mot/.sto (``time``, ``flexion``, ``deviation`` taken as
    time_s, fe and rud unless ``columns`` maps them).

    ``columns`` is a column mapping (text or dict, see ``parse_column_mapping``);
    ``a4_mm`` and ``sensor_origin_mm`` are needed for fingertip-pose files only;
    ``report_note`` receives the one note reading itself can make (a clock time
    passing midnight).
    """
    mapping = _validated_mapping(columns)
    path = Path(path)
    try:
        kind = not_a_regular_file(path)
    except OSError as error:
        raise TrajectoryError(f"{name}: cannot read: {error.strerror or error}") from None
    if kind:
        raise TrajectoryError(f"{name}: is {kind}, not a recording file")
    if columnar_candidate(path):
        from misalign.trajectory.columnar import ColumnarUnavailable, columnar_columns
        try:
            found = columnar_columns(path, name)
            if found is not None:
                header, access = found
                return _recorded_series(name, header, access, mapping, a4_mm,
                                        sensor_origin_mm, report_note)
        except ColumnarUnavailable:
            pass  # the careful reader below finds and names whatever was unusual
    header, rows, kind = _read_rows(path, name)
    if kind != "csv":
        mapping = opensim_default_mapping(name, header, kind, mapping)
    return _recorded_series(name, header, CarefulColumns(name, rows), mapping, a4_mm,
                            sensor_origin_mm, report_note)


def _recorded_series(name, header, rows, mapping, a4_mm, sensor_origin_mm,
                     report_note) -> RecordedSeries:
    resolved = _resolve_columns(name, header, mapping)
    if not rows.row_count:
        raise TrajectoryError(f"{name}: no data rows (needs at least 2 samples)")
    if _TIME_COLUMN not in resolved:
        raise TrajectoryError(f"{name}: missing required column time_s "
                              f"(header: {', '.join(header)}; map the file's with --columns, "
                              f"e.g. time_s=Time,fe_deg=Pitch,rud_deg=-Yaw)")
    pose_columns_present = [column for column in _POSE_COLUMNS if column in resolved]
    angle_columns_present = [column for column in _ANGLE_COLUMNS if column in resolved]
    for angle in ("rud", "fe"):
        if f"{angle}_deg" in resolved and f"{angle}_rad" in resolved:
            raise TrajectoryError(f"{name}: has both {resolved[angle + '_deg'][1]} and "
                                  f"{resolved[angle + '_rad'][1]}; give one unit per angle")

    time_s = rows.times(*resolved[_TIME_COLUMN][:2], report_note)
    if pose_columns_present:
        missing = [column for column in _POSE_COLUMNS if column not in resolved]
        if missing:
            raise TrajectoryError(f"{name}: pose file is missing column(s) {', '.join(missing)}")
        if angle_columns_present or _D2_COLUMN in resolved:
            extra = angle_columns_present + ([_D2_COLUMN] if _D2_COLUMN in resolved else [])
            raise TrajectoryError(f"{name}: has both pose columns and {', '.join(extra)}; "
                                  f"angles and d2 come from the poses, remove one set")
        rud_rad, fe_rad, d2_mm, pose_note = _angles_from_poses(
            name, rows, resolved, a4_mm, sensor_origin_mm)
        rud_label, fe_label = "RUD (from pose)", "FE (from pose)"
        d2_label = "d2 (from pose x_mm)"
    else:
        pose_note = None
        found = {angle: next((f"{angle}_{unit}" for unit in ("deg", "rad")
                              if f"{angle}_{unit}" in resolved), None) for angle in ("rud", "fe")}
        missing = [f"{angle}_deg or {angle}_rad"
                   for angle, column in found.items() if column is None]
        if missing:
            raise TrajectoryError(f"{name}: missing required column(s) {'; '.join(missing)} "
                                  f"(header: {', '.join(header)}; map the file's with "
                                  f"--columns, e.g. fe_deg=Pitch,rud_deg=-Yaw)")
        rud_label, fe_label = resolved[found["rud"]][1], resolved[found["fe"]][1]
        rud_rad = rows.numbers(*resolved[found["rud"]], degrees=found["rud"].endswith("deg"))
        fe_rad = rows.numbers(*resolved[found["fe"]], degrees=found["fe"].endswith("deg"))
        d2_mm, d2_label = None, None
        if _D2_COLUMN in resolved:
            d2_label = resolved[_D2_COLUMN][1]
            d2_mm = rows.numbers(*resolved[_D2_COLUMN])

    return RecordedSeries(
        name=name, line_numbers=rows.line_numbers, time_s=time_s,
        time_label=resolved[_TIME_COLUMN][1], rud_rad=rud_rad, rud_label=rud_label,
        fe_rad=fe_rad, fe_label=fe_label, d2_mm=d2_mm,
        d2_label=d2_label, pose_note=pose_note)
