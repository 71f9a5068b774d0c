"""The three evaluation levels behind one call, and what a design's optimiser evaluates.

``evaluate(case, level)`` returns the case's PlantTrajectory at ``kinematic``
(``misalign.levels._kinematic``), ``quasi-static`` (``misalign.levels._quasistatic``) or ``dynamic``
(``misalign.levels._dynamic``). A design with passive degrees of freedom cannot run at the
kinematic level: ``case_level`` refuses it, or in a comparison falls back to the
quasi-static level.
"""

from __future__ import annotations

from misalign.levels._case import PlantTrajectory, StudyCase, case_with
from misalign.trajectory.motion import WristMotion
from misalign.plant.designs import Preparation
from misalign.levels._kinematic import evaluate_kinematic
from misalign.levels._metrics import study_metrics
from misalign.levels._quasistatic import solve_quasi_static
from misalign.levels._readout import read_loads


def evaluate(case: StudyCase, level: str, report=None) -> PlantTrajectory:
    """The plant trajectory of a case at a level (``report``: progress of long runs)."""
    if level == "kinematic":
        return evaluate_kinematic(case)
    if level == "quasi-static":
        return solve_quasi_static(case)
    from misalign.levels._dynamic import simulate
    return simulate(case, report=report)


def case_level(case: StudyCase, requested: str, *, fallback: bool) -> str:
    """The level a case runs at (``fallback``: kinematic becomes quasi-static for a
    design with passive degrees of freedom instead of being refused)."""
    if requested == "kinematic" and case.system.has_passive_dofs:
        if fallback:
            return "quasi-static"
        evaluate_kinematic(case)  # raises LevelError with the reason
    return requested


def tuning_objective(settings, motion, level="quasi-static"):
    """objective(design, parameters, centre_mm) -> metrics of a candidate on the motion,
    at the study's level (the dynamic level tunes on its quasi-static limit)."""
    tuning_level = "quasi-static" if level == "dynamic" else level

    def objective(design, parameters, centre_mm):
        case = case_with(design, settings, motion, Preparation(parameters, centre_mm))
        loads = read_loads(case, evaluate(case, case_level(case, tuning_level, fallback=True)))
        return study_metrics(motion, loads, settings, case.centre_offset_mm)

    return objective


def prepare_case(design, settings, motion: WristMotion, *, d2_model, centre_mm,
                 objective=None) -> StudyCase:
    """Resolve the design for this study and write everything into a plant context.

    ``objective`` evaluates candidates for a design that optimises its parameters
    (default: its metrics at the study's level, ``tuning_objective``)."""
    parameters = settings.parameters_of(design)
    if objective is None:
        objective = tuning_objective(settings, motion, settings.level)
    preparation = design.prepare(parameters, centre_mm=centre_mm, motion=motion,
                                 d2_model=d2_model, objective=objective)
    return case_with(design, settings, motion, preparation)
