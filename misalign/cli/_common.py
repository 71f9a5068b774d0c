"""The command-line layer shared by ``misalign.study`` and ``misalign.view``.

Argument definitions (with help that explains the physics), the settings they produce,
and the one-line error policy: bad input or numerical trouble is one line on stderr
naming the file, row or field, exit status 2, no traceback. The library never imports
this module; the commands do, and none imports another. Heavy imports (the designs,
hence pydrake) wait until a function needs them, so ``misalign.fit`` stays light.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys

import numpy as np

from misalign.plant._settings import load_settings, validate_settings
from misalign.settings._study import (
    ENGINES,
    LEVELS,
    MODES,
    MOUNTS,
    POSTURES,
    STRAP_MODELS,
    SettingsError,
    StudySettings,
)
from misalign.trajectory.flags import (  # noqa: F401 (RECORDING_FLAGS: re-exported)
    COLUMNS_HELP,
    NEUTRAL_CALIBRATION_HELP,
    RECORDING_FLAGS,
    add_recording_arguments,
    recording_changes,
)
from misalign.util._errors import InputError, one_line

LOOPBACK_HOST = "127.0.0.1"


class OneLineErrorParser(argparse.ArgumentParser):
    """Usage errors as one line and exit status 2, like every other bad input; every
    command also takes ``--traceback`` (see ``interruptible``)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.add_argument(
            "--traceback",
            action="store_true",
            help="on an internal error (a defect of misalign, not of the "
            "input) print the whole traceback instead of one line "
            "naming the file that holds it",
        )

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {one_line(ValueError(message))}\n")


def reporter(prog, kind="note"):
    def report(message):
        print(f"{prog}: {kind}: {message}", file=sys.stderr)

    return report


def design_help() -> str:
    from misalign.plant.designs import DESIGNS

    return (
        "exoskeleton design(s): a name, a comma list, all (compare every design on "
        "the same trajectory), or list (print the designs). "
        + "; ".join(f"{name}: {design.summary}" for name, design in DESIGNS.items())
    )


def human_help() -> str:
    from misalign.plant.humans import HUMANS

    return (
        "the human wrist model the designs are strapped to: a name, a comma list or "
        "all (compare the designs against each). "
        + "; ".join(f"{name}: {human.summary}" for name, human in HUMANS.items())
    )


def add_study_arguments(parser):
    """The flags that define a study (shared by both commands)."""
    # Long: one add_argument per flag, each with its help in physical terms: a table.
    from misalign.d2 import D2_MODEL_NAMES

    parser.add_argument(
        "--design", default=None, metavar="NAME[,NAME...]|all|list", help=design_help()
    )
    parser.add_argument("--human", default=None, metavar="NAME[,NAME...]|all", help=human_help())
    parser.add_argument(
        "--trajectory",
        default=None,
        metavar="CSV|MOT",
        help="recorded wrist motion: a CSV of time_s plus rud_deg/fe_deg (or _rad), "
        "optionally d2_mm, or fingertip poses; or an OpenSim .mot/.sto (its flexion "
        "and deviation coordinates: same signs as ours). Default: the shipped "
        "synthetic protocol trial (10 FE cycles in 40 s, 10 deg extension to 30 deg "
        "flexion)",
    )
    parser.add_argument(
        "--columns",
        default=None,
        metavar="MAP",
        help=COLUMNS_HELP,
    )
    parser.add_argument(
        "--d2-model",
        default=None,
        metavar="NAME[,NAME...]|all|FIT.json",
        help="where the wrist's rotation centre sits as a function of RUD and FE: "
        f"{', '.join(D2_MODEL_NAMES)} (default published-extension-positive: Yu & "
        "Xu's printed regression read with FE extension-positive, the reading that "
        "agrees with their text), a fit JSON written by python -m misalign.fit, a "
        "comma list or all (the d2 model drives the answer: compare them)",
    )
    parser.add_argument(
        "--mode",
        default=None,
        choices=MODES,
        help="robot-led: the motors drive the exo's joints along its drive law and the "
        "base is rigid on the forearm, so all of the misalignment goes into the hand "
        "strap; human-led: motors off (passive joints) and the base floating on the "
        "forearm strap, dragged by the hand",
    )
    parser.add_argument(
        "--mount",
        default=None,
        choices=MOUNTS,
        help="override the mode's mount of the exo base. rigid (robot-led's default): "
        "welded to the forearm, so all of the misalignment goes into the hand strap. "
        "strapped (human-led's default): the base floats on the forearm strap, the two "
        "straps share the misalignment in series but carry the device's weight too. "
        "Neither bounds the other: a comparison reports both",
    )
    parser.add_argument(
        "--level",
        default=None,
        choices=LEVELS,
        help="kinematic: everything prescribed, statics (only when nothing is passive); "
        "quasi-static: passive degrees of freedom balanced by strap springs, design "
        "springs, friction and gravity, no inertia; dynamic: with inertia, gravity, strap "
        "damping and friction, stepped in time (see --engine)",
    )
    parser.add_argument(
        "--engine",
        default=None,
        choices=ENGINES,
        help="the dynamic level's integrator. compiled (default): misalign's implicit "
        "stepper, straps and springs implicit so the step is set by the motion, Coulomb "
        "friction as stick and slip, its error estimated by a step-halving check at the "
        "peak; drake: Drake's Simulator (discrete SAP), the oracle, explicit in the "
        "straps (steps of a few ms or less) and without Coulomb friction",
    )
    parser.add_argument(
        "--dt",
        default=None,
        type=float,
        metavar="S",
        help="the dynamic level's time step in seconds (default: the compiled engine "
        "halves its step from 10 ms until its estimated error is within 0.02 N and 2 um "
        "at the peak; Drake's takes half its stability limit)",
    )
    parser.add_argument(
        "--strap-model",
        default=None,
        choices=STRAP_MODELS,
        help="how each strap holds the limb. patch: its cuff as a contact patch over the "
        "limb (tightened to a pressure, skin friction: parts of it stick and parts slip, "
        "an edge can lift off), so a strap can slide; bushing: a linear 6-axis spring "
        "at the cuff's centre, which never slides and pushes back linearly however far",
    )
    parser.add_argument(
        "--posture",
        default=None,
        choices=POSTURES,
        help="the horizontal forearm's pronation-supination, which sets gravity in the "
        "forearm frame: thumb-up (default; neutral, gravity ulnar +Y0), palm-down "
        "(gravity volar +Z0), palm-up (gravity dorsal -Z0). The paper's set-up reads "
        "either way (see docs/guide.md). Replaces the config's posture and its "
        "gravity_in_forearm_m_s2, if it gives one",
    )
    parser.add_argument(
        "--config",
        default=None,
        metavar="TOML",
        help="study settings file (anthropometry, straps, [exo], [design.<name>] "
        "parameters, gravity, seed); flags given here override it",
    )
    parser.add_argument(
        "--exo-centre-mm",
        type=float,
        default=None,
        help="the exo's joint centre along the forearm axis, mm from the radius; "
        "default: where the d2 model puts the wrist's centre at neutral",
    )
    parser.add_argument(
        "--a4-mm",
        type=float,
        default=None,
        help="rotation centre to middle fingertip, mm (the paper's a4)",
    )
    parser.add_argument(
        "--sensor-origin-mm",
        default=None,
        metavar="X,Y,Z",
        help="for fingertip-pose recordings made in the Leap Motion frame {L}: where the "
        "sensor's origin sits in the wrist frame {0}, mm (the paper's p_0Lorg); "
        "without it, poses are taken to be in {0} already",
    )
    parser.add_argument(
        "--lowpass-hz",
        type=float,
        default=None,
        help="zero-phase low-pass cutoff applied to the recording, Hz (no lag)",
    )
    parser.add_argument(
        "--neutral-calibration-s",
        type=float,
        default=None,
        help=NEUTRAL_CALIBRATION_HELP,
    )
    add_recording_arguments(parser)
    parser.add_argument(
        "--outside-domain",
        default=None,
        choices=("extend", "clamp", "refuse", "extrapolate"),
        help="samples whose angles leave the d2 model's domain of validity (the angles its "
        "data covered, where the law is well-conditioned: the published law's valley "
        "lies just outside, at a few deg of ulnar deviation in extension). extend "
        "(default): the law continued from the domain's edge along its slope, at most "
        "2.9 mm more, with no jump in d2 or its slope; clamp: the law at the sample's "
        "projection onto the domain; refuse; extrapolate: the law as it is. All mark "
        "the samples; a d2 outside the plausible range 0-40 mm is refused in any case",
    )
    return parser


def recording_from_arguments(settings, arguments):
    """settings.recording with the [recording] flags given on the command line (the
    flags themselves: misalign.trajectory.flags, shared with its check command)."""
    return dataclasses.replace(settings.recording, **recording_changes(arguments))


def add_server_arguments(group):
    group.add_argument(
        "--host",
        default=None,
        help="address to serve on (default 127.0.0.1: this machine only). "
        "A non-loopback address such as 0.0.0.0 lets anyone on the "
        "network connect, so it is used only when given here",
    )
    group.add_argument(
        "--port",
        type=int,
        default=8080,
        help="port to serve on (0: any free port; if taken, the next free one is used and printed)",
    )


def check_port_number(port):
    """``--port``: 0 (any free port) to 65535, checked even when nothing is served."""
    if not 0 <= port <= 65535:
        raise InputError(f"--port must be from 0 (any free port) to 65535, got {port}")


def check_frame_time(time_s, runs=None):
    """``--time`` (s, in the recording's time): finite, and within the recording once
    the runs are known; raises ValueError naming the flag."""
    if time_s is None:
        return
    if not math.isfinite(time_s):
        raise InputError(f"--time must be a finite time in the recording, s, got {time_s:g}")
    if runs:
        start_s = min(float(run.motion.time_s[0]) for run in runs)
        end_s = max(float(run.motion.time_s[-1]) for run in runs)
        if not start_s <= time_s <= end_s:
            raise InputError(
                f"--time {time_s:g} s is outside the recording ({start_s:g}..{end_s:g} s)"
            )


def settings_from_arguments(arguments) -> StudySettings:
    """Flags over --config over defaults, validated."""
    settings = load_settings(arguments.config) if arguments.config else StudySettings()
    top = {}
    for flag in (
        "design",
        "human",
        "trajectory",
        "columns",
        "d2_model",
        "mode",
        "mount",
        "level",
        "lowpass_hz",
        "neutral_calibration_s",
        "outside_domain",
    ):
        value = getattr(arguments, flag)
        if value is not None:
            top[flag] = value
    if getattr(arguments, "strap_model", None) is not None:
        top["strap_model"] = arguments.strap_model
    if getattr(arguments, "engine", None) is not None:
        top["engine"] = arguments.engine
    if getattr(arguments, "dt", None) is not None:
        top["time_step_s"] = arguments.dt
    if arguments.sensor_origin_mm is not None:
        try:
            origin = tuple(float(v) for v in arguments.sensor_origin_mm.split(","))
        except ValueError:
            origin = ()
        if len(origin) != 3 or not all(np.isfinite(origin)):
            raise SettingsError(
                f"command line: --sensor-origin-mm must be three numbers "
                f"X,Y,Z, got {arguments.sensor_origin_mm!r}"
            )
        top["sensor_origin_mm"] = origin
    if arguments.posture is not None:
        # A flag overrides the file, the file's explicit gravity vector included.
        top["posture"] = arguments.posture
        top["gravity_in_forearm_m_s2"] = None
    if arguments.exo_centre_mm is not None:
        top["exo"] = dataclasses.replace(settings.exo, centre_mm=arguments.exo_centre_mm)
    if arguments.a4_mm is not None:
        top["anthropometry"] = dataclasses.replace(settings.anthropometry, a4_mm=arguments.a4_mm)
    top["recording"] = recording_from_arguments(settings, arguments)
    if getattr(arguments, "format", None) is not None:
        top["timeseries_format"] = arguments.format
    return validate_settings(dataclasses.replace(settings, **top), where="command line")


def design_list() -> str:
    """``--design list``: one line per design (name, DOF, motors, what it does)."""
    from misalign.plant._system import system_for
    from misalign.plant.designs import DESIGNS

    settings = StudySettings()
    lines = []
    for name, design in DESIGNS.items():
        system = system_for(design, "rigid", "driven", settings.gravity_in_forearm_m_s2)
        facts = design.describe(system.plant, system.exo, design.default_parameters())
        passive = f", passive {'+'.join(facts['passive'])}" if facts["passive"] else ""
        lines.append(
            f"{name:<18} {facts['dof']} DOF, motors {'+'.join(facts['motors'])}"
            f"{passive}, moving mass {facts['moving_mass_kg']:.2f} kg: "
            f"{design.summary}"
        )
    return "\n".join(lines)


def interruptible(prog, main_body, *, traceback=False):
    """Run a command's body so that Ctrl-C and SIGTERM end it with one line and exit
    status 130 (SIGTERM: 143), after the ``finally`` blocks that remove staging
    directories have run; no traceback, and no numpy RuntimeWarning.

    The body reports bad input itself (one line, exit status 2). Any other exception
    escaping it is a defect of misalign: one line saying so, exit status 1, and the
    traceback in a file the line names (``traceback``: re-raised, whole, instead)."""
    import signal

    def terminate(signum, frame):
        raise KeyboardInterrupt(signum)

    import warnings

    previous = signal.signal(signal.SIGTERM, terminate)
    try:
        # Overflow in absurd input is not the user's to read as a numpy warning: every
        # non-finite result is refused explicitly, in one line (misalign.runs._runner).
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return main_body()
    except KeyboardInterrupt as interrupt:
        terminated = bool(interrupt.args) and interrupt.args[0] == signal.SIGTERM
        print(
            f"{prog}: {'terminated' if terminated else 'interrupted'}; nothing was written",
            file=sys.stderr,
        )
        return 143 if terminated else 130
    except Exception as error:
        if traceback:
            raise
        return report_defect(prog, error)
    finally:
        signal.signal(signal.SIGTERM, previous)


def report_defect(prog: str, error: BaseException) -> int:
    """One line saying an internal error happened, with where its traceback was written
    (a new file in the temporary directory); exit status 1."""
    import tempfile
    import traceback as traceback_module

    text = "".join(traceback_module.format_exception(error))
    try:
        descriptor, path = tempfile.mkstemp(prefix="misalign-traceback-", suffix=".txt")
        with open(descriptor, "w", encoding="utf-8") as stream:
            stream.write(text)
        where = f"traceback in {path}"
    except OSError:
        where = "rerun with --traceback to see it"
    print(
        f"{prog}: internal error (a defect of misalign, not of your input; please "
        f"report it): {type(error).__name__}: {one_line(error)}; {where}",
        file=sys.stderr,
    )
    return 1
