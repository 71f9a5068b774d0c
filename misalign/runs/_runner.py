"""Running studies: trajectory -> wrist model -> plant -> level -> readout -> metrics.

The library behind ``python -m misalign.study`` and ``python -m misalign.view`` (they
only parse arguments and report errors; see ``misalign.cli._common``). A study is one or more
cases: every selected design on the same trajectory and settings, for every selected
d2 model and human model. ``run_study`` returns the cases; ``write_study`` writes one case's files,
``misalign.runs._comparison`` the comparison of several.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from misalign.d2 import (
    D2DomainError,
    D2ImplausibleError,
    D2PoleError,
    d2_model_by_name,
    sensitivity,
)
from misalign.levels._case import EvaluationError, LevelError, PlantTrajectory, StudyCase
from misalign.levels._pipeline import (
    evaluate_case,
    prepare_case,
    refuse_non_finite,
    tuning_objective,
)
from misalign.levels._readout import Loads
from misalign.levels._segments import recording_columns, with_segment_rates
from misalign.plant._settings import validate_settings
from misalign.plant.designs import design_by_name
from misalign.runs._recording import StudyError, load_study_trajectory
from misalign.runs._rud_dependence import rud_dependence_metrics, rud_dependence_text
from misalign.runs._selection import Selection
from misalign.runs._summary import summary_of, versions  # noqa: F401 (re-exported)
from misalign.settings._study import StudySettings
from misalign.trajectory import Trajectory
from misalign.trajectory.motion import WristMotion, wrist_motion
from misalign.util._errors import InputError, one_line

# What the user must know when a study runs on the paper's printed regression.
PAPER_READING_NOTES = {
    "published-extension-positive": "d2 model: Yu & Xu's eq. (fit_d) read with FE "
    "extension-positive; as printed "
    "(flexion-positive, Table I) it has a pole inside the protocol range and rises "
    "with flexion, against the paper's own text (see docs/physics.md)",
}


@dataclass
class StudyRun:
    """One case of a study: a design and a d2 model on the study's trajectory."""

    settings: StudySettings
    design: object
    trajectory: Trajectory
    motion: WristMotion
    case: StudyCase
    plant_trajectory: PlantTrajectory
    loads: Loads
    metrics: dict
    d2_model_name: str
    level: str
    # The d2 model's domain evaluation and sensitivity (empty when d2 was measured).
    d2_facts: dict = dataclasses.field(default_factory=dict)

    @property
    def exo_centre_mm(self):
        return self.case.centre_mm

    @property
    def human_name(self):
        return self.case.human_model.name


def prepare_motion(
    settings: StudySettings, trajectory: Trajectory, d2_model_name=None, report=None
):
    """(motion, aligned exo centre mm, d2 model, its name): the wrist-model stage."""
    name = d2_model_name or settings.d2_model
    try:
        d2_model = d2_model_by_name(name)
    except ValueError as error:
        raise StudyError(str(error)) from None
    try:
        motion = wrist_motion(
            trajectory.time_s,
            trajectory.rud_rad,
            trajectory.fe_rad,
            d2_model=d2_model,
            d2_mm=trajectory.d2_mm,
            outside_domain=settings.outside_domain,
        )
    except (D2PoleError, D2DomainError, D2ImplausibleError) as error:
        where = ""
        if getattr(error, "index", None) is not None:
            where = f" at t = {trajectory.time_s[error.index]:.3f} s"
        advice = ""
        message = one_line(error)
        if isinstance(error, D2PoleError):
            # The library's advice (allow_pole=True) is not a flag of the study.
            message = message.replace("; pass allow_pole=True to evaluate anyway", "")
            advice = (
                "; --outside-domain extend (the default) or clamp keeps the model "
                "inside its domain, away from the pole"
            )
        if isinstance(error, D2DomainError):
            advice = (
                "; --outside-domain extend (the default) continues the law beyond its "
                "domain, bounded (such samples are marked in the outputs)"
            )
        raise StudyError(
            f"{trajectory.source}: d2 model {name!r} is unusable on this "
            f"trajectory{where}: {message}{advice}"
        ) from None
    # A recording split at its gaps: rates within each segment (misalign.levels._segments).
    motion = with_segment_rates(motion, trajectory.segments)
    evaluation = motion.d2_evaluation
    if report is not None and evaluation is not None and evaluation.n_outside:
        first = evaluation.first_outside
        treatment = {
            "extend": "given the law's bounded extension beyond its domain "
            f"(at most {evaluation.summary()['max_extension_mm']:.2f} mm "
            "added)",
            "clamp": "evaluated at their projection onto the domain",
            "extrapolate": "extrapolated",
        }[settings.outside_domain]
        report(
            f"d2 model {name}: {evaluation.n_outside} of {evaluation.n_samples} samples "
            f"({100 * evaluation.fraction_outside:.1f} %) lie outside its domain of "
            f"validity (first at t = {trajectory.time_s[first]:.3f} s) and were "
            f"{treatment}; they are marked in the d2_outside_domain column"
        )
    if settings.exo.centre_mm is not None:
        centre_mm = settings.exo.centre_mm
    else:
        # Aligned at neutral: where the wrist's centre is with both angles zero.
        centre_mm = motion.neutral_d2_mm
    return motion, centre_mm, d2_model, getattr(d2_model, "name", name)


def run_case(
    settings: StudySettings,
    design,
    trajectory: Trajectory,
    *,
    d2_model_name=None,
    fallback=False,
    report=None,
    level: str | None = None,
    rud_dependence: bool = True,
) -> StudyRun:
    """One design with one d2 model on a loaded trajectory (at ``level``, by default
    the settings'). ``rud_dependence``: also run it with RUD = 0 and add how much of
    the hand strap's load RUD makes (``misalign.runs._rud_dependence``)."""
    level = level or settings.level
    motion, centre_mm, d2_model, d2_name = prepare_motion(
        settings, trajectory, d2_model_name, report=report
    )
    try:
        case = prepare_case(
            design,
            settings,
            motion,
            d2_model=d2_model,
            centre_mm=centre_mm,
            objective=tuning_objective(settings, motion, level),
        )
        # Checked for finite results after the design's notes are told, as they explain
        # what a refused result came from.
        result = evaluate_case(
            case,
            level,
            fallback=fallback,
            segments=trajectory.segments,
            report=report,
            check_finite=False,
        )
    except LevelError as error:
        raise StudyError(str(error)) from None
    if report is not None:
        for note in case.preparation.notes:
            report(note)
    refuse_non_finite(design, result.level, motion, result.loads, result.metrics)
    d2_facts = {}
    if motion.d2_evaluation is not None:
        d2_facts = {
            "domain": motion.d2_evaluation.summary(),
            "sensitivity": sensitivity(d2_model, motion.rud_rad, motion.fe_rad).summary(),
        }
    if rud_dependence:

        def rerun(zeroed):
            return run_case(
                settings,
                design,
                zeroed,
                d2_model_name=d2_model_name,
                fallback=fallback,
                level=level,
                rud_dependence=False,
            ).metrics

        result.metrics.update(rud_dependence_metrics(trajectory, result.metrics, rerun))
    return StudyRun(
        settings=settings,
        design=design,
        trajectory=trajectory,
        motion=motion,
        case=case,
        plant_trajectory=result.plant_trajectory,
        loads=result.loads,
        metrics=result.metrics,
        d2_model_name=d2_name,
        level=result.level,
        d2_facts=d2_facts,
    )


def run_study(
    settings: StudySettings, report=None, *, fallback=False, trajectory: Trajectory | None = None
) -> list:
    """Every selected design x d2 model on the study's trajectory; a list of StudyRun.

    ``trajectory``: the settings' recording, already loaded (the viewer's re-runs).

    A design with passive degrees of freedom asked for the kinematic level runs at the
    quasi-static level instead (with a note) in a comparison or when ``fallback``; a
    single design on its own is refused, since the user asked for a level it cannot
    have."""
    settings = validate_settings(settings)
    selection = Selection.of(settings)
    designs = [design_by_name(name) for name in selection.designs]
    d2_names = list(selection.d2_models)
    humans = selection.humans
    comparison = fallback or selection.is_comparison
    # Everything that can be refused is checked before any note or any case runs.
    for name in d2_names:
        try:
            d2_model_by_name(name)
        except ValueError as error:
            raise StudyError(str(error)) from None
    passive = [d for d in designs if case_has_passive(d, settings)]
    if settings.level == "kinematic" and passive and not comparison:
        from misalign.levels._kinematic import passive_description
        from misalign.plant._system import system_for

        system = system_for(
            passive[0], settings.resolved_mount, settings.drive, settings.gravity_in_forearm_m_s2
        )
        raise StudyError(
            f"level kinematic needs every degree of freedom prescribed; "
            f"{passive[0].name} has {passive_description(system)} "
            "(use --level quasi-static or dynamic)"
        )
    if trajectory is None:
        trajectory = load_study_trajectory(settings, report=report)
    if trajectory.d2_mm is None:
        d2_names = usable_d2_models(
            settings, trajectory, d2_names, skip_unusable=selection.all_d2_models, report=report
        )
    if report is not None and trajectory.d2_mm is None:
        for name in d2_names:
            if name in PAPER_READING_NOTES:
                report(PAPER_READING_NOTES[name])
    level = settings.level
    if comparison and settings.level == "kinematic" and passive:
        # Like for like: every case at the lowest level all of them can run, not the
        # fully prescribed ones kinematic (with the straps' damping) beside the passive
        # ones quasi-static (without). The settings keep the level asked for.
        level = "quasi-static"
        if report is not None:
            report(
                "level kinematic needs every degree of freedom prescribed, and "
                f"{', '.join(d.name for d in passive)} ha{'s' if len(passive) == 1 else 've'} "
                "passive joints: every design runs at the quasi-static level, the lowest "
                "level all of them can run (--level dynamic for all at the dynamic level)"
            )
    runs = []
    for d2_name in d2_names:
        for human in humans:
            case_settings = dataclasses.replace(settings, d2_model=d2_name, human=human)
            for design in designs:
                runs.append(
                    run_case(
                        case_settings,
                        design,
                        trajectory,
                        d2_model_name=d2_name,
                        fallback=comparison,
                        report=report,
                        level=level,
                    )
                )
    return runs


def usable_d2_models(settings, trajectory, names, *, skip_unusable, report=None):
    """The d2 models that can be evaluated on the trajectory. Asked by name, an unusable
    one is an error; under ``--d2-model all`` (which includes the paper's printed law,
    with its pole, as a demonstration) it is left out with a note."""
    usable = []
    for name in names:
        try:
            prepare_motion(settings, trajectory, name)
        except StudyError as error:
            if not skip_unusable:
                raise
            if report is not None:
                report(f"--d2-model all: left out {name}: {one_line(error)}")
            continue
        usable.append(name)
    if not usable:
        raise StudyError(f"{trajectory.source}: no d2 model is usable on this trajectory")
    return usable


def case_has_passive(design, settings) -> bool:
    from misalign.plant._system import system_for

    system = system_for(
        design, settings.resolved_mount, settings.drive, settings.gravity_in_forearm_m_s2
    )
    return system.has_passive_dofs


def plot_title(run: StudyRun) -> str:
    return (
        f"{run.design.name}, {run.settings.mode} ({run.case.system.mount} mount), "
        f"{run.level}; human {run.human_name}, d2 model {run.d2_model_name}"
    )


def fill_case_directory(run: StudyRun, directory):
    from misalign.runs._pressure_map import strap_patches
    from misalign.runs._report import timeseries_columns, write_case_files

    columns = recording_columns(
        timeseries_columns(run.motion, run.loads, run.settings, run.case.centre_offset_mm),
        run.trajectory,
    )
    write_case_files(
        directory,
        columns=columns,
        summary=summary_of(run, headline(run.metrics)),
        plot_title=plot_title(run),
        timeseries_format=run.settings.timeseries_format,
        pressure_maps=strap_patches(run.loads),
    )


def write_study(run: StudyRun, out_dir) -> Path:
    """One case's files, atomically, into out_dir."""
    from misalign.runs._output import replace_directory, study_inputs

    return replace_directory(
        out_dir,
        lambda staging: fill_case_directory(run, staging),
        inputs=study_inputs(run.settings),
    )


def headline(metrics: dict) -> str:
    """The hand strap's answer in one line, with how much of it rests on the d2 model's
    extension beyond its domain of validity."""
    inside = metrics.get("hand_force_peak_inside_domain_n")
    inside_text = "no sample inside" if inside is None else f"{inside:.2f} N"
    spike = "an isolated sample" if metrics.get("hand_force_peak_isolated") else "sustained"
    outside = metrics.get("d2_outside_domain_fraction", 0.0)
    near = metrics.get("hand_force_near_peak_outside_domain_fraction", 0.0)
    return (
        f"hand strap: force p95 {metrics['hand_force_p95_n']:.2f} N, peak "
        f"{metrics['hand_force_peak_n']:.2f} N at t = {metrics['hand_force_peak_time_s']:.2f} s "
        f"({spike}), peak inside the d2 model's domain {inside_text}; outside the domain: "
        f"{100 * outside:.1f} % of the samples, {100 * near:.1f} % of the time near the peak"
        f"{rud_dependence_text(metrics)}"
    )


def _cell(value) -> str:
    if isinstance(value, bool):
        return f"{'yes' if value else 'no':>10}"
    if isinstance(value, float):
        return f"{value:10.4f}"
    return f"{'-' if value is None else value:>10}"


def format_metrics(run: StudyRun) -> str:
    rows = [(key, value) for key, value in run.metrics.items() if not isinstance(value, dict)]
    width = max(len(key) for key, _ in rows)
    lines = [
        f"misalign study: {run.design.name}, {run.settings.mode} "
        f"({run.case.system.mount} mount), {run.level}, human {run.human_name}, "
        f"d2 model {run.d2_model_name}, "
        f"{run.motion.samples} samples, exo centre {run.exo_centre_mm:.2f} mm",
        f"  {headline(run.metrics)}",
    ]
    if run.level == "dynamic":
        from misalign.levels._stepper import describe_step

        lines.append(f"  {describe_step(run.plant_trajectory.diagnostics)}")
    lines += [f"  {key:<{width}}  {_cell(value)}" for key, value in rows]
    return "\n".join(lines)


# Every error a command reports as one line with exit status 2 (bad input or numerical
# trouble); anything else is a bug and keeps its traceback.
INPUT_ERRORS = (InputError, EvaluationError)
