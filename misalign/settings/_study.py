"""Study settings: typed, frozen dataclasses loaded from TOML, with the seed inside.

A study is fully described by one ``StudySettings``: which exoskeleton design, how it
interacts with the wrist, at which evaluation level, the d2 model, the trajectory and
every physical parameter (anthropometry, strap stiffness and damping, exoskeleton masses,
gravity). Anything not given in a file keeps the default documented here.

Strap defaults come from measured limb-interface stiffness (Schiebl et al., Sensors
2025, upper arm): 2.1 N/mm along the limb, 4.5 N/mm across it, 0.03 N m/deg about the
long axis and about 0.2 N m/deg about the other two. No wrist-specific values were found.

Gravity comes from a named forearm ``posture`` (``POSTURE_GRAVITY_M_S2``) unless
``gravity_in_forearm_m_s2`` gives the vector explicitly: an explicit vector wins over the
posture (the library and a file alike); a file that writes both and they disagree is
refused; ``--posture`` on the command line replaces a file's vector (flags override the
file). The comfort thresholds are the ``[comfort]`` table (``ComfortSettings``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import tomllib

from misalign.settings._comfort import COMFORT_LOADS, ComfortSettings  # noqa: F401
from misalign.settings._errors import SettingsError
from misalign.settings._parts import (  # noqa: F401
    POSTURE_GRAVITY_M_S2,
    POSTURES,
    Anthropometry,
    ExoSettings,
    PostureGravity,
    StrapSettings,
)
from misalign.settings._ranges import bounded, range_violation
from misalign.settings._recording import RecordingSettings, validate_recording
from misalign.util._errors import one_line
from misalign.util._files import not_a_regular_file


@dataclass(frozen=True)
class StudySettings:
    """Everything that defines one study run."""

    # A design name, a comma list of names, or "all" (a comparison).
    design: str = "fixed_axis"
    # robot-led: motors drive the exo's joints along its drive law, base rigid on the
    # forearm; human-led: motors off (passive joints), base floating on the forearm strap.
    mode: str = "robot-led"
    # Overrides the mode's mount of the exo base: "rigid" or "strapped".
    mount: str | None = None
    level: str = "kinematic"
    # How a strap carries load: "bushing" (a linear 6-axis spring at a point) or "patch"
    # (its cuff as a contact patch over the limb: pressure, skin friction, stick and
    # slip, lift-off; misalign.plant.straps).
    strap_model: str = "patch"
    # Dynamic level: "compiled" (misalign's implicit stepper) or "drake" (the oracle).
    engine: str = "compiled"
    # The human wrist model (misalign.plant.humans): "yu_xu" (the paper's sliding centre),
    # "two_row" (OpenSim's radiocarpal + midcarpal rows) or "fixed_pivot" (one fixed
    # centre); a comma list or "all" compares the designs against each.
    human: str = "yu_xu"
    # A name from misalign.d2.D2_MODEL_NAMES or the path of a fit JSON.
    d2_model: str = "published-extension-positive"
    # None: the shipped synthetic protocol trial.
    trajectory: str | None = None
    columns: str | None = None
    sample_rate_hz: float = bounded(
        100.0,
        1.0,
        2000.0,
        unit="Hz",
        why="wrist motion has no content above ~20 Hz; motion capture records at up to ~1 kHz",
    )
    # Fingertip-pose recordings in the Leap sensor frame {L}: the sensor origin in {0}
    # (the paper's p_0Lorg, mm). None: poses are already in {0}.
    sensor_origin_mm: tuple[float, float, float] | None = bounded(
        None,
        -2000.0,
        2000.0,
        unit="mm",
        flag="--sensor-origin-mm",
        why="each component: a sensor within arm's reach",
    )
    # Zero-phase low-pass cutoff; the trajectory stage also needs it below the Nyquist
    # frequency and above one period per recording.
    lowpass_hz: float | None = bounded(
        None,
        1e-3,
        1000.0,
        unit="Hz",
        flag="--lowpass-hz",
        why="below Nyquist and above one period per recording, checked on the recording",
    )
    neutral_calibration_s: float | None = bounded(
        None,
        1e-3,
        3600.0,
        unit="s",
        flag="--neutral-calibration-s",
        why="a rest period at the start, shorter than the recording",
    )
    # Samples whose angles lie outside the d2 model's domain of validity: "extend" (the
    # law continued beyond its domain, bounded, without a jump in value or slope:
    # misalign.d2.extension), "clamp" (the law at the samples' projection onto the
    # domain), "refuse" or "extrapolate" (the law as it is); all marked. A d2 outside
    # the plausible range is refused in any case.
    outside_domain: str = "extend"
    # Forearm horizontal, in one of POSTURES; it sets gravity unless the vector below
    # is given. Default thumb-up (neutral pronation-supination): gravity +Y0, ulnarly.
    posture: str = "thumb-up"
    # Gravity in the forearm frame {0}, m/s^2: an explicit vector, which wins over the
    # posture. None (default): the posture's vector. Read it after construction: it is
    # always the vector in use.
    gravity_in_forearm_m_s2: tuple[float, float, float] | None = bounded(
        None, -30.0, 30.0, unit="m/s^2", why="each component: up to 3 g"
    )
    # Dynamic step; None: error-controlled (compiled) or half the stability limit (drake).
    time_step_s: float | None = bounded(
        None, 1e-5, 0.1, unit="s", flag="--dt", why="below 1e-5 s a dynamic run takes hours"
    )
    # How timeseries is written: "csv" (timeseries.csv) or "parquet" (timeseries.parquet,
    # columnar and typed, for long recordings).
    timeseries_format: str = "csv"
    seed: int = bounded(0, 0, 2**32 - 1, why="numpy's seed range")
    anthropometry: Anthropometry = field(default_factory=Anthropometry)
    hand_strap: StrapSettings = field(default_factory=StrapSettings)
    forearm_strap: StrapSettings = field(default_factory=StrapSettings)
    exo: ExoSettings = field(default_factory=ExoSettings)
    comfort: ComfortSettings = field(default_factory=ComfortSettings)
    # Gaps, time window, static neutral trial: the [recording] table.
    recording: RecordingSettings = field(default_factory=RecordingSettings)
    # Design name -> its parameters (the [design.<name>] tables); designs not listed
    # use their defaults.
    design_parameters: dict = field(default_factory=dict)

    def __post_init__(self):
        gravity = self.gravity_in_forearm_m_s2
        if gravity is None or isinstance(gravity, PostureGravity):
            if self.posture not in POSTURE_GRAVITY_M_S2:
                raise SettingsError(
                    f"field posture must be one of {', '.join(POSTURES)}, got {self.posture!r}"
                )
            gravity = PostureGravity(POSTURE_GRAVITY_M_S2[self.posture])
        else:
            gravity = tuple(gravity)
        object.__setattr__(self, "gravity_in_forearm_m_s2", gravity)

    @property
    def gravity_source(self):
        """ "posture" or "explicit" (gravity_in_forearm_m_s2 given, posture not used)."""
        return "posture" if isinstance(self.gravity_in_forearm_m_s2, PostureGravity) else "explicit"

    def to_dict(self):
        """Plain dict (for summary.json), tuples as lists, with where gravity came from."""
        record = _jsonable(dataclasses.asdict(self))
        record["gravity_source"] = self.gravity_source
        return record

    def parameters_of(self, design):
        """The parameters of a design: its table (a file's ``[design.<name>]`` table is
        built into ``design.Parameters`` here, checked field by field and range by
        range, when ``misalign.plant.validate_settings`` has not built it yet), or its
        defaults."""
        parameters = self.design_parameters.get(design.name)
        if isinstance(parameters, DesignTable):
            parameters = build_design_parameters(design.Parameters, parameters, design.name)
        return parameters or design.default_parameters()

    @property
    def drive(self):
        return MODE_DRIVE_MOUNT[self.mode][0]

    @property
    def resolved_mount(self):
        return self.mount or MODE_DRIVE_MOUNT[self.mode][1]


MODES = ("robot-led", "human-led")
# The user-facing shorthand: mode -> (drive of the motor joints, default mount).
MODE_DRIVE_MOUNT = {"robot-led": ("driven", "rigid"), "human-led": ("passive", "strapped")}
MOUNTS = ("rigid", "strapped")
LEVELS = ("kinematic", "quasi-static", "dynamic")
STRAP_MODELS = ("patch", "bushing")
ENGINES = ("compiled", "drake")
TIMESERIES_FORMATS = ("csv", "parquet")
# As misalign.d2.POLICIES (not imported: the settings stay free of the model code).
OUTSIDE_DOMAIN_POLICIES = ("extend", "clamp", "refuse", "extrapolate")
# Fields that moved out of [exo] into each design's own table.
_MOVED_TO_DESIGN = ("base_mass_kg", "gimbal_mass_kg", "hand_link_mass_kg")

_NESTED = {
    "anthropometry": Anthropometry,
    "hand_strap": StrapSettings,
    "forearm_strap": StrapSettings,
    "exo": ExoSettings,
    "comfort": ComfortSettings,
    "recording": RecordingSettings,
}


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


def _coerce(where, name, value, annotation):
    """Check one TOML value against its field's annotation; ints are fine for floats."""
    annotation = str(annotation)
    optional = "None" in annotation
    if value is None and optional:
        return None
    if annotation.startswith("tuple"):
        if (
            not isinstance(value, list)
            or len(value) != 3
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        ):
            raise SettingsError(f"{where}: field {name} must be a list of 3 numbers")
        return tuple(float(v) for v in value)
    if annotation.startswith("float"):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SettingsError(f"{where}: field {name} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise SettingsError(f"{where}: field {name} must be finite, got {value!r}")
        return float(value)
    if annotation.startswith("int"):
        if isinstance(value, bool) or not isinstance(value, int):
            raise SettingsError(f"{where}: field {name} must be an integer, got {value!r}")
        return value
    if annotation.startswith("str"):
        if not isinstance(value, str):
            raise SettingsError(f"{where}: field {name} must be a string, got {value!r}")
        return value
    return value


class DesignTable(dict):
    """A ``[design.<name>]`` table as the file gave it, with where it came from.

    The settings layer knows no designs: the plant layer (``misalign.plant.validate_settings``)
    checks the name against the registry and builds the design's own parameters from it
    (``build_fields``)."""

    def __init__(self, table=(), where="settings"):
        # The defaults let dataclasses.asdict rebuild one from its items.
        super().__init__(table)
        self.where = where


def _design_tables(value, where):
    """The TOML ``design`` key: a name (or comma list / "all"), or a table with ``name``
    and one sub-table per design: ``[design.<name>]``."""
    if isinstance(value, str):
        return value, {}
    if not isinstance(value, dict):
        raise SettingsError(f"{where}: field design must be a name or a table")
    name = value.get("name", "fixed_axis")
    if not isinstance(name, str):
        raise SettingsError(f"{where}: field design.name must be a string, got {name!r}")
    parameters = {}
    for key, table in value.items():
        if key == "name":
            continue
        if not isinstance(table, dict):
            raise SettingsError(f"{where}: design.{key} must be a table")
        parameters[key] = DesignTable(table, f"{where} [design.{key}]")
    return name, parameters


def build_design_parameters(parameters_cls, table: DesignTable, name: str, where: str = "settings"):
    """A ``[design.<name>]`` table built into the design's ``Parameters``, each field
    checked against its type and range (SettingsError naming ``where`` and the field)."""
    parameters = build_fields(parameters_cls, table, table.where)
    violation = range_violation(parameters, prefix=f"design.{name}.")
    if violation:
        raise SettingsError(f"{where}: {violation}")
    return parameters


def build_fields(cls, table, where):
    """``cls(**table)`` with every value checked against its field: unknown fields, types
    and ranges raise SettingsError naming ``where`` and the field."""
    return _build(cls, table, where)


def _build(cls, table, where):
    known = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for name, value in table.items():
        if cls is StudySettings and name == "design":
            kwargs["design"], kwargs["design_parameters"] = _design_tables(value, where)
            continue
        if cls is ExoSettings and name in _MOVED_TO_DESIGN:
            raise SettingsError(
                f"{where}: field {name} moved to the design's own table, "
                f"e.g. [design.fixed_axis] {name} = {value!r}"
            )
        if name not in known or (cls is StudySettings and name == "design_parameters"):
            raise SettingsError(
                f"{where}: unknown field {name!r} (known: {', '.join(sorted(known))})"
            )
        if name in _NESTED and cls is StudySettings:
            if not isinstance(value, dict):
                raise SettingsError(f"{where}: [{name}] must be a table")
            kwargs[name] = _build(_NESTED[name], value, f"{where} [{name}]")
        else:
            kwargs[name] = _coerce(where, name, value, known[name].type)
    if (
        cls is StudySettings
        and "posture" in kwargs
        and kwargs.get("gravity_in_forearm_m_s2") is not None
        and kwargs["posture"] in POSTURE_GRAVITY_M_S2
        and tuple(kwargs["gravity_in_forearm_m_s2"]) != POSTURE_GRAVITY_M_S2[kwargs["posture"]]
    ):
        posture = kwargs["posture"]
        raise SettingsError(
            f"{where}: fields posture and gravity_in_forearm_m_s2 disagree (posture "
            f"{posture} is gravity {list(POSTURE_GRAVITY_M_S2[posture])} m/s^2); give "
            "one of them: the vector, when given, overrides the posture"
        )
    try:
        return cls(**kwargs)
    except ValueError as error:
        raise SettingsError(f"{where}: {error}") from None


def validate(settings: StudySettings, where="settings"):
    """Physical sanity of the values; raises SettingsError naming the field."""
    if settings.mode not in MODES:
        raise SettingsError(
            f"{where}: field mode must be one of {', '.join(MODES)}, got {settings.mode!r}"
        )
    if settings.mount is not None and settings.mount not in MOUNTS:
        raise SettingsError(
            f"{where}: field mount must be one of {', '.join(MOUNTS)}, got {settings.mount!r}"
        )
    if settings.outside_domain not in OUTSIDE_DOMAIN_POLICIES:
        raise SettingsError(
            f"{where}: field outside_domain must be one of "
            f"{', '.join(OUTSIDE_DOMAIN_POLICIES)}, "
            f"got {settings.outside_domain!r}"
        )
    if settings.level not in LEVELS:
        raise SettingsError(
            f"{where}: field level must be one of {', '.join(LEVELS)}, got {settings.level!r}"
        )
    for name, allowed in (("strap_model", STRAP_MODELS), ("engine", ENGINES)):
        if getattr(settings, name) not in allowed:
            raise SettingsError(
                f"{where}: field {name} must be one of {', '.join(allowed)}, "
                f"got {getattr(settings, name)!r}"
            )
    if settings.posture not in POSTURES:
        raise SettingsError(
            f"{where}: field posture must be one of {', '.join(POSTURES)}, got {settings.posture!r}"
        )
    # Never None once constructed: __post_init__ puts the posture's vector in its place.
    gravity = tuple(settings.gravity_in_forearm_m_s2 or ())
    if len(gravity) != 3 or not all(
        isinstance(g, (int, float)) and not isinstance(g, bool) and math.isfinite(g)
        for g in gravity
    ):
        raise SettingsError(
            f"{where}: field gravity_in_forearm_m_s2 must be 3 finite "
            f"numbers, got {list(gravity)!r}"
        )
    # Every bounded number (the fields declared with misalign.settings._ranges.bounded, docs/reference.md's
    # input-range table): finite and within its physical range.
    violation = range_violation(settings)
    if violation:
        raise SettingsError(f"{where}: {violation}")
    for name in ("hand_strap", "forearm_strap"):
        strap = getattr(settings, name)
        if strap.friction_dynamic > strap.friction_static:
            raise SettingsError(
                f"{where}: field {name}.friction_dynamic ({strap.friction_dynamic!r}) must "
                f"not exceed {name}.friction_static ({strap.friction_static!r})"
            )
        if not 2.0 * strap.transverse_stiffness_n_per_mm > strap.axial_stiffness_n_per_mm:
            raise SettingsError(
                f"{where}: field {name}.axial_stiffness_n_per_mm must be less than twice "
                "transverse_stiffness_n_per_mm (a contact patch's axial stiffness is its "
                "skin's shear alone, its transverse one half shear and half pressure)"
            )
    validate_comfort(settings.comfort, where)
    validate_recording(settings.recording, where)
    if settings.timeseries_format not in TIMESERIES_FORMATS:
        raise SettingsError(
            f"{where}: field timeseries_format (--format) must be one of "
            f"{', '.join(TIMESERIES_FORMATS)}, got {settings.timeseries_format!r}"
        )
    for design_name, parameters in settings.design_parameters.items():
        if isinstance(parameters, DesignTable):
            continue  # not built yet: misalign.plant.validate_settings checks it
        violation = range_violation(parameters, prefix=f"design.{design_name}.")
        if violation:
            raise SettingsError(f"{where}: {violation}")
    if settings.anthropometry.hand_cuff_mm >= settings.anthropometry.a4_mm:
        raise SettingsError(f"{where}: field anthropometry.hand_cuff_mm must be less than a4_mm")
    return settings


def validate_comfort(comfort: ComfortSettings, where="settings"):
    """Every threshold finite and within its range, and each pain threshold above its
    discomfort threshold; raises SettingsError naming the field."""
    violation = range_violation(comfort, prefix="comfort.")
    if violation:
        raise SettingsError(f"{where}: {violation}")
    for load in COMFORT_LOADS:
        discomfort = getattr(comfort, f"{load}_discomfort_kpa")
        pain = getattr(comfort, f"{load}_pain_kpa")
        if not pain > discomfort:
            raise SettingsError(
                f"{where}: field comfort.{load}_pain_kpa ({pain!r}) must "
                f"be above comfort.{load}_discomfort_kpa ({discomfort!r})"
            )
    return comfort


def load_settings(path) -> StudySettings:
    """Read a study TOML file (top-level fields plus [anthropometry], [hand_strap],
    [forearm_strap], [exo], [comfort] and [recording] tables) into validated
    StudySettings."""
    path = Path(path)
    try:
        kind = not_a_regular_file(path)
        if kind:
            raise SettingsError(f"{path}: is {kind}, not a settings file")
        with path.open("rb") as stream:
            table = tomllib.load(stream)
    except FileNotFoundError:
        raise SettingsError(f"{path}: no such settings file") from None
    except RecursionError:
        raise SettingsError(f"{path}: not valid TOML (nested too deeply)") from None
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        # A binary file fails in the decoder, not the parser: name the file either way.
        raise SettingsError(f"{path}: not valid TOML ({one_line(error)})") from None
    return validate(_build(StudySettings, table, str(path)), where=str(path))


def replace(settings: StudySettings, **changes) -> StudySettings:
    """dataclasses.replace that re-validates."""
    return validate(dataclasses.replace(settings, **changes))
