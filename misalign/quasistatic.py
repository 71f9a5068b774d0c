"""Quasi-static level: the passive exo solved for force balance at every sample.

Human-led, the exo's base floats on the forearm strap and its joints are free, so at
each sample its 8 degrees of freedom (base rotation vector and translation, two joint
angles) settle where the two straps' springs and the device's weight balance: zero net
force and moment on the device and zero moment about each joint axis. The straps are
Drake's LinearBushingRollPitchYaw law (stiffness part) evaluated in a compiled kernel
(``misalign.kernels``); Newton's method runs sample after sample from the previous
solution, so each sample costs a few residual evaluations. A sample that does not
converge is reported by index and time, never returned. Rates are ignored: this is the
limit of a slow motion, which the dynamic level approaches (tested), and at every
solution Drake's own generalized forces on the passive joints vanish (tested).
"""

from __future__ import annotations

import numpy as np

from misalign.evaluation import (EvaluationError, EvaluationResult, StrapLoads,
                                 _exo_mass_properties, _rotation_hand)
from misalign.motion import WristMotion
from misalign.plant import WristExoPlant

# Moments are divided by this lever (m) so force and moment residuals weigh alike.
MOMENT_SCALE_M = 0.05
# Converged when every residual is below this (N, or N m / MOMENT_SCALE_M): a
# millionth of a newton, far below any strap force of interest.
TOLERANCE_N = 1e-6
MAX_ITERATIONS = 40
FINITE_DIFFERENCE_STEP = 1e-7


def human_cuff_poses(motion: WristMotion, anthropometry):
    """(R_0C, p_0C) of the human forearm and hand cuffs over the motion."""
    n = motion.samples
    R_forearm = np.ascontiguousarray(np.broadcast_to(
        np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]), (n, 3, 3)))
    p_forearm = np.zeros((n, 3))
    p_forearm[:, 0] = -anthropometry.forearm_cuff_mm * 1e-3
    R_hand = _rotation_hand(motion.rud_rad, motion.fe_rad)
    R_hand_cuff = np.ascontiguousarray(
        np.stack([R_hand[..., 0], R_hand[..., 2], -R_hand[..., 1]], axis=-1))
    p_hand_cuff = R_hand[..., 0] * (anthropometry.hand_cuff_mm * 1e-3)
    p_hand_cuff[:, 0] += motion.d2_mm * 1e-3
    return {"forearm_cuff": (R_forearm, p_forearm), "hand_cuff": (R_hand_cuff, p_hand_cuff)}


def _strap_loads(loads):
    """StrapLoads from kernel rows (offset, force at Bo, pure torque), torque about Co."""
    offset, force, torque = loads[:, 0], loads[:, 1], loads[:, 2]
    return StrapLoads(displacement_m=offset.copy(), force_n=force.copy(),
                      torque_nm=torque + np.cross(-0.5 * offset, force))


def solve_quasi_static(system: WristExoPlant, motion: WristMotion) -> EvaluationResult:
    """Quasi-static level: human-led balance solve, or robot-led statics."""
    if system.mode == "robot-led":
        from misalign.evaluation import evaluate_kinematic
        return evaluate_kinematic(system, motion, damping=False)
    settings = system.settings
    n = motion.samples
    states = np.zeros((n, 8))
    hand_loads = np.zeros((n, 3, 3))
    forearm_loads = np.zeros((n, 3, 3))
    iterations = np.zeros(n, dtype=np.int64)
    failed = system.design.human_led_balance(
        motion, cuffs=human_cuff_poses(motion, settings.anthropometry),
        centre_mm=system.exo_centre_mm, settings=settings,
        mass_properties=_exo_mass_properties(system), moment_scale_m=MOMENT_SCALE_M,
        tolerance=TOLERANCE_N, max_iterations=MAX_ITERATIONS,
        step=FINITE_DIFFERENCE_STEP,
        out=(states, hand_loads, forearm_loads, iterations))
    if failed >= 0 or not np.all(np.isfinite(states)):
        bad = failed if failed >= 0 else int(np.argmax(~np.isfinite(states).all(axis=1)))
        raise EvaluationError(f"quasi-static solve did not converge at sample {bad} "
                              f"(t = {motion.time_s[bad]:.3f} s) within {MAX_ITERATIONS} "
                              "Newton iterations")
    return EvaluationResult(level="quasi-static", hand=_strap_loads(hand_loads),
                            forearm=_strap_loads(forearm_loads), exo_angles_rad=states[:, 6:],
                            exo_torques_nm=np.zeros((n, 2)),
                            diagnostics={"newton_iterations_max": int(iterations.max()),
                                         "newton_iterations_mean": float(iterations.mean()),
                                         "base_rotation_vector_rad": states[:, 0:3],
                                         "base_translation_m": states[:, 3:6]})


def equilibrium_at_start(*, settings, design, exo_centre_mm, motion: WristMotion):
    """(X_WorldExoBase, exo angles) of the device at rest on its straps at sample 0.

    The dynamic level starts from here, so it shows the response to the motion rather
    than the device settling onto its straps.
    """
    from pydrake.math import RigidTransform, RotationMatrix
    from pydrake.multibody.plant import MultibodyPlant
    from scipy.spatial.transform import Rotation

    from misalign.plant import add_wrist_and_exo
    system = add_wrist_and_exo(MultibodyPlant(0.0), design=design, mode="human-led",
                               settings=settings, exo_centre_mm=exo_centre_mm)
    first = WristMotion(*(np.asarray(getattr(motion, f))[:1] for f in
                          ("time_s", "d2_mm", "rud_rad", "fe_rad", "d2_rate_mm_s",
                           "rud_rate_rad_s", "fe_rate_rad_s")), d2_source=motion.d2_source)
    result = solve_quasi_static(system, first)
    R = Rotation.from_rotvec(result.diagnostics["base_rotation_vector_rad"][0]).as_matrix()
    X = RigidTransform(RotationMatrix(R), result.diagnostics["base_translation_m"][0])
    return X, result.exo_angles_rad[0]
