"""Compiled per-sample kernel of the wrist model's forward kinematics (numba).

A few dozen floating-point operations per sample: in numpy each is a pass over memory,
so one fused loop is what makes 1e7 poses/s possible. The engine's kernels, generic over
any plant, are in ``misalign.plant.tree._kernels``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# --------------------------------------------------------------------------------------
# The wrist's forward kinematics (see misalign.wrist._chain.forward_kinematics).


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
