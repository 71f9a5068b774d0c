"""The evaluation levels: one case (a design on one motion), the kinematic, quasi-static
and dynamic levels that each return a plant trajectory, the one readout that turns it
into loads, metrics, segments and Drake's per-sample oracle."""

from misalign.util._lazy import lazy_exports

_EXPORTS = {
    "CaseResult": "_pipeline",
    "EvaluationError": "_case",
    "JointReading": "_readout",
    "LevelError": "_case",
    "Loads": "_readout",
    "PlantTrajectory": "_case",
    "StrapLoads": "_readout",
    "StudyCase": "_case",
    "case_level": "_evaluate",
    "case_with": "_case",
    "evaluate": "_evaluate",
    "evaluate_by_segment": "_segments",
    "evaluate_case": "_pipeline",
    "evaluate_kinematic": "_kinematic",
    "evaluate_per_sample": "_oracle",
    "prepare_case": "_pipeline",
    "read_loads": "_readout",
    "refuse_non_finite": "_pipeline",
    "simulate": "_dynamic",
    "solve_quasi_static": "_quasistatic",
    "study_metrics": "_metrics",
    "tuning_objective": "_pipeline",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
