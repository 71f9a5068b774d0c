"""A study's scale, told before it starts: its case count, an estimate of its time and of
the memory its rows take, and a cap above which it is refused unless asked.

The count is arithmetic over the study's dimensions (designs x human models x d2
models x motions x swept values x mounts), so a study of a million cases is refused at
once, not after the 36 s it took to build the case list. The estimates are rough (a
factor of two either way): per case a fixed cost plus a cost per sample at the study's
level, measured on the shipped studies (a 1250-case quasi-static cohort of 4001-sample
trials ran its cases in 12.3-13.3 s on one worker, ~10 ms each; the kinematic level is
about a third of that per sample; the dynamic level runs 20-60x real time; a strapped
mount's cases about five times a rigid one's) and divided among the workers, plus a
second per design and mount for each worker's plants (the 125-case shipped cohort of
five designs: estimated 6 s on 2 workers, 7.5 s measured); a case's row holds ~200
values, ~10 kB in memory and in the journal.
"""

from __future__ import annotations

import math

from misalign.batch._study_specs import DEFAULT_MAX_CASES
from misalign.util._errors import InputError

__all__ = ["DEFAULT_MAX_CASES", "case_count", "check_scale", "describe", "estimate"]
CASE_FIXED_S = 2e-3
# Each worker builds one plant per design on its first case (and loads the compiled
# kernels): about a second each, in parallel across the workers.
PLANT_PER_DESIGN_S = 1.0
SECONDS_PER_SAMPLE = {"kinematic": 0.8e-6, "quasi-static": 2.5e-6}
# A strapped base is a floating body the straps hold: every design's balance is a solve
# (the shipped cohort's cases, quasi-static, patch straps: 175-285 ms each strapped
# against 28-62 ms rigid, CPU time, about five times as much over the five designs;
# with bushing straps 49-71 ms against 7-46 ms, about three times).
MOUNT_COST = {"rigid": 1.0, "strapped": 5.0}
# Multiples of real time of a dynamic case, each run twice (the RUD-zero rerun): Drake's
# Simulator ~20x; the compiled stepper 300-900x per run on the shipped designs.
DYNAMIC_REAL_TIME_FACTOR = {"drake": 20.0, "compiled": 150.0}
ROW_BYTES = 10_000


class ScaleError(InputError):
    """A study above its case cap; the message gives the count, the estimate and the fix."""


def case_count(study, subjects) -> int:
    """How many grid cases the study has (what ``grid_cases`` would build)."""
    from misalign.batch._cases import subject_motions, swept_combinations

    motions = len(subject_motions(study, subjects))
    per_design = sum(len(swept_combinations(study, design)) for design in study.designs)
    mounts = max(1, len(study.mounts))
    return per_design * len(study.humans) * len(study.d2_models) * motions * mounts


def estimate(study, count: int, samples: int, duration_s: float, workers: int) -> dict:
    """{"cases", "seconds", "bytes"}: the time on ``workers`` and the rows' memory."""
    if study.level == "dynamic":
        per_case = CASE_FIXED_S + duration_s / DYNAMIC_REAL_TIME_FACTOR[study.settings.engine]
    else:
        mounts = study.mount_axis
        factor = sum(MOUNT_COST.get(mount, 1.0) for mount in mounts) / len(mounts)
        per_case = CASE_FIXED_S + samples * SECONDS_PER_SAMPLE.get(study.level, 2.5e-6) * factor
    return {
        "cases": count,
        "seconds": count * per_case / max(1, workers)
        + PLANT_PER_DESIGN_S * len(study.designs) * max(1, len(study.mounts)),
        "bytes": count * ROW_BYTES,
    }


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    if seconds < 2 * 86400:
        return f"{seconds / 3600:.1f} h"
    return f"{seconds / 86400:.1f} days"


def _size(nbytes: float) -> str:
    for unit, scale in (("GB", 1e9), ("MB", 1e6)):
        if nbytes >= scale:
            return f"{nbytes / scale:.1f} {unit}"
    return f"{math.ceil(nbytes / 1e3):.0f} kB"


def describe(numbers: dict, workers: int, level: str) -> str:
    return (
        f"{numbers['cases']:,} cases at the {level} level: about "
        f"{_duration(numbers['seconds'])} on {workers} worker{'s' if workers != 1 else ''} "
        f"(a rough estimate), ~{_size(numbers['bytes'])} of rows"
    )


def check_scale(study, numbers: dict, workers: int) -> None:
    """Refuse a study above its cap, before anything is built or written."""
    if numbers["cases"] <= study.max_cases:
        return
    raise ScaleError(
        f"{study.path}: {describe(numbers, workers, study.level)}, above the cap of "
        f"{study.max_cases:,} cases; raise it with max_cases = N in the study file or "
        "--max-cases N, or study fewer subjects, values or designs"
    )
