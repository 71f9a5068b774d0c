"""The equations of motion on the compiled tree (numba): each body's inertial load
(d'Alembert) through the statics' subtree projection, the BDF formulas of the passive
coordinates, the prescribed path's cubic Hermite segments, and ``inverse_dynamics``,
what the tests hold against Drake's. ``misalign.plant.tree._dynamics`` steps with them.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from misalign.plant.tree._kinematics import (
    BLOCK,
    FLOATING,
    PRISMATIC,
    REVOLUTE,
    _block_kinematics,
    _block_loads,
    _block_project,
    _workspace,
)
from misalign.plant.tree._math import (
    _add,
    _cross,
    _load,
    _mul,
    _pose,
    _position,
    _rotate,
    _scale,
    _sub,
    _vec,
    fast,
)

# Below this rotation (rad) the exponential map's first-order form is exact in doubles.
SMALL_ANGLE = 1e-12


# Compiled with a Python entry too (the tests call it), inlined where the stepper calls it.
@njit(cache=True, inline="always")
def _hermite(tau, span, q0, q1, v0, v1):
    """(position, rate, second derivative) of the cubic Hermite segment at tau in [0, 1]
    of a span of ``span`` seconds: Drake's PiecewisePolynomial.CubicHermite."""
    t2 = tau * tau
    t3 = t2 * tau
    q = (
        (2 * t3 - 3 * t2 + 1) * q0
        + (t3 - 2 * t2 + tau) * span * v0
        + (3 * t2 - 2 * t3) * q1
        + (t3 - t2) * span * v1
    )
    qd = (
        ((6 * t2 - 6 * tau) * q0 + (6 * tau - 6 * t2) * q1) / span
        + (3 * t2 - 4 * tau + 1) * v0
        + (3 * t2 - 2 * tau) * v1
    )
    qdd = ((12 * tau - 6) * (q0 - q1) / span + (6 * tau - 4) * v0 + (6 * tau - 2) * v1) / span
    return q, qd, qdd


@fast
def _quaternion_step(delta, q, out):
    """out = quaternion of exp([delta]x) R(q), both [w x y z] (delta in the parent's F)."""
    theta = np.sqrt(delta[0] * delta[0] + delta[1] * delta[1] + delta[2] * delta[2])
    if theta < SMALL_ANGLE:
        w, x, y, z = 1.0, 0.5 * delta[0], 0.5 * delta[1], 0.5 * delta[2]
    else:
        s = np.sin(0.5 * theta) / theta
        w, x, y, z = np.cos(0.5 * theta), s * delta[0], s * delta[1], s * delta[2]
    a0, a1, a2, a3 = q[0], q[1], q[2], q[3]
    out[0] = w * a0 - x * a1 - y * a2 - z * a3
    out[1] = w * a1 + x * a0 + y * a3 - z * a2
    out[2] = w * a2 - x * a3 + y * a0 + z * a1
    out[3] = w * a3 + x * a2 - y * a1 + z * a0
    norm = np.sqrt(out[0] ** 2 + out[1] ** 2 + out[2] ** 2 + out[3] ** 2)
    for i in range(4):
        out[i] /= norm


@fast
def _add_inertial_loads(q, v, vdot, i, s, tree, inertia, rotational, work, acc):
    """Each body's spatial acceleration at state row i (q, v, vdot) held in workspace slot s
    (poses and velocities from ``_block_kinematics``) into ``acc`` (bodies, 6: alpha, a
    of Bo, in W), and its d'Alembert load, -m a_c at the centre of mass and
    -(I alpha + w x I w), added to the slot's loads about the world origin."""
    # Long: the forward acceleration pass and the inertial loads share each body's
    # joint frame; split, numba would compile one more function at a first run.
    (parent, joint_type, joint_q, joint_v, axis, R_PF, p_PF, R_MB, p_MB, fixed, plain) = tree
    mass, com = inertia
    XB, VB, FB, MB = work[0], work[1], work[4], work[5]
    zero = (0.0, 0.0, 0.0)
    for b in range(parent.shape[0]):
        kind = joint_type[b]
        P = parent[b]
        X_WB = _pose(XB, b, s)
        p_B = _position(X_WB)
        if P >= 0:
            X_WP = _pose(XB, P, s)
            X_WF = _mul(X_WP, _load(R_PF, p_PF, b))
            w_P = _vec(VB, P, s, 0)
            alpha_P = (acc[P, 0], acc[P, 1], acc[P, 2])
            a_P = (acc[P, 3], acc[P, 4], acc[P, 5])
            r = _sub(p_B, _position(X_WP))
        else:
            X_WF = _load(R_PF, p_PF, b)
            w_P, alpha_P, a_P, r = zero, zero, zero, zero
        jv = joint_v[b]
        w_j, alpha_j, v_rel, a_rel = zero, zero, zero, zero
        if kind == REVOLUTE:
            u = _rotate(X_WF, (axis[b, 0], axis[b, 1], axis[b, 2]))
            w_j = _scale(u, v[i, jv])
            alpha_j = _scale(u, vdot[i, jv])
            r_FB = _sub(p_B, _position(X_WF))
            v_rel = _cross(w_j, r_FB)
            a_rel = _add(_cross(alpha_j, r_FB), _cross(w_j, v_rel))
        elif kind == PRISMATIC:
            u = _rotate(X_WF, (axis[b, 0], axis[b, 1], axis[b, 2]))
            v_rel = _scale(u, v[i, jv])
            a_rel = _scale(u, vdot[i, jv])
        elif kind == FLOATING:
            jq = joint_q[b]
            w_j = _rotate(X_WF, (v[i, jv], v[i, jv + 1], v[i, jv + 2]))
            alpha_j = _rotate(X_WF, (vdot[i, jv], vdot[i, jv + 1], vdot[i, jv + 2]))
            p_M = _add(_position(X_WF), _rotate(X_WF, (q[i, jq + 4], q[i, jq + 5],
                                                        q[i, jq + 6])))  # fmt: skip
            r_MB = _sub(p_B, p_M)
            wxs = _cross(w_j, r_MB)
            v_rel = _add(_rotate(X_WF, (v[i, jv + 3], v[i, jv + 4], v[i, jv + 5])),
                         wxs)  # fmt: skip
            a_rel = _add(_add(_rotate(X_WF, (vdot[i, jv + 3], vdot[i, jv + 4], vdot[i, jv + 5])),
                              _cross(alpha_j, r_MB)), _cross(w_j, wxs))  # fmt: skip
        alpha = _add(_add(alpha_P, alpha_j), _cross(w_P, w_j))
        a = _add(_add(_add(a_P, _cross(alpha_P, r)), _cross(w_P, _cross(w_P, r))),
                 _add(_scale(_cross(w_P, v_rel), 2.0), a_rel))  # fmt: skip
        acc[b, 0], acc[b, 1], acc[b, 2] = alpha[0], alpha[1], alpha[2]
        acc[b, 3], acc[b, 4], acc[b, 5] = a[0], a[1], a[2]
        m = mass[b]
        if m == 0.0:
            continue
        w = _vec(VB, b, s, 0)
        c = _rotate(X_WB, (com[b, 0], com[b, 1], com[b, 2]))
        a_c = _add(_add(a, _cross(alpha, c)), _cross(w, _cross(w, c)))
        # I_W x = R I_B R^T x, one product at a time.
        Ia = _inertia_times(X_WB, rotational, b, alpha)
        Iw = _inertia_times(X_WB, rotational, b, w)
        moment = _add(Ia, _cross(w, Iw))
        f = _scale(a_c, m)
        m_O = _add(_cross(_add(p_B, c), f), moment)
        for j in range(3):
            FB[b, s, j] -= f[j]
            MB[b, s, j] -= m_O[j]


@fast
def _inertia_times(X_WB, rotational, b, x):
    """R_WB I_B R_WB^T x."""
    y = (X_WB[0] * x[0] + X_WB[3] * x[1] + X_WB[6] * x[2],
         X_WB[1] * x[0] + X_WB[4] * x[1] + X_WB[7] * x[2],
         X_WB[2] * x[0] + X_WB[5] * x[1] + X_WB[8] * x[2])  # fmt: skip
    z = (rotational[b, 0, 0] * y[0] + rotational[b, 0, 1] * y[1] + rotational[b, 0, 2] * y[2],
         rotational[b, 1, 0] * y[0] + rotational[b, 1, 1] * y[1] + rotational[b, 1, 2] * y[2],
         rotational[b, 2, 0] * y[0] + rotational[b, 2, 1] * y[1] + rotational[b, 2, 2] * y[2])  # fmt: skip
    return _rotate(X_WB, z)


@njit(cache=True, inline="always")
def _bdf(order, ratio):
    """(position: of q_n, of q_{n-1}, of h v_{n+1}; acceleration h a_{n+1}: of v_{n+1},
    v_n, v_{n-1}) of variable-step BDF ``order`` (2, 1, or 0: the state at t_n held,
    at rest), ``ratio`` = this step over the last."""
    if order == 0:
        return 1.0, 0.0, 0.0, 0.0, 0.0, 0.0
    if order == 1:
        return 1.0, 0.0, 1.0, 1.0, -1.0, 0.0
    w = ratio
    return ((1.0 + w) ** 2 / (1.0 + 2.0 * w), -w * w / (1.0 + 2.0 * w),
            (1.0 + w) / (1.0 + 2.0 * w), (1.0 + 2.0 * w) / (1.0 + w), -(1.0 + w),
            w * w / (1.0 + w))  # fmt: skip


@fast
def _passive_state(x, bdf, h, layout, history, q_row, v_row, a_row, quaternion,
                   friction_state):  # fmt: skip
    """The passive coordinates, velocities and accelerations at t_{n+1} from the unknown
    velocities x by the BDF coefficients ``bdf`` (``_bdf``) into the state rows."""
    kinds, q_starts, v_starts = layout[0], layout[1], layout[2]
    q_n, q_m, v_n, v_m, delta_n = history
    cq0, cq1, cv, ca0, ca1, ca2 = bdf
    k = 0
    for p in range(kinds.shape[0]):
        qs, vs = q_starts[p], v_starts[p]
        if kinds[p] == FLOATING:
            delta = np.empty(3)
            for i in range(3):
                delta[i] = (cq0 - 1.0) * delta_n[p, i] + cv * h * x[k + i]
            _quaternion_step(delta, q_n[qs : qs + 4], quaternion)
            for i in range(4):
                q_row[0, qs + i] = quaternion[i]
            for i in range(3):
                q_row[0, qs + 4 + i] = (
                    cq0 * q_n[qs + 4 + i] + cq1 * q_m[qs + 4 + i] + (cv * h * x[k + 3 + i])
                )
            for i in range(6):
                v_row[0, vs + i] = x[k + i]
                a_row[0, vs + i] = (ca0 * x[k + i] + ca1 * v_n[vs + i] + ca2 * v_m[vs + i]) / h
            k += 6
        elif friction_state[p] == 2:
            # Sticking: the joint stays where it is (BDF2's history would creep it on by
            # a third of its last step, then a ninth...).
            q_row[0, qs] = q_n[qs]
            v_row[0, vs] = 0.0
            a_row[0, vs] = (ca1 * v_n[vs] + ca2 * v_m[vs]) / h
            k += 1
        else:
            q_row[0, qs] = cq0 * q_n[qs] + cq1 * q_m[qs] + cv * h * x[k]
            v_row[0, vs] = x[k]
            a_row[0, vs] = (ca0 * x[k] + ca1 * v_n[vs] + ca2 * v_m[vs]) / h
            k += 1


@njit(cache=True)
def inverse_dynamics(q, v, a, tree, frames, bushings, inertia, rotational, gravity,
                     joint_damping, out):  # fmt: skip
    """out[i] = the generalized applied forces (gravity, bushings, joint damping) less
    the inertial ones, M(q) a + C(q, v) v, at each state: minus Drake's
    CalcInverseDynamics with the force elements' contribution as its applied forces,
    for every velocity, BLOCK states at a time (a contact patch's wrench at state i in
    ``bushings[4][i]``): what the tests hold against Drake, and the dynamic level when
    nothing is passive (every state prescribed, nothing to step)."""
    nv = v.shape[1]
    work = _workspace(tree[0].shape[0], frames[0].shape[0], np.int64(BLOCK), bushings[0].shape[0])
    acc = np.zeros((tree[0].shape[0], 6))
    wanted = np.ones(nv, dtype=np.bool_)
    for start in range(0, q.shape[0], BLOCK):
        count = min(BLOCK, q.shape[0] - start)
        _block_kinematics(q, v, start, count, True, tree, frames, work, start > 0, False)
        _block_loads(start, count, True, tree, frames, bushings, inertia, gravity, work)
        for s in range(count):
            _add_inertial_loads(q, v, a, start + s, s, tree, inertia, rotational, work, acc)
        _block_project(v, start, count, True, tree, joint_damping, work, out, start, wanted)
