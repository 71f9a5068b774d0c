"""Study files: a cohort, sweeps and design optimisations described in one TOML file.

``load_study_file(path)`` reads and validates a study file into a frozen ``StudyFile``;
anything wrong is one ``SettingsError`` line naming the file and the field, raised
before any case runs. The format (README, "Cohorts, sweeps and optimisation")::

    name = "stiffness-sweep"          # default: the file's stem
    seed = 0                          # every draw of the cohort derives from it
    designs = ["fixed_axis", "passive_slider"]   # or "all"
    humans = ["yu_xu"]                # or "all"
    d2_models = ["published-extension-positive"] # names or fit JSON paths
    mode = "robot-led"                # robot-led | human-led
    mount = "rigid"                   # optional: overrides the mode's mount
    level = "quasi-static"            # kinematic (designs with passive joints fall
                                      # back to quasi-static) | quasi-static | dynamic
    batch_size = 0                    # cases per Dask task; 0: chosen from the count

    [settings]                        # the base settings, as in a --config file:
    [settings.hand_strap]             # anthropometry, straps, exo, comfort, posture,
    contact_area_cm2 = 24.0           # [settings.design.<name>] tables ...

    [trajectories]
    protocol = true                   # one synthetic protocol trial per subject
    duration_s = 40.0                 # its shape (misalign.trajectory.protocol)
    cycles = 10
    sample_rate_hz = 100.0
    files = ["recordings/*.csv"]      # and/or recordings (globs, relative to this file)

    [cohort]                          # the synthetic population, seeded
    subjects = 25
    d2_offset_mean_mm = -0.39         # the paper's held-out d2 error, -0.39 +- 3.14 mm
    d2_offset_sd_mm = 3.14

    [sweep]                           # axes, full factorial; design.<name>.* axes
    "hand_strap.axial_stiffness_n_per_mm" = [0.2, 0.5, 1, 2.1, 5]   # expand only
    "design.passive_slider.friction_n" = [0, 1, 2]                  # that design

    [[optimise]]                      # design questions answered from the cohort
    kind = "centre"                   # centre | slider_friction | strap_stiffness
    design = "fixed_axis"

Swept paths are checked against the settings' and designs' dataclasses, and every swept
value against its field's ``misalign.settings._ranges.bounded`` range.
"""

from __future__ import annotations

import dataclasses
import glob
import hashlib
import json
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from misalign.settings._ranges import bounded, range_violation
from misalign.settings._study import (LEVELS, MODES, MOUNTS, SettingsError, StudySettings, _build,
                               validate)


@dataclass(frozen=True)
class CohortSpec:
    """The SYNTHETIC population: each subject's hand length a4, d2 offset (added to the
    d2 model: the subject's centre sits that far from where the model puts it) and RUD
    drift, drawn from normal distributions. Defaults after the paper: 25 subjects, the
    held-out d2 error -0.39 +- 3.14 mm; a4 and drift as ``misalign.trajectory.cohort``."""

    subjects: int = bounded(25, 1, 10000, why="a cohort of one to ten thousand")
    a4_mean_mm: float = bounded(180.0, 120.0, 260.0, unit="mm", why="adult hands")
    a4_sd_mm: float = bounded(10.0, 0.0, 30.0, unit="mm", why="adult hands vary ~10 mm")
    d2_offset_mean_mm: float = bounded(-0.39, -10.0, 10.0, unit="mm",
                                       why="the paper's held-out mean error is -0.39 mm")
    d2_offset_sd_mm: float = bounded(3.14, 0.0, 10.0, unit="mm",
                                     why="the paper's held-out spread is 3.14 mm")
    rud_drift_mean_deg: float = bounded(1.0, 0.0, 10.0, unit="deg",
                                        why="a slow drift of a few degrees")
    rud_drift_sd_deg: float = bounded(0.3, 0.0, 5.0, unit="deg",
                                      why="a slow drift of a few degrees")


@dataclass(frozen=True)
class TrajectorySpec:
    """Which motions every subject performs: the protocol generator (one synthetic trial
    per subject, with the subject's RUD drift) and/or recordings (every subject runs
    every file, with the subject's a4 and d2 offset)."""

    protocol: bool = True
    duration_s: float = bounded(40.0, 0.5, 600.0, unit="s", why="the paper: 40 s")
    cycles: int = bounded(10, 1, 200, why="the paper: 10 FE cycles")
    sample_rate_hz: float = bounded(100.0, 5.0, 2000.0, unit="Hz",
                                    why="wrist motion has no content above ~20 Hz")
    extension_deg: float = bounded(10.0, 0.0, 70.0, unit="deg", why="the paper: 10 deg")
    flexion_deg: float = bounded(30.0, 0.0, 80.0, unit="deg", why="the paper: 30 deg")
    rud_per_fe: float = bounded(0.10, -1.0, 1.0, why="dart-thrower coupling, deg/deg")
    files: tuple = ()


OPTIMISE_KINDS = ("centre", "slider_friction", "strap_stiffness")


@dataclass(frozen=True)
class OptimiseSpec:
    """One design question. ``centre``: the fixed exo centre (mm along X0) that
    minimises the cohort's 95th-percentile peak hand-strap force of ``design``;
    ``slider_friction``: the Coulomb friction of ``design``'s slide (passive_slider)
    above which it stops helping against ``reference``; ``strap_stiffness``: the
    STIFFEST value of ``parameter`` that keeps the cohort's 95th percentiles of the hand
    strap's shear and pressure under their discomfort thresholds (the loads grow with
    stiffness, so the thresholds bound it from above)."""

    kind: str
    design: str = "fixed_axis"
    reference: str = "fixed_axis"
    # A settings path, a comma list of them (all set to the value) or an alias:
    # hand_strap.stiffness_n_per_mm sets the axial and the transverse stiffness.
    parameter: str = "hand_strap.stiffness_n_per_mm"
    low: float | None = None
    high: float | None = None
    percentile: float = bounded(95.0, 50.0, 100.0, why="a high percentile of the cohort")
    # Resolution of the answer, in the parameter's unit.
    tolerance: float = bounded(0.01, 1e-6, 10.0, why="the search's resolution")


@dataclass(frozen=True)
class SweepAxis:
    path: str           # e.g. "hand_strap.axial_stiffness_n_per_mm"
    values: tuple       # floats
    design: str | None  # design.<name>.* axes apply to that design only


@dataclass(frozen=True)
class StudyFile:
    path: Path
    name: str
    seed: int
    designs: tuple
    humans: tuple
    d2_models: tuple
    level: str
    settings: StudySettings
    trajectories: TrajectorySpec
    cohort: CohortSpec
    sweep: tuple = ()
    optimise: tuple = ()
    batch_size: int = 0
    text_sha256: str = ""

    def fingerprint(self) -> str:
        """What a resumed run must share with the interrupted one: the file's text and
        the trajectory files' bytes."""
        digest = hashlib.sha256(self.text_sha256.encode())
        for name in self.trajectories.files:
            digest.update(name.encode())
            digest.update(hashlib.sha256(Path(name).read_bytes()).hexdigest().encode())
        return digest.hexdigest()

    def to_dict(self):
        return {"name": self.name, "path": str(self.path), "seed": self.seed,
                "designs": list(self.designs), "humans": list(self.humans),
                "d2_models": list(self.d2_models), "level": self.level,
                "trajectories": dataclasses.asdict(self.trajectories),
                "cohort": dataclasses.asdict(self.cohort),
                "sweep": {axis.path: list(axis.values) for axis in self.sweep},
                "optimise": [dataclasses.asdict(o) for o in self.optimise],
                "settings": self.settings.to_dict()}


TOP_FIELDS = ("name", "seed", "designs", "humans", "d2_models", "mode", "mount", "level",
              "batch_size", "settings", "trajectories", "cohort", "sweep", "optimise")


def _names(value, where, field_name, known, allow_all=True):
    if isinstance(value, str):
        names = list(known) if (allow_all and value.strip() == "all") else [
            part.strip() for part in value.split(",") if part.strip()]
    elif isinstance(value, list) and all(isinstance(v, str) for v in value):
        names = list(value)
    else:
        raise SettingsError(f"{where}: field {field_name} must be a list of names or "
                            f"\"all\", got {value!r}")
    if not names:
        raise SettingsError(f"{where}: field {field_name} is empty")
    if known is not None:
        unknown = [n for n in names if n not in known]
        if unknown:
            raise SettingsError(f"{where}: field {field_name}: unknown {unknown[0]!r} "
                                f"(known: {', '.join(known)}{', or all' if allow_all else ''})")
    if len(set(names)) != len(names):
        raise SettingsError(f"{where}: field {field_name} names {names!r} more than once")
    return tuple(names)


def _checked(instance, where, prefix):
    violation = range_violation(instance, prefix=prefix)
    if violation:
        raise SettingsError(f"{where}: {violation}")
    return instance


def _table(value, where, name):
    if not isinstance(value, dict):
        raise SettingsError(f"{where}: [{name}] must be a table")
    return value


def _trajectories(table, where, directory):
    table = dict(_table(table, where, "trajectories"))
    files = table.pop("files", [])
    if isinstance(files, str):
        files = [files]
    if not isinstance(files, list) or not all(isinstance(f, str) for f in files):
        raise SettingsError(f"{where} [trajectories]: field files must be a list of paths "
                            f"or globs, got {files!r}")
    protocol = table.get("protocol", True)
    if not isinstance(protocol, bool):
        raise SettingsError(f"{where} [trajectories]: field protocol must be true or false, "
                            f"got {protocol!r}")
    resolved = []
    for pattern in files:
        full = pattern if Path(pattern).is_absolute() else str(directory / pattern)
        matches = sorted(glob.glob(full))
        if not matches:
            raise SettingsError(f"{where} [trajectories]: field files: {pattern!r} matches "
                                "no file")
        resolved += [m for m in matches if m not in resolved]
    spec = _build(TrajectorySpec, table, f"{where} [trajectories]")
    spec = dataclasses.replace(spec, files=tuple(resolved))
    if not spec.protocol and not spec.files:
        raise SettingsError(f"{where} [trajectories]: no trajectory: set protocol = true "
                            "or give files")
    return _checked(spec, where, "trajectories.")


# One number for both force stiffnesses of a strap (axial and transverse): an isotropic
# strap, the way the published interface stiffnesses are quoted.
STIFFNESS_ALIASES = {f"{strap}.stiffness_n_per_mm": (f"{strap}.axial_stiffness_n_per_mm",
                                                     f"{strap}.transverse_stiffness_n_per_mm")
                     for strap in ("hand_strap", "forearm_strap")}


def _settings_field(path, where):
    """The dataclass field of a dotted settings path (an alias: its first field), or an
    error naming the file and the path."""
    path = STIFFNESS_ALIASES.get(path, (path,))[0]
    parts = path.split(".")
    if parts[0] == "design":
        from misalign.plant.designs import DESIGNS
        if len(parts) != 3 or parts[1] not in DESIGNS:
            raise SettingsError(f"{where} [sweep]: field {path!r}: a design axis is "
                                f"design.<name>.<field> with a name in {', '.join(DESIGNS)}")
        cls = DESIGNS[parts[1]].Parameters
        parts = parts[2:]
    else:
        cls = StudySettings
    for depth, part in enumerate(parts):
        known = {f.name: f for f in dataclasses.fields(cls)}
        if part not in known:
            raise SettingsError(f"{where} [sweep]: field {path!r}: unknown {part!r} "
                                f"(known: {', '.join(sorted(known))})")
        found = known[part]
        if depth < len(parts) - 1:
            default = (found.default_factory() if found.default_factory
                       is not dataclasses.MISSING else found.default)
            if not dataclasses.is_dataclass(default):
                raise SettingsError(f"{where} [sweep]: field {path!r}: {part} is not a table")
            cls = type(default)
    if "range" not in found.metadata or "tuple" in str(found.type):
        raise SettingsError(f"{where} [sweep]: field {path!r} is not a number that can be "
                            "swept")
    return found


# Fields the cohort or the runner sets for every case: sweeping them would be overwritten.
NOT_SWEPT = {"anthropometry.a4_mm": "it is drawn per subject by [cohort]",
             "seed": "it is the study's seed", "sample_rate_hz": "see [trajectories]"}


def apply_values(settings: StudySettings, values) -> StudySettings:
    """``settings`` with swept values ((path, value), ...) written in (no validation)."""
    values = [(real, value) for path, value in values
              for real in STIFFNESS_ALIASES.get(path, (path,))]
    for path, value in values:
        parts = path.split(".")
        if parts[0] == "design":
            from misalign.plant.designs import design_by_name
            design = design_by_name(parts[1])
            parameters = dataclasses.replace(settings.parameters_of(design),
                                             **{parts[2]: value})
            settings = dataclasses.replace(settings, design_parameters={
                **settings.design_parameters, parts[1]: parameters})
        elif len(parts) == 1:
            settings = dataclasses.replace(settings, **{parts[0]: value})
        else:
            table = dataclasses.replace(getattr(settings, parts[0]), **{parts[1]: value})
            settings = dataclasses.replace(settings, **{parts[0]: table})
    return settings


def _sweep(table, where, base, designs):
    axes = []
    for path, values in _table(table, where, "sweep").items():
        if path in NOT_SWEPT:
            raise SettingsError(f"{where} [sweep]: field {path!r} cannot be swept: "
                                f"{NOT_SWEPT[path]}")
        found = _settings_field(path, where)
        if not isinstance(values, list) or not values:
            raise SettingsError(f"{where} [sweep]: field {path} must be a non-empty list of "
                                f"numbers, got {values!r}")
        numbers = []
        for value in values:
            if (isinstance(value, bool) or not isinstance(value, (int, float))
                    or not math.isfinite(value)):
                raise SettingsError(f"{where} [sweep]: field {path}: {value!r} is not a "
                                    "finite number")
            number = int(value) if "int" in str(found.type) else float(value)
            try:
                validate(apply_values(base, [(path, number)]), where=f"{where} [sweep]")
            except (SettingsError, ValueError) as error:
                raise SettingsError(str(error).splitlines()[0]) from None
            numbers.append(number)
        if len(set(numbers)) != len(numbers):
            raise SettingsError(f"{where} [sweep]: field {path} repeats a value: {values!r}")
        design = path.split(".")[1] if path.startswith("design.") else None
        if design is not None and design not in designs:
            raise SettingsError(f"{where} [sweep]: field {path}: design {design} is not "
                                f"among the study's designs ({', '.join(designs)})")
        axes.append(SweepAxis(path=path, values=tuple(numbers), design=design))
    return tuple(axes)


def _optimise(entries, where, base, designs):
    from misalign.plant.designs import DESIGNS
    if isinstance(entries, dict):
        entries = [entries]
    if not isinstance(entries, list):
        raise SettingsError(f"{where}: [[optimise]] must be an array of tables")
    specs = []
    for number, entry in enumerate(entries, start=1):
        here = f"{where} [[optimise]] #{number}"
        entry = _table(entry, here, "optimise")
        kind = entry.get("kind")
        if kind not in OPTIMISE_KINDS:
            raise SettingsError(f"{here}: field kind must be one of "
                                f"{', '.join(OPTIMISE_KINDS)}, got {kind!r}")
        spec = _build(OptimiseSpec, entry, here)
        for name in (spec.design, spec.reference):
            if name not in DESIGNS:
                raise SettingsError(f"{here}: unknown design {name!r} (known: "
                                    f"{', '.join(DESIGNS)})")
        if kind == "slider_friction" and spec.design != "passive_slider":
            raise SettingsError(f"{here}: slider_friction optimises passive_slider's "
                                f"friction_n, not {spec.design}")
        if kind == "strap_stiffness":
            for path in parameter_paths(spec):
                _settings_field(path, here)
                if not path.startswith("hand_strap.") or "stiffness_n_per_mm" not in path:
                    raise SettingsError(f"{here}: field parameter must be hand_strap force "
                                        f"stiffnesses (N/mm), got {spec.parameter!r}")
        low, high = default_bounds(spec, base)
        spec = dataclasses.replace(spec, low=low, high=high)
        if not low < high:
            raise SettingsError(f"{here}: fields low ({low!r}) and high ({high!r}) must "
                                "satisfy low < high")
        for value in (low, high):
            try:
                validate(apply_values(base, [(p, value) for p in parameter_paths(spec)]),
                         where=here)
            except (SettingsError, ValueError) as error:
                raise SettingsError(str(error).splitlines()[0]) from None
        specs.append(spec)
    return tuple(specs)


def parameter_paths(spec: OptimiseSpec) -> tuple:
    """The settings paths an optimisation sets (a strap_stiffness ``parameter`` may be a
    comma list, every path set to the same value: an isotropic strap)."""
    if spec.kind == "centre":
        return ("exo.centre_mm",)
    if spec.kind == "slider_friction":
        return ("design.passive_slider.friction_n",)
    return tuple(p.strip() for p in spec.parameter.split(",") if p.strip())


def default_bounds(spec: OptimiseSpec, base: StudySettings):
    """The search interval: given, or per kind (centre: the wrist centre's plausible
    band 8..28 mm; friction 0..20 N; stiffness the published span 0.2..5 N/mm)."""
    defaults = {"centre": (8.0, 28.0), "slider_friction": (0.0, 20.0),
                "strap_stiffness": (0.2, 5.0)}[spec.kind]
    low = defaults[0] if spec.low is None else spec.low
    high = defaults[1] if spec.high is None else spec.high
    return float(low), float(high)


def parse_study(table: dict, path: Path, text_sha256: str = "") -> StudyFile:
    where = str(path)
    for key in table:
        if key not in TOP_FIELDS:
            raise SettingsError(f"{where}: unknown field {key!r} (known: "
                                f"{', '.join(TOP_FIELDS)})")
    from misalign.plant.designs import DESIGNS
    from misalign.plant.humans import HUMANS
    designs = _names(table.get("designs", "all"), where, "designs", DESIGNS)
    humans = _names(table.get("humans", ["yu_xu"]), where, "humans", HUMANS)
    d2_models = _names(table.get("d2_models", ["published-extension-positive"]), where,
                       "d2_models", None, allow_all=False)
    d2_models = tuple(_d2_model(name, where, path.parent) for name in d2_models)
    settings_table = dict(_table(table.get("settings", {}), where, "settings"))
    for key in ("design", "trajectory", "human", "d2_model"):
        if key in settings_table and not (key == "design" and isinstance(
                settings_table[key], dict) and "name" not in settings_table[key]):
            raise SettingsError(f"{where} [settings]: field {key} is given by the study "
                                "(designs, humans, d2_models, [trajectories])")
    for key in ("mode", "mount", "level"):
        if key in table:
            settings_table[key] = table[key]
    settings_table.setdefault("level", "quasi-static")
    settings = _build(StudySettings, settings_table, f"{where} [settings]")
    if "seed" in table:
        seed = table["seed"]
        if isinstance(seed, bool) or not isinstance(seed, int):
            raise SettingsError(f"{where}: field seed must be an integer, got {seed!r}")
        settings = dataclasses.replace(settings, seed=seed)
    settings = dataclasses.replace(settings, design=designs[0], human=humans[0],
                                   d2_model=d2_models[0])
    try:
        from misalign.plant import validate_settings
        settings = validate_settings(settings, where=where)
    except SettingsError:
        raise
    name = table.get("name", path.stem)
    batch_size = table.get("batch_size", 0)
    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or not 0 <= batch_size <= 10000:
        raise SettingsError(f"{where}: field batch_size must be an integer within 0..10000 "
                            f"(0: chosen from the case count), got {batch_size!r}")
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]{0,99}", name):
        raise SettingsError(f"{where}: field name must be letters, digits, '.', '_' or '-' "
                            f"(it names the output directory results/NAME), got {name!r}")
    cohort = _checked(_build(CohortSpec, _table(table.get("cohort", {}), where, "cohort"),
                             f"{where} [cohort]"), where, "cohort.")
    trajectories = _trajectories(table.get("trajectories", {}), where, path.parent)
    sweep = _sweep(table.get("sweep", {}), where, settings, designs)
    optimise = _optimise(table.get("optimise", []), where, settings, designs)
    return StudyFile(path=path, name=name, seed=settings.seed, designs=designs,
                     humans=humans, d2_models=d2_models, level=settings.level,
                     settings=settings, trajectories=trajectories, cohort=cohort,
                     sweep=sweep, optimise=optimise, batch_size=batch_size,
                     text_sha256=text_sha256)


def _d2_model(name, where, directory):
    from misalign.d2 import D2_MODEL_NAMES, d2_model_by_name
    if name in D2_MODEL_NAMES:
        return name
    candidate = Path(name) if Path(name).is_absolute() else directory / name
    try:
        d2_model_by_name(str(candidate))
    except ValueError as error:
        raise SettingsError(f"{where}: field d2_models: {str(error).splitlines()[0]}") from None
    return str(candidate)


def load_study_file(path) -> StudyFile:
    """Read and validate a study file; SettingsError (one line) for anything wrong."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise SettingsError(f"{path}: no such study file") from None
    except OSError as error:
        raise SettingsError(f"{path}: cannot be read ({error.strerror})") from None
    try:
        table = tomllib.loads(data.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as error:
        raise SettingsError(f"{path}: not valid TOML ({str(error).splitlines()[0]})") from None
    return parse_study(table, path, hashlib.sha256(data).hexdigest())


def study_json(study: StudyFile) -> str:
    return json.dumps(study.to_dict(), indent=2, sort_keys=True)
