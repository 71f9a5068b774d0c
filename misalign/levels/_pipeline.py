"""The one case pipeline: a prepared case -> its level -> plant trajectory -> loads ->
metrics, checked finite. A single study, a comparison, a study file's cases and a
design's optimiser all evaluate a case through ``evaluate_case``.

``prepare_case`` resolves a design for a study (an optimising design searches its
parameters with ``tuning_objective``, which evaluates each candidate the same way).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from misalign.levels._case import EvaluationError, PlantTrajectory, StudyCase, case_with
from misalign.levels._evaluate import case_level, evaluate
from misalign.levels._metrics import study_metrics
from misalign.levels._readout import Loads, read_loads
from misalign.levels._segments import evaluate_by_segment
from misalign.plant.designs import Preparation
from misalign.trajectory.motion import WristMotion


@dataclass(frozen=True)
class CaseResult:
    """What a case's evaluation gives: the level it ran at, and at that level its plant
    trajectory, the loads read from it and the metrics of those loads."""

    level: str
    plant_trajectory: PlantTrajectory
    loads: Loads
    metrics: dict


def evaluate_case(
    case: StudyCase,
    requested_level: str,
    *,
    fallback: bool,
    segments=None,
    report=None,
    check_finite: bool = True,
) -> CaseResult:
    """Evaluate a prepared case at ``requested_level``.

    ``fallback``: a design with passive degrees of freedom asked for the kinematic level
    runs quasi-static instead of being refused. ``segments`` (the recording's
    ``(start, stop)`` sample ranges): evaluated segment by segment when there are
    several, or when time does not start at 0 (a window: the dynamic level simulates
    from t = 0 on the motion's own time base). ``check_finite``: refuse a result that is
    not finite (EvaluationError naming the quantity and its time)."""
    level = case_level(case, requested_level, fallback=fallback)
    if segments is not None and (len(segments) > 1 or case.motion.time_s[0] != 0.0):
        plant_trajectory, loads = evaluate_by_segment(case, level, segments, report=report)
    else:
        plant_trajectory = evaluate(case, level, report=report)
        loads = read_loads(case, plant_trajectory)
    metrics = study_metrics(case.motion, loads, case.settings, case.centre_offset_mm)
    metrics.update(step_metrics(plant_trajectory.diagnostics))
    if check_finite:
        refuse_non_finite(case.design, level, case.motion, loads, metrics)
    return CaseResult(level=level, plant_trajectory=plant_trajectory, loads=loads, metrics=metrics)


def step_metrics(diagnostics: dict) -> dict:
    """The compiled dynamic stepper's step and error estimate as metrics (a study
    file's rows keep them), or nothing for the other levels and engines."""
    if diagnostics.get("engine") != "compiled":
        return {}
    return {
        "dynamic_time_step_s": float(diagnostics["time_step_s"]),
        "dynamic_error_estimate_n": float(diagnostics["error_estimate_n"]),
        "dynamic_error_estimate_m": float(diagnostics["error_estimate_m"]),
    }


def refuse_non_finite(design, level: str, motion: WristMotion, loads: Loads, metrics: dict) -> None:
    """Every number that leaves a case is finite: an output that would not be is a
    refused run (naming the quantity and the first time), never a written one."""
    arrays = {
        "hand strap force": loads.hand.force_n,
        "hand strap displacement": loads.hand.displacement_m,
        "forearm load": loads.forearm.force_n,
        "forearm moment": loads.forearm.torque_nm,
        "d2": motion.d2_mm,
    }
    arrays.update({f"{joint.name} effort": joint.effort for joint in loads.joints})
    for name, values in arrays.items():
        finite = np.isfinite(np.asarray(values, dtype=float))
        if not finite.all():
            row = int(np.argmin(finite.reshape(len(finite), -1).all(axis=1)))
            raise EvaluationError(
                f"{design.name} at the {level} level: {name} is not finite "
                f"at t = {motion.time_s[row]:.3f} s (sample {row}); check "
                "the settings for values out of physical range"
            )
    for key, value in metrics.items():
        if isinstance(value, float) and not np.isfinite(value):
            raise EvaluationError(
                f"{design.name} at the {level} level: metric {key} is not "
                "finite; check the settings for values out of physical range"
            )


def tuning_objective(settings, motion, level="quasi-static"):
    """objective(design, parameters, centre_mm) -> metrics of a candidate on the motion,
    at the study's level (the dynamic level tunes on its quasi-static limit). A
    candidate's non-finite metrics are the optimiser's to rank, not a refusal."""
    tuning_level = "quasi-static" if level == "dynamic" else level

    def objective(design, parameters, centre_mm):
        case = case_with(design, settings, motion, Preparation(parameters, centre_mm))
        return evaluate_case(case, tuning_level, fallback=True, check_finite=False).metrics

    return objective


def prepare_case(
    design, settings, motion: WristMotion, *, d2_model, centre_mm, objective=None
) -> StudyCase:
    """Resolve the design for this study and write everything into a plant context.

    ``objective`` evaluates candidates for a design that optimises its parameters
    (default: its metrics at the study's level, ``tuning_objective``)."""
    parameters = settings.parameters_of(design)
    if objective is None:
        objective = tuning_objective(settings, motion, settings.level)
    preparation = design.prepare(
        parameters, centre_mm=centre_mm, motion=motion, d2_model=d2_model, objective=objective
    )
    return case_with(design, settings, motion, preparation)
