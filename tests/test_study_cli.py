"""python -m misalign.study end to end, and every kind of bad input it must refuse."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from misalign.settings import StudySettings, load_settings

REPO = Path(__file__).resolve().parents[1]


def run_study(*arguments, cwd):
    return subprocess.run([sys.executable, "-m", "misalign.study", *arguments], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("study") / "out"
    completed = run_study("--design", "fixed_axis", "--out", str(out), cwd=out.parent)
    return completed, out


def test_main_command_on_the_shipped_trajectory(default_run):
    completed, out = default_run
    assert completed.returncode == 0, completed.stderr
    assert "hand_disp_peak_mm" in completed.stdout
    header = (out / "timeseries.csv").read_text().splitlines()[0].split(",")
    for column in ("time_s", "rud_deg", "fe_deg", "d2_mm", "hand_disp_axial_mm",
                   "hand_disp_normal_mm", "hand_disp_lateral_mm", "hand_disp_mm",
                   "hand_force_axial_n", "hand_force_normal_n", "hand_force_lateral_n",
                   "hand_force_n", "hand_torque_nm", "forearm_force_n", "exo_rud_deg",
                   "exo_fe_deg", "exo_rud_torque_nm", "exo_fe_torque_nm"):
        assert column in header
    table = np.loadtxt(out / "timeseries.csv", delimiter=",", skiprows=1)
    assert table.shape == (4001, len(header))
    summary = json.loads((out / "summary.json").read_text())
    for key in ("design", "mode", "level", "d2_model", "trajectory", "samples", "versions",
                "parameters", "metrics"):
        assert key in summary
    metrics = summary["metrics"]
    for key in ("hand_disp_peak_mm", "hand_disp_rms_mm", "hand_force_peak_n",
                "hand_force_rms_n", "hand_pressure_peak_kpa", "comfort"):
        assert key in metrics
    # Robot-led fixed axis: the strap slides exactly as far as the centre moves.
    column = header.index("hand_disp_mm")
    offset = header.index("centre_offset_mm")
    np.testing.assert_allclose(table[:, column], np.abs(table[:, offset]), atol=1e-12)
    assert metrics["hand_disp_peak_mm"] == pytest.approx(np.abs(table[:, offset]).max(), abs=1e-12)
    assert (out / "strap_loads.png").stat().st_size > 10_000


def test_same_input_same_output_bit_for_bit(default_run, tmp_path):
    _, out = default_run
    again = tmp_path / "again"
    completed = run_study("--design", "fixed_axis", "--out", str(again), cwd=tmp_path)
    assert completed.returncode == 0, completed.stderr
    for name in ("timeseries.csv", "strap_loads.png"):
        assert (again / name).read_bytes() == (out / name).read_bytes()
    first = json.loads((out / "summary.json").read_text())
    second = json.loads((again / "summary.json").read_text())
    assert first == second


def test_human_led_quasi_static_run(tmp_path):
    out = tmp_path / "human"
    completed = run_study("--design", "fixed_axis", "--mode", "human-led", "--level",
                          "quasi-static", "--out", str(out), cwd=tmp_path)
    assert completed.returncode == 0, completed.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["metrics"]["forearm_disp_peak_mm"] > 0.1
    assert summary["metrics"]["exo_fe_error_peak_deg"] > 0.0


def test_shipped_config_is_the_defaults():
    loaded = load_settings(REPO / "studies" / "fixed_axis.toml")
    assert loaded == StudySettings()


def _csv(tmp_path, text, name="trial.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


BAD_INPUTS = {
    "unknown design": (["--design", "wobbly"], "wobbly"),
    "missing file": (["--design", "fixed_axis", "--trajectory", "nope.csv"], "nope.csv"),
    "missing column": (["--design", "fixed_axis", "--trajectory", "{cols}"], "fe_deg"),
    "not a number": (["--design", "fixed_axis", "--trajectory", "{nan}"], "row 3"),
    "time backwards": (["--design", "fixed_axis", "--trajectory", "{back}"], "row 4"),
    "angle out of range": (["--design", "fixed_axis", "--trajectory", "{range}"], "fe_deg"),
    "d2 pole": (["--design", "fixed_axis", "--d2-model", "published-as-printed"], "pole"),
    "unknown d2 model": (["--design", "fixed_axis", "--d2-model", "magic"], "magic"),
    "kinematic human-led": (["--design", "fixed_axis", "--mode", "human-led"], "kinematic"),
    "bad config field": (["--design", "fixed_axis", "--config", "{config}"], "wobble"),
    "bad config value": (["--design", "fixed_axis", "--config", "{config_value}"], "a4_mm"),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_input_is_one_line_exit_2_and_writes_nothing(case, tmp_path):
    files = {
        "cols": _csv(tmp_path, "time_s,rud_deg\n0,0\n0.01,0\n", "cols.csv"),
        "nan": _csv(tmp_path, "time_s,rud_deg,fe_deg\n0,0,0\n0.01,0,abc\n0.02,0,0\n", "nan.csv"),
        "back": _csv(tmp_path, "time_s,rud_deg,fe_deg\n0,0,0\n0.02,0,0\n0.01,0,0\n", "back.csv"),
        "range": _csv(tmp_path, "time_s,rud_deg,fe_deg\n0,0,0\n0.01,0,170\n0.02,0,0\n", "range.csv"),
        "config": _csv(tmp_path, "wobble = 1\n", "bad.toml"),
        "config_value": _csv(tmp_path, "[anthropometry]\na4_mm = 'long'\n", "bad2.toml"),
    }
    arguments, expected = BAD_INPUTS[case]
    arguments = [a.format(**{k: str(v) for k, v in files.items()}) for a in arguments]
    out = tmp_path / "out"
    completed = run_study(*arguments, "--out", str(out), cwd=tmp_path)
    assert completed.returncode == 2, (completed.stdout, completed.stderr)
    lines = completed.stderr.strip().splitlines()
    assert len(lines) == 1, completed.stderr
    assert "Traceback" not in completed.stderr
    assert expected in lines[0]
    assert not out.exists()
    assert not any(p.name.startswith(".out") for p in tmp_path.iterdir())


def test_fingertip_pose_recording_in_the_sensor_frame(tmp_path):
    """Poses from the Leap frame go through eq. (0l_trans) and the exact IK; their
    measured d2 (here 20 mm, the exo centre 18 mm) then drives the strap."""
    from misalign import wrist
    from misalign.protocol import ProtocolSettings, protocol_trajectory
    time_s, rud_deg, fe_deg = protocol_trajectory(ProtocolSettings(duration_s=4.0, cycles=1))
    origin_mm = np.array([250.0, -30.0, -120.0])
    X_L5 = wrist.wrist_poses_to_sensor(
        wrist.forward_kinematics(20.0, np.radians(rud_deg), np.radians(fe_deg), 180.0),
        origin_mm)
    header = "time_s,x_mm,y_mm,z_mm,r11,r12,r13,r21,r22,r23,r31,r32,r33"
    lines = [header] + [",".join(repr(float(v)) for v in
                                 (t, *X[:3, 3], *X[:3, :3].reshape(-1)))
                        for t, X in zip(time_s, X_L5)]
    poses = tmp_path / "poses.csv"
    poses.write_text("\n".join(lines) + "\n")
    out = tmp_path / "out"
    completed = run_study("--design", "fixed_axis", "--trajectory", str(poses),
                          "--sensor-origin-mm", "250,-30,-120", "--exo-centre-mm", "18",
                          "--out", str(out), cwd=tmp_path)
    assert completed.returncode == 0, completed.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["d2_source"] == "measured"
    # Exact IK on exact poses: the 2 mm offset comes back to round-off.
    assert summary["metrics"]["hand_disp_peak_mm"] == pytest.approx(2.0, abs=1e-9)
    assert summary["parameters"]["sensor_origin_mm"] == [250.0, -30.0, -120.0]
