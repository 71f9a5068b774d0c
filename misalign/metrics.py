"""Metrics of a study: peak and RMS strap displacement and force, cuff pressure, comfort.

Pressure under a cuff is the normal (palmar-dorsal) strap force over the cuff's contact
area. The comfort flag compares the peak pressure with the only cuff thresholds found
in the literature, measured on a knee-exoskeleton cuff (Ergonomics 2020): discomfort
from 13.7-30.4 kPa, pain from 52.9-60.6 kPa (ranges across subjects and sites). No
wrist-specific threshold was found; treat the flag as an order-of-magnitude guide.
"""

from __future__ import annotations

import numpy as np

from misalign.evaluation import EvaluationResult
from misalign.motion import WristMotion

DISCOMFORT_PRESSURE_KPA = (13.7, 30.4)
PAIN_PRESSURE_KPA = (52.9, 60.6)


def _rms(values):
    return float(np.sqrt(np.mean(np.square(values))))


def cuff_pressure_kpa(normal_force_n, contact_area_cm2):
    """Mean pressure (kPa) of a normal force (N) spread on a contact area (cm^2)."""
    return np.abs(normal_force_n) / (contact_area_cm2 * 1e-4) * 1e-3


def comfort_flag(peak_pressure_kpa):
    if peak_pressure_kpa >= PAIN_PRESSURE_KPA[0]:
        return "pain-possible"
    if peak_pressure_kpa >= DISCOMFORT_PRESSURE_KPA[0]:
        return "discomfort-possible"
    return "below-discomfort"


def study_metrics(motion: WristMotion, result: EvaluationResult, settings, exo_centre_mm):
    """Scalar metrics of one run (units in the names)."""
    hand_disp_mm = 1e3 * np.linalg.norm(result.hand.displacement_m, axis=1)
    hand_force_n = np.linalg.norm(result.hand.force_n, axis=1)
    forearm_disp_mm = 1e3 * np.linalg.norm(result.forearm.displacement_m, axis=1)
    forearm_force_n = np.linalg.norm(result.forearm.force_n, axis=1)
    hand_pressure = cuff_pressure_kpa(result.hand.force_n[:, 1], settings.hand_strap.contact_area_cm2)
    forearm_pressure = cuff_pressure_kpa(result.forearm.force_n[:, 1],
                                         settings.forearm_strap.contact_area_cm2)
    angle_error_deg = np.degrees(result.exo_angles_rad - np.stack(
        [motion.rud_rad, motion.fe_rad], axis=1))
    peak_pressure = float(max(hand_pressure.max(), forearm_pressure.max()))
    return {
        "centre_offset_peak_mm": float(np.max(np.abs(motion.d2_mm - exo_centre_mm))),
        "hand_disp_peak_mm": float(hand_disp_mm.max()),
        "hand_disp_rms_mm": _rms(hand_disp_mm),
        "hand_disp_axial_peak_mm": float(1e3 * np.abs(result.hand.displacement_m[:, 0]).max()),
        "hand_force_peak_n": float(hand_force_n.max()),
        "hand_force_rms_n": _rms(hand_force_n),
        "hand_force_axial_peak_n": float(np.abs(result.hand.force_n[:, 0]).max()),
        "hand_torque_peak_nm": float(np.linalg.norm(result.hand.torque_nm, axis=1).max()),
        "hand_pressure_peak_kpa": float(hand_pressure.max()),
        "forearm_disp_peak_mm": float(forearm_disp_mm.max()),
        "forearm_force_peak_n": float(forearm_force_n.max()),
        "forearm_pressure_peak_kpa": float(forearm_pressure.max()),
        "exo_rud_error_peak_deg": float(np.abs(angle_error_deg[:, 0]).max()),
        "exo_fe_error_peak_deg": float(np.abs(angle_error_deg[:, 1]).max()),
        "exo_rud_torque_peak_nm": float(np.abs(result.exo_torques_nm[:, 0]).max()),
        "exo_fe_torque_peak_nm": float(np.abs(result.exo_torques_nm[:, 1]).max()),
        "comfort": comfort_flag(peak_pressure),
        "comfort_thresholds_kpa": {"discomfort": list(DISCOMFORT_PRESSURE_KPA),
                                   "pain": list(PAIN_PRESSURE_KPA)},
    }
