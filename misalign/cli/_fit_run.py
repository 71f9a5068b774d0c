"""The work behind ``python -m misalign.fit``: reading the wrist poses of a CSV (or
drawing a synthetic cohort), fitting the rational and quadratic d2 laws, the held-out
check on the paper's 9/16 split, and the report."""

from __future__ import annotations

import csv
import math

import numpy as np

import misalign
from misalign import d2 as d2_module
from misalign.d2.models import PolynomialD2
from misalign.trajectory import cohort as cohort_module
from misalign.trajectory.poses import rotation_defects
from misalign.util._errors import InputError
from misalign.wrist import _chain as wrist

MIN_SAMPLES = 30  # 11 coefficients: demand ~3 samples per unknown before fitting
# A quadratic law in two angles cannot be identified on less than this span of each.
MIN_SPAN_DEG = 1.0
# What a recording of a wrist can hold (the study's trajectory envelope; d2's plausible
# range widened as the study's trajectory loader does; a4 of a hand).
COLUMN_RANGES = {"rud_deg": (-35.0, 45.0), "fe_deg": (-85.0, 95.0), "d2_mm": (-50.0, 100.0),
                 "a4_mm": (100.0, 300.0)}


def _read_csv(path, sensor_origin_mm):
    """{subject: (rud_rad, fe_rad, d2_mm)} from a CSV in either layout."""
    # Long: one pass over the rows that names the row and field of every refusal.
    try:
        handle = path.open(newline="")
    except OSError as error:
        raise InputError(f"{path}: cannot read: {error.strerror or error}") from None
    with handle:
        reader = csv.reader(handle)
        try:
            header = next(reader)
        except StopIteration:
            raise InputError(f"{path}: empty file (no header row)") from None
        except (csv.Error, UnicodeDecodeError) as error:
            raise InputError(f"{path}: not a CSV file: {error}") from None
        header = [h.strip() for h in header]
        if all(c in header for c in cohort_module.ANGLE_COLUMNS):
            layout, numeric = "angles", cohort_module.ANGLE_COLUMNS[1:]
        elif all(c in header for c in cohort_module.POSE_COLUMNS):
            layout, numeric = "poses", cohort_module.POSE_COLUMNS[1:]
        else:
            wanted = (cohort_module.POSE_COLUMNS if any(c in header for c in ("x_mm", "r11"))
                      else cohort_module.ANGLE_COLUMNS)
            missing = [c for c in wanted if c not in header]
            raise InputError(f"{path}: missing column(s) {', '.join(missing)}")
        if layout == "poses" and sensor_origin_mm is None:
            raise InputError(f"{path}: the poses layout needs --sensor-origin-mm X,Y,Z")
        position = {c: header.index(c) for c in ("subject",) + tuple(numeric)}
        subjects, rows = [], []
        try:
            for row_number, row in enumerate(reader, start=2):
                if not row or all(not cell.strip() for cell in row):
                    continue
                if len(row) < len(header):
                    raise InputError(f"{path} row {row_number}: {len(row)} cells, "
                                     f"header has {len(header)}")
                values = []
                for column in numeric:
                    cell = row[position[column]].strip()
                    try:
                        value = float(cell)
                    except ValueError:
                        raise InputError(f"{path} row {row_number} column {column}: "
                                         f"not a number {cell!r}") from None
                    if not math.isfinite(value):
                        raise InputError(f"{path} row {row_number} column {column}: "
                                         f"not finite {cell!r}")
                    low, high = COLUMN_RANGES.get(column, (-math.inf, math.inf))
                    if not low <= value <= high:
                        raise InputError(f"{path} row {row_number} column {column}: {value:g} "
                                         f"is outside {low:g}..{high:g} (a unit or sign "
                                         "mistake?)")
                    values.append(value)
                subjects.append(row[position["subject"]].strip())
                rows.append(values)
        except (csv.Error, UnicodeDecodeError) as error:
            raise InputError(f"{path}: not a CSV file: {error}") from None
    if len(rows) < MIN_SAMPLES:
        raise InputError(f"{path}: {len(rows)} samples; fitting 11 coefficients needs "
                         f"at least {MIN_SAMPLES}")
    data = np.array(rows)
    subject_ids = np.array(subjects)
    result = {}
    for subject in dict.fromkeys(subjects):  # first-appearance order
        block = data[subject_ids == subject]
        if layout == "angles":
            result[subject] = (np.radians(block[:, 0]), np.radians(block[:, 1]), block[:, 2])
        else:
            a4_mm = block[:, 0]
            if np.any(a4_mm <= 0):
                raise InputError(f"{path}: subject {subject!r} has a4_mm <= 0")
            X_L5 = np.zeros((block.shape[0], 4, 4))
            X_L5[:, :3, 3] = block[:, 1:4]
            X_L5[:, :3, :3] = block[:, 4:13].reshape(-1, 3, 3)
            rotations = X_L5[:, :3, :3]
            # The recordings' own check (misalign.trajectory.reading), so a pose the
            # study takes the fit takes too, and the other way round.
            error, refused = rotation_defects(rotations)
            if np.any(refused):
                bad = int(np.argmax(refused))
                raise InputError(f"{path}: subject {subject!r} sample {bad + 1}: r11..r33 is "
                                 f"not a rotation matrix (|R^T R - I| = {error[bad]:.3g}, "
                                 f"det = {np.linalg.det(rotations[bad]):.3g})")
            X_L5[:, 3, 3] = 1.0
            d2_mm, rud, fe = wrist.angles_from_sensor_poses(X_L5, np.asarray(sensor_origin_mm),
                                                            a4_mm)
            result[subject] = (rud, fe, d2_mm)
    return result


def _synthetic_subjects(subjects, seed, truth="synthetic"):
    law, settings = cohort_module.TRUTHS[truth]
    cohort = cohort_module.make_cohort(subjects=subjects, seed=seed, settings=settings,
                                       truth_d2_law=law)
    measured = {}
    for trial in cohort.subjects:
        d2_mm, rud, fe = trial.inverse_kinematics()
        measured[trial.subject_id] = (rud, fe, d2_mm)
    return measured, cohort


# ------------------------------------------------------------------------ pipeline


RATIONAL_NAMES = tuple(f"a{i + 1}" for i in range(11))
# The polynomial is eq. (fit_z)'s numerator: its six coefficients carry the numerator's
# names (the denominator a2..a10 is 0).
POLYNOMIAL_NAMES = ("a1", "a3", "a5", "a7", "a9", "a11")


def _held_out_rmse(model, subjects):
    """RMSE of estimate - observed over all samples of the held-out subjects (mm);
    inf if the model has a pole there."""
    try:
        deviation = np.concatenate([np.asarray(model(rud, fe), dtype=float) - observed
                                    for rud, fe, observed in subjects.values()])
    except d2_module.D2PoleError:
        return math.inf
    return float(np.sqrt(np.mean(deviation ** 2)))


def _truth_check(model, truth, measured, ids, validation_ids):
    """SYNTHETIC only: the fitted law against the known truth law (no subject offsets,
    no noise) at the measured angles: all subjects and the held-out ones."""
    def compare(subject_ids):
        rud = np.concatenate([measured[s][0] for s in subject_ids])
        fe = np.concatenate([measured[s][1] for s in subject_ids])
        try:
            difference = np.asarray(model(rud, fe), dtype=float) - truth(rud, fe)
        except d2_module.D2PoleError:
            return math.inf, math.inf
        return float(np.sqrt(np.mean(difference ** 2))), float(np.max(np.abs(difference)))
    rms, worst = compare(ids)
    check = {"rms_mm": rms, "max_abs_mm": worst, "held_out_rms_mm": None,
             "held_out_max_abs_mm": None}
    if validation_ids:
        check["held_out_rms_mm"], check["held_out_max_abs_mm"] = compare(validation_ids)
    return check


def _form_report(result, names, rud, fe, observed, held_out, truth, measured, ids,
                 validation_ids):
    model = result.model
    fit_stats = d2_module.goodness_of_fit(observed, model(rud, fe))
    validation, held_out_rmse = None, None
    if validation_ids:
        held_out_rmse = _held_out_rmse(model, held_out)
        if math.isfinite(held_out_rmse):
            validation = d2_module.validate_per_subject(model, held_out)
    return {
        "model": model.to_dict(),
        "coefficients": {n: float(c) for n, c in zip(names, model.coefficients)},
        "fit": result.to_dict(),
        "goodness_of_fit": {k: fit_stats[k] for k in ("n", "sse", "rmse", "r", "r2",
                                                       "spearman_rho", "spearman_p")},
        "held_out_rmse_mm": held_out_rmse,
        "validation": validation,
        "truth_check_synthetic": (None if truth is None else
                                  _truth_check(model, truth, measured, ids, validation_ids)),
    }


def run(arguments):
    """Fit both forms and validate; returns the JSON document (a dict)."""
    # Long: the fit's steps in order (data, both forms, held-out check, truth check,
    # document); each step's results feed the document built at the end.
    truth = None
    if arguments.csv is not None:
        if arguments.truth != "synthetic":
            raise InputError("--truth chooses the synthetic cohort's law; it does not apply "
                             "with --csv")
        measured = _read_csv(arguments.csv, arguments.sensor_origin_mm)
        source = {"kind": "csv", "path": str(arguments.csv)}
    else:
        if arguments.subjects < 2:
            raise InputError("--subjects must be at least 2")
        measured, cohort = _synthetic_subjects(arguments.subjects, arguments.seed,
                                               arguments.truth)
        truth = cohort_module.TRUTHS[arguments.truth][0]
        source = {"kind": "synthetic-cohort", "subjects": arguments.subjects,
                  "seed": arguments.seed, "truth": arguments.truth,
                  "truth_d2_law": truth.to_dict()}
        if arguments.truth != "synthetic":
            settings = cohort_module.TRUTHS[arguments.truth][1]
            source["cohort_settings"] = {
                k: getattr(settings, k) for k in (
                    "d2_offset_sd_mm", "d2_noise_sd_mm", "rud_per_fe_mean", "rud_per_fe_sd",
                    "rud_drift_mean_deg", "rud_drift_sd_deg", "rud_offset_mean_deg",
                    "rud_offset_sd_deg")}
    ids = list(measured)
    if not 1 <= arguments.fit_subjects <= len(ids):
        raise InputError(f"--fit-subjects must be between 1 and {len(ids)} (subjects in the data)")
    rng = np.random.Generator(np.random.PCG64(arguments.seed))
    chosen = set(rng.choice(len(ids), size=arguments.fit_subjects, replace=False).tolist())
    fit_ids = [s for i, s in enumerate(ids) if i in chosen]
    validation_ids = [s for i, s in enumerate(ids) if i not in chosen]
    rud = np.concatenate([measured[s][0] for s in fit_ids])
    fe = np.concatenate([measured[s][1] for s in fit_ids])
    observed = np.concatenate([measured[s][2] for s in fit_ids])
    if observed.size < MIN_SAMPLES:
        raise InputError(f"the fit subjects have {observed.size} samples; fitting 11 "
                         f"coefficients needs at least {MIN_SAMPLES}")
    spans_deg = np.degrees([np.ptp(rud), np.ptp(fe)])
    if np.any(spans_deg < MIN_SPAN_DEG) or np.ptp(observed) == 0.0:
        raise InputError(f"the fit subjects' samples span {spans_deg[0]:.3g} deg of RUD and "
                         f"{spans_deg[1]:.3g} deg of FE and {np.ptp(observed):.3g} mm of d2: "
                         f"a law of the angles needs at least {MIN_SPAN_DEG:g} deg of each and "
                         "a d2 that varies (degenerate data)")
    try:
        rational = d2_module.RationalD2.fit(
            rud, fe, observed, method=arguments.method, seed=arguments.seed,
            fe_sign=arguments.fe_sign, generations=arguments.generations,
            denominator_margin=arguments.denominator_margin,
            domain_padding_deg=arguments.domain_padding_deg, name=f"fitted-{arguments.method}")
        polynomial = PolynomialD2.fit(
            rud, fe, observed, seed=arguments.seed, fe_sign=arguments.fe_sign,
            domain_padding_deg=arguments.domain_padding_deg, name="fitted-polynomial")
    except d2_module.D2FitError as error:
        raise InputError(f"fit failed: {error}") from None
    held_out = {s: measured[s] for s in validation_ids}
    forms = {
        "rational": _form_report(rational, RATIONAL_NAMES, rud, fe, observed, held_out,
                                 truth, measured, ids, validation_ids),
        "polynomial": _form_report(polynomial, POLYNOMIAL_NAMES, rud, fe, observed, held_out,
                                   truth, measured, ids, validation_ids),
    }
    if validation_ids:
        errors = {name: form["held_out_rmse_mm"] for name, form in forms.items()}
        if not any(math.isfinite(e) for e in errors.values()):
            raise InputError("both fitted forms have a pole on the validation data")
        # Strictly lower wins; on a tie the simpler polynomial.
        winner = "rational" if errors["rational"] < errors["polynomial"] else "polynomial"
        reason = (f"lower held-out RMSE on the {len(validation_ids)} validation subjects: "
                  f"{winner} {errors[winner]:.4f} mm vs "
                  f"{'polynomial' if winner == 'rational' else 'rational'} "
                  f"{errors['polynomial' if winner == 'rational' else 'rational']:.4f} mm")
    else:
        winner = "rational"
        reason = "no validation subjects: nothing to choose on; the paper's rational form kept"
    best = forms[winner]
    import scipy
    document = {
        "format": "misalign.d2-fit", "format_version": 2,
        "chosen_form": winner,
        "selection": {"criterion": "held-out RMSE (mm) over all samples of the validation "
                                   "subjects; strictly lower wins, ties go to the polynomial",
                      "reason": reason},
        "model": best["model"],
        "coefficients": best["coefficients"],
        "fe_sign": arguments.fe_sign, "method": arguments.method, "seed": arguments.seed,
        "fit": best["fit"],
        "goodness_of_fit": best["goodness_of_fit"],
        "held_out_rmse_mm": best["held_out_rmse_mm"],
        "validation": best["validation"],
        "truth_check_synthetic": best["truth_check_synthetic"],
        "forms": forms,
        "fit_subjects": fit_ids, "validation_subjects": validation_ids,
        "source": source,
        "parameters": {"fit_subjects": arguments.fit_subjects, "method": arguments.method,
                       "generations": arguments.generations, "fe_sign": arguments.fe_sign,
                       "denominator_margin": arguments.denominator_margin,
                       "domain_padding_deg": arguments.domain_padding_deg,
                       "sensor_origin_mm": arguments.sensor_origin_mm,
                       "truth": None if arguments.csv is not None else arguments.truth},
        "paper": {"coefficients": list(d2_module.PUBLISHED_COEFFICIENTS),
                  "goodness_of_fit": d2_module.PAPER_GOODNESS_OF_FIT,
                  "validation": d2_module.PAPER_VALIDATION},
        "versions": {"misalign": misalign.__version__, "numpy": np.__version__,
                     "scipy": scipy.__version__},
    }
    return document


def _fmt(value, width, digits=4):
    if value is None:
        return f"{'-':>{width}}"
    if isinstance(value, float) and not math.isfinite(value):
        return f"{'pole':>{width}}"
    return f"{value:>{width}.{digits}f}"


def format_report(document):
    lines = []
    source = document["source"]
    if source["kind"] == "synthetic-cohort":
        lines.append(f"SYNTHETIC cohort: {source['subjects']} subjects, seed {source['seed']}, "
                     f"truth {source['truth']} ({source['truth_d2_law']['name']})")
    else:
        lines.append(f"data: {source['path']}")
    lines.append(f"fit on {len(document['fit_subjects'])} subjects, validate on "
                 f"{len(document['validation_subjects'])}; rational method {document['method']}, "
                 f"fe_sign {document['fe_sign']:+d}")
    rational, polynomial = document["forms"]["rational"], document["forms"]["polynomial"]
    lines.append("")
    lines.append(f"{'coefficient':<12}{'rational':>14}{'polynomial':>14}{'paper (fit_d)':>16}")
    for (name, value), paper in zip(rational["coefficients"].items(),
                                    document["paper"]["coefficients"]):
        poly = polynomial["coefficients"].get(name)
        poly_text = f"{poly:>14.4f}" if poly is not None else f"{'0':>14}"
        lines.append(f"{name:<12}{value:>14.4f}{poly_text}{paper:>16.2f}")
    lines.append("")
    pg = document["paper"]["goodness_of_fit"]
    g_r, g_p = rational["goodness_of_fit"], polynomial["goodness_of_fit"]
    lines.append(f"{'fit statistic':<28}{'rational':>14}{'polynomial':>14}{'paper':>10}")
    lines.append(f"{'N samples':<28}{g_r['n']:>14d}{g_p['n']:>14d}{'~4151*':>10}")
    for key, label in (("sse", "SSE (mm^2)"), ("rmse", "RMSE (mm)"), ("r", "R"),
                       ("r2", "R^2 = 1 - SSE/SST")):
        lines.append(f"{label:<28}{g_r[key]:>14.4f}{g_p[key]:>14.4f}{pg[key]:>10.2f}")
    lines.append(f"{'Spearman rho (obs vs est)':<28}{g_r['spearman_rho']:>14.4f}"
                 f"{g_p['spearman_rho']:>14.4f}{'':>10}")
    if document["validation_subjects"]:
        lines.append(f"{'held-out RMSE (mm)':<28}{_fmt(rational['held_out_rmse_mm'], 14)}"
                     f"{_fmt(polynomial['held_out_rmse_mm'], 14)}{'':>10}")
    if document["truth_check_synthetic"] is not None:
        t_r, t_p = rational["truth_check_synthetic"], polynomial["truth_check_synthetic"]
        lines.append(f"{'vs SYNTHETIC truth RMS (mm)':<28}{_fmt(t_r['rms_mm'], 14)}"
                     f"{_fmt(t_p['rms_mm'], 14)}{'':>10}")
        if document["validation_subjects"]:
            lines.append(f"{'  held-out subjects':<28}{_fmt(t_r['held_out_rms_mm'], 14)}"
                         f"{_fmt(t_p['held_out_rms_mm'], 14)}{'':>10}")
        lines.append(f"{'  max |error| (mm)':<28}{_fmt(t_r['max_abs_mm'], 14)}"
                     f"{_fmt(t_p['max_abs_mm'], 14)}{'':>10}")
    lines.append("")
    lines.append(f"chosen: {document['chosen_form']} ({document['selection']['reason']})")
    v, pv = document["validation"], document["paper"]["validation"]
    if v is not None:
        lines.append(f"validation of the {document['chosen_form']} law on {v['subjects']} "
                     "subjects (across-subject mean +- SD of per-subject means)")
        lines.append(f"{'deviation est - obs (mm)':<28}"
                     f"{v['deviation_mean_mm']:>8.2f} +- {v['deviation_sd_mm']:<6.2f}"
                     f"  paper {pv['deviation_mean_mm']:.2f} +- {pv['deviation_sd_mm']:.2f}")
        lines.append(f"{'percentage error (%)':<28}"
                     f"{v['percentage_error_mean']:>8.2f} +- {v['percentage_error_sd']:<6.2f}"
                     f"  paper {pv['percentage_error_mean']:.2f} +- {pv['percentage_error_sd']:.2f}")
    lines.append("* implied by the paper's SSE / RMSE^2")
    return "\n".join(lines)
