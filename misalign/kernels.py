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
