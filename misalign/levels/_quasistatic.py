"""Quasi-static level: the passive degrees of freedom balanced at every sample.

Whatever the plant leaves passive (a base floating on the forearm strap, motors switched
off, a design's passive slides and rotations) settles at each sample where gravity, the
straps and the design's springs balance: every generalized force on a passive velocity
vanishes, the floating base's six included. Joints with Coulomb friction stick while the
load on them stays within it and slide against it otherwise, so the answer depends on
the path, sample after sample. Newton's method runs in a compiled kernel over the tree
read from the plant (``misalign.plant.tree._kernels.quasi_static_balance``), each sample
starting from the last. Rates and inertia are ignored: the limit of a slow motion, which
the dynamic level approaches (tested). A sample that does not converge is reported by
index and time, never returned.
"""

from __future__ import annotations

import numpy as np

from misalign.levels._case import EvaluationError, PlantTrajectory, StudyCase
from misalign.levels._kinematic import evaluate_kinematic
from misalign.plant.tree import _kernels as tree_kernels
from misalign.plant.tree._kernels import FLOATING, PRISMATIC, REVOLUTE

# Moments are divided by this lever (m) so force and moment residuals weigh alike.
MOMENT_SCALE_M = 0.05
# Converged when every residual is below this (N, or N m / MOMENT_SCALE_M): a
# millionth of a newton, far below any strap force of interest.
TOLERANCE_N = 1e-6
MAX_ITERATIONS = 40
FINITE_DIFFERENCE_STEP = 1e-7
# Gravity's share per settling step of a device on contact patches, and the smallest
# step the ramp may halve down to (misalign.levels._quasistatic._settle).
SETTLE_STEP = 1.0 / 8.0
SETTLE_STEP_MIN = 1.0 / 1024.0


def passive_layout(case: StudyCase):
    """The passive degrees of freedom as the kernel sees them: kinds, position and
    velocity starts, Coulomb friction, and the starting unknowns."""
    system = case.system
    kinds, q_starts, v_starts, friction, x0 = [], [], [], [], []
    coulomb = case.design.coulomb_friction(case.parameters)
    q_guess, _ = case.prescribed_states(with_rates=False)
    if system.floating_base:
        kinds.append(FLOATING)
        q_starts.append(system.base_body.floating_positions_start())
        v_starts.append(system.base_body.floating_velocities_start_in_v())
        friction.append(0.0)
        x0.extend([0.0] * 6)
    for joint in system.passive_joints:
        kinds.append(PRISMATIC if joint.type_name() == "prismatic" else REVOLUTE)
        q_starts.append(joint.position_start())
        v_starts.append(joint.velocity_start())
        friction.append(float(coulomb.get(joint.name(), 0.0)))
        x0.append(q_guess[0, joint.position_start()])
    return (
        np.array(kinds, dtype=np.int64),
        np.array(q_starts, dtype=np.int64),
        np.array(v_starts, dtype=np.int64),
        np.array(friction),
        np.array(x0, dtype=float),
    )


def solve_quasi_static(case: StudyCase, *, start=None) -> PlantTrajectory:
    """Quasi-static level; ``start`` optionally gives the unknowns at the first sample."""
    if not case.system.has_passive_dofs:
        return evaluate_kinematic(case, damping=False)
    motion = case.motion
    q, _ = case.prescribed_states(with_rates=False)
    kinds, q_starts, v_starts, friction, x0 = passive_layout(case)
    if start is not None:
        x0 = np.asarray(start, dtype=float)
    n = motion.samples
    solution = np.zeros((n, x0.shape[0]))
    generalized = np.zeros((n, case.tree.nv))
    iterations = np.zeros(n, dtype=np.int64)
    tree = case.tree
    patches = _PatchOutputs(tree, n, q[:1])
    layout = (kinds, q_starts, v_starts, friction)

    def balance(rows, gravity, start, outputs, patch_arguments):
        return tree_kernels.quasi_static_balance(
            rows,
            tree.tree,
            tree.frames,
            tree.bushings + (np.zeros((1, max(len(tree.bushing_slots), 1), 6)),),
            tree.inertia,
            gravity,
            *layout,
            start,
            MOMENT_SCALE_M,
            TOLERANCE_N,
            MAX_ITERATIONS,
            FINITE_DIFFERENCE_STEP,
            *outputs,
            *patch_arguments,
        )

    failed = -1
    if tree.patch_slots and start is None:
        x0, failed = _settle(balance, q[:1], tree, x0, patches)
    patches.start = (patches.anchors.copy(), patches.regimes.copy())
    if failed < 0:
        failed = balance(
            q, tree.gravity, x0, (solution, generalized, iterations), patches.arguments
        )
    if failed >= 0 or not np.all(np.isfinite(q)):
        bad = failed if failed >= 0 else int(np.argmax(~np.isfinite(q).all(axis=1)))
        raise EvaluationError(
            f"quasi-static balance of {case.design.name} did not converge at sample {bad} "
            f"(t = {motion.time_s[bad]:.3f} s) within {MAX_ITERATIONS} Newton iterations: "
            "check the straps' stiffness and the design's springs (a passive joint with "
            "nothing to hold it has no balance)"
        )
    v = np.zeros((n, tree.nv))
    efforts = case.motor_efforts(generalized)
    diagnostics = {
        "newton_iterations_max": int(iterations.max()),
        "newton_iterations_mean": float(iterations.mean()),
    }
    return PlantTrajectory(
        time_s=motion.time_s,
        positions=q,
        velocities=v,
        efforts=efforts,
        level="quasi-static",
        diagnostics=diagnostics,
        patch_path=patches.path(),
    )


def _settle(balance, first_row, tree, x0, patches):
    """Contact patches settle onto the limb as the device is let go: gravity ramped up
    at the first sample, their state carried, so that a device the tightening cannot
    hold turns or slides into its rest along a path, not in one jump. The ramp's steps
    start at SETTLE_STEP of gravity and halve where a balance fails (down to
    SETTLE_STEP_MIN). Returns (the unknowns at rest, -1 or 0 if it failed)."""
    fraction, step = 0.0, SETTLE_STEP
    while fraction < 1.0:
        target = min(1.0, fraction + step)
        row = (np.zeros((1, x0.shape[0])), np.zeros((1, tree.nv)), np.zeros(1, np.int64))
        if balance(first_row, target * tree.gravity, x0, row, patches.settling()) < 0:
            fraction, x0 = target, row[0][0].copy()
            step = min(2.0 * step, SETTLE_STEP)
        elif step > SETTLE_STEP_MIN:
            step *= 0.5
        else:
            return x0, 0
    return x0, -1


class _PatchOutputs:
    """The contact patches' state and outputs the balance fills, and their PatchPath."""

    def __init__(self, tree, n, first_row):
        from misalign.plant.straps._patch import NS, initial_state

        self.tree = tree
        count = len(tree.patch_slots)
        # Put on at the first sample, the passive coordinates at their starting guess (a
        # floating base aligned on the forearm), unloaded in shear; then let go (_settle).
        if count:
            from misalign.plant.tree._patches import patch_poses

            R_AC, p_AC = patch_poses(tree, first_row, compiled=False)
            self.anchors, self.regimes = initial_state(tree.patches, R_AC[0], p_AC[0])
        else:
            self.anchors, self.regimes = initial_state(tree.patches)
        self.wrench = np.zeros((n, count, 6))
        self.samples = np.zeros((n, count, NS))
        self.pressure_map = np.zeros(tree.patches[0].shape[:2])
        self.arguments = (
            tree.patches,
            np.array(tree.patch_slots, dtype=np.int64),
            self.anchors,
            self.regimes,
            self.wrench,
            self.samples,
            self.pressure_map,
        )

    def settling(self):
        """The arguments of a one-sample balance that carries the state but keeps none of
        its outputs."""
        return self.arguments[:4] + (
            np.zeros((1,) + self.wrench.shape[1:]),
            np.zeros((1,) + self.samples.shape[1:]),
            np.zeros_like(self.pressure_map),
        )

    def path(self):
        if not self.tree.patch_slots:
            return None
        from misalign.plant.tree._patches import PatchPath

        return PatchPath(
            self.wrench,
            self.samples,
            self.pressure_map,
            self.anchors,
            self.regimes,
            start=self.start,
        )


def equilibrium_at_start(case: StudyCase) -> np.ndarray:
    """The plant's positions at rest on its straps at the motion's first sample."""
    first = case_at_first_sample(case)
    return solve_quasi_static(first).positions[0]


def rest_at_start(case: StudyCase):
    """(positions, patch state) at rest on the straps at the motion's first sample: the
    balance of the passive degrees of freedom (or the prescribed state when nothing is
    passive), and the contact patches' (anchors, regimes) after it (None without
    patches)."""
    first = case_at_first_sample(case)
    if case.system.has_passive_dofs:
        trajectory = solve_quasi_static(first)
        positions, path = trajectory.positions[0], trajectory.patch_path
    else:
        positions, path = first.prescribed_states()[0][0], None
        if case.tree.patch_slots:
            from misalign.plant.tree._patches import walk_patches

            path = walk_patches(case.tree, positions[None, :], compiled=True)
    return positions, None if path is None else (path.anchors, path.regimes)


def case_at_first_sample(case: StudyCase) -> StudyCase:
    import dataclasses

    motion = case.motion
    first_motion = dataclasses.replace(
        motion,
        **{
            name: np.asarray(getattr(motion, name))[:1]
            for name in (
                "time_s",
                "d2_mm",
                "rud_rad",
                "fe_rad",
                "d2_rate_mm_s",
                "rud_rate_rad_s",
                "fe_rate_rad_s",
            )
        },
        d2_outside_domain=None,
        d2_evaluation=None,
    )

    def first(law):
        return {name: (values[:1], rates[:1]) for name, (values, rates) in law.items()}

    return dataclasses.replace(
        case,
        motion=first_motion,
        law=first(case.law),
        human_law=first(case.human_law),
        human_centre_mm=case.human_centre_mm[:1],
    )


__all__ = [
    "EvaluationError",
    "solve_quasi_static",
    "equilibrium_at_start",
    "MOMENT_SCALE_M",
    "TOLERANCE_N",
]
