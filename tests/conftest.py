"""Shared fixtures: short motions and cases on the registry's cached plants."""

import ast
import dataclasses
import functools
from pathlib import Path

import numpy as np
import pytest

from misalign.levels._pipeline import prepare_case
from misalign.plant.designs import design_by_name
from misalign.settings._study import StudySettings
from misalign.trajectory.motion import wrist_motion
from misalign.trajectory.protocol import ProtocolSettings, protocol_trajectory


def linear_d2(rud_rad, fe_rad):
    """A smooth d2 law with both angle dependences (mm): falls with flexion."""
    return 18.0 - 8.0 * np.asarray(fe_rad) + 3.0 * np.asarray(rud_rad)


linear_d2.name = "linear-test-law"


@pytest.fixture(scope="session")
def settings():
    return StudySettings()


def short_motion(duration_s=8.0, cycles=2, sample_rate_hz=100.0, d2_model=linear_d2):
    time_s, rud_deg, fe_deg = protocol_trajectory(
        ProtocolSettings(duration_s=duration_s, cycles=cycles, sample_rate_hz=sample_rate_hz)
    )
    return wrist_motion(time_s, np.radians(rud_deg), np.radians(fe_deg), d2_model=d2_model)


@pytest.fixture(scope="session")
def protocol_motion():
    """Two protocol cycles (8 s at 100 Hz) with a d2 law that moves the centre."""
    return short_motion()


def make_case(
    design_name,
    motion,
    *,
    settings=None,
    mode="robot-led",
    mount=None,
    centre_mm=18.0,
    d2_model=linear_d2,
    objective=None,
    **changes,
):
    """A StudyCase of a registered design (``changes`` replace settings fields)."""
    settings = dataclasses.replace(settings or StudySettings(), mode=mode, mount=mount, **changes)
    return prepare_case(
        design_by_name(design_name),
        settings,
        motion,
        d2_model=d2_model,
        centre_mm=centre_mm,
        objective=objective,
    )


@functools.cache
def parsed_source(path):
    """(text, ast tree) of a source file, read and parsed once per session: the layer
    check (tests/test_layers.py) and the size rules (tests/test_tooling.py) both walk
    every module of the package, and parsing is most of their time."""
    text = Path(path).read_text()
    return text, ast.parse(text, str(path))


def run_study_command(argv):
    """(status, stdout, stderr) of ``python -m misalign.study`` run in-process; argparse
    usage errors raise SystemExit(2) instead of returning, so that becomes the status.
    Usable in module-scoped fixtures, where capsys cannot go."""
    from misalign.study import main

    return run_command(main, argv)


def run_command(main, argv):
    """(status, stdout, stderr) of a command's ``main(argv)`` run in-process."""
    import io
    from contextlib import redirect_stderr, redirect_stdout

    stdout, stderr = io.StringIO(), io.StringIO()
    with redirect_stdout(stdout), redirect_stderr(stderr):
        try:
            status = main([str(a) for a in argv])
        except SystemExit as exit_:
            status = exit_.code
    return status, stdout.getvalue(), stderr.getvalue()


def interruptible_child():
    """``preexec_fn`` for a child a test sends SIGINT: Ctrl-C's default handling, even
    when the test run itself was started in the background (a shell's background jobs
    inherit SIGINT ignored, and Python then never installs its KeyboardInterrupt)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)
