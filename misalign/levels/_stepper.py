"""Dynamic level on the compiled tree: an implicit stepper with its error estimated.

``step_dynamics(case)`` runs the compiled stepper of ``misalign.plant.tree._dynamics``
over the motion: the prescribed coordinates exactly on their cubic Hermite path, the
passive ones by BDF2 implicit in gravity, the straps (bushings or contact patches),
joint damping, inertia and Coulomb friction (stick and slip). The passive degrees of
freedom start at rest on the straps (the quasi-static balance at the first sample), as
on Drake's path (``misalign.levels._dynamic``, ``engine = "drake"``), which stays the
oracle.

The step: ``time_step_s`` when given, else the sample interval divided into the fewest
equal steps of at most ``MAX_STEP_S``; the very first step is a ladder of steps from
1/32 of it up (the device starts at rest while the hand already moves: a transient of a
few milliseconds). Its error is then estimated, not assumed: two windows, the first
``ERROR_START_S`` and ``ERROR_WINDOW_S`` around the hand strap's peak force, are
stepped again from the nearest checkpoint at the step and at half of it, and the larger
difference, scaled for a second-order method (4/3 of it), is the estimate in force and
in displacement. Without a requested step, a run whose estimate exceeds
``ERROR_TOLERANCE_N`` or ``ERROR_TOLERANCE_M`` is run again at a step divided by the
power of two its excess asks for at second order (``_refinement``), down to
1/2^``MAX_HALVINGS`` of it. The estimate is local to its windows: an error elsewhere in the
run is not seen (a contact patch's slip path, whose friction drop is a jump, converges
slowly with the step: see tests/test_dynamic_compiled.py).
"""

from __future__ import annotations

import math

import numpy as np

from misalign.levels._case import EvaluationError, PlantTrajectory, StudyCase
from misalign.levels._prescribed import prescribed_columns, prescribed_dynamics
from misalign.levels._quasistatic import (
    MOMENT_SCALE_M,
    passive_layout,
    rest_at_start,
)
from misalign.plant.tree._dynamics import LADDER, dynamic_rollout
from misalign.plant.tree._kernels import FLOATING, PRISMATIC, REVOLUTE, WELD

# The largest default step: the shipped trials' 100 Hz sample interval.
MAX_STEP_S = 0.01
# The estimate's acceptance at the peak: 0.02 N and 2 micrometres, well inside what a
# strap's comfort or a design's ranking could notice (tenths of a newton, millimetres).
ERROR_TOLERANCE_N = 0.02
ERROR_TOLERANCE_M = 2e-6
MAX_HALVINGS = 4
# The windows stepped again: the first second (the device let go at rest while the hand
# already moves: its transient lasts a few hundred milliseconds, 0.26 s into one trial
# at its worst) and a quarter of a second round the peak.
ERROR_START_S = 1.0
ERROR_WINDOW_S = 0.25
# Newton on each step: converged below ten micronewtons (moments over the quasi-static
# level's lever). Against 1e-6 N on the shipped trial: 8e-6 N and 2 nm on the hand
# strap, for 2.5 evaluations a step instead of 3.1.
TOLERANCE_N = 1e-5
MAX_ITERATIONS = 40
# Finite-difference step of the Jacobian in the unknown velocities (m/s, rad/s).
VELOCITY_STEP = 1e-6
# Friction and patch states are kept every this many samples for the error's window.
CHECKPOINT_SAMPLES = 50
BDF_ORDER = 2
# A run of more steps than this says so before it starts (when given somewhere to report).
PROGRESS_STEPS = 200_000


def steps_per_sample(time_s, time_step_s: float | None) -> int:
    """The number of equal steps in the longest sample interval: at most ``time_step_s``
    (or MAX_STEP_S) each."""
    longest = float(np.max(np.diff(time_s))) if len(time_s) > 1 else MAX_STEP_S
    step = MAX_STEP_S if time_step_s is None else float(time_step_s)
    return max(1, math.ceil(longest / step - 1e-9))


class _Rollout:
    """One case's arrays for the kernel, and the runs over them."""

    def __init__(self, case: StudyCase):
        self.case = case
        tree = case.tree
        self.prescribed, q, v = prescribed_columns(case)
        # The prescribed states, kept: a plant with nothing passive is exactly them.
        self.prescribed_states = (q, v)
        kinds, q_starts, v_starts, friction, _ = passive_layout(case)
        self.layout = (kinds, q_starts, v_starts, friction)
        initial, patch_state = rest_at_start(case)
        self.initial_q = np.asarray(initial, dtype=float)
        self.initial_v = v[0].copy()
        for start, kind in zip(v_starts, kinds):
            self.initial_v[start : start + (6 if kind == FLOATING else 1)] = 0.0
        if tree.patch_slots:
            self.anchors, self.regimes = patch_state
        else:
            from misalign.plant.straps._patch import initial_state

            self.anchors, self.regimes = initial_state(tree.patches)
        self.friction_start = np.where(friction > 0.0, 2, 0).astype(np.int64)
        self.wanted, self.inertia, self.tree_inner = _what_moves(case, kinds, v_starts)
        self.bushings = tree.bushings + (np.zeros((1, max(len(tree.bushing_slots), 1), 6)),)

    def run(self, first, stop, steps, positions, velocities, friction_state, anchors, regimes,
            keep_checkpoints=True):  # fmt: skip
        """Step samples first..stop-1 (positions[first], velocities[first] given);
        returns (generalized, iterations, wrench, samples, pressure map, checkpoints,
        the hand strap's (N, 2) |force| N and |displacement| m)."""
        from misalign.plant.straps._patch import NS

        case, tree = self.case, self.case.tree
        n, count = positions.shape[0], len(tree.patch_slots)
        generalized = np.zeros((n, tree.nv))
        iterations = np.zeros(n, dtype=np.int64)
        wrench = np.zeros((n, count, 6))
        samples = np.zeros((n, count, NS))
        pressure_map = np.zeros(tree.patches[0].shape[:2])
        every = CHECKPOINT_SAMPLES if keep_checkpoints else 0
        slots = max(1, -(-(stop - first) // CHECKPOINT_SAMPLES))
        friction_out = np.zeros((slots, len(friction_state)), dtype=np.int64)
        anchors_out = np.zeros((slots,) + anchors.shape)
        regimes_out = np.zeros((slots,) + regimes.shape, dtype=np.int64)
        strap = np.zeros((n, 2))
        failed = dynamic_rollout(
            case.motion.time_s,
            np.int64(steps),
            np.int64(BDF_ORDER),
            np.int64(first),
            np.int64(stop),
            positions,
            velocities,
            self.prescribed,
            tree.tree,
            tree.frames,
            self.bushings,
            self.inertia,
            tree.rotational_inertia,
            tree.gravity,
            tree.joint_damping,
            self.layout,
            MOMENT_SCALE_M,
            TOLERANCE_N,
            MAX_ITERATIONS,
            VELOCITY_STEP,
            generalized,
            iterations,
            friction_state,
            tree.patches,
            np.array(tree.patch_slots, dtype=np.int64),
            anchors,
            regimes,
            wrench,
            samples,
            pressure_map,
            np.int64(every),
            friction_out,
            anchors_out,
            regimes_out,
            self.wanted,
            self.tree_inner,
            np.int64(tree.bushing(case.system.hand_strap)),
            strap,
        )
        if failed >= 0:
            raise EvaluationError(
                f"dynamic level (compiled) of {case.design.name}: the step to t = "
                f"{case.motion.time_s[failed]:.3f} s did not converge within "
                f"{MAX_ITERATIONS} Newton iterations (step "
                f"{1e3 * self.step_s(steps):.3g} ms): lower time_step_s"
            )
        return (
            generalized,
            iterations,
            wrench,
            samples,
            pressure_map,
            (
                friction_out,
                anchors_out,
                regimes_out,
            ),
            strap,
        )

    def step_s(self, steps: int) -> float:
        """The step (s) in a mean sample interval: exact on a uniform time base."""
        time_s = self.case.motion.time_s
        if len(time_s) < 2:
            return 0.0
        return float(time_s[-1] - time_s[0]) / (len(time_s) - 1) / steps

    def full(self, steps):
        n = self.case.motion.samples
        positions = np.zeros((n, self.case.tree.nq))
        velocities = np.zeros((n, self.case.tree.nv))
        positions[0], velocities[0] = self.initial_q, self.initial_v
        friction_state = self.friction_start.copy()
        anchors, regimes = self.anchors.copy(), self.regimes.copy()
        outputs = self.run(0, n, steps, positions, velocities, friction_state, anchors,
                           regimes)  # fmt: skip
        return positions, velocities, outputs, (anchors, regimes)


def _what_moves(case: StudyCase, kinds, v_starts):
    """(wanted rows, inertia with zero mass off their subtrees, the tree with ``fixed``
    on every body the passive coordinates do not move) for the kernel: the rows the
    stepper reads are the passive joints' and the motors'; a body outside all their
    subtrees loads none of them, and a body no passive joint carries stays where the
    step's prescribed coordinates put it through a step's Newton iterations."""
    tree = case.tree
    wanted = np.zeros(tree.nv, dtype=np.bool_)
    passive_rows = np.zeros(tree.nv, dtype=np.bool_)
    for start, kind in zip(v_starts, kinds):
        passive_rows[start : start + (6 if kind == FLOATING else 1)] = True
    wanted |= passive_rows
    wanted[case.motor_velocity_indices()] = True
    parent, joint_type, joint_v = tree.tree[0], tree.tree[1], tree.tree[3]
    widths = {WELD: 0, REVOLUTE: 1, PRISMATIC: 1, FLOATING: 6}
    nb = len(parent)
    relevant = np.zeros(nb, dtype=np.bool_)
    carried = np.zeros(nb, dtype=np.bool_)
    for b in range(nb):  # topological order: parents first
        rows = slice(joint_v[b], joint_v[b] + widths[int(joint_type[b])])
        up = parent[b]
        relevant[b] = bool(wanted[rows].any()) or (up >= 0 and relevant[up])
        carried[b] = bool(passive_rows[rows].any()) or (up >= 0 and carried[up])
    mass, com = tree.inertia
    inertia = (np.where(relevant, mass, 0.0), com)
    inner = tree.tree[:9] + ((~carried) | tree.tree[9],) + tree.tree[10:]
    return wanted, inertia, inner


def _refinement(error_n: float, error_m: float, halvings_left: int) -> int:
    """The power of two to divide the step by: a second-order error shrinks with the
    step squared, so the estimate's excess over the tolerance says how far to go (at
    least once, at most the halvings left)."""
    excess = max(error_n / ERROR_TOLERANCE_N, error_m / ERROR_TOLERANCE_M, 1.0)
    halvings = math.ceil(math.log2(math.sqrt(excess)) + 1e-9)
    return 2 ** min(max(halvings, 1), halvings_left)


def estimate_error(rollout: _Rollout, steps, positions, velocities, outputs):
    """(force error N, displacement error m, (first, stop) samples): the hand strap's
    largest difference between this step and half of it, both from the same checkpoint,
    times 4/3 (second order), over two windows: the start (the device let go at rest
    while the hand already moves) and around the peak force; the larger is returned."""
    case = rollout.case
    time_s = case.motion.time_s
    n = len(time_s)
    if n < 3 or not len(rollout.layout[0]):
        # Nothing passive: every state is the prescribed path's own, exact at any step.
        return 0.0, 0.0, (0, n)
    peak = int(np.argmax(outputs[6][:, 0]))
    period = float(np.median(np.diff(time_s)))
    width = max(10, int(round(ERROR_WINDOW_S / period)))
    start_width = max(10, int(round(ERROR_START_S / period)))
    checkpoints = {0: (0, min(n, start_width + 1))}
    checkpoint = max(0, peak - width // 2) // CHECKPOINT_SAMPLES
    first = checkpoint * CHECKPOINT_SAMPLES
    stop = min(n, max(peak + width // 2, first + width) + 1)
    # A peak in the first second shares the start's checkpoint: one window covers both.
    checkpoints[checkpoint] = (first, max(stop, checkpoints.get(checkpoint, (0, 0))[1]))
    friction_cp, anchors_cp, regimes_cp = outputs[5]
    worst = (0.0, 0.0, (0, min(n, start_width + 1)))
    for checkpoint, (first, stop) in sorted(checkpoints.items()):
        runs = []
        for factor in (1, 2):
            q = positions.copy()
            v = velocities.copy()
            window = rollout.run(
                first,
                stop,
                factor * steps,
                q,
                v,
                friction_cp[checkpoint].copy(),
                anchors_cp[checkpoint].copy(),
                regimes_cp[checkpoint].copy(),
                keep_checkpoints=False,
            )
            runs.append(window[6][first:stop])
        (f1, d1), (f2, d2) = runs[0].T, runs[1].T
        scale = 2.0**BDF_ORDER / (2.0**BDF_ORDER - 1.0)
        error_n = float(scale * np.max(np.abs(f1 - f2)))
        error_m = float(scale * np.max(np.abs(d1 - d2)))
        if error_n / ERROR_TOLERANCE_N + error_m / ERROR_TOLERANCE_M > (
            worst[0] / ERROR_TOLERANCE_N + worst[1] / ERROR_TOLERANCE_M
        ):
            worst = (error_n, error_m, (first, stop))
    return worst


def step_dynamics(case: StudyCase, *, report=None) -> PlantTrajectory:
    """The dynamic level on the compiled tree (see the module docstring)."""
    settings = case.settings
    rollout = _Rollout(case)
    if not len(rollout.layout[0]):
        return prescribed_dynamics(rollout)
    requested = settings.time_step_s
    steps = steps_per_sample(case.motion.time_s, requested)
    halvings = 0
    while True:
        total = steps * (case.motion.samples - 1)
        if report is not None and total > PROGRESS_STEPS:
            report(
                f"dynamic level, {case.design.name}: {total} steps of "
                f"{1e3 * rollout.step_s(steps):.3g} ms for {case.motion.samples} samples"
            )
        positions, velocities, outputs, patch_end = rollout.full(steps)
        error_n, error_m, window = estimate_error(rollout, steps, positions, velocities, outputs)
        within = error_n <= ERROR_TOLERANCE_N and error_m <= ERROR_TOLERANCE_M
        if requested is not None or within or halvings == MAX_HALVINGS:
            break
        if report is not None:
            report(
                f"dynamic level, {case.design.name}: step {1e3 * rollout.step_s(steps):.3g} "
                f"ms estimated {error_n:.3g} N / {1e6 * error_m:.3g} um off; dividing it by "
                f"{_refinement(error_n, error_m, MAX_HALVINGS - halvings)}"
            )
        factor = _refinement(error_n, error_m, MAX_HALVINGS - halvings)
        steps *= factor
        halvings += int(round(math.log2(factor)))
    if not within and report is not None:
        report(
            f"dynamic level, {case.design.name}: estimated error {error_n:.3g} N / "
            f"{1e6 * error_m:.3g} um at a step of {1e3 * rollout.step_s(steps):.3g} ms, above "
            f"{ERROR_TOLERANCE_N:g} N / {1e6 * ERROR_TOLERANCE_M:g} um"
            + (" (the requested step)" if requested is not None else f" after {halvings} halvings")
        )
    generalized, iterations, wrench, samples, pressure_map = outputs[:5]
    efforts = case.motor_efforts(generalized)
    patch_path = None
    if case.tree.patch_slots:
        from misalign.plant.tree._patches import PatchPath

        patch_path = PatchPath(
            wrench,
            samples,
            pressure_map,
            patch_end[0],
            patch_end[1],
            start=(rollout.anchors.copy(), rollout.regimes.copy()),
        )
    step_s = rollout.step_s(steps)
    return PlantTrajectory(
        time_s=case.motion.time_s,
        positions=positions,
        velocities=velocities,
        efforts=efforts,
        level="dynamic",
        patch_path=patch_path,
        diagnostics={
            "engine": "compiled",
            "time_step_s": step_s,
            "steps": int(steps * (case.motion.samples - 1) + LADDER),
            "step_requested": requested is not None,
            "step_halvings": halvings,
            "error_estimate_n": error_n,
            "error_estimate_m": error_m,
            "error_window_s": [
                float(case.motion.time_s[window[0]]),
                float(case.motion.time_s[window[1] - 1]),
            ],
            "error_within_tolerance": bool(within),
            "residual_evaluations_mean": float(iterations.mean()),
        },
    )


def describe_step(diagnostics: dict) -> str:
    """One line on how a dynamic run stepped: its engine, step and estimated error."""
    step_ms = 1e3 * float(diagnostics.get("time_step_s", float("nan")))
    steps = diagnostics.get("steps", 0)
    if diagnostics.get("engine") != "compiled":
        limit_ms = 1e3 * float(diagnostics.get("stability_limit_s", float("nan")))
        return (
            f"dynamic level: Drake's Simulator, {steps} steps of {step_ms:.3g} ms "
            f"(explicit stability limit {limit_ms:.3g} ms), no error estimate"
        )
    if diagnostics.get("exact"):
        return (
            "dynamic level: compiled, nothing passive: every state is the prescribed "
            "path's own (no step, no error), the motors' efforts its inverse dynamics"
        )
    halvings = int(diagnostics.get("step_halvings", 0))
    if diagnostics.get("step_requested"):
        chosen = "as requested"
    elif halvings:
        chosen = f"{1e3 * MAX_STEP_S:g} ms halved {halvings} time(s) by the error check"
    else:
        chosen = "the default, within the error check"
    start_s, end_s = diagnostics.get("error_window_s", (0.0, 0.0))
    verdict = "within" if diagnostics.get("error_within_tolerance") else "NOT within"
    return (
        f"dynamic level: compiled stepper (BDF2), {steps} steps of {step_ms:.3g} ms "
        f"({chosen}); estimated error of the hand strap "
        f"{diagnostics.get('error_estimate_n', 0.0):.2g} N, "
        f"{1e6 * diagnostics.get('error_estimate_m', 0.0):.2g} um (the worse of the "
        f"start and the peak, here {start_s:.2f}-{end_s:.2f} s), {verdict} {ERROR_TOLERANCE_N:g} N / "
        f"{1e6 * ERROR_TOLERANCE_M:g} um"
    )
