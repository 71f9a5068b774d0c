"""Rotation vectors to rotation matrices for stacks of samples.

The quasi-static level describes the floating exo base's orientation by a rotation
vector (axis times angle, rad); this turns those into matrices for Drake and the viewer.
The strap law itself (Drake's LinearBushingRollPitchYaw) is evaluated in
``misalign.kernels``.
"""

from __future__ import annotations

import numpy as np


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
