"""Speed of the evaluation levels, each printed against baselines measured in this run.

* kinematic level (robot-led, vectorised closed form) vs Drake's per-sample evaluation
  of the same plant: target >= 1e7 samples/s on one core;
* quasi-static human-led balance: target >= 1e5 samples/s;
* dynamic: a 40 s trial, target >= 50x real time;
* the whole ``python -m misalign.study --design fixed_axis``, against the bare cost of
  starting Python and importing pydrake.

Run: python bench/bench_engine.py [--samples 1000000]
"""

import argparse
import subprocess
import sys
import tempfile
import time

import numpy as np
from pydrake.multibody.plant import MultibodyPlant

from misalign.designs import design_by_name
from misalign.evaluation import evaluate_kinematic, evaluate_with_drake_per_sample
from misalign.motion import WristMotion
from misalign.plant import add_wrist_and_exo
from misalign.quasistatic import solve_quasi_static
from misalign.settings import StudySettings
from misalign.simulation import simulate
from misalign.study import prepare_motion
from misalign.trajectory import protocol_default_trajectory


def best_of(function, repeats=3):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return min(times)


def tiled(motion, samples):
    reps = int(np.ceil(samples / motion.samples))
    fields = ("time_s", "d2_mm", "rud_rad", "fe_rad", "d2_rate_mm_s", "rud_rate_rad_s",
              "fe_rate_rad_s")
    return WristMotion(*(np.tile(getattr(motion, f), reps)[:samples] for f in fields),
                       d2_source=motion.d2_source)


def report(name, rate, unit, target=None, baseline=None, baseline_name=""):
    line = f"{name:<34} {rate:12.4g} {unit}"
    if baseline is not None:
        line += f"   {rate / baseline:8.1f}x {baseline_name}"
    if target is not None:
        line += f"   target {target:.0e}: {'PASS' if rate >= target else 'MISS'}"
    print(line)


def main():
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--samples", type=int, default=1_000_000)
    arguments = parser.parse_args()
    settings = StudySettings()
    design = design_by_name("fixed_axis")
    motion, centre_mm, _ = prepare_motion(settings, protocol_default_trajectory())
    robot = add_wrist_and_exo(MultibodyPlant(0.0), design=design, mode="robot-led",
                              settings=settings, exo_centre_mm=centre_mm)
    human = add_wrist_and_exo(MultibodyPlant(0.0), design=design, mode="human-led",
                              settings=settings, exo_centre_mm=centre_mm)

    drake_samples = 2000
    drake_rate = drake_samples / best_of(
        lambda: evaluate_with_drake_per_sample(robot, tiled(motion, drake_samples)), 1)
    report("drake per-sample (baseline)", drake_rate, "samples/s")

    big = tiled(motion, arguments.samples)
    kinematic_rate = big.samples / best_of(lambda: evaluate_kinematic(robot, big))
    report("kinematic level", kinematic_rate, "samples/s", 1e7, drake_rate, "drake")

    quasi_motion = tiled(motion, 100_000)
    quasi_rate = quasi_motion.samples / best_of(lambda: solve_quasi_static(human, quasi_motion), 1)
    report("quasi-static human-led", quasi_rate, "samples/s", 1e5, drake_rate, "drake")

    for mode in ("robot-led", "human-led"):
        start = time.perf_counter()
        result = simulate(design=design, mode=mode, settings=settings,
                          exo_centre_mm=centre_mm, motion=motion)
        wall = time.perf_counter() - start
        real_time_factor = (motion.time_s[-1] - motion.time_s[0]) / wall
        report(f"dynamic 40 s {mode}", real_time_factor, "x real time", 50)
        print(f"{'':<34} time step {result.diagnostics['time_step_s']:.4g} s, "
              f"limit {result.diagnostics['stability_limit_s']:.4g} s, "
              f"{result.diagnostics['steps']} steps, {1e6 * wall / result.diagnostics['steps']:.1f} us/step")

    bare = best_of(lambda: subprocess.run([sys.executable, "-c", "import pydrake.all"],
                                          check=True), 1)
    with tempfile.TemporaryDirectory() as out:
        whole = best_of(lambda: subprocess.run(
            [sys.executable, "-m", "misalign.study", "--design", "fixed_axis", "--out", out],
            check=True, capture_output=True), 1)
    print(f"{'python -m misalign.study':<34} {whole:12.3f} s        "
          f"{whole / bare:8.1f}x python+import pydrake ({bare:.2f} s)")


if __name__ == "__main__":
    main()
