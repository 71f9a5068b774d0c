"""The plot's helper process (misalign.runs._plot_process): the same PNG bytes as drawing in
this process, a fallback when the helper is gone, and no helper left behind by the
study command, whether it succeeds or refuses its input. (The rest of the suite draws
in-process: conftest sets MISALIGN_PLOT_PROCESS=0.)"""

import os
from pathlib import Path

import numpy as np
import pytest

from misalign.runs._plot_process import PlotProcess
from misalign.runs._strap_plot import plot_strap_loads

from conftest import run_study_command


def _columns():
    t = np.linspace(0.0, 4.0, 401)
    columns = {"time_s": t, "fe_deg": 20 * np.sin(t), "rud_deg": 3 * np.cos(t)}
    for axis in ("axial", "normal", "lateral"):
        columns[f"hand_disp_{axis}_mm"] = np.sin(t + len(axis))
        columns[f"hand_force_{axis}_n"] = 2 * np.sin(t + len(axis))
    columns["hand_disp_mm"] = np.abs(np.sin(t))
    columns["hand_force_n"] = 2 * np.abs(np.sin(t))
    columns["forearm_disp_mm"] = np.zeros_like(t)
    return columns


def _helpers_of_this_process():
    """Live misalign.runs._plot_process children of this process (from /proc)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            status = (entry / "status").read_text()
            command = (entry / "cmdline").read_bytes().replace(b"\0", b" ")
        except OSError:
            continue
        parent = next((line.split()[1] for line in status.splitlines()
                       if line.startswith("PPid:")), None)
        state = next((line.split()[1] for line in status.splitlines()
                      if line.startswith("State:")), "")
        if parent == str(os.getpid()) and b"misalign.runs._plot_process" in command and state != "Z":
            found.append(int(entry.name))
    return found


@pytest.mark.parametrize("forearm_moves", [False, True])
def test_the_helper_draws_the_same_bytes_as_this_process(tmp_path, forearm_moves):
    """The helper draws on a frame it drew once before (and after a warm-up figure);
    this process on a fresh one: the same bytes, with and without the forearm's line."""
    columns = _columns()
    if forearm_moves:
        columns["forearm_disp_mm"] = 0.5 * np.abs(np.cos(columns["time_s"]))
    plot_strap_loads(tmp_path / "here.png", columns, "a title")
    helper = PlotProcess()
    assert helper.start(tmp_path / "helper.png", columns, "a title")() is True  # not a fallback
    assert (tmp_path / "helper.png").read_bytes() == (tmp_path / "here.png").read_bytes()
    assert helper.process is None and _helpers_of_this_process() == []


def test_a_dead_helper_falls_back_to_drawing_here(tmp_path):
    columns = _columns()
    plot_strap_loads(tmp_path / "here.png", columns, "t")
    helper = PlotProcess()
    helper.process.kill()
    helper.process.wait()
    helper(tmp_path / "fallback.png", columns, "t")
    assert (tmp_path / "fallback.png").read_bytes() == (tmp_path / "here.png").read_bytes()


@pytest.mark.parametrize("flags,status", [([], 0), (["--a4-mm", "5000"], 2)])
def test_the_study_command_leaves_no_helper_behind(flags, status, tmp_path, monkeypatch):
    monkeypatch.setenv("MISALIGN_PLOT_PROCESS", "1")
    code, _, stderr = run_study_command(["--design", "fixed_axis", "--out", tmp_path / "out",
                                         *flags])
    assert code == status, stderr
    assert _helpers_of_this_process() == []
    if status == 0:
        monkeypatch.setenv("MISALIGN_PLOT_PROCESS", "0")
        code, _, _ = run_study_command(["--design", "fixed_axis", "--out", tmp_path / "here"])
        assert code == 0
        assert ((tmp_path / "out" / "strap_loads.png").read_bytes()
                == (tmp_path / "here" / "strap_loads.png").read_bytes())
