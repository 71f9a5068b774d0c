"""The output protocol never loses what misalign did not write, nor an earlier run on a
crash: inputs inside DIR, a study file's directory, a symbolic link, a process killed at
each step of the swap, staging left behind (misalign.runs._output)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from conftest import run_command

from misalign.runs._output import OUTPUT_MARKER, OutputError, recover_interrupted, replace_directory
from misalign.study import main as study_main

SHIPPED = Path(__file__).resolve().parents[1] / "studies" / "protocol_trial.csv"


def _refused(argv, fragment):
    status, _, stderr = run_command(study_main, argv)
    lines = [line for line in stderr.splitlines() if ": note:" not in line]
    assert status == 2 and len(lines) == 1 and fragment in lines[0], stderr


def _run(out, **extra):
    argv = ["--design", "fixed_axis", "--out", out]
    for flag, value in extra.items():
        argv += [f"--{flag}", value]
    status, _, stderr = run_command(study_main, argv)
    assert status == 0, stderr


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """A directory the study command wrote (the default study), made once: each test
    below works on its own copy of it."""
    out = tmp_path_factory.mktemp("written") / "out"
    _run(out)
    return out


def _copy_of(written, out):
    shutil.copytree(written, out, symlinks=True)
    return out


def test_a_recording_inside_the_output_directory_is_never_deleted(written, tmp_path):
    out = _copy_of(written, tmp_path / "out")
    recording = out / "my_recording.csv"
    recording.write_bytes(SHIPPED.read_bytes())
    # The directory now holds a file misalign did not write, and the run's own input.
    _refused(
        ["--design", "fixed_axis", "--out", out, "--trajectory", recording], "my_recording.csv"
    )
    assert recording.read_bytes() == SHIPPED.read_bytes()


def test_an_input_inside_a_directory_misalign_wrote_is_refused(written, tmp_path):
    out = _copy_of(written, tmp_path / "out")
    inner = out / "inputs"
    inner.mkdir()
    recording = inner / "trial.csv"
    recording.write_bytes(SHIPPED.read_bytes())
    with pytest.raises(OutputError, match="an input of this run"):
        replace_directory(out, lambda staging: None, inputs=[recording])
    assert recording.is_file()


def test_a_single_study_does_not_replace_a_study_files_results(tmp_path):
    out = tmp_path / "study"
    (out / "journal").mkdir(parents=True)
    (out / OUTPUT_MARKER).write_text("written by misalign; a study resumes from journal/\n")
    (out / "study.json").write_text("{}\n")
    (out / "journal" / "batch-0.json").write_text("[]\n")
    _refused(["--design", "fixed_axis", "--out", out], "study file's results")
    assert (out / "journal" / "batch-0.json").read_text() == "[]\n"


def test_a_symbolic_link_is_refused_and_its_target_kept(written, tmp_path):
    target = _copy_of(written, tmp_path / "target")
    before = (target / "summary.json").read_bytes()
    link = tmp_path / "link"
    link.symlink_to(target)
    _refused(["--design", "fixed_axis", "--out", link], "symbolic link")
    assert link.is_symlink() and (target / "summary.json").read_bytes() == before


# A child process replaces DIR and is killed (os._exit) at the n-th rename of the swap.
_KILLED_SWAP = textwrap.dedent("""
    import os, sys
    from pathlib import Path
    from misalign.runs import _output
    real, calls, kill_at = os.replace, [], int(sys.argv[2])
    def replace(*args):
        calls.append(args)
        if len(calls) == kill_at:
            os._exit(9)
        real(*args)
    _output.os.replace = replace
    def fill(staging):
        (staging / "summary.json").write_text("new\\n")
    _output.replace_directory(Path(sys.argv[1]), fill)
""")


@pytest.mark.parametrize("kill_at", [1, 2])
def test_a_swap_killed_at_each_step_loses_nothing_and_the_next_run_recovers(tmp_path, kill_at):
    out = tmp_path / "out"
    out.mkdir()
    (out / OUTPUT_MARKER).write_text("written by misalign\n")
    (out / "summary.json").write_text("old\n")
    child = subprocess.run([sys.executable, "-c", _KILLED_SWAP, str(out), str(kill_at)])
    assert child.returncode == 9
    leftovers = sorted(p.name.split("-")[1] for p in tmp_path.glob(".out-*"))
    if kill_at == 1:
        # Killed before the earlier run moved: it is in place; the staging is left.
        assert (out / "summary.json").read_text() == "old\n"
        assert leftovers == ["old", "stage"]
    else:
        # Killed between the two renames: DIR is absent, the earlier run whole aside.
        assert not out.exists()
        (kept,) = tmp_path.glob(".out-old-*/out")
        assert (kept / "summary.json").read_text() == "old\n"
    notes = []
    recover_interrupted(out, report=notes.append)
    assert (out / "summary.json").read_text() == "old\n"
    assert not list(tmp_path.glob(".out-*")), "the dead process's directories reclaimed"
    assert bool(notes) == (kill_at == 2)
    replace_directory(out, lambda staging: (staging / "summary.json").write_text("new\n"))
    assert (out / "summary.json").read_text() == "new\n"


def test_a_live_runs_staging_is_left_alone(tmp_path):
    out = tmp_path / "out"
    live = tmp_path / ".out-stage-live"
    live.mkdir()
    (live / ".misalign-owner").write_text(f"{os.getppid()}\n")  # a live process
    unmarked = tmp_path / ".out-stage-unmarked"
    unmarked.mkdir()  # not provably ours
    recover_interrupted(out)
    assert live.is_dir() and unmarked.is_dir()
