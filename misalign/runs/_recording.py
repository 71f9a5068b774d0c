"""The study's recording, loaded from its settings, and loaded ahead on a thread.

``load_study_trajectory`` reads the recording a study's settings name (or the shipped
trial) with their gap, window, calibration and filter settings. This module imports
no engine (neither pydrake nor numba), so the study command can start
``TrajectoryAhead`` before it imports the engine: a long recording's columnar read
(pyarrow's parser and compute kernels, which release the GIL) then runs on the second
core while the first imports pydrake and numba and loads numba's kernels. Its notes and
its error reach the study when it takes the trajectory, in the order a plain load
would give them.
"""

from __future__ import annotations

import threading

from misalign.trajectory import (Trajectory, TrajectoryError, default_trajectory_path,
                                 load_trajectory, parse_column_mapping)
from misalign.trajectory.reading import columnar_candidate
from misalign.util._errors import InputError


class StudyError(InputError):
    """Bad input to a study; the message is one line naming the file, row or field."""


def load_study_trajectory(settings, report=None) -> Trajectory:
    path = settings.trajectory or default_trajectory_path()
    columns = parse_column_mapping(settings.columns) if settings.columns else None
    recording = settings.recording
    try:
        return load_trajectory(path, columns=columns, sample_rate_hz=settings.sample_rate_hz,
                               neutral_calibration_s=settings.neutral_calibration_s,
                               max_gap_s=recording.max_gap_s, on_gap=recording.on_gap,
                               min_segment_s=recording.min_segment_s,
                               start_s=recording.start_s, end_s=recording.end_s,
                               neutral_from=recording.neutral_from,
                               lowpass_hz=settings.lowpass_hz,
                               a4_mm=settings.anthropometry.a4_mm,
                               sensor_origin_mm=settings.sensor_origin_mm, report=report)
    except TrajectoryError as error:
        raise StudyError(str(error)) from None


def worth_loading_ahead(settings) -> bool:
    """Whether the recording goes to the columnar reader (the careful reader of a short
    one is pure Python: on a thread it would only take turns with the imports)."""
    return bool(settings.trajectory) and columnar_candidate(settings.trajectory)


class TrajectoryAhead:
    """``load_study_trajectory(settings)`` started on a thread; ``take(report)`` waits
    for it, passes its notes to ``report`` and returns the trajectory or raises its
    error, as the plain call would have."""

    def __init__(self, settings):
        self.settings = settings
        self._notes, self._result, self._error = [], None, None
        self._thread = threading.Thread(target=self._load, name="misalign-trajectory",
                                        daemon=True)
        self._thread.start()

    def _load(self):
        try:
            self._result = load_study_trajectory(self.settings, report=self._notes.append)
        except Exception as error:  # raised again by take(), in the study's thread
            self._error = error

    def take(self, report=None) -> Trajectory:
        self._thread.join()
        if report is not None:
            for note in self._notes:
                report(note)
        if self._error is not None:
            raise self._error
        return self._result
