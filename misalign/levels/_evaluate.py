"""The three evaluation levels behind one call.

``evaluate(case, level)`` returns the case's PlantTrajectory at ``kinematic``
(``misalign.levels._kinematic``), ``quasi-static`` (``misalign.levels._quasistatic``) or ``dynamic``
(``misalign.levels._dynamic``). A design with passive degrees of freedom cannot run at the
kinematic level: ``case_level`` refuses it, or in a comparison falls back to the
quasi-static level.
"""

from __future__ import annotations

from misalign.levels._case import PlantTrajectory, StudyCase
from misalign.levels._kinematic import evaluate_kinematic
from misalign.levels._quasistatic import solve_quasi_static


def evaluate(case: StudyCase, level: str, report=None) -> PlantTrajectory:
    """The plant trajectory of a case at a level (``report``: progress of long runs)."""
    if level == "kinematic":
        return evaluate_kinematic(case)
    if level == "quasi-static":
        return solve_quasi_static(case)
    if case.settings.engine == "compiled":
        from misalign.levels._stepper import step_dynamics

        return step_dynamics(case, report=report)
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
