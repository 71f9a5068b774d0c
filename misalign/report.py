"""Outputs of a study case: timeseries.csv, summary.json and a plot, written atomically.

Everything is first written into a staging directory beside the output directory and
moved into place only when all files are complete, so a failure leaves nothing
half-written.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from misalign.metrics import cuff_pressure_kpa, cuff_shear_kpa, joint_units

AXES = ("axial", "normal", "lateral")


def _per_sample(values, n, name):
    values = np.asarray(values, dtype=float)
    if values.shape != (n,):
        raise ValueError(f"{name}: expected one value per sample ({n}), got shape {values.shape}")
    return values


def timeseries_columns(motion, loads, settings, centre_offset_mm):
    """Ordered mapping column name -> (N,) array, units in the names.
    ``centre_offset_mm``: the human model's centre minus the exo's along X0."""
    columns = {
        "time_s": motion.time_s,
        "rud_deg": np.degrees(motion.rud_rad),
        "fe_deg": np.degrees(motion.fe_rad),
        "d2_mm": motion.d2_mm,
        # 1 where the d2 model was evaluated outside its domain (clamped or extrapolated).
        "d2_outside_domain": (np.zeros(len(motion.time_s)) if motion.d2_outside_domain is None
                              else motion.d2_outside_domain.astype(float)),
        "centre_offset_mm": _per_sample(centre_offset_mm, len(motion.time_s),
                                        "centre_offset_mm"),
    }
    for strap_name, strap_loads, strap in (("hand", loads.hand, settings.hand_strap),
                                           ("forearm", loads.forearm, settings.forearm_strap)):
        for quantity, values, scale, unit in (("disp", strap_loads.displacement_m, 1e3, "mm"),
                                              ("force", strap_loads.force_n, 1.0, "n"),
                                              ("torque", strap_loads.torque_nm, 1.0, "nm")):
            for k, axis in enumerate(AXES):
                columns[f"{strap_name}_{quantity}_{axis}_{unit}"] = scale * values[:, k]
            columns[f"{strap_name}_{quantity}_{unit}"] = scale * np.linalg.norm(values, axis=1)
        columns[f"{strap_name}_pressure_kpa"] = cuff_pressure_kpa(strap_loads.force_n[:, 1],
                                                                  strap.contact_area_cm2)
        columns[f"{strap_name}_shear_kpa"] = cuff_shear_kpa(
            strap_loads.force_n[:, 0], strap_loads.force_n[:, 2], strap.contact_area_cm2)
    for joint in loads.joints:
        unit, scale, effort_unit = joint_units(joint)
        columns[f"{joint.name}_{unit}"] = scale * joint.position
        if joint.follows is not None:
            columns[f"{joint.name}_error_{unit}"] = scale * (joint.position - joint.follows)
        if joint.motor:
            effort_name = "force" if joint.prismatic else "torque"
            columns[f"{joint.name}_{effort_name}_{effort_unit}"] = joint.effort
    if loads.base_translation_m is not None:
        for k, axis in enumerate("xyz"):
            columns[f"exo_base_{axis}_mm"] = 1e3 * loads.base_translation_m[:, k]
        for k, axis in enumerate("xyz"):
            columns[f"exo_base_rotation_{axis}_deg"] = np.degrees(
                loads.base_rotation_vector_rad[:, k])
    return columns


def _arrow_table(columns):
    """A pyarrow table of the (N,) columns: int64 where the column is integer, float64
    otherwise. Built from the arrays' buffers, since pyarrow.table() on numpy arrays
    imports pandas (~0.2 s a run)."""
    import pyarrow
    arrays = []
    for values in columns.values():
        values = np.asarray(values)
        integer = np.issubdtype(values.dtype, np.integer) or values.dtype == bool
        values = np.ascontiguousarray(values, dtype=np.int64 if integer else np.float64)
        arrays.append(pyarrow.Array.from_buffers(
            pyarrow.int64() if integer else pyarrow.float64(), len(values),
            [None, pyarrow.py_buffer(values)]))
    return pyarrow.Table.from_arrays(arrays, names=list(columns))


def write_csv(path, columns):
    """The columns as CSV through pyarrow's columnar writer: every number the shortest
    text that reads back to the same double (nothing rounded away, the same run gives
    the same bytes), about 20x faster than formatting row by row in Python."""
    import pyarrow.csv
    with open(path, "wb") as stream:
        # The header unquoted, as before (pyarrow quotes header names).
        stream.write((",".join(columns) + "\n").encode())
        pyarrow.csv.write_csv(_arrow_table(columns), stream,
                              pyarrow.csv.WriteOptions(include_header=False,
                                                       quoting_style="none"))


def write_parquet(path, columns):
    """The columns as Parquet (typed float64/int64 columns, compressed): for long
    recordings, several times smaller and faster than CSV to write and to read."""
    import pyarrow.parquet
    pyarrow.parquet.write_table(_arrow_table(columns), path, compression="zstd")


def write_motion_mot(path, columns, title):
    """An OpenSim motion file of the wrist's and the exo's angles (degrees): ``time``,
    the wrist's ``flexion`` and ``deviation`` (OpenSim's wrist coordinates, the same signs
    as fe and rud) and every exo joint angle column ``exo_*_deg`` (not their errors nor
    a strapped base's rotation), so
    a study opens in OpenSim's GUI beside the model. Values as the shortest round-trip
    text of the doubles."""
    import pyarrow.csv
    from misalign.trajectory.opensim import mot_header
    selected = {"time": columns["time_s"], "flexion": columns["fe_deg"],
                "deviation": columns["rud_deg"]}
    selected.update({name: values for name, values in columns.items()
                     if name.startswith("exo_") and name.endswith("_deg")
                     and not name.endswith("_error_deg") and not name.startswith("exo_base_")})
    with open(path, "wb") as stream:
        stream.write(mot_header(title, rows=len(columns["time_s"]), labels=list(selected),
                                in_degrees=True).encode())
        pyarrow.csv.write_csv(_arrow_table(selected), stream,
                              pyarrow.csv.WriteOptions(include_header=False, delimiter="\t",
                                                       quoting_style="none"))


# A plot line needs about two points per pixel across the figure (990 at 9 in and
# 110 dpi): longer series are drawn as the minimum and maximum of each of this many
# buckets, which keeps every peak visible and the plot's cost independent of length.
PLOT_BUCKETS = 1000


def decimated_for_plot(time_s, values, buckets=PLOT_BUCKETS):
    """(time_s, values) with at most about 2 * ``buckets`` points: each bucket's minimum
    and maximum in time order (the series itself when it is short enough), so every
    peak survives."""
    time_s, values = np.asarray(time_s), np.asarray(values)
    if len(time_s) <= 2 * buckets:
        return time_s, values
    size = -(-len(values) // buckets)  # samples per bucket, the last one shorter
    whole = len(values) // size * size
    blocks = values[:whole].reshape(-1, size)
    starts = np.arange(0, whole, size)
    lows = [starts + blocks.argmin(axis=1)]
    highs = [starts + blocks.argmax(axis=1)]
    if whole < len(values):
        lows.append([whole + int(np.argmin(values[whole:]))])
        highs.append([whole + int(np.argmax(values[whole:]))])
    low, high = np.concatenate(lows), np.concatenate(highs)
    index = np.column_stack([np.minimum(low, high), np.maximum(low, high)]).ravel()
    return time_s[index], values[index]


def _plot(path, columns, title):
    # The object-oriented API without pyplot: pyplot's import and its figure manager
    # cost a study about 0.2 s, and a fixed layout saves tight_layout's text measuring.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(9, 8))
    FigureCanvasAgg(figure)
    top, middle, bottom = figure.subplots(3, 1, sharex=True)
    t = columns["time_s"]

    def line(axes, name, *style, **options):
        axes.plot(*decimated_for_plot(t, columns[name]), *style, **options)

    line(top, "fe_deg", label="FE (flexion +)")
    line(top, "rud_deg", label="RUD (ulnar +)")
    top.set_ylabel("wrist angle (deg)")
    top.legend(loc="upper right")
    for axis in AXES:
        line(middle, f"hand_disp_{axis}_mm", label=f"hand {axis}")
    line(middle, "hand_disp_mm", "k", label="hand |disp|")
    if np.any(columns["forearm_disp_mm"]):
        line(middle, "forearm_disp_mm", "k--", label="forearm |disp|")
    middle.set_ylabel("strap displacement (mm)")
    middle.legend(loc="upper right", fontsize="small")
    for axis in AXES:
        line(bottom, f"hand_force_{axis}_n", label=f"hand {axis}")
    line(bottom, "hand_force_n", "k", label="hand |force|")
    bottom.set_ylabel("strap force on hand (N)")
    bottom.set_xlabel("time (s)")
    bottom.legend(loc="upper right", fontsize="small")
    top.set_title(title)
    figure.subplots_adjust(left=0.08, right=0.98, top=0.96, bottom=0.06, hspace=0.08)
    # No software/date metadata keeps the PNG byte-identical across runs; the lightest
    # zlib level encodes ~4x faster than the default for a slightly larger file.
    figure.savefig(path, dpi=110, metadata={"Software": None},
                   pil_kwargs={"compress_level": 1})


def write_json(path, value):
    with open(path, "w") as stream:
        json.dump(value, stream, indent=2, sort_keys=False, allow_nan=False)
        stream.write("\n")


def write_case_files(directory, *, columns, summary, plot_title, timeseries_format="csv"):
    """timeseries.csv (or .parquet), summary.json, motion.mot and strap_loads.png into an
    existing directory."""
    directory = Path(directory)
    if timeseries_format == "parquet":
        write_parquet(directory / "timeseries.parquet", columns)
    else:
        write_csv(directory / "timeseries.csv", columns)
    write_motion_mot(directory / "motion.mot", columns, plot_title)
    write_json(directory / "summary.json", summary)
    _plot(directory / "strap_loads.png", columns, plot_title)


# Marks a directory as one misalign wrote, so a rerun may replace it whole.
OUTPUT_MARKER = ".misalign-output"


class OutputError(ValueError):
    """An output destination that cannot be used; the message names it and the fix."""


def check_output_directory(out_dir):
    """Refuse, before any work, an output directory a run could not own: an existing
    file, a directory holding files misalign did not write, an unwritable place."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputError(f"--out {out_dir}: is a file, not a directory")
    if out_dir.is_dir() and any(out_dir.iterdir()) and not _is_misalign_output(out_dir):
        raise OutputError(f"--out {out_dir}: holds files misalign did not write; choose a "
                          "new or empty directory (a rerun replaces only misalign's own)")
    parent = out_dir if out_dir.is_dir() else _existing_parent(out_dir)
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"--out {out_dir}: {parent} is not writable")


def _is_misalign_output(directory):
    """Our marker, or (written before the marker existed) a study's or comparison's
    summary at the top."""
    return any((directory / name).is_file()
               for name in (OUTPUT_MARKER, "summary.json", "comparison.csv"))


def _existing_parent(path):
    path = path.absolute()
    while not path.exists():
        path = path.parent
    return path


def replace_directory(out_dir, fill):
    """Build a whole output directory in a staging directory beside it with
    ``fill(staging)``, then put it in the place of ``out_dir``: each run owns its
    directory (no file of an earlier run survives beside the new ones), and a failure
    leaves the old one as it was."""
    out_dir = Path(out_dir)
    check_output_directory(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}-", dir=out_dir.parent))
    retired = None
    try:
        fill(staging)
        (staging / OUTPUT_MARKER).write_text("written by misalign; a rerun replaces this "
                                             "directory\n")
        os.chmod(staging, 0o755)
        if out_dir.exists():
            retired = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}-old-", dir=out_dir.parent))
            os.replace(out_dir, retired / out_dir.name)
        os.replace(staging, out_dir)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
        if retired is not None:
            shutil.rmtree(retired, ignore_errors=True)
    return out_dir
