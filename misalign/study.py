"""Strap displacement and strap forces of a wrist exoskeleton driven along a recorded
wrist motion, when the human wrist's rotation centre moves (Yu & Xu's d2) and the
device's joint axes stay where they were aligned.

The human wrist is the paper's improved chain (prismatic d2 along the forearm, radio-
ulnar deviation, flexion-extension, hand), the exoskeleton a design from the registry,
the two joined by compliant cuffs (Drake LinearBushingRollPitchYaw). The recording's
angles drive both; d2 comes from a d2 model (or the recording's own d2 column).

Writes timeseries.csv (one row per sample), summary.json (metrics, versions, every
parameter) and strap_loads.png into --out, and prints the metrics.

Example:
    python -m misalign.study --design fixed_axis
    python -m misalign.study --design fixed_axis --mode human-led --level dynamic
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from misalign import __version__
from misalign.d2 import D2_MODEL_NAMES, D2PoleError, d2_model_by_name
from misalign.designs import DESIGNS, design_by_name
from misalign.evaluation import EvaluationError, EvaluationResult, evaluate_kinematic
from misalign.metrics import study_metrics
from misalign.motion import WristMotion, wrist_motion
from misalign.settings import (LEVELS, MODES, SettingsError, StudySettings, load_settings,
                               validate)
from misalign.trajectory import (Trajectory, TrajectoryError, default_trajectory_path,
                                 load_trajectory)


# What the user must know when a study runs on the paper's printed regression.
PAPER_READING_NOTES = {
    "published-extension-positive":
        "d2 model: Yu & Xu's eq. (fit_d) read with FE extension-positive; as printed "
        "(flexion-positive, Table I) it has a pole inside the protocol range and rises "
        "with flexion, against the paper's own text (see README)",
}


class StudyError(ValueError):
    """Bad input to a study; the message is one line naming the file, row or field."""


@dataclass
class StudyRun:
    settings: StudySettings
    trajectory: Trajectory
    motion: WristMotion
    exo_centre_mm: float
    result: EvaluationResult
    metrics: dict
    d2_model_name: str


def _versions():
    import importlib.metadata
    versions = {"misalign": __version__, "python": sys.version.split()[0]}
    for package in ("drake", "numpy", "scipy"):
        try:
            versions[package] = importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:
            versions[package] = "unknown"
    return versions


def load_study_trajectory(settings: StudySettings, report=None) -> Trajectory:
    from misalign.trajectory import parse_column_mapping
    path = settings.trajectory or default_trajectory_path()
    columns = parse_column_mapping(settings.columns) if settings.columns else None
    return load_trajectory(path, columns=columns, sample_rate_hz=settings.sample_rate_hz,
                           neutral_calibration_s=settings.neutral_calibration_s,
                           lowpass_hz=settings.lowpass_hz,
                           a4_mm=settings.anthropometry.a4_mm,
                           sensor_origin_mm=settings.sensor_origin_mm, report=report)


def prepare_motion(settings: StudySettings, trajectory: Trajectory):
    """(motion, exo_centre_mm, d2 model name): the wrist-model stage of a study."""
    try:
        d2_model = d2_model_by_name(settings.d2_model)
    except ValueError as error:
        raise StudyError(str(error)) from None
    try:
        motion = wrist_motion(trajectory.time_s, trajectory.rud_rad, trajectory.fe_rad,
                              d2_model=d2_model, d2_mm=trajectory.d2_mm)
    except D2PoleError as error:
        where = ""
        if getattr(error, "index", None) is not None:
            where = f" at t = {trajectory.time_s[error.index]:.3f} s"
        raise StudyError(f"{trajectory.source}: d2 model {settings.d2_model!r} is unusable "
                         f"on this trajectory{where}: {str(error).splitlines()[0]}") from None
    if settings.exo.centre_mm is not None:
        centre_mm = settings.exo.centre_mm
    else:
        # Aligned at neutral: where the wrist's centre is with both angles zero.
        centre_mm = float(np.asarray(d2_model(np.zeros(1), np.zeros(1)))[0])
    return motion, centre_mm, getattr(d2_model, "name", settings.d2_model)


def evaluate(settings: StudySettings, motion: WristMotion, exo_centre_mm: float):
    """The evaluation stage at the settings' level."""
    from pydrake.multibody.plant import MultibodyPlant

    from misalign.plant import add_wrist_and_exo
    design = design_by_name(settings.design)
    if settings.level == "dynamic":
        from misalign.simulation import simulate
        initial_base_pose = initial_angles = None
        if settings.mode == "human-led":
            # Start the device at rest on its straps, not dropped from the aligned pose.
            from misalign.quasistatic import equilibrium_at_start
            initial_base_pose, initial_angles = equilibrium_at_start(
                settings=settings, design=design, exo_centre_mm=exo_centre_mm, motion=motion)
        return simulate(design=design, mode=settings.mode, settings=settings,
                        exo_centre_mm=exo_centre_mm, motion=motion,
                        initial_base_pose=initial_base_pose,
                        initial_exo_angles_rad=initial_angles)
    system = add_wrist_and_exo(MultibodyPlant(0.0), design=design, mode=settings.mode,
                               settings=settings, exo_centre_mm=exo_centre_mm)
    if settings.level == "kinematic":
        return evaluate_kinematic(system, motion)
    from misalign.quasistatic import solve_quasi_static
    return solve_quasi_static(system, motion)


def run_study(settings: StudySettings, report=None) -> StudyRun:
    """trajectory -> wrist model -> plant -> evaluation -> metrics, no files written."""
    validate(settings)
    if settings.design not in DESIGNS:
        raise StudyError(f"unknown design {settings.design!r} "
                         f"(known: {', '.join(sorted(DESIGNS))})")
    if settings.level == "kinematic" and settings.mode != "robot-led":
        raise StudyError("level kinematic needs mode robot-led: human-led the device has "
                         "passive degrees of freedom (use --level quasi-static or dynamic)")
    try:
        trajectory = load_study_trajectory(settings, report=report)
    except TrajectoryError as error:
        raise StudyError(str(error)) from None
    motion, centre_mm, d2_name = prepare_motion(settings, trajectory)
    if (report is not None and trajectory.d2_mm is None
            and settings.d2_model in PAPER_READING_NOTES):
        report(PAPER_READING_NOTES[settings.d2_model])
    result = evaluate(settings, motion, centre_mm)
    metrics = study_metrics(motion, result, settings, centre_mm)
    return StudyRun(settings=settings, trajectory=trajectory, motion=motion,
                    exo_centre_mm=centre_mm, result=result, metrics=metrics,
                    d2_model_name=d2_name)


def summary_of(run: StudyRun) -> dict:
    diagnostics = {key: value for key, value in run.result.diagnostics.items()
                   if np.ndim(value) == 0}
    return {
        "design": run.settings.design,
        "mode": run.settings.mode,
        "level": run.settings.level,
        "d2_model": run.d2_model_name,
        "d2_source": run.motion.d2_source,
        "trajectory": run.trajectory.source,
        "trajectory_notes": list(run.trajectory.notes),
        "samples": run.motion.samples,
        "duration_s": float(run.motion.time_s[-1] - run.motion.time_s[0]),
        "exo_centre_mm": run.exo_centre_mm,
        "metrics": run.metrics,
        "diagnostics": {key: float(value) if isinstance(value, (float, np.floating)) else value
                        for key, value in diagnostics.items()},
        "versions": _versions(),
        "parameters": run.settings.to_dict(),
    }


def write_study(run: StudyRun, out_dir) -> Path:
    from misalign.report import timeseries_columns, write_outputs
    columns = timeseries_columns(run.motion, run.result, run.settings, run.exo_centre_mm)
    title = (f"{run.settings.design}, {run.settings.mode}, {run.settings.level}; "
             f"d2 model {run.d2_model_name}")
    return write_outputs(out_dir, columns=columns, summary=summary_of(run), plot_title=title)


def format_metrics(run: StudyRun) -> str:
    rows = [(key, value) for key, value in run.metrics.items() if not isinstance(value, dict)]
    width = max(len(key) for key, _ in rows)
    lines = [f"misalign study: {run.settings.design}, {run.settings.mode}, "
             f"{run.settings.level}, d2 model {run.d2_model_name}, "
             f"{run.motion.samples} samples, exo centre {run.exo_centre_mm:.2f} mm"]
    for key, value in rows:
        text = f"{value:10.4f}" if isinstance(value, float) else f"{value:>10}"
        lines.append(f"  {key:<{width}}  {text}")
    return "\n".join(lines)


class OneLineErrorParser(argparse.ArgumentParser):
    """Usage errors as one line and exit status 2, like every other bad input."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_argument_parser():
    parser = OneLineErrorParser(
        prog="python -m misalign.study", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--design", default=None, choices=sorted(DESIGNS),
        help="exoskeleton design. fixed_axis: RUD and FE axes meet at one fixed centre "
             "(aligned with the wrist at neutral) and ignore the moving centre d2")
    parser.add_argument(
        "--trajectory", default=None, metavar="CSV",
        help="recorded wrist motion: time_s plus rud_deg/fe_deg (or _rad), optionally "
             "d2_mm; or fingertip poses. Default: the shipped synthetic protocol trial "
             "(10 FE cycles in 40 s, 10 deg extension to 30 deg flexion)")
    parser.add_argument(
        "--columns", default=None, metavar="MAP",
        help="map our column names to the file's, e.g. "
             "time_s=Timestamp,fe_deg=Flexion,rud_deg=Deviation")
    parser.add_argument(
        "--d2-model", default=None, metavar="NAME|FIT.json",
        help="where the wrist's rotation centre sits as a function of RUD and FE: "
             f"{', '.join(D2_MODEL_NAMES)} (default published-extension-positive: Yu & "
             "Xu's printed regression read with FE extension-positive, the reading that "
             "agrees with their text), or a fit JSON written by python -m misalign.fit")
    parser.add_argument(
        "--mode", default=None, choices=MODES,
        help="robot-led: the exo is rigid on the forearm and its motors drive the wrist, "
             "so all of the misalignment goes into the hand strap; human-led: passive exo "
             "joints and a base floating on the forearm strap, dragged by the hand")
    parser.add_argument(
        "--level", default=None, choices=LEVELS,
        help="kinematic: both sides prescribed, closed form (robot-led only); "
             "quasi-static: passive DOFs balanced by strap springs and gravity, no "
             "inertia; dynamic: Drake simulation with inertia, gravity and strap damping")
    parser.add_argument(
        "--config", default=None, metavar="TOML",
        help="study settings file (anthropometry, strap stiffness and damping, exo masses "
             "and centre, gravity, seed); flags given here override it")
    parser.add_argument(
        "--out", default=None, metavar="DIR",
        help="output directory (default results/DESIGN-MODE-LEVEL)")
    parser.add_argument(
        "--exo-centre-mm", type=float, default=None,
        help="the exo's fixed joint centre along the forearm axis, mm from the radius; "
             "default: where the d2 model puts the wrist's centre at neutral")
    parser.add_argument(
        "--a4-mm", type=float, default=None,
        help="rotation centre to middle fingertip, mm (the paper's a4)")
    parser.add_argument(
        "--sensor-origin-mm", default=None, metavar="X,Y,Z",
        help="for fingertip-pose recordings made in the Leap Motion frame {L}: where the "
             "sensor's origin sits in the wrist frame {0}, mm (the paper's p_0Lorg); "
             "without it, poses are taken to be in {0} already")
    parser.add_argument(
        "--lowpass-hz", type=float, default=None,
        help="zero-phase low-pass cutoff applied to the recording, Hz (no lag)")
    parser.add_argument(
        "--neutral-calibration-s", type=float, default=None,
        help="subtract the mean posture over the first this many seconds (subject at rest)")
    return parser


def settings_from_arguments(arguments) -> StudySettings:
    settings = load_settings(arguments.config) if arguments.config else StudySettings()
    top = {}
    for flag, field in (("design", "design"), ("trajectory", "trajectory"),
                        ("columns", "columns"), ("d2_model", "d2_model"), ("mode", "mode"),
                        ("level", "level"), ("lowpass_hz", "lowpass_hz"),
                        ("neutral_calibration_s", "neutral_calibration_s")):
        value = getattr(arguments, flag)
        if value is not None:
            top[field] = value
    if arguments.sensor_origin_mm is not None:
        try:
            origin = tuple(float(v) for v in arguments.sensor_origin_mm.split(","))
        except ValueError:
            origin = ()
        if len(origin) != 3 or not all(np.isfinite(origin)):
            raise SettingsError(f"command line: --sensor-origin-mm must be three numbers "
                                f"X,Y,Z, got {arguments.sensor_origin_mm!r}")
        top["sensor_origin_mm"] = origin
    if arguments.exo_centre_mm is not None:
        top["exo"] = dataclasses.replace(settings.exo, centre_mm=arguments.exo_centre_mm)
    if arguments.a4_mm is not None:
        top["anthropometry"] = dataclasses.replace(settings.anthropometry,
                                                   a4_mm=arguments.a4_mm)
    return validate(dataclasses.replace(settings, **top), where="command line")


# Every error a command reports as one line with exit status 2 (bad input or numerical
# trouble); anything else is a bug and keeps its traceback.
INPUT_ERRORS = (StudyError, SettingsError, TrajectoryError, EvaluationError, ValueError)


def one_line(error) -> str:
    text = str(error)
    return text.splitlines()[0] if text else type(error).__name__


def run_from_arguments(arguments, report=None) -> StudyRun:
    """The study the parsed command line asks for (flags over --config over defaults)."""
    settings = settings_from_arguments(arguments)
    if arguments.design is None and not arguments.config:
        raise StudyError("--design is required (known: " + ", ".join(sorted(DESIGNS)) + ")")
    return run_study(settings, report=report)


def main(argv=None):
    from misalign.view import add_view_arguments, handle_view_arguments
    parser = add_view_arguments(build_argument_parser())
    arguments = parser.parse_args(argv)

    def notice(message):
        print(f"{parser.prog}: note: {message}", file=sys.stderr)

    from misalign.view import ViewError, check_host
    try:
        if arguments.view:
            # Refuse a non-loopback address before the study runs, not after.
            check_host(arguments.host or "127.0.0.1", arguments.host is not None)
        run = run_from_arguments(arguments, report=notice)
    except (*INPUT_ERRORS, ViewError) as error:
        print(f"{parser.prog}: error: {one_line(error)}", file=sys.stderr)
        return 2
    settings = run.settings
    out_dir = arguments.out or Path("results") / f"{settings.design}-{settings.mode}-{settings.level}"
    write_study(run, out_dir)
    print(format_metrics(run))
    print(f"wrote {Path(out_dir) / 'timeseries.csv'}, summary.json, strap_loads.png")
    handle_view_arguments(arguments, run, out_dir)
    return 0


if __name__ == "__main__":
    sys.exit(main())
