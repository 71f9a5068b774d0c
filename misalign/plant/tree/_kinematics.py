"""Compiled kinematics of a kinematic tree read from a MultibodyPlant (numba): block
kinematics (poses and spatial velocities of bodies and frames), bushings, generalized
forces, and the one-pass evaluation of a set of states (``evaluate_states``) and of
frame poses (``frame_poses``).

Conventions (Drake's): a body's inboard joint connects frame F on the parent body P to
frame M on the child body B, X_WB = X_WP X_PF X_FM(q) X_MB. Joint types: WELD (X_FM
fixed, folded into X_PF), REVOLUTE (rotation about the unit axis in F), PRISMATIC
(translation along it), FLOATING (Drake's quaternion floating joint: q = [qw qx qy qz
x y z], v = [w_FM_F, v_FM_F], F the world frame). Spatial forces are accumulated about
the world origin, so a subtree's load is a plain sum; a joint's generalized force is
then the axis component of its subtree's moment about the joint (revolute), of its
force (prismatic), or the moment about Bo and the force (floating), as
``MultibodyPlant.CalcGeneralizedForces`` defines them.

A strap's wrench (a bushing's law, or a contact patch's given wrench) is
``misalign.plant.tree._bushings``'.

numba's cache (``cache=True``) is keyed on each function's own source file: a change
here (or to a constant here) is not seen by the compiled callers in
``misalign.plant.tree._statics``. After editing this module, delete the
``misalign/plant/tree/__pycache__/*.nb*`` files (or touch the callers' modules).

numba types a bare constant argument as a literal and compiles a separate version of
the callee for each literal value, a few seconds each at a first run. Calls that need
no such version pass ``np.int64(...)`` and ``np.bool_(...)`` instead, so they share
one; the balance's one-slot calls in ``misalign.plant.tree._statics`` keep their
literals on purpose: with the velocity branches pruned and the slot loop folded, the
balance runs about 1.5x faster.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import njit

from misalign.plant.tree._bushings import _bushing, _given_wrench
from misalign.plant.tree._math import (
    _add,
    _axis_angle,
    _cross,
    _dot,
    _load,
    _mul,
    _pose,
    _position,
    _quaternion_pose,
    _rotate,
    _rotate_back,
    _scale,
    _sub,
    _vec,
    fast,
)

WELD, REVOLUTE, PRISMATIC, FLOATING = 0, 1, 2, 3
# At most this many threads share a pass over the states.
CHUNKS = 8
# Fewer samples than this per thread: one thread (a thread's start-up would dominate).
THREAD_SAMPLES = 20_000

BLOCK = 64


@fast
def _put_pose(X, b, s, P):
    for j in range(12):
        X[b, s, j] = P[j]


@fast
def _put_vec(V, b, s, o, u):
    V[b, s, o], V[b, s, o + 1], V[b, s, o + 2] = u[0], u[1], u[2]


@fast
def _workspace(bodies, frames, slots, bushings):
    """Poses (12: R row by row, p) and spatial velocities (6: w, v of the origin), in W,
    of every body and frame for ``slots`` samples processed together; per-body subtree
    force and moment; each bushing's displacement, force and torque about Co (9)."""
    return (np.zeros((bodies, slots, 12)), np.zeros((bodies, slots, 6)),
            np.zeros((frames, slots, 12)), np.zeros((frames, slots, 6)),
            np.zeros((bodies, slots, 3)), np.zeros((bodies, slots, 3)),
            np.zeros((max(bushings, 1), slots, 9)))  # fmt: skip


# The kernels' long argument lists stay filled to the width (fmt: skip), not one a line.
@fast
def _block_kinematics(q, v, start, count, with_velocity, tree, frames, work, skip_fixed,
                      all_frames):  # fmt: skip
    """Kinematics of ``count`` consecutive states from ``start`` into the workspace.

    Bodies are the outer loop and samples the inner one: a body's pose depends on its
    parent's, so one sample's tree is a chain of dependent products, while different
    samples are independent and the processor overlaps them. Only the frames the loads
    need (the first ``frames[3][0]``) unless ``all_frames``; bodies welded to the world
    are skipped when ``skip_fixed`` (the workspace already holds them)."""
    # Long: one fused pass (bodies outer, samples inner) over the workspace; each
    # helper split out is one more function numba compiles at a first run.
    (parent, joint_type, joint_q, joint_v, axis, R_PF, p_PF, R_MB, p_MB, fixed, plain) = tree
    frame_body, R_BF, p_BF, hot = frames
    XB, VB, XF, VF = work[0], work[1], work[2], work[3]
    zero = (0.0, 0.0, 0.0)
    for b in range(parent.shape[0]):
        if skip_fixed and fixed[b]:
            continue
        P = parent[b]
        kind = joint_type[b]
        u = (axis[b, 0], axis[b, 1], axis[b, 2])
        jq, jv = joint_q[b], joint_v[b]
        X_PF = _load(R_PF, p_PF, b)
        X_MB = _load(R_MB, p_MB, b)
        # Most joint frames are not turned from their bodies (plain offsets): skip the
        # rotation products then (``plain`` bit 1: X_PF has R = I; bit 2: X_MB = I).
        plain_PF, plain_MB = plain[b] & 1, plain[b] & 2
        offset_PF = (X_PF[9], X_PF[10], X_PF[11])
        for s in range(count):
            i = start + s
            if P < 0:
                X_WF = X_PF
            elif plain_PF:
                X_WP = _pose(XB, P, s)
                o = _add(_position(X_WP), _rotate(X_WP, offset_PF))
                X_WF = (X_WP[0], X_WP[1], X_WP[2], X_WP[3], X_WP[4], X_WP[5], X_WP[6],
                        X_WP[7], X_WP[8], o[0], o[1], o[2])  # fmt: skip
            else:
                X_WF = _mul(_pose(XB, P, s), X_PF)
            if kind == REVOLUTE:
                X_WM = _mul(X_WF, _axis_angle(u[0], u[1], u[2], q[i, jq]))
            elif kind == PRISMATIC:
                o = _add(_position(X_WF), _scale(_rotate(X_WF, u), q[i, jq]))
                X_WM = (X_WF[0], X_WF[1], X_WF[2], X_WF[3], X_WF[4], X_WF[5], X_WF[6],
                        X_WF[7], X_WF[8], o[0], o[1], o[2])  # fmt: skip
            elif kind == FLOATING:
                X_WM = _mul(X_WF, _quaternion_pose(q[i, jq], q[i, jq + 1], q[i, jq + 2],
                                                   q[i, jq + 3], q[i, jq + 4], q[i, jq + 5],
                                                   q[i, jq + 6]))  # fmt: skip
            else:
                X_WM = X_WF
            X_WB = X_WM if plain_MB else _mul(X_WM, X_MB)
            _put_pose(XB, b, s, X_WB)
            if not with_velocity:
                continue
            p_B = _position(X_WB)
            if P >= 0:
                w = _vec(VB, P, s, 0)
                velocity = _add(_vec(VB, P, s, 3),
                                _cross(w, _sub(p_B, (XB[P, s, 9], XB[P, s, 10], XB[P, s, 11]))))  # fmt: skip
            else:
                w = zero
                velocity = zero
            if kind == REVOLUTE:
                joint_w = _scale(_rotate(X_WF, u), v[i, jv])
                w = _add(w, joint_w)
                velocity = _add(velocity, _cross(joint_w, _sub(p_B, _position(X_WM))))
            elif kind == PRISMATIC:
                velocity = _add(velocity, _scale(_rotate(X_WF, u), v[i, jv]))
            elif kind == FLOATING:
                joint_w = _rotate(X_WF, (v[i, jv], v[i, jv + 1], v[i, jv + 2]))
                w = _add(w, joint_w)
                velocity = _add(velocity, _add(
                    _rotate(X_WF, (v[i, jv + 3], v[i, jv + 4], v[i, jv + 5])),
                    _cross(joint_w, _sub(p_B, _position(X_WM)))))  # fmt: skip
            _put_vec(VB, b, s, 0, w)
            _put_vec(VB, b, s, 3, velocity)
    nf = frame_body.shape[0] if all_frames else hot[0]
    for f in range(nf):
        b = frame_body[f]
        X_BF = _load(R_BF, p_BF, f)
        for s in range(count):
            X_WB = _pose(XB, b, s)
            X = _mul(X_WB, X_BF)
            _put_pose(XF, f, s, X)
            if with_velocity:
                w = _vec(VB, b, s, 0)
                _put_vec(VF, f, s, 0, w)
                _put_vec(VF, f, s, 3, _add(_vec(VB, b, s, 3),
                                           _cross(w, _sub(_position(X), _position(X_WB)))))  # fmt: skip


@fast
def _block_generalized(v, start, count, with_velocity, tree, frames, bushings, inertia,
                       gravity, joint_damping, work, out, out_start, wanted):  # fmt: skip
    """Generalized forces of gravity, every bushing and joint damping for the states the
    workspace holds (MultibodyPlant::CalcGeneralizedForces of
    CalcForceElementsContribution) into ``out[out_start + s]``; the workspace's force
    and moment arrays end up holding each body's subtree load about the world origin.
    Only the velocities ``wanted`` (a boolean per velocity) are computed; the others
    hold the joint damping term alone."""
    _block_loads(start, count, with_velocity, tree, frames, bushings, inertia, gravity, work)
    _block_project(v, start, count, with_velocity, tree, joint_damping, work, out, out_start,
                   wanted)  # fmt: skip


@fast
def _block_loads(start, count, with_velocity, tree, frames, bushings, inertia, gravity, work):
    """Each body's own load (gravity, bushings) as a force and a moment about the world
    origin into the workspace's force and moment arrays (``_block_project`` sums and
    projects them; the dynamic stepper adds the bodies' inertial loads in between)."""
    parent = tree[0]
    mass, com = inertia
    bushing_A, bushing_C, patch_of = bushings[0], bushings[1], bushings[3]
    frame_body = frames[0]
    XB, XF, FB, MB = work[0], work[2], work[4], work[5]
    nb = parent.shape[0]
    g = (gravity[0], gravity[1], gravity[2])
    for b in range(nb):
        weight = _scale(g, mass[b])
        c = (com[b, 0], com[b, 1], com[b, 2])
        for s in range(count):
            X_WB = _pose(XB, b, s)
            point = _add(_position(X_WB), _rotate(X_WB, c))
            _put_vec(FB, b, s, 0, weight)
            _put_vec(MB, b, s, 0, _cross(point, weight))
    for k in range(bushing_A.shape[0]):
        A = bushing_A[k]
        body_C, body_A = frame_body[bushing_C[k]], frame_body[A]
        for s in range(count):
            p, f_A, t_A = _bushing(k, s, bushings, work, with_velocity)
            if patch_of[k] >= 0:
                # A patch strap's bushing keeps only its damping; the patch adds the rest.
                f_given, t_given = _given_wrench(k, start + s, bushings, p)
                f_A, t_A = _add(f_A, f_given), _add(t_A, t_given)
            # Kept for the readout: p, f and the torque about Co ((-p/2) x f from Bo).
            t_Co = _add(t_A, _cross(_scale(p, -0.5), f_A))
            for j in range(3):
                work[6][k, s, j] = p[j]
                work[6][k, s, 3 + j] = f_A[j]
                work[6][k, s, 6 + j] = t_Co[j]
            X_WA = _pose(XF, A, s)
            f_W = _rotate(X_WA, f_A)
            point = _add(_position(X_WA), _rotate(X_WA, _scale(p, 0.5)))
            m_W = _add(_cross(point, f_W), _rotate(X_WA, t_A))
            for j in range(3):
                FB[body_C, s, j] += f_W[j]
                MB[body_C, s, j] += m_W[j]
                FB[body_A, s, j] -= f_W[j]
                MB[body_A, s, j] -= m_W[j]


@fast
def _block_project(v, start, count, with_velocity, tree, joint_damping, work, out, out_start,
                   wanted):  # fmt: skip
    """Subtree sums of the bodies' loads in the workspace, leaves first (topological
    order reversed), projected on each joint's velocities into ``out[out_start + s]``,
    with the joint damping term."""
    (parent, joint_type, joint_q, joint_v, axis, R_PF, p_PF, R_MB, p_MB, fixed, plain) = tree
    XB, FB, MB = work[0], work[4], work[5]
    nb = parent.shape[0]
    for b in range(nb - 1, -1, -1):
        P = parent[b]
        if P >= 0:
            for s in range(count):
                for j in range(3):
                    FB[P, s, j] += FB[b, s, j]
                    MB[P, s, j] += MB[b, s, j]
    nv = out.shape[1]
    for s in range(count):
        for k in range(nv):
            out[out_start + s, k] = -joint_damping[k] * v[start + s, k] if with_velocity else 0.0
    for b in range(nb):
        kind = joint_type[b]
        k = joint_v[b]
        if kind == WELD or not wanted[k]:
            continue
        X_MB = _load(R_MB, p_MB, b)
        plain_MB = plain[b] & 2
        u_M = (axis[b, 0], axis[b, 1], axis[b, 2])
        for s in range(count):
            F = _vec(FB, b, s, 0)
            M = _vec(MB, b, s, 0)
            X_WB = _pose(XB, b, s)
            row = out_start + s
            if kind == FLOATING:
                # Moment about Bo and force, in W (the floating joint's F is the world).
                about = _sub(M, _cross(_position(X_WB), F))
                for j in range(3):
                    out[row, k + j] += about[j]
                    out[row, k + 3 + j] += F[j]
                continue
            # The joint frame M on the child: R_WM = R_WB R_MB^T, p_WM = p_WB - R_WM p_MB;
            # the axis is the same in F and M for revolute and prismatic joints.
            if plain_MB:
                u = _rotate(X_WB, u_M)
                if kind == PRISMATIC:
                    out[row, k] += _dot(u, F)
                else:
                    out[row, k] += _dot(u, _sub(M, _cross(_position(X_WB), F)))
                continue
            R_WM = (_dot((X_WB[0], X_WB[1], X_WB[2]), (X_MB[0], X_MB[1], X_MB[2])),
                    _dot((X_WB[0], X_WB[1], X_WB[2]), (X_MB[3], X_MB[4], X_MB[5])),
                    _dot((X_WB[0], X_WB[1], X_WB[2]), (X_MB[6], X_MB[7], X_MB[8])),
                    _dot((X_WB[3], X_WB[4], X_WB[5]), (X_MB[0], X_MB[1], X_MB[2])),
                    _dot((X_WB[3], X_WB[4], X_WB[5]), (X_MB[3], X_MB[4], X_MB[5])),
                    _dot((X_WB[3], X_WB[4], X_WB[5]), (X_MB[6], X_MB[7], X_MB[8])),
                    _dot((X_WB[6], X_WB[7], X_WB[8]), (X_MB[0], X_MB[1], X_MB[2])),
                    _dot((X_WB[6], X_WB[7], X_WB[8]), (X_MB[3], X_MB[4], X_MB[5])),
                    _dot((X_WB[6], X_WB[7], X_WB[8]), (X_MB[6], X_MB[7], X_MB[8])),
                    0.0, 0.0, 0.0)  # fmt: skip
            u = _rotate(R_WM, u_M)
            if kind == PRISMATIC:
                out[row, k] += _dot(u, F)
            else:
                p_WM = _sub(_position(X_WB), _rotate(R_WM, _position(X_MB)))
                out[row, k] += _dot(u, _sub(M, _cross(p_WM, F)))


@njit(cache=True, nogil=True)
def _evaluate_range(first, stop, q, v, with_velocity, tree, frames, bushings, inertia,
                    gravity, joint_damping, report_bushings, root, frame, wanted, generalized,
                    displacement, force, torque, root_force, root_moment):  # fmt: skip
    work = _workspace(tree[0].shape[0], frames[0].shape[0], np.int64(BLOCK), bushings[0].shape[0])
    for start in range(first, stop, BLOCK):
        count = min(BLOCK, stop - start)
        _block_kinematics(q, v, start, count, with_velocity, tree, frames, work,
                          start > first, np.bool_(False))  # fmt: skip
        _block_generalized(v, start, count, with_velocity, tree, frames, bushings, inertia,
                           gravity, joint_damping, work, generalized, start, wanted)  # fmt: skip
        for r in range(report_bushings.shape[0]):
            k = report_bushings[r]
            for s in range(count):
                for j in range(3):
                    displacement[start + s, r, j] = work[6][k, s, j]
                    force[start + s, r, j] = work[6][k, s, 3 + j]
                    torque[start + s, r, j] = work[6][k, s, 6 + j]
        if root < 0:
            continue
        for s in range(count):
            X = _pose(work[2], frame, s)
            F = _vec(work[4], root, s, 0)
            M = _sub(_vec(work[5], root, s, 0), _cross(_position(X), F))
            F_frame = _rotate_back(X, F)
            M_frame = _rotate_back(X, M)
            for j in range(3):
                root_force[start + s, j] = F_frame[j]
                root_moment[start + s, j] = M_frame[j]


def evaluate_states(q, v, with_velocity, tree, frames, bushings, inertia, gravity,
                    joint_damping, report_bushings, root, frame, wanted, generalized,
                    displacement, force, torque, root_force, root_moment):  # fmt: skip
    """Everything the levels and the readout need from a set of states, in one pass:

    * ``generalized`` (N, nv): gravity, bushings and joint damping, for the velocities
      ``wanted`` (the others hold their joint damping alone);
    * for each reported bushing: p_AoCo_A, the force on C and the torque on C about Co,
      in A's axes, (N, len(report_bushings), 3) each;
    * when ``root`` >= 0: the external load (gravity and bushings) on the subtree of
      body ``root`` as a force and a moment about the origin of ``frame``, in that
      frame's axes, (N, 3) each: what a weld at the root carries in statics.

    Samples are independent, so ranges of them run on threads (the compiled range
    releases the GIL) when there are enough to pay for a thread; Python threads rather
    than numba's parallel loop, whose compilation took seconds at a first run. Held to
    ``NUMBA_NUM_THREADS`` like numba's own pool (one on a batch worker).
    """
    arguments = (q, v, with_velocity, tree, frames, bushings, inertia, gravity,
                 joint_damping, report_bushings, root, frame, wanted, generalized,
                 displacement, force, torque, root_force, root_moment)  # fmt: skip
    n = q.shape[0]
    threads = max(1, min(numba.config.NUMBA_NUM_THREADS, CHUNKS, n // THREAD_SAMPLES))
    if threads == 1:
        _evaluate_range(0, n, *arguments)
        return
    from concurrent.futures import ThreadPoolExecutor

    size = -(-n // threads)
    with ThreadPoolExecutor(threads) as pool:
        for done in [
            pool.submit(_evaluate_range, k * size, min(n, (k + 1) * size), *arguments)
            for k in range(threads)
        ]:
            done.result()


@njit(cache=True)
def frame_poses(q, tree, frames, R_out, p_out):
    """Pose in W of every listed frame at every state: (N, nf, 3, 3) and (N, nf, 3)."""
    nf = frames[0].shape[0]
    work = _workspace(tree[0].shape[0], nf, np.int64(1), np.int64(0))
    v = np.zeros((q.shape[0], 1))
    for i in range(q.shape[0]):
        _block_kinematics(q, v, i, np.int64(1), np.bool_(False), tree, frames, work, i > 0,
                          np.bool_(True))  # fmt: skip
        for f in range(nf):
            for a in range(3):
                for b in range(3):
                    R_out[i, f, a, b] = work[2][f, 0, 3 * a + b]
                p_out[i, f, a] = work[2][f, 0, 9 + a]
