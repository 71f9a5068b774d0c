"""Speed of the generic engine, each rate printed against baselines measured in this run.

* kinematic level + readout (robot-led fixed_axis, compiled tree read from the plant) vs
  Drake's per-sample evaluation of the same plant and context: target >= 5e6 samples/s;
* quasi-static balance: human-led fixed_axis, target >= 1e5 samples/s; every design's
  rate at robot-led and human-led;
* the straps as contact patches, quasi-static fixed_axis on the shipped trial (balance
  and readout): targets >= 2e4 samples/s human-led and >= 1e5 robot-led, against the
  bushing straps' rate in the same run;
* dynamic: the 40 s trial, in multiples of real time, the compiled stepper against
  Drake's Simulator on the same case (targets: fixed_axis human-led >= 1000x, robot-led
  >= 2000x, floating_cuff human-led >= 300x), with its error against Drake at a fine
  step (targets <= 0.05 N, <= 5 um);
* ``--design all`` at the quasi-static level on the shipped 40 s trial against a single-
  design study in the same run (target < 3x), both as whole commands.

Run: python bench/bench_engine.py [--samples 1000000] [--dynamic-only]
"""

import argparse
import dataclasses
import subprocess
import sys
import tempfile
import time

import numpy as np

from misalign.levels import _oracle as oracle
from misalign.levels._dynamic import simulate
from misalign.levels._kinematic import evaluate_kinematic
from misalign.levels._pipeline import prepare_case
from misalign.levels._quasistatic import solve_quasi_static
from misalign.levels._readout import read_loads
from misalign.plant.designs import DESIGNS
from misalign.runs._runner import load_study_trajectory, prepare_motion
from misalign.settings._study import StudySettings


def best_of(function, repeats=3):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return min(times)


def tiled(motion, samples):
    reps = int(np.ceil(samples / motion.samples))
    fields = (
        "time_s",
        "d2_mm",
        "rud_rad",
        "fe_rad",
        "d2_rate_mm_s",
        "rud_rate_rad_s",
        "fe_rate_rad_s",
    )
    return dataclasses.replace(
        motion, **{f: np.tile(getattr(motion, f), reps)[:samples] for f in fields}
    )


def report(name, rate, unit, target=None, baseline=None, baseline_name="", below=False):
    line = f"{name:<44} {rate:12.4g} {unit}"
    if baseline is not None:
        line += f"   {rate / baseline:8.1f}x {baseline_name}"
    if target is not None:
        ok = rate <= target if below else rate >= target
        line += f"   target {'<' if below else '>='} {target:g}: {'PASS' if ok else 'MISS'}"
    print(line)


def case_for(design_name, motion, d2_model, centre_mm, **changes):
    settings = dataclasses.replace(StudySettings(), **changes)
    return prepare_case(
        DESIGNS[design_name], settings, motion, d2_model=d2_model, centre_mm=centre_mm
    )


def command_seconds(arguments, repeats=3):
    def run():
        with tempfile.TemporaryDirectory() as out:
            subprocess.run(
                [sys.executable, "-m", "misalign.study", *arguments, "--out", out],
                check=True,
                capture_output=True,
            )

    return best_of(run, repeats)


def _hand(case, trajectory):
    loads = read_loads(case, trajectory)
    return (
        np.linalg.norm(loads.hand.force_n, axis=1),
        np.linalg.norm(loads.hand.displacement_m, axis=1),
    )


# (design, mode, target in multiples of real time) of the compiled stepper.
DYNAMIC_TARGETS = (
    ("fixed_axis", "human-led", 1000.0),
    ("fixed_axis", "robot-led", 2000.0),
    ("floating_cuff", "human-led", 300.0),
)
# Drake's reference step: 0.5 ms, or half its stability limit where that is smaller.
REFERENCE_STEP_S = 5e-4


def dynamic_section(motion, d2_model, centre_mm, strap_models=("bushing", "patch")):
    """The 40 s trial at the dynamic level: the compiled stepper (its default step and
    error control) against Drake's Simulator on the same case (its default step), and
    its error against Drake at a fine step (the reference)."""
    from misalign.levels._dynamic import reference_simulation
    from misalign.levels._stepper import step_dynamics

    duration = float(motion.time_s[-1] - motion.time_s[0])
    for strap_model in strap_models:
        for design, mode, target in DYNAMIC_TARGETS:
            case = case_for(
                design, motion, d2_model, centre_mm, mode=mode, level="dynamic",
                strap_model=strap_model,
            )  # fmt: skip
            step_dynamics(case)  # compiled once, outside the timing
            compiled_s = best_of(lambda case=case: step_dynamics(case), 3)
            compiled = step_dynamics(case)
            drake_case = dataclasses.replace(
                case, settings=dataclasses.replace(case.settings, engine="drake")
            )
            drake_s = best_of(lambda drake_case=drake_case: simulate(drake_case), 1)
            fine, reference = reference_simulation(case, REFERENCE_STEP_S)
            (f1, d1), (f2, d2) = _hand(case, compiled), _hand(fine, reference)
            name = f"dynamic {design} {mode}, {strap_model}"
            report(name, duration / compiled_s, "x real time", target=target,
                   baseline=duration / drake_s, baseline_name="Drake's Simulator")  # fmt: skip
            d = compiled.diagnostics
            print(
                f"    step {1e3 * d['time_step_s']:.3g} ms, estimated error "
                f"{d['error_estimate_n']:.2g} N / {1e6 * d['error_estimate_m']:.2g} um; "
                f"against Drake at {1e3 * fine.settings.time_step_s:.3g} ms: peak force "
                f"{abs(f1.max() - f2.max()):.2g} N (largest difference {np.abs(f1 - f2).max():.2g}"
                f" N, target <= 0.05), displacement {1e6 * np.abs(d1 - d2).max():.2g} um "
                f"(target <= 5)"
            )


def main():
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--samples", type=int, default=1_000_000)
    parser.add_argument(
        "--dynamic-only", action="store_true", help="only the dynamic level's section"
    )
    arguments = parser.parse_args()
    settings = StudySettings()
    trajectory = load_study_trajectory(settings)
    motion, centre_mm, d2_model, _ = prepare_motion(settings, trajectory)
    if arguments.dynamic_only:
        dynamic_section(motion, d2_model, centre_mm)
        return
    long_motion = tiled(motion, arguments.samples)

    # Kinematic level + the one readout, against Drake's per-sample evaluation.
    case = case_for("fixed_axis", long_motion, d2_model, centre_mm)
    read_loads(case, evaluate_kinematic(case))  # compile
    # Best of five: the fastest run is the one the machine's other work disturbed least.
    seconds = best_of(lambda: read_loads(case, evaluate_kinematic(case)), 5)
    kinematic_rate = arguments.samples / seconds
    short = case_for("fixed_axis", tiled(motion, 2000), d2_model, centre_mm)
    short_trajectory = evaluate_kinematic(short)
    drake_rate = 2000 / best_of(lambda: oracle.evaluate_per_sample(short, short_trajectory), 1)
    report("Drake per-sample evaluation (baseline)", drake_rate, "samples/s")
    report(
        "kinematic level + readout, fixed_axis",
        kinematic_rate,
        "samples/s",
        target=5e6,
        baseline=drake_rate,
        baseline_name="Drake per-sample",
    )
    for name in ("fixed_axis_tuned", "active_d2"):
        other = case_for(name, long_motion, d2_model, centre_mm)
        read_loads(other, evaluate_kinematic(other))
        rate = arguments.samples / best_of(
            lambda other=other: read_loads(other, evaluate_kinematic(other)), 5
        )
        report(
            f"kinematic level + readout, {name}",
            rate,
            "samples/s",
            baseline=drake_rate,
            baseline_name="Drake per-sample",
        )
    # The two-row human: four prescribed joints instead of three.
    two_row = case_for("fixed_axis", long_motion, d2_model, centre_mm, human="two_row")
    read_loads(two_row, evaluate_kinematic(two_row))
    rate = arguments.samples / best_of(lambda: read_loads(two_row, evaluate_kinematic(two_row)), 5)
    report(
        "kinematic level + readout, fixed_axis/two_row",
        rate,
        "samples/s",
        baseline=drake_rate,
        baseline_name="Drake per-sample",
    )

    # Quasi-static balance over whatever is passive, every design.
    qs_motion = tiled(motion, 40_000)
    for mode in ("human-led", "robot-led"):
        for name in DESIGNS:
            qs_case = case_for(name, qs_motion, d2_model, centre_mm, mode=mode)
            if not qs_case.system.has_passive_dofs:
                continue
            solve_quasi_static(qs_case)  # compile
            rate = qs_motion.samples / best_of(
                lambda qs_case=qs_case: solve_quasi_static(qs_case), 2
            )
            target = 1e5 if (name, mode) == ("fixed_axis", "human-led") else None
            report(
                f"quasi-static {mode}, {name}",
                rate,
                "samples/s",
                target=target,
                baseline=drake_rate,
                baseline_name="Drake per-sample",
            )
    qs_two_row = case_for(
        "fixed_axis", qs_motion, d2_model, centre_mm, mode="human-led", human="two_row"
    )
    solve_quasi_static(qs_two_row)
    rate = qs_motion.samples / best_of(lambda: solve_quasi_static(qs_two_row), 2)
    report(
        "quasi-static human-led, fixed_axis/two_row",
        rate,
        "samples/s",
        baseline=drake_rate,
        baseline_name="Drake per-sample",
    )

    # The strap as a contact patch, quasi-static on the shipped trial (balance and
    # readout), against the bushing's same path in this run.
    for mode, target in (("human-led", 2e4), ("robot-led", 1e5)):
        rates = {}
        for strap_model in ("bushing", "patch"):
            strap_case = case_for(
                "fixed_axis", motion, d2_model, centre_mm, mode=mode, strap_model=strap_model
            )

            def run(strap_case=strap_case):
                read_loads(strap_case, solve_quasi_static(strap_case))

            run()  # compile
            rates[strap_model] = motion.samples / best_of(run, 3)
        report(
            f"quasi-static {mode}, fixed_axis, patch straps",
            rates["patch"],
            "samples/s",
            target=target,
            baseline=rates["bushing"],
            baseline_name="bushing straps",
        )

    dynamic_section(motion, d2_model, centre_mm)

    # Whole commands: a single design against --design all at the quasi-static level.
    single = command_seconds(["--design", "fixed_axis", "--level", "quasi-static"])
    every = command_seconds(["--design", "all", "--level", "quasi-static"])
    report("study --design fixed_axis (baseline)", single, "s")
    report(
        "study --design all, quasi-static",
        every,
        "s",
        target=3.0 * single,
        below=True,
        baseline=single,
        baseline_name="single design",
    )


if __name__ == "__main__":
    main()
