"""Recorded wrist angles over time: the first stage of misalign's data flow.

A ``Trajectory`` holds uniformly sampled radio-ulnar deviation (RUD, beta3, ulnar
positive) and flexion-extension (FE, beta4, flexion positive) in radians, plus the
measured rotation-centre offset d2 in millimetres when the recording has one.
``load_trajectory`` reads a CSV recording (angle columns, or middle-fingertip poses that
go through the wrist model's inverse kinematics), checks every cell, merges duplicate
timestamps, bridges short gaps, resamples onto a uniform grid and optionally calibrates
and low-pass filters it; every change it makes is recorded in ``Trajectory.notes`` and
announced through ``report``. ``write_trajectory_csv`` writes the canonical CSV form so
that writing and loading again gives back the same numbers bit for bit.

The shipped ``studies/protocol_trial.csv`` is SYNTHETIC: misalign.protocol's imitation
of Yu & Xu's recording protocol, not a measurement. Regenerate it with::

    python -m misalign.trajectory --write-default studies/protocol_trial.csv
"""

from __future__ import annotations

import argparse
import csv
import datetime
import decimal
import importlib.resources
import io
import os
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np
import scipy.signal

from misalign import protocol, wrist

__all__ = [
    "Trajectory",
    "TrajectoryError",
    "load_trajectory",
    "parse_column_mapping",
    "write_trajectory_csv",
    "protocol_default_trajectory",
    "default_trajectory_path",
    "write_default_trajectory",
    "DEFAULT_SAMPLE_RATE_HZ",
    "DEFAULT_MAX_GAP_S",
    "RUD_ENVELOPE_DEG",
    "FE_ENVELOPE_DEG",
    "D2_ENVELOPE_MM",
]

# 100 Hz: the protocol generator's rate, and well above the few-hertz content of a
# voluntary wrist motion (Yu & Xu's FE cycles run at 0.25 Hz).
DEFAULT_SAMPLE_RATE_HZ = 100.0
# A quarter second is a visible fraction of a 4 s FE cycle; interpolating across more
# than that would invent motion rather than bridge a dropped packet.
DEFAULT_MAX_GAP_S = 0.25
# Gaps up to this many sample periods are ordinary jitter; longer ones are reported.
BRIDGED_GAP_PERIODS = 1.5
# Two timestamps closer to the uniform grid than this fraction of a period count as on
# it (the float error of decimal timestamps is ~1e-15 s; real jitter is >= microseconds).
REGULAR_GRID_TOLERANCE_PERIODS = 1e-6

# A recording may overshoot the normal range of motion; 15 deg beyond it is a unit or
# sign mistake (degrees in a _rad column, a flipped axis), not a wrist.
ENVELOPE_WIDENING_DEG = 15.0
RUD_ENVELOPE_DEG = (wrist.RUD_RANGE_DEG[0] - ENVELOPE_WIDENING_DEG,
                    wrist.RUD_RANGE_DEG[1] + ENVELOPE_WIDENING_DEG)
FE_ENVELOPE_DEG = (wrist.FE_RANGE_DEG[0] - ENVELOPE_WIDENING_DEG,
                   wrist.FE_RANGE_DEG[1] + ENVELOPE_WIDENING_DEG)
# Open interval for the rotation-centre offset d2 (the capitate sits some 10-30 mm
# distal of the lunate fossa; anything outside this is a wrong a4 or frame).
D2_ENVELOPE_MM = (-50.0, 100.0)

LOWPASS_ORDER = 4
# Largest deviation of a pose file's rotation from orthonormality (Frobenius norm of
# R^T R - I) still taken as a rotation; tracking noise is ~1e-3, garbage is ~1.
ROTATION_ORTHONORMALITY_TOLERANCE = 0.05

_TIME_COLUMN = "time_s"
_ANGLE_COLUMNS = ("rud_deg", "rud_rad", "fe_deg", "fe_rad")
_D2_COLUMN = "d2_mm"
_POSE_COLUMNS = ("x_mm", "y_mm", "z_mm") + tuple(
    f"r{row}{column}" for row in (1, 2, 3) for column in (1, 2, 3))
CANONICAL_COLUMNS = (_TIME_COLUMN,) + _ANGLE_COLUMNS + (_D2_COLUMN,) + _POSE_COLUMNS

_SECONDS_PER_DAY = 86400
_HALF_DAY_S = 43200

# Degree <-> radian conversion is done in 60-digit decimal arithmetic and rounded once
# to the nearest double. Plain float multiplication by pi/180 cannot be inverted: about
# one radian value in twenty has no double whose product with pi/180 rounds to it, so a
# written-and-reloaded trajectory would drift in the last bit.
_DECIMAL_CONTEXT = decimal.Context(prec=60, rounding=decimal.ROUND_HALF_EVEN,
                                   traps=[decimal.InvalidOperation])
_PI_DECIMAL = decimal.Decimal(
    "3.14159265358979323846264338327950288419716939937510582097494459230781640628620899")
_DEG_PER_RAD_DECIMAL = _DECIMAL_CONTEXT.divide(decimal.Decimal(180), _PI_DECIMAL)
_RAD_PER_DEG_DECIMAL = _DECIMAL_CONTEXT.divide(_PI_DECIMAL, decimal.Decimal(180))


class TrajectoryError(ValueError):
    """A bad recording or argument. The message is one line naming file, row and column."""

    def __init__(self, message):
        # One line, always: the CLI prints it as a single stderr line.
        super().__init__(" ".join(str(message).splitlines()))


def _radians_from_degrees_decimal(degrees: decimal.Decimal) -> float:
    return float(_DECIMAL_CONTEXT.multiply(degrees, _RAD_PER_DEG_DECIMAL))


def radians_from_degrees(degrees) -> np.ndarray:
    """Degrees (floats or decimal strings) to radians, each rounded once to the nearest
    double; the exact inverse of the degree text ``write_trajectory_csv`` writes."""
    values = np.asarray(degrees, dtype=object).ravel()
    out = np.array([_radians_from_degrees_decimal(decimal.Decimal(v)) for v in values],
                   dtype=float)
    return out.reshape(np.shape(degrees))


def _degrees_text(radians: float) -> str:
    """Shortest decimal text of an angle in degrees that loads back to exactly ``radians``."""
    exact_degrees = _DECIMAL_CONTEXT.multiply(decimal.Decimal(radians), _DEG_PER_RAD_DECIMAL)
    nearest = float(exact_degrees)
    # Nearest double first (the most faithful degrees), then its neighbours out to 3 ulps
    # (a radian ulp spans up to ~2 degree ulps); one of them reloads exactly for ~95 %
    # of angles, and for every angle that came from degrees in the first place.
    candidates = [nearest]
    above = below = nearest
    for _ in range(3):
        above, below = np.nextafter(above, np.inf), np.nextafter(below, -np.inf)
        candidates += [above, below]
    for candidate in candidates:
        text = repr(float(candidate))
        if _radians_from_degrees_decimal(decimal.Decimal(text)) == radians:
            return text
    # No double in degrees maps onto this radian value; 17 significant decimal digits
    # carry it (their error, < 5e-18 relative, is far below half an ulp of the radians).
    for digits in range(17, 25):
        text = str(decimal.Context(prec=digits).plus(exact_degrees))
        if _radians_from_degrees_decimal(decimal.Decimal(text)) == radians:
            return text
    raise AssertionError(f"no degree text reloads to {radians!r}")  # pragma: no cover


def _read_only(values) -> np.ndarray:
    array = np.array(values, dtype=float)  # a private copy, so freezing it is safe
    array.flags.writeable = False
    return array


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Uniformly sampled wrist angles: RUD (beta3, ulnar +) and FE (beta4, flexion +).

    ``time_s`` starts at 0 and steps by 1 / ``sample_rate_hz``; ``d2_mm`` is the measured
    rotation-centre offset (None when the recording has none); ``notes`` says what
    loading did to the data. Arrays are read-only. Equality is identity; compare samples
    with ``same_samples``.
    """

    time_s: np.ndarray
    rud_rad: np.ndarray
    fe_rad: np.ndarray
    d2_mm: np.ndarray | None
    source: str
    sample_rate_hz: float
    notes: tuple[str, ...] = ()

    def __post_init__(self):
        fields = {"time_s": self.time_s, "rud_rad": self.rud_rad, "fe_rad": self.fe_rad}
        if self.d2_mm is not None:
            fields["d2_mm"] = self.d2_mm
        for name, values in fields.items():
            array = _read_only(values)
            if array.ndim != 1:
                raise TrajectoryError(f"{self.source}: {name} must be 1-D, got shape {array.shape}")
            if array.shape != np.shape(self.time_s):
                raise TrajectoryError(f"{self.source}: {name} has {array.size} samples, "
                                      f"time_s has {np.size(self.time_s)}")
            bad = np.flatnonzero(~np.isfinite(array))
            if bad.size:
                raise TrajectoryError(f"{self.source} sample {bad[0] + 1} {name}: "
                                      f"not finite {float(array[bad[0]])!r}")
            object.__setattr__(self, name, array)
        object.__setattr__(self, "notes", tuple(str(note) for note in self.notes))
        object.__setattr__(self, "sample_rate_hz", float(self.sample_rate_hz))
        if not (np.isfinite(self.sample_rate_hz) and self.sample_rate_hz > 0):
            raise TrajectoryError(f"{self.source}: sample_rate_hz must be positive, "
                                  f"got {self.sample_rate_hz!r}")
        if self.time_s.size < 2:
            raise TrajectoryError(f"{self.source}: needs at least 2 samples, "
                                  f"got {self.time_s.size}")
        if self.time_s[0] != 0.0:
            raise TrajectoryError(f"{self.source}: time_s must start at 0, starts at "
                                  f"{float(self.time_s[0])!r} s")
        period_s = 1.0 / self.sample_rate_hz
        tolerance_s = REGULAR_GRID_TOLERANCE_PERIODS * period_s
        off_grid = np.abs(np.diff(self.time_s) - period_s) > tolerance_s
        if off_grid.any():
            first = int(np.flatnonzero(off_grid)[0])
            raise TrajectoryError(
                f"{self.source} sample {first + 2} time_s: not uniformly sampled at "
                f"{self.sample_rate_hz:g} Hz "
                f"(step {float(self.time_s[first + 1] - self.time_s[first])!r} s)")

    @classmethod
    def from_angles(cls, time_s, rud_rad, fe_rad, d2_mm=None, source="angles from code",
                    *, notes: Sequence[str] = ()):
        """Validated trajectory from uniformly sampled arrays; time_s must start at 0.

        The sample rate is (samples - 1) / duration. Angles must lie in the envelope
        RUD_ENVELOPE_DEG / FE_ENVELOPE_DEG and d2 in D2_ENVELOPE_MM.
        """
        time_s = np.asarray(time_s, dtype=float)
        if time_s.ndim != 1 or time_s.size < 2 or not np.all(np.isfinite(time_s)):
            raise TrajectoryError(f"{source}: time_s must be a finite 1-D array of at least "
                                  f"2 samples")
        duration_s = time_s[-1] - time_s[0]
        if not duration_s > 0:
            raise TrajectoryError(f"{source}: duration must be positive, "
                                  f"got {float(duration_s)!r} s")
        sample_rate_hz = (time_s.size - 1) / duration_s
        for name, values in (("rud_rad", rud_rad), ("fe_rad", fe_rad), ("d2_mm", d2_mm)):
            values = np.asarray(values, dtype=float) if values is not None else np.zeros(0)
            bad = np.flatnonzero(~np.isfinite(values.ravel()))
            if bad.size:
                raise TrajectoryError(f"{source} sample {bad[0] + 1} {name}: not finite "
                                      f"{float(values.ravel()[bad[0]])!r}")
        for name, values_rad, envelope_deg in (("rud_rad", rud_rad, RUD_ENVELOPE_DEG),
                                               ("fe_rad", fe_rad, FE_ENVELOPE_DEG)):
            values_deg = np.rad2deg(np.asarray(values_rad, dtype=float))
            outside = np.flatnonzero(~((values_deg >= envelope_deg[0])
                                       & (values_deg <= envelope_deg[1])))
            if values_deg.shape == time_s.shape and outside.size:
                raise TrajectoryError(
                    f"{source} sample {outside[0] + 1} {name}: {values_deg[outside[0]]:.6g} deg "
                    f"is outside the envelope [{envelope_deg[0]:g}, {envelope_deg[1]:g}] deg")
        if d2_mm is not None:
            d2_values = np.asarray(d2_mm, dtype=float)
            outside = np.flatnonzero(~((d2_values > D2_ENVELOPE_MM[0])
                                       & (d2_values < D2_ENVELOPE_MM[1])))
            if d2_values.shape == time_s.shape and outside.size:
                raise TrajectoryError(
                    f"{source} sample {outside[0] + 1} d2_mm: "
                    f"{float(d2_values[outside[0]])!r} mm is "
                    f"outside ({D2_ENVELOPE_MM[0]:g}, {D2_ENVELOPE_MM[1]:g}) mm")
        return cls(time_s=time_s, rud_rad=rud_rad, fe_rad=fe_rad, d2_mm=d2_mm, source=source,
                   sample_rate_hz=sample_rate_hz, notes=tuple(notes))

    @property
    def rud_deg(self) -> np.ndarray:
        return np.rad2deg(self.rud_rad)

    @property
    def fe_deg(self) -> np.ndarray:
        return np.rad2deg(self.fe_rad)

    @property
    def samples(self) -> int:
        return int(self.time_s.size)

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1])

    def rates(self):
        """(rud_rate_rad_s, fe_rate_rad_s, d2_rate_mm_s or None) by finite differences.

        np.gradient on the uniform step: central differences inside, second-order
        one-sided differences at the two ends (first order when there are only 2 samples).
        """
        period_s = 1.0 / self.sample_rate_hz
        edge_order = 2 if self.samples >= 3 else 1

        def derivative(values):
            rate = np.gradient(values, period_s, edge_order=edge_order)
            rate.flags.writeable = False
            return rate

        d2_rate = None if self.d2_mm is None else derivative(self.d2_mm)
        return derivative(self.rud_rad), derivative(self.fe_rad), d2_rate

    def same_samples(self, other: "Trajectory") -> bool:
        """True when time, angles, d2 and sample rate are identical bit for bit."""
        def bits(values):
            return None if values is None else values.tobytes()
        return (self.sample_rate_hz == other.sample_rate_hz
                and all(bits(getattr(self, name)) == bits(getattr(other, name))
                        for name in ("time_s", "rud_rad", "fe_rad", "d2_mm")))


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


def _resolve_columns(name, header_cells, mapping):
    """{canonical name: (index in row, label for messages)} for the columns the file has."""
    positions: dict[str, list[int]] = {}
    for index, cell in enumerate(header_cells):
        positions.setdefault(cell, []).append(index)
    resolved: dict[str, tuple[int, str]] = {}
    missing_mapped = [header for header in mapping.values() if header not in positions]
    if missing_mapped:
        raise TrajectoryError(f"{name}: mapped column(s) {', '.join(map(repr, missing_mapped))} "
                              f"not in the header")
    mapped_headers = set(mapping.values())
    for canonical in CANONICAL_COLUMNS:
        if canonical in mapping:
            header = mapping[canonical]
            label = f"{header} ({canonical})"
        elif canonical in positions and canonical not in mapped_headers:
            header = label = canonical
        else:
            continue
        if len(positions[header]) > 1:
            raise TrajectoryError(f"{name} row 1 column {header}: header appears "
                                  f"{len(positions[header])} times")
        resolved[canonical] = (positions[header][0], label)
    return resolved


# ------------------------------------------------------------------------------ time

_ISO_PATTERN = re.compile(
    r"(\d{4})-(\d{2})-(\d{2})[T ](\d{2}):(\d{2}):(\d{2}(?:\.\d+)?)"
    r"(Z|[+-]\d{2}(?::?\d{2})?)?")
_CLOCK_24H_PATTERN = re.compile(r"(\d{1,2}):(\d{2}):(\d{2}(?:\.\d+)?)")
_CLOCK_12H_PATTERN = re.compile(r"(\d{1,2}):(\d{2}):(\d{2}(?:\.\d+)?)\s*([AaPp])\.?[Mm]\.?")

_FORMAT_DESCRIPTIONS = {
    "seconds": "seconds",
    "iso": "ISO 8601 date-time without time zone",
    "iso_zoned": "ISO 8601 date-time with time zone",
    "clock_24h": "24-hour clock time",
    "clock_12h": "12-hour clock time",
}


def _detect_time_format(text: str) -> str | None:
    if _ISO_PATTERN.fullmatch(text):
        return "iso_zoned" if _ISO_PATTERN.fullmatch(text).group(7) else "iso"
    if _CLOCK_24H_PATTERN.fullmatch(text):
        return "clock_24h"
    if _CLOCK_12H_PATTERN.fullmatch(text):
        return "clock_12h"
    try:
        if decimal.Decimal(text).is_finite():
            return "seconds"
    except decimal.InvalidOperation:
        pass
    return None


def _clock_seconds(hours: int, minutes: int, seconds_text: str) -> decimal.Decimal:
    seconds = decimal.Decimal(seconds_text)
    if not (0 <= hours <= 23 and 0 <= minutes <= 59 and seconds < 60):
        raise ValueError("hour, minute or second out of range")
    return decimal.Decimal(hours * 3600 + minutes * 60) + seconds


def _parse_time(text: str, time_format: str) -> decimal.Decimal:
    """Seconds as an exact decimal (absolute for ISO, of the day for clock times)."""
    if time_format == "seconds":
        value = decimal.Decimal(text)
        if not value.is_finite():
            raise ValueError("not finite")
        return value
    if time_format in ("iso", "iso_zoned"):
        match = _ISO_PATTERN.fullmatch(text)
        year, month, day, hours, minutes = (int(match.group(i)) for i in range(1, 6))
        days = datetime.date(year, month, day).toordinal()
        seconds = (decimal.Decimal(days * _SECONDS_PER_DAY)
                   + _clock_seconds(hours, minutes, match.group(6)))
        zone = match.group(7)
        if zone and zone != "Z":
            sign = -1 if zone[0] == "-" else 1
            digits = zone[1:].replace(":", "")
            zone_hours, zone_minutes = int(digits[:2]), int(digits[2:] or 0)
            if zone_hours > 23 or zone_minutes > 59:
                raise ValueError("time zone offset out of range")
            seconds -= sign * (zone_hours * 3600 + zone_minutes * 60)
        return seconds
    if time_format == "clock_24h":
        match = _CLOCK_24H_PATTERN.fullmatch(text)
        return _clock_seconds(int(match.group(1)), int(match.group(2)), match.group(3))
    match = _CLOCK_12H_PATTERN.fullmatch(text)
    hours = int(match.group(1))
    if not 1 <= hours <= 12:
        raise ValueError("12-hour clock hour must be 1-12")
    # 12:xx AM is just after midnight, 12:xx PM just after noon.
    hours = hours % 12 + (12 if match.group(4).lower() == "p" else 0)
    return _clock_seconds(hours, int(match.group(2)), match.group(3))


# -------------------------------------------------------------------------- loading

@dataclass
class _Rows:
    line_numbers: list[int]
    cells: list[list[str]]


def _read_rows(path: Path, name: str):
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as error:
        raise TrajectoryError(f"{name}: cannot read: {error}") from error
    # Split on line endings only (str.splitlines also splits on form feeds and the like,
    # which would shift the row numbers in messages away from an editor's).
    lines = re.split(r"\r\n|\r|\n", text)
    numbered_lines = [(number, line) for number, line in enumerate(lines, start=1)
                      if line.strip() and not line.lstrip().startswith("#")]
    if not numbered_lines:
        raise TrajectoryError(f"{name}: no header line (the file is empty or all comments)")
    try:
        parsed = list(csv.reader(line for _, line in numbered_lines))
    except csv.Error as error:
        raise TrajectoryError(f"{name}: not a CSV file: {error}") from error
    if len(parsed) != len(numbered_lines):  # a quoted cell spanning lines
        raise TrajectoryError(f"{name}: quoted cells spanning several lines are not supported")
    header_line, header = numbered_lines[0][0], [cell.strip() for cell in parsed[0]]
    rows = _Rows(line_numbers=[number for number, _ in numbered_lines[1:]],
                 cells=[[cell.strip() for cell in row] for row in parsed[1:]])
    for line_number, row in zip(rows.line_numbers, rows.cells):
        if len(row) != len(header):
            raise TrajectoryError(f"{name} row {line_number}: {len(row)} cells, the header "
                                  f"(row {header_line}) has {len(header)}")
    return header, rows


def _cell_error(name, line_number, label, problem):
    return TrajectoryError(f"{name} row {line_number} column {label}: {problem}")


def _numeric_column(name, rows: _Rows, index, label, *, degrees=False) -> np.ndarray:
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
    return values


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


def _check_envelope(name, rows: _Rows, values, label, low, high, unit, *, open_interval=False,
                    to_display=lambda value: value):
    displayed = to_display(values)
    inside = ((displayed > low) & (displayed < high)) if open_interval else (
        (displayed >= low) & (displayed <= high))
    outside = np.flatnonzero(~inside)
    if outside.size:
        position = int(outside[0])
        bracket = ("(", ")") if open_interval else ("[", "]")
        raise _cell_error(
            name, rows.line_numbers[position], label,
            f"{displayed[position]:.6g} {unit} is outside the plausible range "
            f"{bracket[0]}{low:g}, {high:g}{bracket[1]} {unit} (wrong unit, sign or frame?)")


def _angles_from_poses(name, rows, resolved, a4_mm, sensor_origin_mm):
    if a4_mm is None:
        raise TrajectoryError(f"{name}: has fingertip pose columns; a4_mm (wrist centre to "
                              f"middle fingertip, mm) is required to invert the wrist model")
    a4_mm = float(a4_mm)
    if not (np.isfinite(a4_mm) and a4_mm > 0):
        raise TrajectoryError(f"{name}: a4_mm must be positive, got {a4_mm!r}")
    pose = {column: _numeric_column(name, rows, *resolved[column]) for column in _POSE_COLUMNS}
    poses = np.zeros((len(rows.cells), 4, 4))
    for axis, column in enumerate(("x_mm", "y_mm", "z_mm")):
        poses[:, axis, 3] = pose[column]
    for row in range(3):
        for column in range(3):
            poses[:, row, column] = pose[f"r{row + 1}{column + 1}"]
    poses[:, 3, 3] = 1.0
    rotations = poses[:, :3, :3]
    orthonormality_error = np.linalg.norm(
        np.swapaxes(rotations, -1, -2) @ rotations - np.eye(3), axis=(-2, -1))
    bad = np.flatnonzero(~(orthonormality_error <= ROTATION_ORTHONORMALITY_TOLERANCE)
                         | (np.linalg.det(rotations) <= 0))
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
            f"misalign.wrist.inverse_kinematics with a4 = {a4_mm:g} mm")
    return rud_rad, fe_rad, d2_mm, note


def _merge_duplicate_times(time_s, series, line_numbers):
    """Average the rows that share a timestamp (exact equality of the parsed times).

    ``time_s`` must be non-decreasing, so rows sharing a time are consecutive.
    """
    starts = np.concatenate([[0], np.flatnonzero(np.diff(time_s) != 0) + 1])
    counts = np.diff(np.append(starts, time_s.size))
    merged = []
    for values in series:
        means = np.add.reduceat(values, starts) / counts
        # A group whose rows agree keeps its value bit for bit (a mean of equal numbers
        # can round away from them, and 0.0 + -0.0 loses the sign).
        agree = np.minimum.reduceat(values, starts) == np.maximum.reduceat(values, starts)
        means[agree] = values[starts[agree]]
        merged.append(means)
    duplicated_lines = [line_numbers[start] for start, count in zip(starts, counts) if count > 1]
    merged_lines = [line_numbers[start] for start in starts]
    return time_s[starts], merged, duplicated_lines, merged_lines


def load_trajectory(path, *, columns=None, sample_rate_hz=DEFAULT_SAMPLE_RATE_HZ,
                    max_gap_s=DEFAULT_MAX_GAP_S, neutral_calibration_s=None, lowpass_hz=None,
                    a4_mm=None, sensor_origin_mm=None,
                    report: Callable[[str], None] | None = None) -> Trajectory:
    """Load a CSV recording of wrist angles (or fingertip poses) as a uniform Trajectory.

    Steps, in order (each one that changes the data adds a note and calls ``report``):
    parse and check every cell; fingertip poses -> angles by inverse kinematics; merge
    duplicate timestamps by averaging; reject time running backwards and gaps longer
    than ``max_gap_s``; resample onto ``sample_rate_hz`` by linear interpolation unless
    the file is already uniform at that rate (then it passes through bit for bit);
    subtract the neutral posture (mean over the first ``neutral_calibration_s``);
    zero-phase Butterworth low-pass at ``lowpass_hz``. Raises TrajectoryError.
    """
    path = Path(path)
    name = path.name
    report = report or (lambda message: None)
    notes: list[str] = []

    def report_note(note):
        notes.append(note)
        report(f"{name}: {note}")

    sample_rate_hz = float(sample_rate_hz)
    if not (np.isfinite(sample_rate_hz) and sample_rate_hz > 0):
        raise TrajectoryError(f"{name}: sample_rate_hz must be positive, got {sample_rate_hz!r}")
    if not (max_gap_s is not None and np.isfinite(max_gap_s) and max_gap_s > 0):
        raise TrajectoryError(f"{name}: max_gap_s must be positive, got {max_gap_s!r}")
    period_s = 1.0 / sample_rate_hz
    mapping = _validated_mapping(columns)

    header, rows = _read_rows(path, name)
    resolved = _resolve_columns(name, header, mapping)
    if not rows.cells:
        raise TrajectoryError(f"{name}: no data rows (needs at least 2 samples)")
    if _TIME_COLUMN not in resolved:
        raise TrajectoryError(f"{name}: missing required column time_s "
                              f"(header: {', '.join(header)})")
    pose_columns_present = [column for column in _POSE_COLUMNS if column in resolved]
    angle_columns_present = [column for column in _ANGLE_COLUMNS if column in resolved]
    for angle in ("rud", "fe"):
        if f"{angle}_deg" in resolved and f"{angle}_rad" in resolved:
            raise TrajectoryError(f"{name}: has both {resolved[angle + '_deg'][1]} and "
                                  f"{resolved[angle + '_rad'][1]}; give one unit per angle")

    time_s = _relative_times(name, rows, *resolved[_TIME_COLUMN], report_note)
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
                                  f"(header: {', '.join(header)})")
        rud_label, fe_label = resolved[found["rud"]][1], resolved[found["fe"]][1]
        rud_rad = _numeric_column(name, rows, *resolved[found["rud"]],
                                  degrees=found["rud"].endswith("deg"))
        fe_rad = _numeric_column(name, rows, *resolved[found["fe"]],
                                 degrees=found["fe"].endswith("deg"))
        d2_mm = None
        if _D2_COLUMN in resolved:
            d2_label = resolved[_D2_COLUMN][1]
            d2_mm = _numeric_column(name, rows, *resolved[_D2_COLUMN])

    _check_envelope(name, rows, rud_rad, rud_label, *RUD_ENVELOPE_DEG, "deg", to_display=np.rad2deg)
    _check_envelope(name, rows, fe_rad, fe_label, *FE_ENVELOPE_DEG, "deg", to_display=np.rad2deg)
    if d2_mm is not None:
        _check_envelope(name, rows, d2_mm, d2_label, *D2_ENVELOPE_MM, "mm", open_interval=True)
    if pose_note:
        report_note(pose_note)

    backwards = np.flatnonzero(np.diff(time_s) < 0)
    if backwards.size:
        later = int(backwards[0]) + 1
        raise _cell_error(name, rows.line_numbers[later], resolved[_TIME_COLUMN][1],
                          f"time runs backwards: {float(time_s[later])!r} s after row "
                          f"{rows.line_numbers[later - 1]}'s {float(time_s[later - 1])!r} s "
                          f"(relative to the first row)")

    series = [rud_rad, fe_rad] + ([d2_mm] if d2_mm is not None else [])
    time_s, series, duplicated_lines, line_numbers = _merge_duplicate_times(
        time_s, series, rows.line_numbers)
    if duplicated_lines:
        report_note(f"{len(duplicated_lines)} duplicate timestamp(s) (first at row(s) "
                    f"{_list_rows(duplicated_lines)}) merged by averaging the rows sharing a time")
    if time_s.size < 2 or time_s[-1] <= 0:
        raise TrajectoryError(f"{name}: needs at least 2 distinct times, got {time_s.size} "
                              f"spanning {float(time_s[-1])!r} s")

    steps_s = np.diff(time_s)
    too_long = np.flatnonzero(steps_s > max_gap_s)
    if too_long.size:
        index = int(too_long[0])
        raise TrajectoryError(
            f"{name} rows {line_numbers[index]}-{line_numbers[index + 1]} column "
            f"{resolved[_TIME_COLUMN][1]}: gap of {steps_s[index]:.6g} s exceeds max_gap_s = "
            f"{max_gap_s:g} s")
    # A gap is a step longer than 1.5 periods both of the output grid and of the file's own
    # cadence (its median step), so a regular 50 Hz file loaded at 100 Hz has no gaps.
    median_step_s = float(np.median(steps_s))
    bridged = np.flatnonzero(steps_s > BRIDGED_GAP_PERIODS * max(period_s, median_step_s))
    if bridged.size:
        listed = ", ".join(f"rows {line_numbers[i]}-{line_numbers[i + 1]} ({steps_s[i]:.6g} s)"
                           for i in bridged[:5])
        more = f" and {bridged.size - 5} more" if bridged.size > 5 else ""
        report_note(f"{bridged.size} gap(s) longer than {BRIDGED_GAP_PERIODS:g} sample periods "
                    f"({BRIDGED_GAP_PERIODS * max(period_s, median_step_s):.6g} s) bridged "
                    f"by linear interpolation: {listed}{more}")

    regular = bool(np.all(np.abs(steps_s - period_s) <= REGULAR_GRID_TOLERANCE_PERIODS * period_s))
    if not regular:
        # Linear interpolation: it never overshoots the recorded samples (a spline or a
        # sinc would ring at every corner and invent wrist motion the subject never made);
        # its smoothing is at most the low-pass of a 2-sample average.
        grid_samples = int(np.floor(time_s[-1] * sample_rate_hz + 1e-9)) + 1
        grid_s = np.arange(grid_samples) / sample_rate_hz
        if grid_samples < 2:
            raise TrajectoryError(f"{name}: {float(time_s[-1])!r} s is shorter than one "
                                  f"sample period "
                                  f"at {sample_rate_hz:g} Hz")
        series = [np.interp(grid_s, time_s, values) for values in series]
        report_note(f"resampled from {time_s.size} irregular samples (median step "
                    f"{median_step_s * 1e3:.6g} ms) to {sample_rate_hz:g} Hz by linear "
                    f"interpolation ({grid_samples} samples)")
        time_s = grid_s

    if neutral_calibration_s is not None:
        neutral_calibration_s = float(neutral_calibration_s)
        if not (np.isfinite(neutral_calibration_s) and neutral_calibration_s > 0):
            raise TrajectoryError(f"{name}: neutral_calibration_s must be positive, got "
                                  f"{neutral_calibration_s!r}")
        if neutral_calibration_s > time_s[-1]:
            raise TrajectoryError(f"{name}: neutral_calibration_s = {neutral_calibration_s:g} s "
                                  f"exceeds the recording ({time_s[-1]:g} s)")
        at_rest = time_s <= neutral_calibration_s
        rud_offset_rad, fe_offset_rad = series[0][at_rest].mean(), series[1][at_rest].mean()
        series[0] = series[0] - rud_offset_rad
        series[1] = series[1] - fe_offset_rad
        report_note(f"neutral calibration: subtracted the mean over the first "
                    f"{neutral_calibration_s:g} s ({int(at_rest.sum())} samples): RUD "
                    f"{np.rad2deg(rud_offset_rad):.6g} deg, FE {np.rad2deg(fe_offset_rad):.6g} deg")

    if lowpass_hz is not None:
        lowpass_hz = float(lowpass_hz)
        nyquist_hz = sample_rate_hz / 2.0
        if not (np.isfinite(lowpass_hz) and 0 < lowpass_hz < nyquist_hz):
            raise TrajectoryError(f"{name}: lowpass_hz = {lowpass_hz!r} must be in (0, "
                                  f"{nyquist_hz:g}) Hz (the Nyquist frequency at "
                                  f"{sample_rate_hz:g} Hz)")
        sections = scipy.signal.butter(LOWPASS_ORDER, lowpass_hz, fs=sample_rate_hz, output="sos")
        # sosfiltfilt's default padding (3 x its tap count) must fit inside the signal.
        taps = 2 * len(sections) + 1 - min((sections[:, 2] == 0).sum(), (sections[:, 5] == 0).sum())
        padding_samples = 3 * int(taps)
        if time_s.size <= padding_samples:
            raise TrajectoryError(f"{name}: {time_s.size} samples are too few for the "
                                  f"low-pass filter (needs more than {padding_samples})")
        # Forward-backward filtering: zero phase, so strap forces do not lag the motion.
        series = [scipy.signal.sosfiltfilt(sections, values) for values in series]
        report_note(f"low-pass filtered: {LOWPASS_ORDER}th-order Butterworth at {lowpass_hz:g} Hz, "
                    f"zero phase (scipy.signal.sosfiltfilt)")

    return Trajectory(time_s=time_s, rud_rad=series[0], fe_rad=series[1],
                      d2_mm=series[2] if len(series) > 2 else None, source=name,
                      sample_rate_hz=sample_rate_hz, notes=tuple(notes))


# -------------------------------------------------------------------------- writing

def write_trajectory_csv(path, trajectory: Trajectory, *, comments: Iterable[str] = ()):
    """Write ``time_s,rud_deg,fe_deg[,d2_mm]`` with ``# `` comment lines first, atomically.

    Times and d2 are written as repr() of the doubles; angles as the shortest degree text
    that loads back to the same radians, so load_trajectory(path, sample_rate_hz=
    trajectory.sample_rate_hz) gives back the same samples bit for bit.
    """
    path = Path(path)
    buffer = io.StringIO()
    for comment in comments:
        for line in str(comment).splitlines() or [""]:
            buffer.write(f"# {line}".rstrip() + "\n")
    header = ["time_s", "rud_deg", "fe_deg"] + (["d2_mm"] if trajectory.d2_mm is not None else [])
    buffer.write(",".join(header) + "\n")
    for index in range(trajectory.samples):
        cells = [repr(float(trajectory.time_s[index])),
                 _degrees_text(float(trajectory.rud_rad[index])),
                 _degrees_text(float(trajectory.fe_rad[index]))]
        if trajectory.d2_mm is not None:
            cells.append(repr(float(trajectory.d2_mm[index])))
        buffer.write(",".join(cells) + "\n")
    # Temporary file in the same directory, then an atomic rename: a reader never sees a
    # half-written trajectory, and a crash leaves the old file intact.
    descriptor, temporary_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp",
                                                  dir=path.parent if str(path.parent) else ".")
    try:
        with os.fdopen(descriptor, "w", encoding="utf-8", newline="\n") as handle:
            handle.write(buffer.getvalue())
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(temporary_name, 0o644)
        os.replace(temporary_name, path)
    except BaseException:
        if os.path.exists(temporary_name):
            os.unlink(temporary_name)
        raise


# ------------------------------------------------------------------- shipped default

DEFAULT_TRAJECTORY_FILE_NAME = "protocol_trial.csv"

DEFAULT_TRAJECTORY_COMMENTS = (
    "SYNTHETIC trajectory -- NOT a recording of any subject.",
    "Made by misalign.protocol.protocol_trajectory(ProtocolSettings()) following Yu & Xu's",
    "recording protocol: 10 flexion-extension cycles in 40 s between 10 deg extension and",
    "30 deg flexion (neutral -> extension -> flexion -> neutral), with radio-ulnar deviation",
    "coupled to FE (0.1 deg ulnar per deg of flexion) plus a 1 deg, 13 s drift; 100 Hz.",
    "Angles in degrees: rud_deg ulnar positive, fe_deg flexion positive.",
    "Regenerate: python -m misalign.trajectory --write-default studies/protocol_trial.csv",
)


def protocol_default_trajectory() -> Trajectory:
    """The trajectory ``studies/protocol_trial.csv`` holds: the synthetic protocol trial."""
    settings = protocol.ProtocolSettings()
    time_s, rud_deg, fe_deg = protocol.protocol_trajectory(settings)
    return Trajectory.from_angles(
        time_s, radians_from_degrees(rud_deg), radians_from_degrees(fe_deg),
        source=DEFAULT_TRAJECTORY_FILE_NAME,
        notes=("synthetic: misalign.protocol.protocol_trajectory(ProtocolSettings())",))


def default_trajectory_path() -> Path:
    """Path of the shipped ``studies/protocol_trial.csv`` (package ``misalign.studies``)."""
    return Path(str(importlib.resources.files("misalign.studies") / DEFAULT_TRAJECTORY_FILE_NAME))


def write_default_trajectory(path) -> Path:
    """(Re)generate the shipped synthetic protocol trial at ``path``."""
    write_trajectory_csv(path, protocol_default_trajectory(), comments=DEFAULT_TRAJECTORY_COMMENTS)
    return Path(path)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m misalign.trajectory", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--write-default", metavar="PATH", required=True,
                        help="write the synthetic protocol trial (the shipped "
                             "studies/protocol_trial.csv) to PATH")
    arguments = parser.parse_args(argv)
    written = write_default_trajectory(arguments.write_default)
    print(f"wrote {written}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
