"""Two IMUs through a study: a forearm and a hand sensor's orientations (Euler angles of a
declared sequence, or quaternions) in a CSV, the mounting calibrated at a static neutral
window, give back the wrist angles that generated them; the flags' refusals are one line;
one sensor's absolute heading mapped as a wrist angle is warned about."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import run_study_command as run
from scipy.spatial.transform import Rotation

from misalign.wrist._chain import hand_rotation


def _truth(rate_hz=100.0):
    t = np.arange(0.0, 12.0, 1.0 / rate_hz)
    moving = t >= 2.0  # two still seconds at neutral, then motion
    rud = np.where(moving, 12.0 * np.sin(0.7 * (t - 2.0)), 0.0)
    fe = np.where(moving, 45.0 * np.sin(0.45 * (t - 2.0)), 0.0)
    return t, rud, fe


def _write(path, encoding):
    t, rud, fe = _truth()
    # The forearm turns in the world too; the hand sensor sits turned on the hand.
    world_forearm = Rotation.from_euler(
        "ZYX",
        np.column_stack([20 * np.sin(0.2 * t), 8 * np.cos(0.3 * t), 5 + 0 * t]),
        degrees=True,
    )
    hand = Rotation.from_matrix(
        np.array([hand_rotation(np.radians(a), np.radians(b)) for a, b in zip(rud, fe)])
    )
    world_hand = world_forearm * hand * Rotation.from_euler("xyz", [12, -7, 25], degrees=True)
    if encoding == "ZYX":
        f, h = world_forearm.as_euler("ZYX", degrees=True), world_hand.as_euler("ZYX", degrees=True)
        names = "Yaw1,Pitch1,Roll1,Yaw2,Pitch2,Roll2"
    else:
        f = np.roll(world_forearm.as_quat(), 1, axis=1)  # scalar first
        h = np.roll(world_hand.as_quat(), 1, axis=1)
        names = "qw1,qx1,qy1,qz1,qw2,qx2,qy2,qz2"
    rows = [",".join(f"{v:.12g}" for v in (t[i], *f[i], *h[i])) for i in range(t.size)]
    path.write_text(f"Time,{names}\n" + "\n".join(rows) + "\n")


SENSORS = {
    "ZYX": ["--imu-forearm", "Yaw1,Pitch1,Roll1:ZYX", "--imu-hand", "Yaw2,Pitch2,Roll2:ZYX"],
    "wxyz": ["--imu-forearm", "qw1,qx1,qy1,qz1:wxyz", "--imu-hand", "qw2,qx2,qy2,qz2:wxyz"],
}


@pytest.mark.parametrize(
    "encoding,calibration",
    # One study end to end in the fast loop; the quaternion encoding and the neutral
    # calibration are checked in-process by tests/test_imu.py and tests/test_trajectory.py.
    [
        ("ZYX", ["--neutral-window", "0:1.5"]),
        pytest.param("wxyz", ["--neutral-window", "0:1.5"], marks=pytest.mark.slow),
        pytest.param("ZYX", ["--neutral-calibration-s", "1.5"], marks=pytest.mark.slow),
    ],
)
def test_two_imus_give_back_the_wrist_angles_that_moved_them(encoding, calibration, tmp_path):
    path = tmp_path / "imus.csv"
    _write(path, encoding)
    status, _, stderr = run(
        [
            "--design",
            "fixed_axis",
            "--trajectory",
            path,
            "--columns",
            "time_s=Time",
            *SENSORS[encoding],
            "--forearm-axes",
            "x=distal,y=ulnar,z=volar",
            *calibration,
            "--out",
            tmp_path / "out",
        ]
    )
    assert status == 0, stderr
    assert "wrist angles from two IMUs" in stderr
    rows = np.genfromtxt(tmp_path / "out" / "timeseries.csv", delimiter=",", names=True)
    t, rud, fe = _truth()
    # At the study's 100 Hz the samples pass through unresampled. The file holds 12
    # significant digits: the angles come back to ~1e-9 deg, far
    # inside 1e-6 (what a study would notice: nothing).
    np.testing.assert_allclose(rows["rud_deg"], rud, rtol=0, atol=1e-6)
    np.testing.assert_allclose(rows["fe_deg"], fe, rtol=0, atol=1e-6)
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    imu = summary["recording"]["imu"]
    assert imu["residual_p95_deg"] < 1e-6 and imu["ps_range_deg"] < 1e-6


@pytest.mark.parametrize(
    "extra,expected",
    [
        (["--imu-forearm", "Yaw1,Pitch1,Roll1:ZYX"], "go together"),
        (
            [
                "--imu-forearm",
                "Yaw1,Pitch1:ZYX",
                "--imu-hand",
                "Yaw2,Pitch2,Roll2:ZYX",
                "--neutral-window",
                "0:1.5",
            ],
            "ZYX needs 3 columns, got 2",
        ),
        (
            [
                "--imu-forearm",
                "Yaw9,Pitch1,Roll1:ZYX",
                "--imu-hand",
                "Yaw2,Pitch2,Roll2:ZYX",
                "--neutral-window",
                "0:1.5",
            ],
            "names column 'Yaw9'",
        ),
        ([*SENSORS["ZYX"], "--neutral-median"], "give --neutral-window"),
        (["--forearm-axes", "x=distal"], "describe IMUs"),
    ],
)
def test_imu_flags_refuse_in_one_line(extra, expected, tmp_path):
    path = tmp_path / "imus.csv"
    _write(path, "ZYX")
    status, _, stderr = run(
        [
            "--design",
            "fixed_axis",
            "--trajectory",
            path,
            "--columns",
            "time_s=Time",
            *extra,
            "--out",
            tmp_path / "out",
        ]
    )
    lines = [line for line in stderr.splitlines() if "error" in line]
    assert status == 2 and len(lines) == 1, stderr
    assert expected in lines[0]
    assert not (tmp_path / "out").exists()


def test_one_sensors_absolute_heading_as_a_wrist_angle_is_warned_about(tmp_path):
    t = np.arange(0.0, 20.0, 0.05)
    # A heading swinging about 180 deg: it wraps at +-180 all through the recording.
    heading = ((180.0 + 15.0 * np.sin(0.5 * t) + 180.0) % 360.0) - 180.0
    path = tmp_path / "one.csv"
    path.write_text(
        "Time,Pitch1,Yaw1\n"
        + "".join(f"{a:.3f},{b:.3f},{c:.3f}\n" for a, b, c in zip(t, 20 * np.sin(t), heading))
    )
    status, _, stderr = run(
        [
            "--design",
            "fixed_axis",
            "--trajectory",
            path,
            "--columns",
            "time_s=Time,fe_deg=Pitch1,rud_deg=Yaw1",
            "--out",
            tmp_path / "out",
        ]
    )
    # Its range is no wrist's: refused in one line that says why first.
    lines = [line for line in stderr.splitlines() if "error" in line]
    assert status == 2 and len(lines) == 1, stderr
    assert "one sensor's absolute orientation" in lines[0] and "--imu-forearm" in lines[0]


def test_a_fifo_given_as_an_imu_recording_is_refused_not_read(tmp_path):
    import os

    fifo = tmp_path / "imus.csv"
    os.mkfifo(fifo)
    status, _, stderr = run(
        [
            "--design",
            "fixed_axis",
            "--trajectory",
            fifo,
            "--columns",
            "time_s=Time",
            *SENSORS["ZYX"],
            "--neutral-window",
            "0:1.5",
            "--out",
            tmp_path / "out",
        ]
    )
    assert status == 2 and "FIFO" in stderr
