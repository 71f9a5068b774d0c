"""Comfort from the load that dominates (pressure and shear against [comfort] thresholds)
and gravity from a named forearm posture (issue 8).

Self-contained like test_study_cli: every fixture here is module-scoped, runs the
command in process (misalign.study.main) and writes into its own temporary directory.
"""

import dataclasses
import json
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import run_study_command as run_captured

from misalign.levels._metrics import STRAPS, comfort_flag, comfort_level, study_metrics
from misalign.levels._readout import Loads, StrapLoads
from misalign.runs._runner import run_study
from misalign.settings._comfort import (
    COMFORT_LOADS,
    THRESHOLD_SOURCES,
    threshold_sources,
    upper_bounds,
)
from misalign.settings._study import (
    ComfortSettings,
    SettingsError,
    StudySettings,
    load_settings,
    validate,
)
from misalign.study import main

REPO = Path(__file__).resolve().parents[1]

# The documented vectors (README, "Settings"), written out here rather than read from
# misalign.settings._study, so a changed table in the code fails this test.
DOCUMENTED_GRAVITY = {
    "thumb-up": (0.0, 9.81, 0.0),
    "palm-down": (0.0, 0.0, 9.81),
    "palm-up": (0.0, 0.0, -9.81),
}


def strict_json(text):
    def refuse(constant):
        raise ValueError(f"non-standard JSON constant {constant}")

    return json.loads(text, parse_constant=refuse)


def summary(directory):
    return strict_json((Path(directory) / "summary.json").read_text())


def timeseries(directory):
    path = Path(directory) / "timeseries.csv"
    header = path.read_text().splitlines()[0].split(",")
    table = np.loadtxt(path, delimiter=",", skiprows=1)
    return {name: table[:, k] for k, name in enumerate(header)}


def write_config(path, text):
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def robot_led(tmp_path_factory):
    """The shipped trial, fixed_axis robot-led kinematic (the command's defaults)."""
    out = tmp_path_factory.mktemp("robot") / "out"
    status, _, stderr = run_captured(["--design", "fixed_axis", "--out", out])
    assert status == 0, stderr
    return out


@pytest.fixture(scope="module")
def human_led(tmp_path_factory):
    """The shipped trial, fixed_axis human-led quasi-static (a floating base: a real
    forearm strap with lateral and axial load on both straps)."""
    out = tmp_path_factory.mktemp("human") / "out"
    status, _, stderr = run_captured(
        ["--design", "fixed_axis", "--mode", "human-led", "--level", "quasi-static", "--out", out]
    )
    assert status == 0, stderr
    return out


# ---- A. the stresses and the flag -----------------------------------------------------


# Robot-led checks the same formulas on both straps in the fast loop; the human-led
# quasi-static run of the whole shipped trial is slow.
@pytest.mark.parametrize("case", ["robot_led", pytest.param("human_led", marks=pytest.mark.slow)])
def test_shear_and_pressure_metrics_are_their_closed_forms_from_the_timeseries(case, request):
    """A strap that acts at a point (a bushing, or the rigid mount's load on the forearm)
    spreads its load on the cuff's contact area (misalign.levels._stresses): pressure
    from the force pressing on the wrap-around cuff plus the edge pressure of the
    moments that tilt it, shear from the axial force and the torsion. A contact patch
    resolves its own peak, which the metric and the column must agree on."""
    out = request.getfixturevalue(case)
    record, columns = summary(out), timeseries(out)
    metrics = record["metrics"]
    for strap in STRAPS:
        column = columns[f"{strap}_pressure_kpa"]
        assert metrics[f"{strap}_pressure_peak_kpa"] == pytest.approx(column.max(), rel=1e-12)
        assert metrics[f"{strap}_shear_peak_kpa"] == pytest.approx(
            columns[f"{strap}_shear_kpa"].max(), rel=1e-12
        )
        # A peak is never below the mean over the cuff.
        assert np.all(column >= columns[f"{strap}_pressure_mean_kpa"] - 1e-12)
        if f"{strap}_slip_axial_mm" in columns:
            continue  # a contact patch: its own peak (tests/test_strap_patch.py)
        parameters = record["parameters"][f"{strap}_strap"]
        area_m2 = parameters["contact_area_cm2"] * 1e-4
        width_m = parameters["cuff_width_mm"] * 1e-3
        circumference_m = record["parameters"]["anthropometry"][f"{strap}_circumference_mm"] * 1e-3
        radius_m = circumference_m / (2 * np.pi)
        axial, normal, lateral = (
            columns[f"{strap}_force_{a}_n"] for a in ("axial", "normal", "lateral")
        )
        torsion, tilt_y, tilt_z = (
            columns[f"{strap}_torque_{a}_nm"] for a in ("axial", "normal", "lateral")
        )
        mean = np.sqrt(normal**2 + lateral**2) / area_m2
        edge = 6 * np.sqrt(tilt_y**2 + tilt_z**2) / (area_m2 / width_m * width_m**2)
        shear = (np.abs(axial) + np.abs(torsion) / radius_m) / area_m2
        # The columns are repr-exact floats of the same loads, so only the order of the
        # floating-point operations differs: 1e-12 relative is round-off; a dropped
        # moment or a wrong area is a change of percent.
        assert np.allclose(column, (mean + edge) / 1e3, rtol=1e-12, atol=1e-12)
        assert np.allclose(columns[f"{strap}_shear_kpa"], shear / 1e3, rtol=1e-12, atol=1e-12)


def test_stresses_of_a_point_load_in_closed_form():
    """On a 10 cm^2 hand cuff 30 mm wide (so 33.3 mm across) on a 200 mm hand: axial 3 N,
    normal 2 N, lateral 4 N, a 0.1 N m torsion and 0.05 N m tilting the cuff along the
    limb. Pressure: sqrt(2^2 + 4^2) N / 10 cm^2 = 4.472 kPa pressing, plus the tilt's edge
    pressure 6 x 0.05 / (0.0333 x 0.03^2) = 10 kPa; shear: 3 N / 10 cm^2 = 3 kPa plus
    the torsion 0.1 / (31.83 mm x 10 cm^2) = 3.1416 kPa."""
    n = 5
    force = np.zeros((n, 3))
    torque = np.zeros((n, 3))
    force[2] = (3.0, 2.0, 4.0)
    torque[2] = (0.1, 0.0, 0.05)
    zeros = np.zeros((n, 3))
    loads = Loads(
        hand=StrapLoads(zeros, force, torque),
        forearm=StrapLoads(zeros, zeros, zeros),
        forearm_is_mount=False,
        joints=(),
        base_rotation_vector_rad=None,
        base_translation_m=None,
    )
    settings = dataclasses.replace(
        StudySettings(),
        strap_model="bushing",
        hand_strap=dataclasses.replace(StudySettings().hand_strap, contact_area_cm2=10.0),
    )
    motion = SimpleNamespace(d2_mm=np.zeros(n), time_s=0.01 * np.arange(n))
    metrics = study_metrics(motion, loads, settings, np.zeros(n))
    assert metrics["hand_pressure_mean_peak_kpa"] == pytest.approx(np.sqrt(20.0), rel=1e-12)
    assert metrics["hand_pressure_peak_kpa"] == pytest.approx(np.sqrt(20.0) + 10.0, rel=1e-12)
    assert metrics["hand_shear_peak_kpa"] == pytest.approx(3.0 + np.pi, rel=1e-12)
    # 14.5 kPa of pressure is above the 4.0 kPa discomfort threshold, below pain (17.3).
    assert (metrics["comfort"], metrics["comfort_load"], metrics["comfort_strap"]) == (
        "discomfort-possible",
        "pressure",
        "hand",
    )


def test_shipped_trial_robot_led_is_flagged_by_the_rigid_mounts_moment(robot_led):
    """Robot-led on the rigid mount the hand strap slides rather than pushes: its peak
    pressure (the tightening's 2.7 kPa plus the load) stays below the 4.0 kPa discomfort
    threshold. The rigid mount's moment on the forearm (0.53 N m) presses the forearm
    cuff's edge to 45 kPa, above pain (17.3): the flag names the forearm and pressure.
    Margins of 13 % and 2.6x, so the verdict flips only on a change of model or
    threshold."""
    metrics = summary(robot_led)["metrics"]
    comfort = ComfortSettings()
    assert (metrics["comfort"], metrics["comfort_load"], metrics["comfort_strap"]) == (
        "pain-possible",
        "pressure",
        "forearm",
    )
    assert metrics["hand_pressure_peak_kpa"] < 0.9 * comfort.pressure_discomfort_kpa
    assert metrics["hand_pressure_mean_peak_kpa"] == pytest.approx(2.7, abs=0.05)
    assert metrics["forearm_pressure_peak_kpa"] > 2.5 * comfort.pressure_pain_kpa
    assert metrics["forearm_torque_peak_nm"] > 0.4
    assert metrics["comfort_thresholds_kpa"] == {
        "pressure": {"discomfort": 4.0, "pain": 17.3},
        "shear": {"discomfort": 4.0, "pain": 17.3},
    }


@pytest.mark.slow
def test_shipped_trial_human_led_is_flagged_by_the_hand_straps_pressure(human_led):
    """Human-led the device hangs on both straps; the hand cuff's most loaded element
    reaches about 6.1 kPa (the tightening included), above the 4.0 kPa discomfort
    threshold and far below pain; the shear stays below its threshold."""
    metrics = summary(human_led)["metrics"]
    assert (metrics["comfort"], metrics["comfort_load"], metrics["comfort_strap"]) == (
        "discomfort-possible",
        "pressure",
        "hand",
    )
    assert metrics["comfort_shear"] == "below-discomfort"
    assert 4.4 < metrics["hand_pressure_peak_kpa"] < 12.0


def test_flag_names_what_set_it_and_the_worst_level_wins():
    comfort = ComfortSettings()
    peaks = {
        ("hand", "pressure"): 20.0,
        ("hand", "shear"): 5.0,
        ("forearm", "pressure"): 1.0,
        ("forearm", "shear"): 1.0,
    }
    assert comfort_flag(peaks, comfort) == ("pain-possible", "pressure", "hand")
    peaks[("forearm", "shear")] = 30.0
    assert comfort_flag(peaks, comfort) == ("pain-possible", "shear", "forearm")
    quiet = {key: 0.1 for key in peaks}
    quiet[("hand", "shear")] = 3.9  # 97.5 % of its threshold: the nearest one
    assert comfort_flag(quiet, comfort) == ("below-discomfort", "shear", "hand")


def test_thresholds_from_a_config_table_are_used(tmp_path):
    # Pressure thresholds raised above the rigid mount's 45 kPa edge pressure and shear
    # discomfort lowered below the forearm's 4.6 kPa peak: the same run is now flagged
    # by shear, not pressure.
    config = write_config(
        tmp_path / "comfort.toml",
        """
[comfort]
pressure_discomfort_kpa = 50.0
pressure_pain_kpa = 60.0
shear_discomfort_kpa = 1.5
shear_pain_kpa = 25.0
""",
    )
    out = tmp_path / "out"
    status, _, stderr = run_captured(["--design", "fixed_axis", "--config", config, "--out", out])
    assert status == 0, stderr
    record = summary(out)
    metrics = record["metrics"]
    assert (metrics["comfort"], metrics["comfort_load"], metrics["comfort_strap"]) == (
        "discomfort-possible",
        "shear",
        "forearm",
    )
    assert metrics["comfort_pressure"] == "below-discomfort"
    assert metrics["comfort_thresholds_kpa"] == {
        "pressure": {"discomfort": 50.0, "pain": 60.0},
        "shear": {"discomfort": 1.5, "pain": 25.0},
    }
    assert record["parameters"]["comfort"] == {
        "pressure_discomfort_kpa": 50.0,
        "pressure_pain_kpa": 60.0,
        "shear_discomfort_kpa": 1.5,
        "shear_pain_kpa": 25.0,
    }


def test_shipped_config_spells_out_the_comfort_defaults():
    assert load_settings(REPO / "studies" / "fixed_axis.toml").comfort == ComfortSettings()


@pytest.mark.parametrize(
    "body, field",
    [
        ("shear_discomfort_kpa = -1.0", "shear_discomfort_kpa"),
        ("pressure_pain_kpa = nan", "pressure_pain_kpa"),
        ("pressure_discomfort_kpa = 0", "pressure_discomfort_kpa"),
        ("shear_pain_kpa = 2.0", "shear_pain_kpa"),  # below shear discomfort 4.0
        ("pressure_discomfort_kpa = 20.0", "pressure_pain_kpa"),  # pain 17.3 below it
        ('shear_pain_kpa = "high"', "shear_pain_kpa"),
        ("shear_limit_kpa = 5.0", "shear_limit_kpa"),
    ],
)
def test_bad_threshold_is_one_line_naming_the_field(tmp_path, body, field):
    config = write_config(tmp_path / "bad.toml", f"[comfort]\n{body}\n")
    out = tmp_path / "out"
    status, stdout, stderr = run_captured(
        ["--design", "fixed_axis", "--config", config, "--out", out]
    )
    assert status == 2
    assert len(stderr.strip().splitlines()) == 1, stderr
    assert field in stderr and "Traceback" not in stderr
    assert not out.exists()


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"shear_pain_kpa": float("nan")}, "comfort.shear_pain_kpa"),
        ({"pressure_discomfort_kpa": -4.0}, "comfort.pressure_discomfort_kpa"),
        ({"shear_discomfort_kpa": 20.0}, "comfort.shear_pain_kpa"),
    ],
)
def test_bad_threshold_from_python_is_refused_naming_the_field(changes, field):
    settings = dataclasses.replace(StudySettings(), comfort=ComfortSettings(**changes))
    with pytest.raises(SettingsError, match=re.escape(field)):
        validate(settings)


# ---- A2. where each threshold comes from ---------------------------------------------

# The sourced defaults (docs/reference.md, "Metrics, stresses and comfort"), written out
# here rather than read from misalign.settings._comfort, so a changed default fails here.
DOCUMENTED_THRESHOLDS_KPA = {
    "pressure_discomfort_kpa": 4.0,  # Schiele, IROS 2009: top of 10-30 mmHg, arm
    "pressure_pain_kpa": 17.3,  # Kozinc et al. 2021: women's mean, 20 cm^2, thigh
    "shear_discomfort_kpa": 4.0,  # placeholder: the pressure discomfort threshold
    "shear_pain_kpa": 17.3,  # placeholder: the pressure pain threshold
}
SOURCE_KEYS = {"default_kpa", "source", "region", "measured", "duration", "caveat"}


def threshold_fields():
    return [f.name for f in dataclasses.fields(ComfortSettings)]


def test_defaults_are_the_documented_sourced_values():
    comfort = ComfortSettings()
    assert {name: getattr(comfort, name) for name in threshold_fields()} == (
        DOCUMENTED_THRESHOLDS_KPA
    )
    assert comfort.thresholds_kpa() == {
        "pressure": {"discomfort": 4.0, "pain": 17.3},
        "shear": {"discomfort": 4.0, "pain": 17.3},
    }


def test_every_threshold_names_its_source_region_measure_and_duration():
    assert list(THRESHOLD_SOURCES) == threshold_fields()
    for name, source in THRESHOLD_SOURCES.items():
        entry = source.as_dict()
        assert set(entry) == SOURCE_KEYS, name
        for key in SOURCE_KEYS - {"default_kpa"}:
            assert isinstance(entry[key], str) and entry[key].strip(), (name, key)
        # The source agrees with the default the field declares.
        assert source.default_kpa == getattr(ComfortSettings(), name), name


def test_the_sources_say_what_kind_of_number_each_is():
    """A comfortable range is not an onset, a mean is not an onset, and shear has none."""
    assert (
        "not a measured discomfort onset" in THRESHOLD_SOURCES["pressure_discomfort_kpa"].measured
    )
    assert "not an onset" in THRESHOLD_SOURCES["pressure_pain_kpa"].measured
    assert "thigh" in THRESHOLD_SOURCES["pressure_pain_kpa"].region
    for name in ("shear_discomfort_kpa", "shear_pain_kpa"):
        source = THRESHOLD_SOURCES[name]
        assert source.source.startswith("none: a placeholder")
        assert "not a measured shear threshold" in source.caveat
        # The sacrum's ischaemia shear is named for what it is, not used as the value.
        assert "3.1 kPa" in source.measured and "sacrum" in source.measured
        assert source.default_kpa != 3.1
    # The placeholders are the pressure thresholds, value for value.
    assert THRESHOLD_SOURCES["shear_discomfort_kpa"].default_kpa == (
        THRESHOLD_SOURCES["pressure_discomfort_kpa"].default_kpa
    )
    assert THRESHOLD_SOURCES["shear_pain_kpa"].default_kpa == (
        THRESHOLD_SOURCES["pressure_pain_kpa"].default_kpa
    )


def test_the_upper_bounds_lie_above_every_threshold():
    bounds = upper_bounds()
    assert set(bounds) == {"lower_arm_and_wrist", "hand"}
    for name, bound in bounds.items():
        assert set(bound) == SOURCE_KEYS, name
        assert "ISO/TS 15066" in bound["source"] and "not a comfort threshold" in bound["caveat"]
        assert bound["default_kpa"] > max(DOCUMENTED_THRESHOLDS_KPA.values())
    # The force limits spread on the default 24 cm^2 contact, as the caveats state them.
    area_m2 = StudySettings().hand_strap.contact_area_cm2 * 1e-4
    assert 160.0 / area_m2 / 1e3 == pytest.approx(66.7, abs=0.05)
    assert 140.0 / area_m2 / 1e3 == pytest.approx(58.3, abs=0.05)
    assert "66.7 kPa" in bounds["lower_arm_and_wrist"]["caveat"]
    assert "58.3 kPa" in bounds["hand"]["caveat"]


def test_threshold_sources_are_plain_json_and_say_whose_value_is_used():
    sources = threshold_sources()
    assert strict_json(json.dumps(sources)) == sources
    assert list(sources) == threshold_fields()
    for name, entry in sources.items():
        assert entry["value_kpa"] == entry["default_kpa"] == DOCUMENTED_THRESHOLDS_KPA[name]
        assert entry["from_source"] is True
    # A value from [comfort] is the user's: the entry keeps the source of the default it
    # replaced and says it is not in use.
    own = threshold_sources(ComfortSettings(pressure_pain_kpa=12.0))
    assert own["pressure_pain_kpa"]["value_kpa"] == 12.0
    assert own["pressure_pain_kpa"]["default_kpa"] == 17.3
    assert own["pressure_pain_kpa"]["from_source"] is False
    assert all(own[name]["from_source"] for name in own if name != "pressure_pain_kpa")


@pytest.mark.parametrize("load", ["pressure", "shear"])
def test_the_flag_trips_at_each_sourced_threshold(load):
    """Just below a threshold is the level below; at it (and above) is its level, for
    comfort_level and for the flag over both straps alike."""
    limits = ComfortSettings().thresholds_kpa()[load]
    discomfort, pain = limits["discomfort"], limits["pain"]
    below = lambda value: np.nextafter(value, 0.0)
    cases = [
        (below(discomfort), "below-discomfort"),
        (discomfort, "discomfort-possible"),
        (below(pain), "discomfort-possible"),
        (pain, "pain-possible"),
        (2 * pain, "pain-possible"),
    ]
    for value, level in cases:
        assert comfort_level(value, discomfort, pain) == level, (load, value)
        for strap in STRAPS:
            peaks = {(s, kind): 0.0 for s in STRAPS for kind in COMFORT_LOADS}
            peaks[strap, load] = value
            assert comfort_flag(peaks, ComfortSettings()) == (level, load, strap)


def test_docs_table_gives_each_default_with_its_source():
    """docs/reference.md's comfort-threshold table: one row per field, its default and
    the source's first author (or that it is a placeholder)."""
    lines = (REPO / "docs" / "reference.md").read_text().splitlines()
    start = next(k for k, line in enumerate(lines) if line.startswith("| threshold | value |"))
    rows = {}
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        cells = [cell.strip() for cell in line.strip("|").split("|")]
        rows[cells[0].strip("`")] = cells
    assert list(rows) == threshold_fields()
    for name, cells in rows.items():
        assert float(cells[1]) == DOCUMENTED_THRESHOLDS_KPA[name], name
    assert "Schiele" in rows["pressure_discomfort_kpa"][2]
    assert "Kozinc" in rows["pressure_pain_kpa"][2]
    assert "placeholder" in rows["shear_discomfort_kpa"][2]
    assert "placeholder" in rows["shear_pain_kpa"][2]


# ---- B. posture and gravity ----------------------------------------------------------


@pytest.mark.parametrize(
    "posture",
    [p if p == "thumb-up" else pytest.param(p, marks=pytest.mark.slow) for p in DOCUMENTED_GRAVITY],
)
def test_each_posture_gives_the_documented_gravity_vector(posture, tmp_path):
    settings = StudySettings(posture=posture)
    assert settings.gravity_in_forearm_m_s2 == DOCUMENTED_GRAVITY[posture]
    assert settings.gravity_source == "posture"
    # The plant the study runs on has it, and summary.json records it with the posture.
    (run,) = run_study(StudySettings(posture=posture))
    np.testing.assert_array_equal(
        run.case.plant.gravity_field().gravity_vector(), DOCUMENTED_GRAVITY[posture]
    )
    out = tmp_path / "out"
    status, _, stderr = run_captured(["--design", "fixed_axis", "--posture", posture, "--out", out])
    assert status == 0, stderr
    parameters = summary(out)["parameters"]
    assert parameters["posture"] == posture
    assert parameters["gravity_in_forearm_m_s2"] == list(DOCUMENTED_GRAVITY[posture])
    assert parameters["gravity_source"] == "posture"


def test_default_posture_is_thumb_up_as_before():
    assert StudySettings().posture == "thumb-up"
    assert StudySettings().gravity_in_forearm_m_s2 == (0.0, 9.81, 0.0)


def test_explicit_gravity_wins_over_posture_in_python():
    explicit = StudySettings(posture="palm-down", gravity_in_forearm_m_s2=(0.0, 0.0, 0.0))
    assert explicit.gravity_in_forearm_m_s2 == (0.0, 0.0, 0.0)
    assert explicit.gravity_source == "explicit"
    # Replacing the posture keeps an explicit vector ...
    assert dataclasses.replace(explicit, posture="palm-up").gravity_in_forearm_m_s2 == (
        0.0,
        0.0,
        0.0,
    )
    # ... but re-derives one that came from the posture.
    derived = StudySettings(posture="palm-down")
    moved = dataclasses.replace(derived, posture="palm-up", mode="human-led")
    assert moved.gravity_in_forearm_m_s2 == DOCUMENTED_GRAVITY["palm-up"]
    assert moved.gravity_source == "posture"
    # An explicit vector can be dropped again (None: the posture's).
    back = dataclasses.replace(explicit, gravity_in_forearm_m_s2=None)
    assert back.gravity_in_forearm_m_s2 == DOCUMENTED_GRAVITY["palm-down"]


def test_config_with_explicit_gravity_only_uses_it(tmp_path):
    config = write_config(tmp_path / "g.toml", "gravity_in_forearm_m_s2 = [0.0, 0.0, 0.0]\n")
    loaded = load_settings(config)
    assert loaded.gravity_in_forearm_m_s2 == (0.0, 0.0, 0.0)
    assert loaded.gravity_source == "explicit"


def test_config_with_posture_and_agreeing_gravity_is_accepted(tmp_path):
    config = write_config(
        tmp_path / "g.toml", 'posture = "palm-up"\ngravity_in_forearm_m_s2 = [0, 0, -9.81]\n'
    )
    assert load_settings(config).gravity_in_forearm_m_s2 == (0.0, 0.0, -9.81)


def test_config_with_posture_and_disagreeing_gravity_is_refused(tmp_path):
    config = write_config(
        tmp_path / "g.toml", 'posture = "palm-down"\ngravity_in_forearm_m_s2 = [0.0, 9.81, 0.0]\n'
    )
    out = tmp_path / "out"
    status, _, stderr = run_captured(["--design", "fixed_axis", "--config", config, "--out", out])
    assert status == 2
    assert len(stderr.strip().splitlines()) == 1, stderr
    assert "posture" in stderr and "gravity_in_forearm_m_s2" in stderr
    assert not out.exists()


@pytest.mark.slow
def test_posture_flag_overrides_the_config_gravity(tmp_path):
    config = write_config(tmp_path / "g.toml", "gravity_in_forearm_m_s2 = [0.0, 0.0, 0.0]\n")
    out = tmp_path / "out"
    status, _, stderr = run_captured(
        ["--design", "fixed_axis", "--config", config, "--posture", "palm-down", "--out", out]
    )
    assert status == 0, stderr
    parameters = summary(out)["parameters"]
    assert parameters["posture"] == "palm-down"
    assert parameters["gravity_in_forearm_m_s2"] == [0.0, 0.0, 9.81]
    assert parameters["gravity_source"] == "posture"
    # Without the flag the file's explicit vector is what runs, and is recorded so.
    plain = tmp_path / "plain"
    assert run_captured(["--design", "fixed_axis", "--config", config, "--out", plain])[0] == 0
    assert summary(plain)["parameters"]["gravity_source"] == "explicit"
    assert summary(plain)["parameters"]["gravity_in_forearm_m_s2"] == [0.0, 0.0, 0.0]


@pytest.mark.parametrize(
    "argv, field",
    [
        (["--posture", "sideways"], "--posture"),
    ],
)
def test_bad_posture_flag_is_one_line(argv, field, tmp_path):
    status, _, stderr = run_captured(["--design", "fixed_axis", *argv, "--out", tmp_path / "out"])
    assert status == 2
    assert len(stderr.strip().splitlines()) == 1 and field in stderr


@pytest.mark.parametrize(
    "text, field",
    [
        ('posture = "sideways"\n', "posture"),
        ("gravity_in_forearm_m_s2 = [0.0, nan, 0.0]\n", "gravity_in_forearm_m_s2"),
    ],
)
def test_bad_posture_or_gravity_in_config_is_one_line_naming_the_field(text, field, tmp_path):
    config = write_config(tmp_path / "bad.toml", text)
    status, _, stderr = run_captured(
        ["--design", "fixed_axis", "--config", config, "--out", tmp_path / "out"]
    )
    assert status == 2
    assert len(stderr.strip().splitlines()) == 1, stderr
    assert field in stderr and "Traceback" not in stderr


def readme_posture_table():
    """The rows of the guide's posture table: {(posture, mode): {metric: value}}."""
    lines = (REPO / "docs" / "guide.md").read_text().splitlines()
    start = next(k for k, line in enumerate(lines) if line.startswith("| posture | mode, level |"))
    header = [cell.strip().strip("`") for cell in lines[start].strip("|").split("|")]
    rows = {}
    for line in lines[start + 2 :]:
        if not line.startswith("|"):
            break
        cells = [cell.strip().strip("`") for cell in line.strip("|").split("|")]
        mode, level = (part.strip() for part in cells[1].split(","))
        rows[cells[0], mode, level] = {
            name: float(value) for name, value in zip(header[2:], cells[2:])
        }
    return rows


@pytest.mark.slow
def test_posture_comparison_is_as_documented():
    """The guide's table, re-run: fixed_axis on the shipped trial, robot-led kinematic and
    human-led quasi-static, in each posture."""
    table = readme_posture_table()
    assert {key[0] for key in table} == set(DOCUMENTED_GRAVITY)
    assert len(table) == 6
    runs = {}
    for (posture, mode, level), documented in table.items():
        (run,) = run_study(StudySettings(posture=posture, mode=mode, level=level))
        runs[posture, mode] = run
        for name, value in documented.items():
            # Printed to two decimals, and the runs are deterministic: the run is within
            # half the last digit (0.005, plus float slack) or the table is stale.
            assert run.metrics[name] == pytest.approx(value, abs=0.0051), (posture, mode, name)
    # What the README says about it. Robot-led everything is prescribed: the hand strap
    # is the same in every posture, bit for bit up to round-off (1e-12 N).
    hand = [runs[p, "robot-led"].loads.hand.force_n for p in DOCUMENTED_GRAVITY]
    for other in hand[1:]:
        np.testing.assert_allclose(other, hand[0], rtol=0, atol=1e-12)
    # Human-led, thumb-up's weight turns the device round the forearm: the RUD error is
    # over ten times that of either palm posture (13.2 against 0.3-0.4 deg).
    rud = {p: runs[p, "human-led"].metrics["exo_rud_error_peak_deg"] for p in DOCUMENTED_GRAVITY}
    assert rud["thumb-up"] > 10 * max(rud["palm-down"], rud["palm-up"])
    # ... and no posture changes a comfort flag on the shipped trial.
    for mode in ("robot-led", "human-led"):
        assert len({runs[p, mode].metrics["comfort"] for p in DOCUMENTED_GRAVITY}) == 1


@pytest.mark.slow
def test_timeseries_carries_the_shear_whose_peak_the_metrics_report(tmp_path):
    assert main(["--design", "fixed_axis", "--out", str(tmp_path)]) == 0
    columns = np.genfromtxt(tmp_path / "timeseries.csv", delimiter=",", names=True)
    summary = json.loads((tmp_path / "summary.json").read_text())
    # The same arithmetic on the same forces: equal to round-off.
    assert columns["hand_shear_kpa"].max() == pytest.approx(
        summary["metrics"]["hand_shear_peak_kpa"], rel=1e-12
    )
