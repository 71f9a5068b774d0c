"""Vectorised LinearBushingRollPitchYaw: Drake's strap law on whole arrays of samples.

Drake's bushing (see its class documentation) between frame A (on the exo) and frame C
(on the limb) uses a "half-angle" frame B, halfway between A and C in the angle-axis
sense, with its origin Bo halfway between Ao and Co. With q the roll-pitch-yaw angles of
R_AC and r = p_AoCo = [x y z]_B:

    tau = -K012 q          (gimbal torques),  t = N(q)^T tau   expressed in A
    f   = -Kxyz [x y z]    expressed in B, applied at Bo

N = [[cos q2/cos q1, sin q2/cos q1, 0], [-sin q2, cos q2, 0],
     [cos q2 tan q1, sin q2 tan q1, 1]]. This module implements the stiffness part
(what quasi-static balance needs) for (N, ...) arrays; the tests compare it with Drake's
CalcBushingSpatialForceOnFrameC sample by sample.
"""

from __future__ import annotations

import numpy as np


def apply(R, v):
    """R v for stacks: (N, 3, 3) x (N, 3) -> (N, 3)."""
    return R[..., :, 0] * v[..., 0, None] + R[..., :, 1] * v[..., 1, None] + R[..., :, 2] * v[..., 2, None]


def apply_transpose(R, v):
    """R^T v for stacks: (N, 3, 3) x (N, 3) -> (N, 3)."""
    return R[..., 0, :] * v[..., 0, None] + R[..., 1, :] * v[..., 1, None] + R[..., 2, :] * v[..., 2, None]


def rotation_from_vector(rotation_vector):
    """Rodrigues: rotation matrices (N, 3, 3) from rotation vectors (N, 3), radians."""
    theta = np.linalg.norm(rotation_vector, axis=-1)
    small = theta < 1e-12
    safe = np.where(small, 1.0, theta)
    k = rotation_vector / safe[..., None]
    kx, ky, kz = k[..., 0], k[..., 1], k[..., 2]
    c, s = np.cos(theta), np.sin(theta)
    v = 1.0 - c
    R = np.empty(theta.shape + (3, 3))
    R[..., 0, 0] = c + kx * kx * v
    R[..., 0, 1] = kx * ky * v - kz * s
    R[..., 0, 2] = kx * kz * v + ky * s
    R[..., 1, 0] = ky * kx * v + kz * s
    R[..., 1, 1] = c + ky * ky * v
    R[..., 1, 2] = ky * kz * v - kx * s
    R[..., 2, 0] = kz * kx * v - ky * s
    R[..., 2, 1] = kz * ky * v + kx * s
    R[..., 2, 2] = c + kz * kz * v
    R[small] = np.eye(3)
    return R


def half_rotation(R):
    """R^(1/2): the rotation by half the angle about the same axis, (N, 3, 3)."""
    # Quaternion of R (w >= 0 branch; strap rotations are far below 180 deg).
    w = 0.5 * np.sqrt(np.maximum(1.0 + R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2], 0.0))
    four_w = 4.0 * w
    x = (R[..., 2, 1] - R[..., 1, 2]) / four_w
    y = (R[..., 0, 2] - R[..., 2, 0]) / four_w
    z = (R[..., 1, 0] - R[..., 0, 1]) / four_w
    # sqrt of a unit quaternion with w >= 0: (1 + q) / |1 + q|.
    w1 = 1.0 + w
    norm = np.sqrt(w1 * w1 + x * x + y * y + z * z)
    w1, x, y, z = w1 / norm, x / norm, y / norm, z / norm
    H = np.empty(R.shape)
    H[..., 0, 0] = 1 - 2 * (y * y + z * z)
    H[..., 0, 1] = 2 * (x * y - z * w1)
    H[..., 0, 2] = 2 * (x * z + y * w1)
    H[..., 1, 0] = 2 * (x * y + z * w1)
    H[..., 1, 1] = 1 - 2 * (x * x + z * z)
    H[..., 1, 2] = 2 * (y * z - x * w1)
    H[..., 2, 0] = 2 * (x * z - y * w1)
    H[..., 2, 1] = 2 * (y * z + x * w1)
    H[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return H


def roll_pitch_yaw(R):
    """Drake's roll-pitch-yaw angles (N, 3) of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    pitch = np.arctan2(-R[..., 2, 0], np.hypot(R[..., 0, 0], R[..., 1, 0]))
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    return np.stack([roll, pitch, yaw], axis=-1)


def bushing_stiffness_wrench(R_AC, p_AC_A, torque_stiffness, force_stiffness):
    """Elastic bushing loads on C: (f_A, t_A, p_ABo_A), all (N, 3) in A.

    f_A is the force on C applied at Bo, t_A the pure torque on C; -f_A at Bo and -t_A
    act on A. p_ABo_A = p_AC_A / 2 locates Bo.
    """
    q = roll_pitch_yaw(R_AC)
    tau = -np.asarray(torque_stiffness) * q
    c1, s1 = np.cos(q[..., 1]), np.sin(q[..., 1])
    c2, s2 = np.cos(q[..., 2]), np.sin(q[..., 2])
    # t = N^T tau, with N as in Drake's documentation.
    t_A = np.stack([
        c2 / c1 * tau[..., 0] - s2 * tau[..., 1] + c2 * s1 / c1 * tau[..., 2],
        s2 / c1 * tau[..., 0] + c2 * tau[..., 1] + s2 * s1 / c1 * tau[..., 2],
        tau[..., 2]], axis=-1)
    R_AB = half_rotation(R_AC)
    r_B = apply_transpose(R_AB, p_AC_A)
    f_B = -np.asarray(force_stiffness) * r_B
    f_A = apply(R_AB, f_B)
    return f_A, t_A, 0.5 * p_AC_A
