"""Shared fixtures: short motions and plants, built once per test session."""

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant

from misalign.designs import design_by_name
from misalign.motion import wrist_motion
from misalign.plant import add_wrist_and_exo
from misalign.protocol import ProtocolSettings, protocol_trajectory
from misalign.settings import StudySettings


def linear_d2(rud_rad, fe_rad):
    """A smooth d2 law with both angle dependences (mm): falls with flexion."""
    return 18.0 - 8.0 * np.asarray(fe_rad) + 3.0 * np.asarray(rud_rad)


@pytest.fixture(scope="session")
def settings():
    return StudySettings()


@pytest.fixture(scope="session")
def protocol_motion():
    """Two protocol cycles (8 s at 100 Hz) with a d2 law that moves the centre."""
    time_s, rud_deg, fe_deg = protocol_trajectory(ProtocolSettings(duration_s=8.0, cycles=2))
    return wrist_motion(time_s, np.radians(rud_deg), np.radians(fe_deg), d2_model=linear_d2)


def make_system(settings, mode, centre_mm=18.0):
    return add_wrist_and_exo(MultibodyPlant(0.0), design=design_by_name("fixed_axis"),
                             mode=mode, settings=settings, exo_centre_mm=centre_mm)
