"""Frames every model shares: the cuff frame's orientation on a limb-aligned body."""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

# The cuff frames turn the body axes so that X runs along the limb, Y is volar
# (palmar) and Z radial: roll by +90 deg about the limb axis.
R_BodyCuff = RotationMatrix.MakeXRotation(np.pi / 2)


def cuff_pose(x_m: float) -> RigidTransform:
    """A cuff frame on a limb-aligned body, ``x_m`` along its X axis."""
    return RigidTransform(R_BodyCuff, [x_m, 0.0, 0.0])
