"""The d2 model's domain of validity in a study: the published law's valley (a 4 deg
ulnar offset on the shipped trial) is continued beyond the domain (bounded, no jump) and
marked by default, refused on request, and never evaluated silently; the model's
sensitivity is recorded."""

import json

import numpy as np
import pytest
from conftest import run_study_command as run

from misalign.trajectory import default_trajectory_path, load_trajectory


@pytest.fixture(scope="module")
def offset_trial(tmp_path_factory):
    """The shipped trial with a constant 4 deg ulnar offset: its extension troughs reach
    into the published law's valley (d2 down to -18 mm as printed)."""
    trial = load_trajectory(default_trajectory_path())
    path = tmp_path_factory.mktemp("offset") / "offset.csv"
    rud_deg = np.degrees(trial.rud_rad) + 4.0
    fe_deg = np.degrees(trial.fe_rad)
    path.write_text(
        "time_s,rud_deg,fe_deg\n"
        + "".join(
            f"{t!r},{r!r},{f!r}\n"
            for t, r, f in zip(trial.time_s.tolist(), rud_deg.tolist(), fe_deg.tolist())
        )
    )
    return path


def test_the_valley_is_left_out_and_marked_by_default(offset_trial, tmp_path):
    status, stdout, stderr = run(
        ["--design", "fixed_axis", "--trajectory", offset_trial, "--out", tmp_path]
    )
    assert status == 0, stderr
    assert "outside its domain of validity" in stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    fraction = summary["metrics"]["d2_outside_domain_fraction"]
    # About 15 % of the samples (the extension phases) leave the domain.
    assert 0.05 < fraction < 0.3
    columns = np.genfromtxt(tmp_path / "timeseries.csv", delimiter=",", names=True)
    assert columns["d2_outside_domain"].mean() == pytest.approx(fraction, abs=1e-12)
    # Extended from the domain, d2 stays within 2.94 mm (misalign.d2.extension_bound_mm
    # at the conditioning's 4 mm/deg) of where the paper had data (10-26 mm), not at
    # -18 mm: the strap load is a plausible one, not the 73 N the valley gave.
    assert 10.0 - 2.95 < columns["d2_mm"].min() and columns["d2_mm"].max() < 26.0 + 2.95
    assert summary["d2_model_facts"]["domain"]["policy"] == "extend"
    assert summary["metrics"]["hand_force_peak_n"] < 25.0
    facts = summary["d2_model_facts"]
    assert facts["domain"]["n_outside_domain"] == round(fraction * len(columns))
    # RUD drives the published law: about -1.75 mm/deg at neutral against -0.19 for FE.
    assert facts["sensitivity"]["neutral_rud_mm_per_deg"] == pytest.approx(-1.75, abs=0.01)
    assert facts["sensitivity"]["neutral_fe_mm_per_deg"] == pytest.approx(-0.19, abs=0.01)


def test_the_valley_is_refused_on_request_naming_sample_and_time(offset_trial, tmp_path):
    status, _, stderr = run(
        [
            "--design",
            "fixed_axis",
            "--trajectory",
            offset_trial,
            "--outside-domain",
            "refuse",
            "--out",
            tmp_path / "out",
        ]
    )
    assert status == 2
    lines = [line for line in stderr.splitlines() if "error:" in line]
    assert len(lines) == 1 and "sample" in lines[0] and "t = " in lines[0]
    assert "--outside-domain extend" in lines[0]
    assert not (tmp_path / "out").exists()


def test_extrapolating_into_the_valley_is_refused_by_the_plausible_range(offset_trial, tmp_path):
    status, _, stderr = run(
        [
            "--design",
            "fixed_axis",
            "--trajectory",
            offset_trial,
            "--outside-domain",
            "extrapolate",
            "--out",
            tmp_path / "out",
        ]
    )
    assert status == 2
    assert "plausible range" in stderr and "t = " in stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.slow  # the domain fraction and the policy: the valley test above, in the fast loop
def test_the_shipped_trial_is_inside_the_domain(tmp_path):
    status, _, stderr = run(["--design", "fixed_axis", "--out", tmp_path])
    assert status == 0 and "outside its domain" not in stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["metrics"]["d2_outside_domain_fraction"] == 0.0
    assert summary["parameters"]["outside_domain"] == "extend"


def test_active_d2_keeps_its_estimator_inside_the_domain(offset_trial, tmp_path):
    """The device's controller evaluates its d2 estimate as the study does its d2
    model: continued beyond the domain, never at the printed law's pole or in the valley. With
    the study's own model as estimator the misalignment then vanishes (round-off)."""
    status, _, stderr = run(
        ["--design", "active_d2", "--trajectory", offset_trial, "--out", tmp_path]
    )
    assert status == 0, stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["metrics"]["d2_outside_domain_fraction"] > 0.05
    assert summary["metrics"]["hand_force_peak_n"] < 1e-9
