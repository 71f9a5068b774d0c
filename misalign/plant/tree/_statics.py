"""Compiled quasi-static balance over the passive degrees of freedom (numba): Newton's
method sample after sample on the generalized forces of ``misalign.plant.tree._kinematics``,
with Coulomb friction (stick/slide) on 1-dof joints.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from misalign.plant.straps._patch import patch_law, patch_summary
from misalign.plant.tree._kinematics import (
    FLOATING,
    REVOLUTE,
    _block_generalized,
    _block_kinematics,
    _pose,
    _workspace,
)
from misalign.plant.tree._math import (
    _position,
    _rotate_back,
    _sub,
    fast,
    rotation_vector_to_quaternion,
)

# Passes over a sample while joints switch between sticking and sliding.
SWITCH_PASSES = 4
# The fallback's Jacobian shifts, N per unit of the unknowns (m, rad; moments count
# over MOMENT_SCALE_M): from a hundredth of a strap's stiffness to twice it.
JACOBIAN_SHIFTS = np.array([30.0, 300.0, 3000.0, 10000.0])

# --------------------------------------------------------------------------------------
# Quasi-static balance over the passive degrees of freedom.


@fast
def _passive_to_positions(x, passive_kind, passive_q, q, quaternion):
    """Write the solver's unknowns into a position row: 1-dof joints directly, a floating
    joint as a rotation vector (3) and a translation (3) from x."""
    k = 0
    for p in range(passive_kind.shape[0]):
        if passive_kind[p] == FLOATING:
            rotation_vector_to_quaternion(x[k : k + 3], quaternion)
            start = passive_q[p]
            for i in range(4):
                q[start + i] = quaternion[i]
            for i in range(3):
                q[start + 4 + i] = x[k + 3 + i]
            k += 6
        else:
            q[passive_q[p]] = x[k]
            k += 1


@fast
def _unknown_index(p, passive_kind):
    k = 0
    for i in range(p):
        k += 6 if passive_kind[i] == FLOATING else 1
    return k


@fast
def _patch_wrenches(bushings, work, patch_state):
    """Each contact patch's wrench at the workspace's one state, from the anchors of the
    last sample under this pass's regimes, into the bushings' given row 0."""
    patches, patch_slots, anchors, regimes, anchors_out, status, pressure, shear = patch_state
    bushing_A, bushing_C, given = bushings[0], bushings[1], bushings[4]
    XF = work[2]
    for k in range(patch_slots.shape[0]):
        slot = patch_slots[k]
        X_WA = _pose(XF, bushing_A[slot], 0)
        X_WC = _pose(XF, bushing_C[slot], 0)
        X_AC = _relative(X_WA, X_WC)
        F, M = patch_law(X_AC, k, patches, anchors, regimes, anchors_out, status, pressure, shear)
        for j in range(3):
            given[0, slot, j] = F[j]
            given[0, slot, 3 + j] = M[j]


@fast
def _relative(X_WA, X_WC):
    """X_AC = X_WA^-1 X_WC as a 12-tuple (R row by row, then p)."""
    R = (X_WA[0] * X_WC[0] + X_WA[3] * X_WC[3] + X_WA[6] * X_WC[6],
         X_WA[0] * X_WC[1] + X_WA[3] * X_WC[4] + X_WA[6] * X_WC[7],
         X_WA[0] * X_WC[2] + X_WA[3] * X_WC[5] + X_WA[6] * X_WC[8],
         X_WA[1] * X_WC[0] + X_WA[4] * X_WC[3] + X_WA[7] * X_WC[6],
         X_WA[1] * X_WC[1] + X_WA[4] * X_WC[4] + X_WA[7] * X_WC[7],
         X_WA[1] * X_WC[2] + X_WA[4] * X_WC[5] + X_WA[7] * X_WC[8],
         X_WA[2] * X_WC[0] + X_WA[5] * X_WC[3] + X_WA[8] * X_WC[6],
         X_WA[2] * X_WC[1] + X_WA[5] * X_WC[4] + X_WA[8] * X_WC[7],
         X_WA[2] * X_WC[2] + X_WA[5] * X_WC[5] + X_WA[8] * X_WC[8])  # fmt: skip
    p = _rotate_back(X_WA, _sub(_position(X_WC), _position(X_WA)))
    return (R[0], R[1], R[2], R[3], R[4], R[5], R[6], R[7], R[8], p[0], p[1], p[2])


@fast
def _balance_residual(
    x,
    q_row,
    v_row,
    tree,
    frames,
    bushings,
    inertia,
    gravity,
    joint_damping,
    passive_kind,
    passive_q,
    passive_v,
    friction,
    friction_state,
    x_hold,
    moment_scale_m,
    work,
    generalized,
    quaternion,
    residual,
    wanted,
    skip_fixed,
    patch_state,
):
    """Generalized forces on the passive velocities at x (moments over moment_scale_m so
    that they weigh like forces); a sticking joint with Coulomb friction is held at
    x_hold, a sliding one balances its friction. ``q_row``/``v_row``/``generalized``
    are (1, n) arrays: the block kernels with one slot. ``skip_fixed``: the workspace
    already holds the bodies welded to the world (every call after the first)."""
    _passive_to_positions(x, passive_kind, passive_q, q_row[0], quaternion)
    _block_kinematics(q_row, v_row, 0, 1, False, tree, frames, work, skip_fixed, False)
    _patch_wrenches(bushings, work, patch_state)
    _block_generalized(
        v_row,
        0,
        1,
        False,
        tree,
        frames,
        bushings,
        inertia,
        gravity,
        joint_damping,
        work,
        generalized,
        0,
        wanted,
    )
    _passive_rows(x, x_hold, generalized, passive_kind, passive_v, friction, friction_state,
                  moment_scale_m, residual)  # fmt: skip


# A sticking joint's residual per unit of its unknown off where it is held (N per m or
# rad, or per m/s or rad/s): weighs like a force.
STICK_WEIGHT = 1e4


@fast
def _passive_rows(x, x_hold, generalized, kinds, v_starts, friction, friction_state,
                  moment_scale_m, residual):  # fmt: skip
    """The residual over the passive unknowns from the generalized forces: moments over
    moment_scale_m so that they weigh like forces; a sticking joint (state 2) held at
    x_hold, a sliding one (state +-1) balancing its friction. The quasi-static balance
    and the dynamic stepper share it."""
    k = 0
    for p in range(kinds.shape[0]):
        start = v_starts[p]
        if kinds[p] == FLOATING:
            for i in range(3):
                residual[k + i] = generalized[0, start + i] / moment_scale_m
                residual[k + 3 + i] = generalized[0, start + 3 + i]
            k += 6
            continue
        scale = 1.0 / moment_scale_m if kinds[p] == REVOLUTE else 1.0
        state = friction_state[p]
        if state == 2:
            residual[k] = (x[k] - x_hold[k]) * STICK_WEIGHT
        else:
            residual[k] = (generalized[0, start] - state * friction[p]) * scale
        k += 1


@njit(cache=True)
def quasi_static_balance(
    q,
    tree,
    frames,
    bushings,
    inertia,
    gravity,
    passive_kind,
    passive_q,
    passive_v,
    friction,
    x0,
    moment_scale_m,
    tolerance,
    max_iterations,
    step,
    solution,
    generalized_out,
    iterations,
    patches,
    patch_slots,
    anchors,
    regimes,
    wrench_out,
    samples_out,
    pressure_map,
):
    """Newton's method on the passive degrees of freedom, sample after sample.

    ``q`` (N, nq) holds every prescribed coordinate; the passive ones are written in.
    Each sample starts from the linear extrapolation of the last two solutions, keeping
    the finite-difference Jacobian until an iteration fails to shrink the residual
    fourfold (a chord method). Joints with Coulomb friction (``friction`` > 0, N or N m)
    stick while the load on them stays within it and slide against it otherwise; the
    state carries over from sample to sample. ``solution`` (N, nx) receives the
    unknowns, ``generalized_out`` (N, nv) the generalized forces at the solution.

    Straps with a contact patch (``patch_slots``: their bushing slots; ``bushings[4]``
    a (1, bushings, 6) row for their wrenches) carry their elements' anchors and
    regimes (``anchors``, ``regimes``, updated in place) the same way, each sample
    from the last one's (misalign.plant.straps._patch's law, continuous in the pose).
    ``wrench_out`` (N, patches, 6), ``samples_out`` (N, patches, NS) and
    ``pressure_map`` receive what ``misalign.plant.straps._patch.patch_sequence`` gives.
    Returns the index of the first sample that did not converge, or -1.
    """
    # Long: the Newton iteration, its chord Jacobian and the joints' stick-slip state
    # carried from sample to sample, in one compiled loop that shares them.
    n, nv = q.shape[0], generalized_out.shape[1]
    nx = x0.shape[0]
    nb, nf = tree[0].shape[0], frames[0].shape[0]
    work = _workspace(nb, nf, np.int64(1), bushings[0].shape[0])
    quaternion = np.empty(4)
    v = np.zeros((1, nv))
    zero_damping = np.zeros(nv)
    generalized = np.empty((1, nv))
    # Every velocity: the motors' statics come out of the same pass as the balance.
    wanted = np.ones(nv, dtype=np.bool_)
    x = x0.copy()
    x_hold = x0.copy()
    x_last = x0.copy()
    r = np.empty(nx)
    r_probe = np.empty(nx)
    jacobian = np.empty((nx, nx))
    inverse_jacobian = np.zeros((nx, nx))
    have_jacobian = False
    passive_count = passive_kind.shape[0]
    friction_state = np.zeros(passive_count, dtype=np.int64)
    for p in range(passive_count):
        if friction[p] > 0.0:
            friction_state[p] = 2
    # The bodies welded to the world are computed by the first residual only. A run-time
    # flag rather than a separate pass: one compiled version of the block kinematics.
    fixed_ready = np.bool_(False)
    count, ne = patch_slots.shape[0], patches[0].shape[1]
    anchors_out = anchors.copy()
    status = np.zeros((max(count, 1), ne), dtype=np.int64)
    pressure = np.zeros((max(count, 1), ne))
    shear = np.zeros((max(count, 1), ne))
    patch_state = (patches, patch_slots, anchors, regimes, anchors_out, status, pressure, shear)
    shift = np.zeros(1)
    friction_saved = friction_state.copy()
    x_start = x0.copy()
    for s in range(n):
        row = q[s : s + 1]
        for j in range(nx):
            x_hold[j] = x[j]
        if s > 1:
            for j in range(nx):
                x[j] = 2.0 * solution[s - 1, j] - solution[s - 2, j]
        for j in range(nx):
            x_start[j] = x[j]
        for p in range(passive_count):
            friction_saved[p] = friction_state[p]
        # A sample Newton's method cannot balance from its start is solved again with
        # its Jacobian shifted by -c I (c growing level by level): the residual is the
        # same, so is its root, but a mode held only by sliding friction (a contact
        # patch slipping where a free joint should carry it back: no slope, no Newton
        # step) now gets one, towards the balance.
        level = 0
        shift[0] = 0.0
        while True:
            # Friction joints may switch between sticking and sliding: a few passes.
            ok = False
            for _switch_pass in range(SWITCH_PASSES):
                for p in range(passive_count):
                    if friction_state[p] == 2:
                        k = _unknown_index(p, passive_kind)
                        x[k] = x_hold[k]
                converged = False
                previous_norm = np.inf
                halvings = 0
                for iteration in range(max_iterations):
                    _balance_residual(
                        x,
                        row,
                        v,
                        tree,
                        frames,
                        bushings,
                        inertia,
                        gravity,
                        zero_damping,
                        passive_kind,
                        passive_q,
                        passive_v,
                        friction,
                        friction_state,
                        x_hold,
                        moment_scale_m,
                        work,
                        generalized,
                        quaternion,
                        r,
                        wanted,
                        fixed_ready,
                        patch_state,
                    )
                    fixed_ready = np.bool_(True)
                    norm = 0.0
                    for j in range(nx):
                        norm = max(norm, abs(r[j]))
                    if norm < tolerance:
                        converged = True
                        iterations[s] += iteration
                        break
                    if norm > previous_norm and halvings < 12:
                        # The step overshot (a soft mode, a strongly nonlinear strap): back
                        # up half way towards the last point and rebuild the Jacobian there.
                        for j in range(nx):
                            x[j] = 0.5 * (x[j] + x_last[j])
                        halvings += 1
                        have_jacobian = False
                        continue
                    halvings = 0
                    for j in range(nx):
                        x_last[j] = x[j]
                    if not have_jacobian or norm > 0.25 * previous_norm:
                        for j in range(nx):
                            x[j] += step
                            _balance_residual(
                                x,
                                row,
                                v,
                                tree,
                                frames,
                                bushings,
                                inertia,
                                gravity,
                                zero_damping,
                                passive_kind,
                                passive_q,
                                passive_v,
                                friction,
                                friction_state,
                                x_hold,
                                moment_scale_m,
                                work,
                                generalized,
                                quaternion,
                                r_probe,
                                wanted,
                                fixed_ready,
                                patch_state,
                            )
                            x[j] -= step
                            for i in range(nx):
                                jacobian[i, j] = (r_probe[i] - r[i]) / step
                            # The fallback's shift (see above): a step even along a
                            # mode whose only hold, sliding friction, has no slope.
                            jacobian[j, j] -= shift[0]
                        # A pseudo-inverse: a mode that nothing stiffens (or nearly nothing)
                        # gets no step instead of an infinite one.
                        # Rebound, not copied in: a slice assignment compiles numba's
                        # shape-mismatch message, seconds at a first run.
                        inverse_jacobian = np.linalg.pinv(jacobian, rcond=1e-12)
                        have_jacobian = True
                        iterations[s] += 1
                    previous_norm = norm
                    for i in range(nx):
                        correction = 0.0
                        for j in range(nx):
                            correction += inverse_jacobian[i, j] * r[j]
                        x[i] -= correction
                if not converged:
                    break
                # ``generalized`` now holds the forces at the solution (the last evaluation).
                changed = False
                for p in range(passive_count):
                    if friction[p] <= 0.0:
                        continue
                    value = generalized[0, passive_v[p]]
                    k = _unknown_index(p, passive_kind)
                    if friction_state[p] == 2 and abs(value) > friction[p]:
                        friction_state[p] = 1 if value > 0 else -1
                        changed = True
                    elif friction_state[p] != 2 and (x[k] - x_hold[k]) * friction_state[p] < 0.0:
                        friction_state[p] = 2
                        changed = True
                if not changed:
                    ok = True
                    break
                have_jacobian = False
            if ok:
                break
            if level == JACOBIAN_SHIFTS.shape[0]:
                return s
            for j in range(nx):
                x[j] = x_start[j]
            for p in range(passive_count):
                friction_state[p] = friction_saved[p]
            shift[0] = JACOBIAN_SHIFTS[level]
            level += 1
            have_jacobian = False
        if shift[0] > 0.0:
            # The next sample starts with plain Newton again.
            shift[0] = 0.0
            have_jacobian = False
        for j in range(nx):
            solution[s, j] = x[j]
        for j in range(nv):
            generalized_out[s, j] = generalized[0, j]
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
    return -1
