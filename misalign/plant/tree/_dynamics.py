"""Compiled dynamic stepper over the passive degrees of freedom (numba).

The prescribed coordinates (the human's joints, the driven motors) follow their cubic
Hermite path exactly. The passive ones (a floating base, idle motors, a design's slides)
obey M a = tau(q, v) - C(q, v) v with gravity, every strap (bushing or contact patch),
joint damping and Coulomb friction. Each step is implicit in all of them: variable-step
BDF2 (BDF1 on a first step) on the passive velocities v_{n+1}; at a constant step

    q_{n+1} = 4/3 q_n - 1/3 q_{n-1} + 2/3 h v_{n+1},   a_{n+1} = (3 v_{n+1} - 4 v_n + v_{n-1}) / 2h

(a floating joint's rotation by its increments in F, delta_{n+1} = delta_n / 3 + 2/3 h
w_{n+1}; the coefficients at any step ratio in ``misalign.plant.tree._inertia._bdf``),
and Newton's method (a chord Jacobian by finite differences, Broyden-updated, kept
across steps) solves the passive rows of the equations of motion at t_{n+1}. Those rows
come from d'Alembert (``misalign.plant.tree._inertia``): each body's inertial load joins
gravity and the straps before the statics' subtree sums and projections, so nothing of
the mass matrix is written twice. Being implicit in the straps' stiffness and damping,
the step is limited by the motion and the accuracy wanted, not by the light stages on
stiff straps that an explicit step must resolve. The first step of a run is a ladder of
steps from h / 2^LADDER up, each at most twice the last (BDF2's zero-stability).

Coulomb friction on 1-dof joints sticks (the joint held where it is, its load within
the friction) or slides against the load; a contact patch's elements stick or slip by
their own law (``misalign.plant.straps._patch``) as in the quasi-static balance: their
state steps once per sample, so a patch's law is the same at every level and its
discretisation never depends on the integrator's step (within a sample interval the
elements slip from the last sample's anchors).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from misalign.plant.straps._patch import patch_summary
from misalign.plant.tree._inertia import (  # noqa: F401 (inverse_dynamics re-exported)
    _add_inertial_loads,
    _bdf,
    _hermite,
    _passive_state,
    inverse_dynamics,
)
from misalign.plant.tree._kinematics import (
    FLOATING,
    _block_kinematics,
    _block_loads,
    _block_project,
    _workspace,
)
from misalign.plant.tree._math import fast
from misalign.plant.tree._statics import _passive_rows, _patch_wrenches

# The start's ladder: the first step is split into steps from h / 2^LADDER up.
LADDER = 5


@fast
def _step_residual(x, bdf, h, layout, history, q_row, v_row, a_row, quaternion, tree, frames,
                   bushings, inertia, rotational, gravity, joint_damping, friction_state,
                   moment_scale_m, work, acc, generalized, residual, wanted, skip_fixed,
                   patch_state, zero_velocity):  # fmt: skip
    """The passive rows of the equations of motion at t_{n+1} for the unknown velocities
    x: generalized applied minus inertial forces (moments over moment_scale_m), less a
    sliding joint's friction; a sticking joint's row holds its velocity at zero."""
    _passive_state(x, bdf, h, layout, history, q_row, v_row, a_row, quaternion,
                   friction_state)  # fmt: skip
    _block_kinematics(q_row, v_row, 0, 1, True, tree, frames, work, skip_fixed, False)
    _patch_wrenches(bushings, work, patch_state)
    _block_loads(0, 1, True, tree, frames, bushings, inertia, gravity, work)
    _add_inertial_loads(q_row, v_row, a_row, 0, 0, tree, inertia, rotational, work, acc)
    _block_project(v_row, 0, 1, True, tree, joint_damping, work, generalized, 0, wanted)
    # A sticking joint's velocity is held at zero.
    _passive_rows(x, zero_velocity, generalized, layout[0], layout[2], layout[3],
                  friction_state, moment_scale_m, residual)  # fmt: skip


@njit(cache=True)
def dynamic_rollout(time_s, steps_per_sample, order_max, first, stop, positions, velocities,
                    prescribed, tree, frames, bushings, inertia, rotational, gravity,
                    joint_damping, layout, moment_scale_m, tolerance, max_iterations,
                    fd_step, generalized_out, iterations, friction_state, patches,
                    patch_slots, anchors, regimes, wrench_out, samples_out, pressure_map,
                    checkpoint_every, checkpoint_friction, checkpoint_anchors,
                    checkpoint_regimes, wanted, tree_inner, strap_slot,
                    strap_out):  # fmt: skip
    """Step the plant from sample ``first`` to sample ``stop - 1``,
    ``steps_per_sample`` implicit steps per sample interval.

    ``positions`` (N, nq) and ``velocities`` (N, nv) hold the state at ``first`` and
    receive the others. ``prescribed`` = (position columns, velocity columns, (N, np)
    sample positions, (N, np) rates) of the prescribed coordinates, all 1-dof.
    ``layout`` = (kinds, position starts, velocity starts, Coulomb friction) of the
    passive degrees of freedom (misalign.levels._quasistatic.passive_layout).
    ``friction_state`` (2 stick, +-1 sliding) and the patches' ``anchors`` and
    ``regimes`` carry in and out. ``generalized_out`` (N, nv) receives the applied less
    inertial generalized forces at each sample (minus the motors' efforts on their
    rows), ``iterations`` the residual evaluations per sample; the patches' outputs as
    in ``misalign.plant.tree._statics.quasi_static_balance``; every
    ``checkpoint_every`` samples the friction and patch states go into the checkpoint
    arrays (so that a window can be stepped again from there).

    ``wanted``: the velocities whose rows are needed (the passive ones and the motors');
    ``inertia``'s masses may be zero on bodies outside their subtrees (their loads never
    reach those rows). ``tree_inner``: the tree with ``fixed`` true on every body the
    passive coordinates do not move, for a step's evaluations after its first (those
    bodies' poses and velocities are the step's prescribed ones, already computed).

    ``strap_out`` (N, 2) receives |force| (N) and |p_AoCo| (m) of bushing slot
    ``strap_slot`` (the hand strap) at each sample, for the error estimate.

    The first step from ``first`` is BDF1, the others BDF``order_max``. Returns the
    first sample whose step Newton's method did not converge, or -1.
    """
    # Long: the step's Newton iteration, its chord Jacobian kept across steps, the
    # friction joints' switching and the history shift share their arrays in one loop.
    nq, nv = positions.shape[1], velocities.shape[1]
    kinds, q_starts, v_starts, friction = layout
    passive = kinds.shape[0]
    nx = 0
    for p in range(passive):
        nx += 6 if kinds[p] == FLOATING else 1
    nb, nfr = tree[0].shape[0], frames[0].shape[0]
    work = _workspace(nb, nfr, np.int64(1), bushings[0].shape[0])
    acc = np.zeros((nb, 6))
    quaternion = np.empty(4)
    q_row = np.empty((1, nq))
    v_row = np.empty((1, nv))
    a_row = np.zeros((1, nv))
    generalized = np.empty((1, nv))
    q_n = positions[first].copy()
    q_m = positions[first].copy()
    v_n = velocities[first].copy()
    v_m = velocities[first].copy()
    v_mm = velocities[first].copy()
    delta_n = np.zeros((max(passive, 1), 3))
    history = (q_n, q_m, v_n, v_m, delta_n)
    x = np.zeros(nx)
    zero_velocity = np.zeros(nx)
    x_last = np.zeros(nx)
    x_start = np.zeros(nx)
    r = np.empty(nx)
    r_probe = np.empty(nx)
    r_last = np.empty(nx)
    dx = np.empty(nx)
    dr = np.empty(nx)
    u = np.empty(nx)
    jacobian = np.empty((nx, nx))
    inverse_jacobian = np.zeros((nx, nx))
    have_jacobian = False
    k = 0
    for p in range(passive):
        width = 6 if kinds[p] == FLOATING else 1
        for i in range(width):
            x[k + i] = v_n[v_starts[p] + i]
        k += width
    count, ne = patch_slots.shape[0], patches[0].shape[1]
    anchors_out = anchors.copy()
    status = np.zeros((max(count, 1), ne), dtype=np.int64)
    pressure = np.zeros((max(count, 1), ne))
    shear = np.zeros((max(count, 1), ne))
    patch_state = (patches, patch_slots, anchors, regimes, anchors_out, status, pressure, shear)
    friction_saved = friction_state.copy()
    held = np.zeros(max(passive, 1), dtype=np.bool_)
    p_columns, pv_columns, p_positions, p_rates = prescribed
    fixed_ready = np.bool_(False)
    steps_done = 0
    h_last = 1.0
    h_last2 = 1.0
    # The first sample: the given state, its passive accelerations zero.
    for j in range(nq):
        q_row[0, j] = q_n[j]
    for j in range(nv):
        v_row[0, j] = v_n[j]
    for s in range(first, stop):
        if s == first:
            if s + 1 < time_s.shape[0]:
                # The prescribed accelerations where the first segment starts.
                span = time_s[s + 1] - time_s[s]
                for c in range(p_columns.shape[0]):
                    qp, vp, ap = _hermite(0.0, span, p_positions[s, c], p_positions[s + 1, c],
                                          p_rates[s, c], p_rates[s + 1, c])  # fmt: skip
                    a_row[0, pv_columns[c]] = ap
            _step_residual(x, _bdf(0, 1.0), 1.0, layout, history, q_row,
                           v_row, a_row, quaternion, tree, frames, bushings, inertia,
                           rotational, gravity, joint_damping, friction_state,
                           moment_scale_m, work, acc, generalized, r, wanted, fixed_ready,
                           patch_state, zero_velocity)  # fmt: skip
            fixed_ready = np.bool_(True)
            _commit_patches(s, count, patches, patch_slots, bushings, anchors, anchors_out,
                            regimes, status, pressure, shear, wrench_out, samples_out,
                            pressure_map)  # fmt: skip
            for j in range(nv):
                generalized_out[s, j] = generalized[0, j]
            _record_strap(s, strap_slot, work, strap_out)
            _checkpoint(s, first, checkpoint_every, friction_state, anchors, regimes,
                        checkpoint_friction, checkpoint_anchors, checkpoint_regimes)  # fmt: skip
            continue
        span = time_s[s] - time_s[s - 1]
        h_sample = span / steps_per_sample
        # The first interval's first step is a ladder from h / 2^LADDER (each step at
        # most twice the last, as BDF2's zero-stability asks), so that the start from
        # rest, where the hand already moves, is resolved.
        ladder = LADDER if s == first + 1 else 0
        substeps = steps_per_sample + ladder
        elapsed = 0.0
        for sub in range(substeps):
            if sub < ladder + 1 and ladder > 0:
                h = h_sample / 2.0 ** (ladder - max(sub - 1, 0))
            else:
                h = h_sample
            elapsed += h
            tau = 1.0 if sub == substeps - 1 else elapsed / span
            ratio = h / h_last if steps_done > 0 else 1.0
            bdf = _bdf(np.int64(1) if steps_done == 0 else order_max, ratio)
            # The prescribed coordinates at t_{n+1} on their Hermite segment.
            for c in range(p_columns.shape[0]):
                qp, vp, ap = _hermite(tau, span, p_positions[s - 1, c], p_positions[s, c],
                                      p_rates[s - 1, c], p_rates[s, c])  # fmt: skip
                q_row[0, p_columns[c]] = qp
                v_row[0, pv_columns[c]] = vp
                a_row[0, pv_columns[c]] = ap
            # Start from the velocities extrapolated through the last three steps
            # (Lagrange, at their times).
            h1, h2 = h_last, h_last2
            L0 = (h + h1) * (h + h1 + h2) / (h1 * (h1 + h2))
            L1 = -h * (h + h1 + h2) / (h1 * h2)
            L2 = h * (h + h1) / ((h1 + h2) * h2)
            k = 0
            for p in range(passive):
                width = 6 if kinds[p] == FLOATING else 1
                for i in range(width):
                    vs = v_starts[p] + i
                    if steps_done > 1:
                        x[k + i] = L0 * v_n[vs] + L1 * v_m[vs] + L2 * v_mm[vs]
                    elif steps_done == 1:
                        x[k + i] = v_n[vs] + ratio * (v_n[vs] - v_m[vs])
                    else:
                        x[k + i] = v_n[vs]
                    if friction_state[p] == 2:
                        x[k + i] = 0.0
                k += width
            for j in range(nx):
                x_start[j] = x[j]
            for p in range(passive):
                friction_saved[p] = friction_state[p]
                held[p] = False
            converged_all = False
            for _switch_pass in range(4):
                converged = False
                previous_norm = np.inf
                halvings = 0
                for iteration in range(max_iterations):
                    # A step's first evaluation moves the prescribed bodies to t_{n+1};
                    # the others move only what the passive coordinates carry.
                    first_evaluation = iteration == 0 and _switch_pass == 0
                    step_tree = tree if first_evaluation else tree_inner
                    skip = fixed_ready if first_evaluation else np.bool_(True)
                    _step_residual(x, bdf, h, layout, history, q_row, v_row, a_row,
                                   quaternion, step_tree, frames, bushings, inertia,
                                   rotational, gravity, joint_damping, friction_state,
                                   moment_scale_m, work, acc, generalized, r, wanted, skip,
                                   patch_state, zero_velocity)  # fmt: skip
                    fixed_ready = np.bool_(True)
                    iterations[s] += 1
                    norm = 0.0
                    for j in range(nx):
                        norm = max(norm, abs(r[j]))
                    if norm < tolerance:
                        converged = True
                        break
                    if norm > previous_norm and halvings < 12:
                        for j in range(nx):
                            x[j] = 0.5 * (x[j] + x_last[j])
                        halvings += 1
                        have_jacobian = False
                        continue
                    if iteration > 0 and halvings == 0 and have_jacobian:
                        # Broyden's rank-one update of the inverse Jacobian from this
                        # iteration's step: the chord learns the step's own slope at no
                        # extra evaluation.
                        _broyden(inverse_jacobian, x, x_last, r, r_last, dx, dr, u)
                    halvings = 0
                    for j in range(nx):
                        x_last[j] = x[j]
                        r_last[j] = r[j]
                    if not have_jacobian or norm > 0.5 * previous_norm:
                        for j in range(nx):
                            x[j] += fd_step
                            _step_residual(x, bdf, h, layout, history, q_row, v_row,
                                           a_row, quaternion, tree_inner, frames, bushings,
                                           inertia, rotational, gravity, joint_damping,
                                           friction_state, moment_scale_m, work, acc,
                                           generalized, r_probe, wanted, np.bool_(True),
                                           patch_state, zero_velocity)  # fmt: skip
                            x[j] -= fd_step
                            for i in range(nx):
                                jacobian[i, j] = (r_probe[i] - r[i]) / fd_step
                        iterations[s] += nx
                        inverse_jacobian = np.linalg.pinv(jacobian, rcond=1e-12)
                        have_jacobian = True
                    previous_norm = norm
                    for i in range(nx):
                        correction = 0.0
                        for j in range(nx):
                            correction += inverse_jacobian[i, j] * r[j]
                        x[i] -= correction
                if not converged:
                    return s
                changed = False
                k = 0
                for p in range(passive):
                    if kinds[p] == FLOATING:
                        k += 6
                        continue
                    if friction[p] > 0.0 and not held[p]:
                        value = generalized[0, v_starts[p]]
                        if friction_state[p] == 2 and abs(value) > friction[p]:
                            friction_state[p] = 1 if value > 0 else -1
                            changed = True
                        elif friction_state[p] != 2 and x[k] * friction_state[p] < 0.0:
                            # Breaking away would reverse it within the step (the load
                            # hardly above the friction): it stays held for this step.
                            friction_state[p] = 2
                            held[p] = True
                            changed = True
                    k += 1
                if not changed:
                    converged_all = True
                    break
                have_jacobian = False
            if not converged_all:
                return s
            # Commit the step: the history shifts, the patches keep their new state.
            k = 0
            for p in range(passive):
                if kinds[p] == FLOATING:
                    for i in range(3):
                        delta_n[p, i] = (bdf[0] - 1.0) * delta_n[p, i] + bdf[2] * h * x[k + i]
                    k += 6
                else:
                    k += 1
            for j in range(nq):
                q_m[j] = q_n[j]
                q_n[j] = q_row[0, j]
            for j in range(nv):
                v_mm[j] = v_m[j]
                v_m[j] = v_n[j]
                v_n[j] = v_row[0, j]
            h_last2 = h_last
            h_last = h
            if sub == substeps - 1:
                # The patches step once per sample, as at the other levels: their law's
                # discretisation is the recording's, never the integrator's step.
                _commit_patches(s, count, patches, patch_slots, bushings, anchors,
                                anchors_out, regimes, status, pressure, shear, wrench_out,
                                samples_out, pressure_map)  # fmt: skip
            steps_done += 1
        for j in range(nq):
            positions[s, j] = q_n[j]
        for j in range(nv):
            velocities[s, j] = v_n[j]
            generalized_out[s, j] = generalized[0, j]
        _record_strap(s, strap_slot, work, strap_out)
        _checkpoint(s, first, checkpoint_every, friction_state, anchors, regimes,
                    checkpoint_friction, checkpoint_anchors, checkpoint_regimes)  # fmt: skip
    return -1


@fast
def _record_strap(s, slot, work, strap_out):
    """|force| and |displacement| of a bushing slot from the last evaluation."""
    strap = work[6]
    f = np.sqrt(strap[slot, 0, 3] ** 2 + strap[slot, 0, 4] ** 2 + strap[slot, 0, 5] ** 2)
    p = np.sqrt(strap[slot, 0, 0] ** 2 + strap[slot, 0, 1] ** 2 + strap[slot, 0, 2] ** 2)
    strap_out[s, 0] = f
    strap_out[s, 1] = p


@fast
def _broyden(inverse, x, x_last, r, r_last, dx, dr, u):
    """Good Broyden: H += (dx - H dr) (dx^T H) / (dx^T H dr) for the inverse H."""
    n = x.shape[0]
    for i in range(n):
        dx[i] = x[i] - x_last[i]
        dr[i] = r[i] - r_last[i]
    denominator = 0.0
    for i in range(n):
        u[i] = 0.0
        for j in range(n):
            u[i] += inverse[i, j] * dr[j]
        denominator += dx[i] * u[i]
    if abs(denominator) < 1e-300:
        return
    for j in range(n):
        row = 0.0
        for i in range(n):
            row += dx[i] * inverse[i, j]
        for i in range(n):
            inverse[i, j] += (dx[i] - u[i]) * row / denominator


@fast
def _commit_patches(s, count, patches, patch_slots, bushings, anchors, anchors_out, regimes,
                    status, pressure, shear, wrench_out, samples_out, pressure_map):  # fmt: skip
    given = bushings[4]
    for k in range(count):
        for j in range(6):
            wrench_out[s, k, j] = given[0, patch_slots[k], j]
        for e in range(patches[4][k]):
            for j in range(3):
                anchors[k, e, j] = anchors_out[k, e, j]
            regimes[k, e] = status[k, e]
            pressure_map[k, e] = max(pressure_map[k, e], pressure[k, e])
        patch_summary(k, patches, anchors, status, pressure, shear, samples_out[s], k)


@fast
def _checkpoint(s, first, every, friction_state, anchors, regimes, checkpoint_friction,
                checkpoint_anchors, checkpoint_regimes):  # fmt: skip
    if every <= 0 or (s - first) % every != 0:
        return
    c = (s - first) // every
    if c >= checkpoint_friction.shape[0]:
        return
    for p in range(friction_state.shape[0]):
        checkpoint_friction[c, p] = friction_state[p]
    for k in range(anchors.shape[0]):
        for e in range(anchors.shape[1]):
            for j in range(3):
                checkpoint_anchors[c, k, e, j] = anchors[k, e, j]
            checkpoint_regimes[c, k, e] = regimes[k, e]
