"""The prescribed path as the dynamic level needs it: its columns and rates, its
accelerations at the samples, and the dynamics of a plant with nothing passive (every
state the path's own; the motors' efforts its inverse dynamics, in one blocked pass)."""

from __future__ import annotations

import numpy as np

from misalign.levels._case import PlantTrajectory, StudyCase


def prescribed_columns(case: StudyCase):
    """(position columns, velocity columns, (N, np) positions, (N, np) rates) of the
    prescribed coordinates: the human's joints, then the driven motors."""
    system = case.system
    joints = tuple(system.human_joints) + tuple(system.driven_joints)
    q, v = case.prescribed_states()
    p_columns = np.array([j.position_start() for j in joints], dtype=np.int64)
    v_columns = np.array([j.velocity_start() for j in joints], dtype=np.int64)
    return (
        (
            p_columns,
            v_columns,
            np.ascontiguousarray(q[:, p_columns]),
            np.ascontiguousarray(v[:, v_columns]),
        ),
        q,
        v,
    )


def prescribed_accelerations(time_s, positions, rates):
    """(N, np) second derivatives of the cubic Hermite path at the samples: each
    segment's at its start, the last sample's at the end of the last one (as Drake's
    PiecewisePolynomial evaluates at its breaks)."""
    n = len(time_s)
    out = np.zeros_like(positions)
    if n < 2:
        return out
    span = np.diff(time_s)[:, None]
    q0, q1, v0, v1 = positions[:-1], positions[1:], rates[:-1], rates[1:]
    # d2/dtau2 of the Hermite basis at tau = 0 and tau = 1, over span^2.
    out[:-1] = (-6.0 * (q0 - q1) / span - 4.0 * v0 - 2.0 * v1) / span
    out[-1] = ((6.0 * (q0 - q1) / span + 2.0 * v0 + 4.0 * v1) / span)[-1]
    return out


def prescribed_dynamics(rollout) -> PlantTrajectory:
    """Nothing passive: every state is the prescribed path's own, exact at any step, and
    the motors' efforts are the inverse dynamics along it, in one blocked pass.
    ``rollout``: the stepper's arrays of the case (``misalign.levels._stepper``)."""
    from misalign.plant.tree._dynamics import inverse_dynamics
    from misalign.plant.tree._patches import by_bushing_slot, walk_patches

    case, tree = rollout.case, rollout.case.tree
    p_columns, v_columns, p_positions, p_rates = rollout.prescribed
    q, v = rollout.prescribed_states
    vdot = np.zeros_like(v)
    vdot[:, v_columns] = prescribed_accelerations(case.motion.time_s, p_positions, p_rates)
    bushings = rollout.bushings
    patch_path = None
    if tree.patch_slots:
        patch_path = walk_patches(
            tree, q, compiled=True, state=(rollout.anchors.copy(), rollout.regimes.copy())
        )
        bushings = tree.bushings + (by_bushing_slot(tree, patch_path.wrench),)
    generalized = np.empty_like(v)
    inverse_dynamics(
        q,
        v,
        vdot,
        tree.tree,
        tree.frames,
        bushings,
        tree.inertia,
        tree.rotational_inertia,
        tree.gravity,
        tree.joint_damping,
        generalized,
    )
    efforts = case.motor_efforts(generalized)
    n = case.motion.samples
    return PlantTrajectory(
        time_s=case.motion.time_s,
        positions=q,
        velocities=v,
        efforts=efforts,
        level="dynamic",
        patch_path=patch_path,
        diagnostics={
            "engine": "compiled",
            "time_step_s": rollout.step_s(1),
            "steps": 0,
            "step_requested": case.settings.time_step_s is not None,
            "step_halvings": 0,
            "error_estimate_n": 0.0,
            "error_estimate_m": 0.0,
            "error_window_s": [float(case.motion.time_s[0]), float(case.motion.time_s[n - 1])],
            "error_within_tolerance": True,
            "exact": True,
        },
    )
