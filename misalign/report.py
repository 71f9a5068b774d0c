"""Outputs of a study: timeseries.csv, summary.json and a plot, written atomically.

Everything is first written into a temporary directory beside the output directory and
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

from misalign.metrics import cuff_pressure_kpa

AXES = ("axial", "normal", "lateral")


def timeseries_columns(motion, result, settings, exo_centre_mm):
    """Ordered mapping column name -> (N,) array, units in the names."""
    columns = {
        "time_s": motion.time_s,
        "rud_deg": np.degrees(motion.rud_rad),
        "fe_deg": np.degrees(motion.fe_rad),
        "d2_mm": motion.d2_mm,
        "centre_offset_mm": motion.d2_mm - exo_centre_mm,
    }
    for strap_name, loads, strap in (("hand", result.hand, settings.hand_strap),
                                     ("forearm", result.forearm, settings.forearm_strap)):
        for quantity, values, scale, unit in (("disp", loads.displacement_m, 1e3, "mm"),
                                              ("force", loads.force_n, 1.0, "n"),
                                              ("torque", loads.torque_nm, 1.0, "nm")):
            for k, axis in enumerate(AXES):
                columns[f"{strap_name}_{quantity}_{axis}_{unit}"] = scale * values[:, k]
            columns[f"{strap_name}_{quantity}_{unit}"] = scale * np.linalg.norm(values, axis=1)
        columns[f"{strap_name}_pressure_kpa"] = cuff_pressure_kpa(loads.force_n[:, 1],
                                                                  strap.contact_area_cm2)
    angles_deg = np.degrees(result.exo_angles_rad)
    columns["exo_rud_deg"] = angles_deg[:, 0]
    columns["exo_fe_deg"] = angles_deg[:, 1]
    columns["exo_rud_error_deg"] = angles_deg[:, 0] - columns["rud_deg"]
    columns["exo_fe_error_deg"] = angles_deg[:, 1] - columns["fe_deg"]
    columns["exo_rud_torque_nm"] = result.exo_torques_nm[:, 0]
    columns["exo_fe_torque_nm"] = result.exo_torques_nm[:, 1]
    return columns


def _write_csv(path, columns):
    names = list(columns)
    table = np.column_stack([np.asarray(columns[name], dtype=float) for name in names])
    # repr-exact numbers: the same run gives the same bytes, and nothing is rounded away.
    with open(path, "w", newline="") as stream:
        stream.write(",".join(names) + "\n")
        for row in table:
            stream.write(",".join(repr(float(v)) for v in row) + "\n")


def _plot(path, columns, title):
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib import pyplot

    figure, (top, middle, bottom) = pyplot.subplots(3, 1, figsize=(9, 8), sharex=True)
    t = columns["time_s"]
    top.plot(t, columns["fe_deg"], label="FE (flexion +)")
    top.plot(t, columns["rud_deg"], label="RUD (ulnar +)")
    top.set_ylabel("wrist angle (deg)")
    top.legend(loc="upper right")
    for axis in AXES:
        middle.plot(t, columns[f"hand_disp_{axis}_mm"], label=f"hand {axis}")
    middle.plot(t, columns["hand_disp_mm"], "k", label="hand |disp|")
    if np.any(columns["forearm_disp_mm"]):
        middle.plot(t, columns["forearm_disp_mm"], "k--", label="forearm |disp|")
    middle.set_ylabel("strap displacement (mm)")
    middle.legend(loc="upper right", fontsize="small")
    for axis in AXES:
        bottom.plot(t, columns[f"hand_force_{axis}_n"], label=f"hand {axis}")
    bottom.plot(t, columns["hand_force_n"], "k", label="hand |force|")
    bottom.set_ylabel("strap force on hand (N)")
    bottom.set_xlabel("time (s)")
    bottom.legend(loc="upper right", fontsize="small")
    top.set_title(title)
    figure.tight_layout()
    # A fixed date keeps the PNG byte-identical across runs.
    figure.savefig(path, dpi=110, metadata={"Software": None})
    pyplot.close(figure)


def write_outputs(out_dir, *, columns, summary, plot_title):
    """Write timeseries.csv, summary.json and strap_loads.png into out_dir atomically."""
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}-", dir=out_dir.parent))
    try:
        _write_csv(staging / "timeseries.csv", columns)
        with open(staging / "summary.json", "w") as stream:
            json.dump(summary, stream, indent=2, sort_keys=False)
            stream.write("\n")
        _plot(staging / "strap_loads.png", columns, plot_title)
        out_dir.mkdir(exist_ok=True)
        for item in staging.iterdir():
            os.replace(item, out_dir / item.name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return out_dir
