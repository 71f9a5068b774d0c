"""Compiled per-sample kernels for the hot paths (numba), one loop over the samples.

The kinematic level's closed form is a few dozen floating-point operations per sample;
in numpy each of them is a pass over memory, so fusing them into one compiled loop is
what makes 1e7 samples/s possible. The formulas are the ones documented in
``misalign.designs.FixedAxisDesign`` and ``misalign.evaluation``; the tests compare
the results with Drake's per-sample evaluation of the same plant.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, fastmath=False)
def fixed_axis_robot_led(d2_mm, rud_rad, fe_rad, d2_rate_mm_s, rud_rate_rad_s,
                         fe_rate_rad_s, centre_mm, hand_cuff_m, stiffness_n_per_m,
                         damping_n_s_per_m, link_mass_kg, link_com_m, gimbal_mass_kg,
                         gimbal_com_m, total_mass_kg, gravity_m_s2,
                         displacement_m, force_n, torque_nm, exo_torque_nm, mount_force_n):
    """Fixed-axis exo driven along the wrist's angles: hand strap and motor statics.

    Per sample: cuff offset r = [c3 c4, -c3 s4, s3] (d2 - c) in the cuff axes and its
    rate; strap force f = -K r - D r_dot on the hand, its moment (-r/2) x f about the
    hand cuff's centre; the motor torques that balance the strap's reaction at the
    strap midpoint and the links' weight; the load the rigid mount puts on the forearm.
    Outputs are written into the preallocated (N, 3) / (N, 2) arrays.
    """
    kx, ky, kz = stiffness_n_per_m[0], stiffness_n_per_m[1], stiffness_n_per_m[2]
    dx, dy, dz = damping_n_s_per_m[0], damping_n_s_per_m[1], damping_n_s_per_m[2]
    gx, gy, gz = gravity_m_s2[0], gravity_m_s2[1], gravity_m_s2[2]
    cx, cy, cz = link_com_m[0], link_com_m[1], link_com_m[2]
    gcx, gcy = gimbal_com_m[0], gimbal_com_m[1]
    for i in range(d2_mm.shape[0]):
        c3, s3 = np.cos(rud_rad[i]), np.sin(rud_rad[i])
        c4, s4 = np.cos(fe_rad[i]), np.sin(fe_rad[i])
        w3, w4 = rud_rate_rad_s[i], fe_rate_rad_s[i]
        offset = (d2_mm[i] - centre_mm) * 1e-3
        offset_rate = d2_rate_mm_s[i] * 1e-3
        ux, uy, uz = c3 * c4, -c3 * s4, s3
        px, py, pz = ux * offset, uy * offset, uz * offset
        vx = (-s3 * c4 * w3 - c3 * s4 * w4) * offset + ux * offset_rate
        vy = (s3 * s4 * w3 - c3 * c4 * w4) * offset + uy * offset_rate
        vz = c3 * w3 * offset + uz * offset_rate
        fx = -kx * px - dx * vx
        fy = -ky * py - dy * vy
        fz = -kz * pz - dz * vz
        displacement_m[i, 0], displacement_m[i, 1], displacement_m[i, 2] = px, py, pz
        force_n[i, 0], force_n[i, 1], force_n[i, 2] = fx, fy, fz
        # (-r/2) x f
        hx, hy, hz = -0.5 * px, -0.5 * py, -0.5 * pz
        torque_nm[i, 0] = hy * fz - hz * fy
        torque_nm[i, 1] = hz * fx - hx * fz
        torque_nm[i, 2] = hx * fy - hy * fx
        # Cuff axes in {0}: n (hand), o (palmar), a = [s3, -c3, 0] (FE axis).
        nx, ny, nz = c3 * c4, s3 * c4, s4
        ox, oy, oz = -c3 * s4, -s3 * s4, c4
        ax, ay = s3, -c3
        Fx = -(fx * nx + fy * ox + fz * ax)
        Fy = -(fx * ny + fy * oy + fz * ay)
        Fz = -(fx * nz + fy * oz)
        rx = hand_cuff_m * nx + 0.5 * offset
        ry = hand_cuff_m * ny
        rz = hand_cuff_m * nz
        lx = cx * nx - cy * s3 + cz * ox
        ly = cx * ny + cy * c3 + cz * oy
        lz = cx * nz + cz * oz
        mx = ry * Fz - rz * Fy + link_mass_kg * (ly * gz - lz * gy)
        my = rz * Fx - rx * Fz + link_mass_kg * (lz * gx - lx * gz)
        mz = rx * Fy - ry * Fx + link_mass_kg * (lx * gy - ly * gx)
        gimbal_x = c3 * gcx - s3 * gcy
        gimbal_y = s3 * gcx + c3 * gcy
        exo_torque_nm[i, 0] = -(mz + gimbal_mass_kg * (gimbal_x * gy - gimbal_y * gx))
        exo_torque_nm[i, 1] = -(mx * ax + my * ay)
        mount_force_n[i, 0] = Fx + total_mass_kg * gx
        mount_force_n[i, 1] = Fz + total_mass_kg * gz
        mount_force_n[i, 2] = -(Fy + total_mass_kg * gy)


# --------------------------------------------------------------------------------------
# Human-led quasi-static balance of the fixed-axis exo (see misalign.quasistatic).


@njit(cache=True, inline="always")
def _rotation_from_vector_into(rx, ry, rz, R):
    theta = np.sqrt(rx * rx + ry * ry + rz * rz)
    if theta < 1e-12:
        # First order, I + [r]x: exact to round-off below 1e-12 rad.
        R[0, 0], R[0, 1], R[0, 2] = 1.0, -rz, ry
        R[1, 0], R[1, 1], R[1, 2] = rz, 1.0, -rx
        R[2, 0], R[2, 1], R[2, 2] = -ry, rx, 1.0
        return
    kx, ky, kz = rx / theta, ry / theta, rz / theta
    c, s = np.cos(theta), np.sin(theta)
    v = 1.0 - c
    R[0, 0] = c + kx * kx * v
    R[0, 1] = kx * ky * v - kz * s
    R[0, 2] = kx * kz * v + ky * s
    R[1, 0] = ky * kx * v + kz * s
    R[1, 1] = c + ky * ky * v
    R[1, 2] = ky * kz * v - kx * s
    R[2, 0] = kz * kx * v - ky * s
    R[2, 1] = kz * ky * v + kx * s
    R[2, 2] = c + kz * kz * v


@njit(cache=True, inline="always")
def _matmul_into(A, B, C):
    for i in range(3):
        for j in range(3):
            C[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@njit(cache=True, inline="always")
def _transpose_matmul_into(A, B, C):
    for i in range(3):
        for j in range(3):
            C[i, j] = A[0, i] * B[0, j] + A[1, i] * B[1, j] + A[2, i] * B[2, j]


@njit(cache=True, inline="always")
def _matvec_into(A, v, out):
    for i in range(3):
        out[i] = A[i, 0] * v[0] + A[i, 1] * v[1] + A[i, 2] * v[2]


@njit(cache=True, inline="always")
def _transpose_matvec_into(A, v, out):
    for i in range(3):
        out[i] = A[0, i] * v[0] + A[1, i] * v[1] + A[2, i] * v[2]


@njit(cache=True, inline="always")
def _add_cross(a, b, out):
    """out += a x b"""
    out[0] += a[1] * b[2] - a[2] * b[1]
    out[1] += a[2] * b[0] - a[0] * b[2]
    out[2] += a[0] * b[1] - a[1] * b[0]


@njit(cache=True, inline="always")
def _half_rotation_into(R, H):
    """R^(1/2) about the same axis (quaternion square root, w >= 0 branch)."""
    w = 0.5 * np.sqrt(max(1.0 + R[0, 0] + R[1, 1] + R[2, 2], 0.0))
    x = (R[2, 1] - R[1, 2]) / (4.0 * w)
    y = (R[0, 2] - R[2, 0]) / (4.0 * w)
    z = (R[1, 0] - R[0, 1]) / (4.0 * w)
    w1 = 1.0 + w
    norm = np.sqrt(w1 * w1 + x * x + y * y + z * z)
    w1, x, y, z = w1 / norm, x / norm, y / norm, z / norm
    H[0, 0] = 1 - 2 * (y * y + z * z)
    H[0, 1] = 2 * (x * y - z * w1)
    H[0, 2] = 2 * (x * z + y * w1)
    H[1, 0] = 2 * (x * y + z * w1)
    H[1, 1] = 1 - 2 * (x * x + z * z)
    H[1, 2] = 2 * (y * z - x * w1)
    H[2, 0] = 2 * (x * z - y * w1)
    H[2, 1] = 2 * (y * z + x * w1)
    H[2, 2] = 1 - 2 * (x * x + y * y)


@njit(cache=True, inline="always")
def _bushing_elastic(R_AC, p_AC_A, torque_stiffness, force_stiffness, R_AB, f_A, t_A):
    """Drake's LinearBushingRollPitchYaw, stiffness part: force f_A on C at Bo and pure
    torque t_A on C, both in A.

    With q the roll-pitch-yaw angles of R_AC, B the half-angle frame between A and C
    and r = p_AoCo = [x y z]_B: tau = -K012 q, t = N(q)^T tau with
    N = [[cos q2/cos q1, sin q2/cos q1, 0], [-sin q2, cos q2, 0],
         [cos q2 tan q1, sin q2 tan q1, 1]], and f = -Kxyz [x y z]_B applied at Bo
    (Drake's class documentation).
    """
    roll = np.arctan2(R_AC[2, 1], R_AC[2, 2])
    pitch = np.arctan2(-R_AC[2, 0], np.sqrt(R_AC[0, 0] ** 2 + R_AC[1, 0] ** 2))
    yaw = np.arctan2(R_AC[1, 0], R_AC[0, 0])
    tau0 = -torque_stiffness[0] * roll
    tau1 = -torque_stiffness[1] * pitch
    tau2 = -torque_stiffness[2] * yaw
    c1, s1, c2, s2 = np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    t_A[0] = c2 / c1 * tau0 - s2 * tau1 + c2 * s1 / c1 * tau2
    t_A[1] = s2 / c1 * tau0 + c2 * tau1 + s2 * s1 / c1 * tau2
    t_A[2] = tau2
    _half_rotation_into(R_AC, R_AB)
    f_A[0] = f_A[1] = f_A[2] = 0.0
    for i in range(3):
        r_B = R_AB[0, i] * p_AC_A[0] + R_AB[1, i] * p_AC_A[1] + R_AB[2, i] * p_AC_A[2]
        f_B = -force_stiffness[i] * r_B
        for j in range(3):
            f_A[j] += R_AB[j, i] * f_B


@njit(cache=True, inline="always")
def _cuff_axes_into(R, C):
    """Cuff axes from a body's: X, Z, -Y (the +90 deg roll about the limb)."""
    for i in range(3):
        C[i, 0], C[i, 1], C[i, 2] = R[i, 0], R[i, 2], -R[i, 1]


@njit(cache=True, inline="always")
def _strap_on_exo(R_0A, p_0A, R_0C, p_0C, torque_stiffness, force_stiffness, loads,
                  matrices, vectors, force, moment):
    """Strap offset and loads (rows of ``loads``, in A); adds the strap's force on the
    exo to ``force`` and its moment about the world origin to ``moment``."""
    R_AC, R_AB = matrices[0], matrices[1]
    d, w = vectors[0], vectors[1]
    _transpose_matmul_into(R_0A, R_0C, R_AC)
    for i in range(3):
        d[i] = p_0C[i] - p_0A[i]
    _transpose_matvec_into(R_0A, d, loads[0])
    _bushing_elastic(R_AC, loads[0], torque_stiffness, force_stiffness, R_AB, loads[1],
                     loads[2])
    _matvec_into(R_0A, loads[1], w)            # f on C, in {0}
    for i in range(3):
        w[i] = -w[i]                           # on the exo
        force[i] += w[i]
        d[i] = 0.5 * loads[0][i]
    _matvec_into(R_0A, d, vectors[2])          # Bo - Ao in {0}
    for i in range(3):
        vectors[2][i] += p_0A[i]
    _add_cross(vectors[2], w, moment)
    _matvec_into(R_0A, loads[2], w)            # pure torque on C, in {0}
    for i in range(3):
        moment[i] -= w[i]


@njit(cache=True)
def _balance(x, R_0HandCuff, p_0HandCuff, R_0ForearmCuff, p_0ForearmCuff, centre_m,
             hand_cuff_m, forearm_cuff_m, masses, coms, gravity, hand_k_rot, hand_k,
             forearm_k_rot, forearm_k, moment_scale_m, residual, hand_out, forearm_out,
             matrices, vectors):
    """Residual of the device's equilibrium at state x (8,); strap rows into *_out
    (offset p_AC_A, force f_A at Bo, pure torque t_A). ``matrices`` (8, 3, 3) and
    ``vectors`` (16, 3) are scratch space, so a call allocates nothing."""
    R_0Base, R_0Gimbal, R_0Link, R_joint, R_cuff = (matrices[0], matrices[1], matrices[2],
                                                   matrices[3], matrices[4])
    _rotation_from_vector_into(x[0], x[1], x[2], R_0Base)
    c3, s3, c4, s4 = np.cos(x[6]), np.sin(x[6]), np.cos(x[7]), np.sin(x[7])
    R_joint[0, 0], R_joint[0, 1], R_joint[0, 2] = c3, -s3, 0.0
    R_joint[1, 0], R_joint[1, 1], R_joint[1, 2] = s3, c3, 0.0
    R_joint[2, 0], R_joint[2, 1], R_joint[2, 2] = 0.0, 0.0, 1.0
    _matmul_into(R_0Base, R_joint, R_0Gimbal)
    # FE is a rotation about -Y by fe: Ry(-fe).
    R_joint[0, 0], R_joint[0, 1], R_joint[0, 2] = c4, 0.0, -s4
    R_joint[1, 0], R_joint[1, 1], R_joint[1, 2] = 0.0, 1.0, 0.0
    R_joint[2, 0], R_joint[2, 1], R_joint[2, 2] = s4, 0.0, c4
    _matmul_into(R_0Gimbal, R_joint, R_0Link)
    centre, point = vectors[0], vectors[1]
    base_force, base_moment = vectors[2], vectors[3]
    gimbal_force, gimbal_moment = vectors[4], vectors[5]
    link_force, link_moment = vectors[6], vectors[7]
    weight = vectors[8]
    for i in range(3):
        centre[i] = x[3 + i] + R_0Base[i, 0] * centre_m
        base_force[i] = base_moment[i] = gimbal_force[i] = gimbal_moment[i] = 0.0
        link_force[i] = link_moment[i] = 0.0
    bodies = ((R_0Base, base_force, base_moment), (R_0Gimbal, gimbal_force, gimbal_moment),
              (R_0Link, link_force, link_moment))
    for b in range(3):
        R_body, force, moment = bodies[b]
        _matvec_into(R_body, coms[b], point)
        for i in range(3):
            point[i] += x[3 + i] if b == 0 else centre[i]
            weight[i] = masses[b] * gravity[i]
            force[i] += weight[i]
        _add_cross(point, weight, moment)
    _cuff_axes_into(R_0Base, R_cuff)
    for i in range(3):
        point[i] = x[3 + i] - R_0Base[i, 0] * forearm_cuff_m
    _strap_on_exo(R_cuff, point, R_0ForearmCuff, p_0ForearmCuff, forearm_k_rot, forearm_k,
                  forearm_out, matrices[5:7], vectors[9:12], base_force, base_moment)
    _cuff_axes_into(R_0Link, R_cuff)
    for i in range(3):
        point[i] = centre[i] + R_0Link[i, 0] * hand_cuff_m
    _strap_on_exo(R_cuff, point, R_0HandCuff, p_0HandCuff, hand_k_rot, hand_k, hand_out,
                  matrices[5:7], vectors[9:12], link_force, link_moment)
    # Net wrench on the device, then the moments about each joint axis of what it carries.
    rud_moment, fe_moment, carried = vectors[12], vectors[13], vectors[14]
    for i in range(3):
        residual[i] = base_force[i] + gimbal_force[i] + link_force[i]
        residual[3 + i] = (base_moment[i] + gimbal_moment[i] + link_moment[i]) / moment_scale_m
        rud_moment[i] = gimbal_moment[i] + link_moment[i]
        fe_moment[i] = link_moment[i]
        carried[i] = -(gimbal_force[i] + link_force[i])
    _add_cross(centre, carried, rud_moment)
    for i in range(3):
        carried[i] = -link_force[i]
    _add_cross(centre, carried, fe_moment)
    residual[6] = (rud_moment[0] * R_0Base[0, 2] + rud_moment[1] * R_0Base[1, 2]
                   + rud_moment[2] * R_0Base[2, 2]) / moment_scale_m
    # The FE axis is -Y of the gimbal.
    residual[7] = -(fe_moment[0] * R_0Gimbal[0, 1] + fe_moment[1] * R_0Gimbal[1, 1]
                    + fe_moment[2] * R_0Gimbal[2, 1]) / moment_scale_m


@njit(cache=True)
def fixed_axis_human_led_balance(rud_rad, fe_rad, R_0HandCuff, p_0HandCuff, R_0ForearmCuff,
                                 p_0ForearmCuff, centre_m, hand_cuff_m, forearm_cuff_m,
                                 masses, coms, gravity, hand_k_rot, hand_k, forearm_k_rot,
                                 forearm_k, moment_scale_m, tolerance, max_iterations,
                                 step, states, hand_loads, forearm_loads, iterations):
    """Newton solve of the passive exo's balance, sample after sample.

    Each sample starts from the linear extrapolation of the two previous solutions;
    the finite-difference Jacobian is kept from sample to sample and rebuilt
    only when an iteration fails to shrink the residual fourfold (a chord method).
    Returns the index of the first sample that did not converge, or -1.
    """
    n = rud_rad.shape[0]
    x = np.zeros(8)
    x[6], x[7] = rud_rad[0], fe_rad[0]
    r = np.empty(8)
    r_probe = np.empty(8)
    scratch_hand = np.empty((3, 3))
    scratch_forearm = np.empty((3, 3))
    matrices = np.empty((8, 3, 3))
    vectors = np.empty((16, 3))
    inverse_jacobian = np.zeros((8, 8))
    have_jacobian = False
    for k in range(n):
        if k > 1:
            # Linear extrapolation of the last two solutions: the motion is smooth.
            x[:] = 2.0 * states[k - 1] - states[k - 2]
        elif k == 1:
            x[6] += rud_rad[1] - rud_rad[0]
            x[7] += fe_rad[1] - fe_rad[0]
        converged = False
        previous_norm = np.inf
        for iteration in range(max_iterations):
            _balance(x, R_0HandCuff[k], p_0HandCuff[k], R_0ForearmCuff[k], p_0ForearmCuff[k],
                     centre_m, hand_cuff_m, forearm_cuff_m, masses, coms, gravity,
                     hand_k_rot, hand_k, forearm_k_rot, forearm_k, moment_scale_m, r,
                     hand_loads[k], forearm_loads[k], matrices, vectors)
            norm = np.max(np.abs(r))
            if norm < tolerance:
                converged = True
                iterations[k] = iteration
                break
            if not have_jacobian or norm > 0.25 * previous_norm:
                jacobian = np.empty((8, 8))
                for j in range(8):
                    x[j] += step
                    _balance(x, R_0HandCuff[k], p_0HandCuff[k], R_0ForearmCuff[k],
                             p_0ForearmCuff[k], centre_m, hand_cuff_m, forearm_cuff_m,
                             masses, coms, gravity, hand_k_rot, hand_k, forearm_k_rot,
                             forearm_k, moment_scale_m, r_probe, scratch_hand,
                             scratch_forearm, matrices, vectors)
                    x[j] -= step
                    for i in range(8):
                        jacobian[i, j] = (r_probe[i] - r[i]) / step
                inverse_jacobian[:, :] = np.linalg.inv(jacobian)
                have_jacobian = True
            previous_norm = norm
            x -= inverse_jacobian @ r
        if not converged:
            return k
        states[k] = x
    return -1


# --------------------------------------------------------------------------------------
# The wrist's forward kinematics (see misalign.wrist.forward_kinematics).


@njit(cache=True)
def wrist_forward_kinematics(d2_mm, rud_rad, fe_rad, a4_mm, out):
    """X_05 for flat (N,) inputs into out (N, 4, 4): n, o, a columns and p, per sample."""
    for i in range(d2_mm.shape[0]):
        c3, s3 = np.cos(rud_rad[i]), np.sin(rud_rad[i])
        c4, s4 = np.cos(fe_rad[i]), np.sin(fe_rad[i])
        X = out[i]
        X[0, 0], X[0, 1], X[0, 2], X[0, 3] = c3 * c4, -c3 * s4, s3, d2_mm[i] + a4_mm[i] * c3 * c4
        X[1, 0], X[1, 1], X[1, 2], X[1, 3] = s3 * c4, -s3 * s4, -c3, a4_mm[i] * s3 * c4
        X[2, 0], X[2, 1], X[2, 2], X[2, 3] = s4, c4, 0.0, a4_mm[i] * s4
        X[3, 0], X[3, 1], X[3, 2], X[3, 3] = 0.0, 0.0, 0.0, 1.0
