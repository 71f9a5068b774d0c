"""Conditioning a recording as read into uniform samples a Trajectory can hold.

The steps ``load_trajectory`` runs on a ``RecordedSeries``, in order: range checks
(``check_plausible_ranges``, before anything else touches the values), then
``condition_recording``: reject time running backwards, merge duplicate timestamps by
averaging, reject gaps longer than ``max_gap_s`` and report the shorter ones it
bridges, resample onto the uniform grid by linear interpolation (a file already
uniform at the rate passes through bit for bit), subtract the neutral posture, and
low-pass filter with a zero-phase Butterworth. Each step that changes the data says
so through ``report_note``; rejections are one-line TrajectoryErrors naming the rows.
"""

from __future__ import annotations

import numpy as np

from misalign.trajectory.reading import RecordedSeries, _cell_error, _list_rows
from misalign.trajectory.samples import (D2_ENVELOPE_MM, FE_ENVELOPE_DEG,
                                         REGULAR_GRID_TOLERANCE_PERIODS, RUD_ENVELOPE_DEG,
                                         TrajectoryError)

__all__ = ["check_plausible_ranges", "condition_recording", "BRIDGED_GAP_PERIODS",
           "LOWPASS_ORDER"]

# Gaps up to this many sample periods are ordinary jitter; longer ones are reported.
BRIDGED_GAP_PERIODS = 1.5

LOWPASS_ORDER = 4


# ----------------------------------------------------------------------- range checks

def check_plausible_ranges(recording: RecordedSeries):
    """Raise TrajectoryError at the first row whose RUD, FE or d2 is implausible."""
    name, line_numbers = recording.name, recording.line_numbers
    _check_envelope(name, line_numbers, recording.rud_rad, recording.rud_label,
                    *RUD_ENVELOPE_DEG, "deg", to_display=np.rad2deg)
    _check_envelope(name, line_numbers, recording.fe_rad, recording.fe_label,
                    *FE_ENVELOPE_DEG, "deg", to_display=np.rad2deg)
    if recording.d2_mm is not None:
        _check_envelope(name, line_numbers, recording.d2_mm, recording.d2_label,
                        *D2_ENVELOPE_MM, "mm", open_interval=True)


def _check_envelope(name, line_numbers, values, label, low, high, unit, *, open_interval=False,
                    to_display=lambda value: value):
    displayed = to_display(values)
    inside = ((displayed > low) & (displayed < high)) if open_interval else (
        (displayed >= low) & (displayed <= high))
    outside = np.flatnonzero(~inside)
    if outside.size:
        position = int(outside[0])
        bracket = ("(", ")") if open_interval else ("[", "]")
        raise _cell_error(
            name, line_numbers[position], label,
            f"{displayed[position]:.6g} {unit} is outside the plausible range "
            f"{bracket[0]}{low:g}, {high:g}{bracket[1]} {unit} (wrong unit, sign or frame?)")


# ------------------------------------------------------------------------- the steps

def condition_recording(recording: RecordedSeries, *, sample_rate_hz, max_gap_s,
                        neutral_calibration_s, lowpass_hz, report_note):
    """(time_s, [rud_rad, fe_rad(, d2_mm)]) on the uniform grid at ``sample_rate_hz``.

    ``sample_rate_hz`` and ``max_gap_s`` must already be checked positive (the loader
    does so before reading); ``neutral_calibration_s`` and ``lowpass_hz`` may be None.
    """
    name = recording.name
    _check_time_runs_forward(recording)
    time_s, series, line_numbers = _merge_duplicate_timestamps(recording, report_note)
    _check_gaps(name, time_s, line_numbers, recording.time_label, sample_rate_hz, max_gap_s,
                report_note)
    time_s, series = _resample_uniformly(name, time_s, series, sample_rate_hz, report_note)
    if neutral_calibration_s is not None:
        series = _subtract_neutral(name, time_s, series, neutral_calibration_s, report_note)
    if lowpass_hz is not None:
        series = _lowpass_filter(name, time_s, series, sample_rate_hz, lowpass_hz, report_note)
    return time_s, series


def _check_time_runs_forward(recording: RecordedSeries):
    time_s, line_numbers = recording.time_s, recording.line_numbers
    backwards = np.flatnonzero(np.diff(time_s) < 0)
    if backwards.size:
        later = int(backwards[0]) + 1
        raise _cell_error(recording.name, line_numbers[later], recording.time_label,
                          f"time runs backwards: {float(time_s[later])!r} s after row "
                          f"{line_numbers[later - 1]}'s {float(time_s[later - 1])!r} s "
                          f"(relative to the first row)")


def _merge_duplicate_timestamps(recording: RecordedSeries, report_note):
    """(time_s, series, line numbers of the merged rows); needs at least 2 distinct times."""
    name = recording.name
    series = [recording.rud_rad, recording.fe_rad] + (
        [recording.d2_mm] if recording.d2_mm is not None else [])
    time_s, series, duplicated_lines, line_numbers = _merge_duplicate_times(
        recording.time_s, series, recording.line_numbers)
    if duplicated_lines:
        report_note(f"{len(duplicated_lines)} duplicate timestamp(s) (first at row(s) "
                    f"{_list_rows(duplicated_lines)}) merged by averaging the rows sharing a time")
    if time_s.size < 2 or time_s[-1] <= 0:
        raise TrajectoryError(f"{name}: needs at least 2 distinct times, got {time_s.size} "
                              f"spanning {float(time_s[-1])!r} s")
    return time_s, series, line_numbers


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


def _check_gaps(name, time_s, line_numbers, time_label, sample_rate_hz, max_gap_s, report_note):
    period_s = 1.0 / sample_rate_hz
    steps_s = np.diff(time_s)
    too_long = np.flatnonzero(steps_s > max_gap_s)
    if too_long.size:
        index = int(too_long[0])
        raise TrajectoryError(
            f"{name} rows {line_numbers[index]}-{line_numbers[index + 1]} column "
            f"{time_label}: gap of {steps_s[index]:.6g} s exceeds max_gap_s = "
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


# The most samples a study takes (about 10 GB through the engine and the outputs).
MAX_SAMPLES = 10_000_000


def _resample_uniformly(name, time_s, series, sample_rate_hz, report_note):
    period_s = 1.0 / sample_rate_hz
    steps_s = np.diff(time_s)
    regular = bool(np.all(np.abs(steps_s - period_s) <= REGULAR_GRID_TOLERANCE_PERIODS * period_s))
    if regular:
        return time_s, series
    # Linear interpolation: it never overshoots the recorded samples (a spline or a
    # sinc would ring at every corner and invent wrist motion the subject never made);
    # its smoothing is at most the low-pass of a 2-sample average.
    median_step_s = float(np.median(steps_s))
    grid_samples = int(np.floor(time_s[-1] * sample_rate_hz + 1e-9)) + 1
    if grid_samples > MAX_SAMPLES:
        # Refused before allocating: each sample costs about 1 kB through the study.
        raise TrajectoryError(f"{name}: {float(time_s[-1]):g} s at sample_rate_hz = "
                              f"{sample_rate_hz:g} is {grid_samples:.3g} samples, above the "
                              f"limit of {MAX_SAMPLES:.0e}; lower sample_rate_hz or study a "
                              "shorter part of the recording")
    grid_s = np.arange(grid_samples) / sample_rate_hz
    if grid_samples < 2:
        raise TrajectoryError(f"{name}: {float(time_s[-1])!r} s is shorter than one "
                              f"sample period "
                              f"at {sample_rate_hz:g} Hz")
    series = [np.interp(grid_s, time_s, values) for values in series]
    report_note(f"resampled from {time_s.size} irregular samples (median step "
                f"{median_step_s * 1e3:.6g} ms) to {sample_rate_hz:g} Hz by linear "
                f"interpolation ({grid_samples} samples)")
    return grid_s, series


def _subtract_neutral(name, time_s, series, neutral_calibration_s, report_note):
    neutral_calibration_s = float(neutral_calibration_s)
    if not (np.isfinite(neutral_calibration_s) and neutral_calibration_s > 0):
        raise TrajectoryError(f"{name}: neutral_calibration_s must be positive, got "
                              f"{neutral_calibration_s!r}")
    if neutral_calibration_s > time_s[-1]:
        raise TrajectoryError(f"{name}: neutral_calibration_s = {neutral_calibration_s:g} s "
                              f"exceeds the recording ({time_s[-1]:g} s)")
    at_rest = time_s <= neutral_calibration_s
    rud_offset_rad, fe_offset_rad = series[0][at_rest].mean(), series[1][at_rest].mean()
    series = list(series)
    series[0] = series[0] - rud_offset_rad
    series[1] = series[1] - fe_offset_rad
    report_note(f"neutral calibration: subtracted the mean over the first "
                f"{neutral_calibration_s:g} s ({int(at_rest.sum())} samples): RUD "
                f"{np.rad2deg(rud_offset_rad):.6g} deg, FE {np.rad2deg(fe_offset_rad):.6g} deg")
    return series


def _lowpass_filter(name, time_s, series, sample_rate_hz, lowpass_hz, report_note):
    lowpass_hz = float(lowpass_hz)
    nyquist_hz = sample_rate_hz / 2.0
    # Below one period per recording the filter cannot settle (its initial state is then
    # a singular solve): the cutoff would remove the motion itself anyway.
    lowest_hz = 1.0 / max(float(time_s[-1] - time_s[0]), 1e-12)
    if not (np.isfinite(lowpass_hz) and lowest_hz <= lowpass_hz < nyquist_hz):
        raise TrajectoryError(f"{name}: lowpass_hz = {lowpass_hz!r} must be in "
                              f"[{lowest_hz:.3g}, {nyquist_hz:g}) Hz (one period per "
                              f"recording, up to the Nyquist frequency at "
                              f"{sample_rate_hz:g} Hz)")
    # Imported when a filter is asked for: scipy.signal costs every other run ~0.4 s.
    import scipy.signal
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
    return series
