"""A recording split at its gaps, evaluated segment by segment.

A Trajectory of several segments (misalign.trajectory: split at gaps longer than
``max_gap_s``) is one motion in the recording's own time, but no level may run across a
gap: rates come from each segment's own samples, the quasi-static level restarts from
its equilibrium guess and the dynamic level from rest on the straps at each segment's
first sample (each segment is a motion on its own time base, starting at 0), and the
results are put back together in the recording's time, so that metrics cover all the
segments. A one-segment recording takes none of this: it runs as it always did.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from misalign.levels._case import PlantTrajectory, case_with
from misalign.levels._evaluate import evaluate
from misalign.levels._readout import Loads, StrapLoads, read_loads
from misalign.trajectory.motion import WristMotion, signal_rate

__all__ = ["with_segment_rates", "evaluate_by_segment", "recording_columns"]

_PER_SAMPLE = (
    "time_s",
    "d2_mm",
    "rud_rad",
    "fe_rad",
    "d2_rate_mm_s",
    "rud_rate_rad_s",
    "fe_rate_rad_s",
)


def with_segment_rates(motion: WristMotion, segments) -> WristMotion:
    """The motion with its rates differentiated within each segment, never across a gap."""
    if len(segments) == 1:
        return motion

    def rate(values):
        return np.concatenate(
            [signal_rate(values[start:stop], motion.time_s[start:stop]) for start, stop in segments]
        )

    return dataclasses.replace(
        motion,
        d2_rate_mm_s=rate(motion.d2_mm),
        rud_rate_rad_s=rate(motion.rud_rad),
        fe_rate_rad_s=rate(motion.fe_rad),
    )


def segment_motion(motion: WristMotion, start, stop) -> WristMotion:
    """Samples start..stop of the motion as a motion of its own, time from 0."""
    changes = {name: np.asarray(getattr(motion, name))[start:stop] for name in _PER_SAMPLE}
    changes["time_s"] = changes["time_s"] - motion.time_s[start]
    outside = motion.d2_outside_domain
    return dataclasses.replace(
        motion,
        **changes,
        d2_evaluation=None,
        d2_outside_domain=None if outside is None else outside[start:stop],
    )


def evaluate_by_segment(case, level, segments, report=None):
    """(PlantTrajectory, Loads) of the whole motion, each segment evaluated on its own
    (the case's resolved design parameters and centre kept: a tuned design is tuned once,
    on all segments)."""
    parts = []
    for start, stop in segments:
        piece = case_with(
            case.design,
            case.settings,
            segment_motion(case.motion, start, stop),
            _segment_preparation(case.preparation, case.motion.samples, start, stop),
        )
        trajectory = evaluate(piece, level, report=report)
        parts.append((trajectory, read_loads(piece, trajectory)))
    return (
        _joined_trajectories([t for t, _ in parts], case.motion.time_s, level),
        _joined_loads([loads for _, loads in parts]),
    )


def _segment_preparation(preparation, samples, start, stop):
    """The design's preparation for samples start..stop: per-sample drive-law inputs
    (e.g. active_d2's d2 estimate) cut to the segment, everything else as resolved."""
    inputs = {
        name: (
            value[start:stop]
            if isinstance(value, np.ndarray) and value.shape[:1] == (samples,)
            else value
        )
        for name, value in preparation.law_inputs.items()
    }
    return dataclasses.replace(preparation, law_inputs=inputs)


def _joined_trajectories(parts, time_s, level) -> PlantTrajectory:
    diagnostics = {}
    for part in parts:
        for key, value in part.diagnostics.items():
            if isinstance(value, (bool, np.bool_)):
                # A flag holds for the whole only if it holds for every segment.
                diagnostics[key] = bool(diagnostics.get(key, True) and value)
            elif isinstance(value, str):
                diagnostics.setdefault(key, value)
            elif isinstance(value, (int, float, np.integer, np.floating)):
                # Steps add up; everything else (iteration counts, step limits) is the
                # worst segment's.
                diagnostics[key] = (
                    diagnostics.get(key, 0) + value
                    if key == "steps"
                    else max(diagnostics.get(key, value), value)
                )
    diagnostics["segments"] = len(parts)
    return PlantTrajectory(
        time_s=time_s,
        positions=np.concatenate([p.positions for p in parts]),
        velocities=np.concatenate([p.velocities for p in parts]),
        efforts=np.concatenate([p.efforts for p in parts]),
        level=level,
        diagnostics=diagnostics,
    )


def _joined_strap(straps) -> StrapLoads:
    return StrapLoads(
        *(
            np.concatenate([getattr(strap, name) for strap in straps])
            for name in ("displacement_m", "force_n", "torque_nm")
        )
    )


def _joined_loads(parts) -> Loads:
    first = parts[0]
    joints = []
    for k, joint in enumerate(first.joints):
        readings = [part.joints[k] for part in parts]
        joints.append(
            dataclasses.replace(
                joint,
                position=np.concatenate([r.position for r in readings]),
                effort=np.concatenate([r.effort for r in readings]),
                follows=None
                if joint.follows is None
                else np.concatenate([r.follows for r in readings]),
            )
        )
    rotation = translation = None
    if first.base_rotation_vector_rad is not None:
        rotation = np.concatenate([part.base_rotation_vector_rad for part in parts])
        translation = np.concatenate([part.base_translation_m for part in parts])
    return Loads(
        hand=_joined_strap([p.hand for p in parts]),
        forearm=_joined_strap([p.forearm for p in parts]),
        forearm_is_mount=first.forearm_is_mount,
        joints=tuple(joints),
        base_rotation_vector_rad=rotation,
        base_translation_m=translation,
    )


def recording_columns(columns: dict, trajectory) -> dict:
    """The time-series columns with the recording's own: ``segment`` (0, 1, ... after
    ``time_s``) and ``angle_clamped`` (1 where a range clamp touched the sample, after
    ``fe_deg``)."""
    clamped = (
        np.zeros(trajectory.samples, dtype=np.int64)
        if trajectory.clamped is None
        else trajectory.clamped.astype(np.int64)
    )
    result = {}
    for name, values in columns.items():
        result[name] = values
        if name == "time_s":
            result["segment"] = trajectory.segment_index
        if name == "fe_deg":
            result["angle_clamped"] = clamped
    return result
