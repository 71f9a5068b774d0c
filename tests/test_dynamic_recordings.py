"""The dynamic level on a recording shaped like real ones: ~11 Hz clock-time stamps with
jitter, duplicated rows, a gap that splits it, and motion far outside the paper's
protocol (its d2 model's extension beyond the domain)."""

import json

import numpy as np
import pytest
from conftest import run_study_command as run


@pytest.fixture(scope="module")
def messy_recording(tmp_path_factory):
    rng = np.random.default_rng(3)
    time_s = np.cumsum(rng.normal(0.09, 0.01, 330))
    time_s -= time_s[0]
    time_s[150:] += 0.8  # a gap longer than max_gap_s: two segments
    fe_deg = 40.0 * np.sin(2 * np.pi * 0.2 * time_s)
    rud_deg = 5.0 + 20.0 * np.sin(2 * np.pi * 0.13 * time_s)
    rows = [f"{t:.3f},{r:.3f},{f:.3f}\n" for t, r, f in zip(time_s, rud_deg, fe_deg)]
    for k in sorted(rng.choice(len(rows), 12, replace=False), reverse=True):
        rows.insert(k, rows[k])  # duplicated rows, as a logger writes them
    path = tmp_path_factory.mktemp("messy") / "messy.csv"
    path.write_text("time_s,rud_deg,fe_deg\n" + "".join(rows))
    return path


def _study(path, out, *extra):
    status, stdout, stderr = run(
        ["--design", "fixed_axis", "--trajectory", path, "--out", out, *extra]
    )
    assert status == 0, stderr
    return json.loads((out / "summary.json").read_text())


@pytest.mark.slow
def test_the_dynamic_level_runs_a_messy_recording_segment_by_segment(messy_recording, tmp_path):
    summary = _study(messy_recording, tmp_path, "--level", "dynamic", "--mode", "human-led")
    assert summary["segments"]["count"] == 2
    assert summary["metrics"]["d2_outside_domain_fraction"] > 0.3
    rows = np.genfromtxt(tmp_path / "timeseries.csv", delimiter=",", names=True)
    # One state per sample (it once logged one state fewer than the segment's samples).
    assert len(rows) == summary["samples"]
    assert np.all(np.isfinite(rows["hand_force_n"]))
    assert 0.5 < summary["metrics"]["hand_force_p95_n"] < 60.0


@pytest.mark.slow
def test_robot_led_the_dynamic_level_tracks_the_kinematic_one_on_it(messy_recording, tmp_path):
    # Bushing straps: a contact patch's path over this jittery recording is stepped anew
    # by each level's readout (tests/test_strap_patch_levels.py checks the patch's
    # dynamic level on its own).
    kinematic = _study(messy_recording, tmp_path / "k", "--strap-model", "bushing")["metrics"]
    dynamic = _study(
        messy_recording, tmp_path / "d", "--level", "dynamic", "--strap-model", "bushing"
    )["metrics"]
    # Every joint prescribed: the heavy prescribed joints (1e4 x their inertia) follow
    # their path to micrometres, so the strap forces agree to a few hundredths of a
    # newton (as on the protocol trial, tests/test_engine.py).
    for key in ("hand_force_p50_n", "hand_force_p95_n", "hand_force_peak_n"):
        assert dynamic[key] == pytest.approx(kinematic[key], abs=0.05), key
    # The strap's displacement to a few micrometres (5.4 um at p95 now that the radial
    # half of this recording is outside the published law's domain and extended).
    assert dynamic["hand_disp_p95_mm"] == pytest.approx(kinematic["hand_disp_p95_mm"], abs=8e-3)


@pytest.mark.slow
def test_one_state_per_sample_whatever_the_floating_point_of_the_last_time():
    """A segment's times are its recording's grid minus its first time: k/100 + t0 - t0,
    not k/100. With 115 samples a periodic logger published 114 states (its last
    period fell just after the last sample time); the level must give 115."""
    from conftest import make_case

    from misalign.levels._dynamic import simulate
    from misalign.trajectory.motion import wrist_motion

    t0 = 27.37
    time_s = (t0 + np.arange(115) / 100.0) - t0
    assert np.sum(np.arange(117) * (time_s[1] - time_s[0]) <= time_s[-1]) != 115
    rud = np.radians(3.0 * np.sin(2 * np.pi * 0.5 * time_s))
    fe = np.radians(20.0 * np.sin(2 * np.pi * 0.4 * time_s))
    from conftest import linear_d2

    motion = wrist_motion(time_s, rud, fe, d2_model=linear_d2)
    trajectory = simulate(make_case("fixed_axis", motion, mode="human-led"))
    assert trajectory.positions.shape[0] == 115
    assert np.all(np.isfinite(trajectory.positions))


@pytest.mark.slow
def test_the_compiled_stepper_matches_drakes_simulator_on_it(messy_recording, tmp_path):
    # Human-led on the messy recording (two segments, each let go at rest; far outside
    # the protocol): the compiled stepper at its own step against Drake's Simulator at
    # 0.2 ms, bushing straps (Drake at its default step is 0.13 N off its own 0.2 ms
    # peak here; the compiled stepper 0.013 N). The bar is the 0.05 N; the
    # displacement to 5 um.
    both = {}
    for engine, step in (("compiled", ()), ("drake", ("--dt", "0.0002"))):
        both[engine] = _study(
            messy_recording,
            tmp_path / engine,
            "--level",
            "dynamic",
            "--mode",
            "human-led",
            "--strap-model",
            "bushing",
            "--engine",
            engine,
            *step,
        )["metrics"]
    compiled, drake = both["compiled"], both["drake"]
    for key in ("hand_force_p50_n", "hand_force_p95_n", "hand_force_peak_n"):
        assert compiled[key] == pytest.approx(drake[key], abs=0.05), key
    assert compiled["hand_disp_peak_mm"] == pytest.approx(drake["hand_disp_peak_mm"], abs=5e-3)
    assert compiled["dynamic_error_estimate_n"] <= 0.02
