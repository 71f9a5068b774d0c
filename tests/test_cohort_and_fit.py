"""Tests of the SYNTHETIC cohort and the ``python -m misalign.fit`` pipeline."""

import json
import subprocess
import sys

import numpy as np
import pytest

from misalign import cohort, d2

ROTATION_NOISE = cohort.CohortSettings().rotation_noise_per_entry
POSITION_NOISE_PER_AXIS_MM = cohort.CohortSettings().position_noise_rms_mm / np.sqrt(3)


@pytest.fixture(scope="module")
def small_cohort():
    return cohort.make_cohort(subjects=6, seed=3)


def test_cohort_is_reproducible_bit_for_bit(small_cohort):
    again = cohort.make_cohort(subjects=6, seed=3)
    for a, b in zip(small_cohort.subjects, again.subjects):
        assert a.subject_id == b.subject_id and a.a4_mm == b.a4_mm
        np.testing.assert_array_equal(a.X_L5, b.X_L5)
        np.testing.assert_array_equal(a.truth_d2_mm, b.truth_d2_mm)
    other = cohort.make_cohort(subjects=6, seed=4)
    assert not np.array_equal(other.subjects[0].X_L5, small_cohort.subjects[0].X_L5)
    # Subject k does not depend on the cohort size (per-subject spawned generators).
    np.testing.assert_array_equal(cohort.make_cohort(subjects=2, seed=3).subjects[1].X_L5,
                                  small_cohort.subjects[1].X_L5)


def test_cohort_follows_the_protocol(small_cohort):
    trial = small_cohort.subjects[0]
    assert trial.time_s[-1] == 40.0 and trial.X_L5.shape == (trial.time_s.size, 4, 4)
    fe_deg = np.degrees(trial.truth_fe_rad)
    assert fe_deg.min() == pytest.approx(-10.0, abs=1e-6)
    assert fe_deg.max() == pytest.approx(30.0, abs=1e-6)
    # Measured rotations are slightly non-orthonormal, as real ones are.
    R = trial.X_L5[:, :3, :3]
    error = np.abs(np.einsum("nji,njk->nik", R, R) - np.eye(3)).max()
    assert 1e-4 < error < 0.1
    # The truth law falls with flexion, as the paper's text says.
    law = cohort.TRUTH_D2_LAW
    assert law(0.0, 0.0) == 18.0
    assert law(0.0, np.radians(-10)) > 20.0 and law(0.0, np.radians(30)) < 15.0
    assert np.min(law.denominator(np.radians(np.linspace(-20, 30, 51))[:, None],
                                  np.radians(np.linspace(-10, 30, 41))[None, :])) > 0.9


def test_ik_recovers_truth_within_noise(small_cohort):
    for trial in small_cohort.subjects:
        d2_mm, rud, fe = trial.inverse_kinematics()
        # Angle error ~ (sqrt(2)/2) x per-entry rotation noise (two noisy entries over a
        # sum of ~2); bound the RMS at 1.0 x the per-entry SD (40 % room, 4001 samples).
        for estimate, truth in ((rud, trial.truth_rud_rad), (fe, trial.truth_fe_rad)):
            assert np.sqrt(np.mean((estimate - truth) ** 2)) < ROTATION_NOISE
            assert abs(np.mean(estimate - truth)) < 0.25 * ROTATION_NOISE
        # d2 error = position noise on p_x plus a4 sin(fe) x angle noise:
        # ~0.40 mm + ~0.2 mm in quadrature; bound the RMS at 0.6 mm.
        assert np.sqrt(np.mean((d2_mm - trial.truth_d2_mm) ** 2)) < 0.6


def test_split_is_random_disjoint_and_reproducible():
    c = cohort.make_cohort(subjects=25, seed=0)
    fit, validation = c.split(fit_subjects=9, seed=5)
    ids_fit = [s.subject_id for s in fit]
    ids_val = [s.subject_id for s in validation]
    assert len(ids_fit) == 9 and len(ids_val) == 16 and not set(ids_fit) & set(ids_val)
    assert ids_fit == [s.subject_id for s in c.split(9, seed=5)[0]]
    assert ids_fit != [s.subject_id for s in c.split(9, seed=6)[0]]
    with pytest.raises(ValueError):
        c.split(fit_subjects=26)


def test_csv_round_trip_both_layouts(small_cohort, tmp_path):
    from misalign import fit
    path = small_cohort.to_csv(tmp_path / "poses.csv", layout="poses")
    measured = fit._read_csv(path, list(small_cohort.settings.sensor_origin_mm))
    trial = small_cohort.subjects[0]
    d2_mm, rud, fe = trial.inverse_kinematics()
    np.testing.assert_array_equal(measured[trial.subject_id][2], d2_mm)  # repr floats: exact
    angles = small_cohort.to_csv(tmp_path / "angles.csv", layout="angles")
    measured = fit._read_csv(angles, None)
    np.testing.assert_allclose(measured[trial.subject_id][0], rud, atol=1e-12)


# ------------------------------------------------------------------ the CLI

def _run_fit(*arguments, cwd=None):
    return subprocess.run([sys.executable, "-m", "misalign.fit", *arguments],
                          capture_output=True, text=True, cwd=cwd, timeout=300)


def test_fit_cli_default_cohort_end_to_end(tmp_path):
    out = tmp_path / "fit.json"
    result = _run_fit("--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "a11" in result.stdout and "7565.68" in result.stdout
    document = json.loads(out.read_text())
    assert document["method"] == "lsq" and len(document["fit_subjects"]) == 9
    assert document["validation"]["subjects"] == 16
    assert set(document["versions"]) == {"misalign", "numpy", "scipy"}
    model = d2.d2_model_by_name(str(out))
    assert isinstance(model, d2.RationalD2)
    # SYNTHETIC truth is known: the fitted law is within ~the subject offsets' spread
    # (d2 offset SD 1.5 mm, mean of 9 subjects ~0.5 mm) of it.
    assert document["truth_check_synthetic"]["rms_mm"] < 1.5
    assert document["goodness_of_fit"]["rmse"] < 2.5


def test_fit_cli_is_byte_reproducible_and_runs_sga(tmp_path):
    args = ("--subjects", "4", "--fit-subjects", "2", "--method", "sga",
            "--generations", "40", "--seed", "11")
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert _run_fit(*args, "--out", str(a)).returncode == 0
    assert _run_fit(*args, "--out", str(b)).returncode == 0
    assert a.read_bytes() == b.read_bytes()
    assert json.loads(a.read_text())["method"] == "sga"


def _assert_one_line_error(result, out, *fragments):
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("misalign.fit: error:")
    assert "Traceback" not in result.stderr
    for fragment in fragments:
        assert fragment in lines[0]
    assert not out.exists()
    assert not list(out.parent.glob(".fit.json.*"))   # no temp file left behind


def _angles_csv(path, rows):
    lines = ["subject,rud_deg,fe_deg,d2_mm"] + [",".join(map(str, row)) for row in rows]
    path.write_text("\n".join(lines) + "\n")
    return path


def _good_rows(n=60):
    rng = np.random.default_rng(0)
    rud = rng.uniform(-3, 10, n)
    fe = rng.uniform(-10, 30, n)
    d2_mm = cohort.TRUTH_D2_LAW(np.radians(rud), np.radians(fe)) + rng.normal(0, 0.3, n)
    return [[f"S{i % 3}", a, b, c] for i, (a, b, c) in enumerate(zip(rud, fe, d2_mm))]


def test_fit_cli_bad_inputs(tmp_path):
    out = tmp_path / "fit.json"
    _assert_one_line_error(_run_fit("--csv", str(tmp_path / "missing.csv"), "--out", str(out)),
                           out, "missing.csv")
    rows = _good_rows()
    rows[15][2] = "abc"   # header is row 1, so list index 15 is CSV row 17
    bad = _angles_csv(tmp_path / "data.csv", rows)
    _assert_one_line_error(_run_fit("--csv", str(bad), "--fit-subjects", "2", "--out", str(out)),
                           out, "data.csv row 17 column fe_deg: not a number 'abc'")
    rows = _good_rows()
    rows[4][3] = "nan"
    _assert_one_line_error(_run_fit("--csv", str(_angles_csv(tmp_path / "n.csv", rows)),
                                    "--fit-subjects", "2", "--out", str(out)),
                           out, "row 6 column d2_mm")
    (tmp_path / "cols.csv").write_text("subject,rud_deg,d2_mm\nS1,1,18\n")
    _assert_one_line_error(_run_fit("--csv", str(tmp_path / "cols.csv"), "--out", str(out)),
                           out, "missing column(s) fe_deg")
    few = _angles_csv(tmp_path / "few.csv", _good_rows(12))
    _assert_one_line_error(_run_fit("--csv", str(few), "--out", str(out)), out, "at least 30")
    (tmp_path / "poses.csv").write_text(",".join(cohort.POSE_COLUMNS) + "\n")
    _assert_one_line_error(_run_fit("--csv", str(tmp_path / "poses.csv"), "--out", str(out)),
                           out, "--sensor-origin-mm")
    _assert_one_line_error(_run_fit("--method", "newton", "--out", str(out)), out, "newton")


def test_fit_cli_on_a_good_csv(tmp_path):
    out = tmp_path / "fit.json"
    good = _angles_csv(tmp_path / "good.csv", _good_rows(90))
    result = _run_fit("--csv", str(good), "--fit-subjects", "2", "--out", str(out))
    assert result.returncode == 0, result.stderr
    document = json.loads(out.read_text())
    assert document["validation"]["subjects"] == 1
    assert document["goodness_of_fit"]["rmse"] < 0.5   # noise 0.3 mm on a benign law
