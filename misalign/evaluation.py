"""Evaluation levels: strap displacement, strap forces and exo joint loads along a motion.

Three levels, which agree where physics says they must:

* ``kinematic`` (robot-led): both sides prescribed. The design's compiled closed form
  gives each cuff's relative motion, the bushing law gives the strap force (stiffness
  and damping), and statics gives the exo joint torques. It equals Drake's per-sample
  evaluation of the same plant (``evaluate_with_drake_per_sample``), which the tests
  and the bench use as the oracle.
* ``quasi-static``: the passive degrees of freedom (human-led: the exo base on its
  forearm strap and the exo joints) are solved for force balance of the strap springs
  and gravity at every sample; rates and inertia are ignored (an infinitely slow
  motion). Robot-led nothing is passive, so it is the kinematic level without damping.
* ``dynamic``: Drake's Simulator with inertia, the prescribed side following the
  recording through inverse-dynamics drives (see ``misalign.simulation``).

Conventions of every result: strap quantities are in the exo cuff's axes (axial along
the limb, normal palmar positive, lateral radial positive); displacement is the limb
cuff's centre relative to the exo cuff's centre; force and torque are what the strap
applies to the limb (torque about the limb cuff's centre).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.multibody.tree import MultibodyForces

from misalign.motion import WristMotion
from misalign.plant import (WristExoPlant, configure_context, set_exo_joints,
                            set_human_joints)


@dataclass(frozen=True)
class StrapLoads:
    """One strap over the samples, (N, 3) arrays in the exo cuff's axes."""

    displacement_m: np.ndarray
    force_n: np.ndarray
    torque_nm: np.ndarray


@dataclass(frozen=True)
class EvaluationResult:
    level: str
    hand: StrapLoads
    forearm: StrapLoads
    exo_angles_rad: np.ndarray
    exo_torques_nm: np.ndarray
    # Free-form facts worth recording (solver iterations, time step, ...).
    diagnostics: dict


class EvaluationError(RuntimeError):
    """Numerical trouble: a solve that did not converge, a diverging simulation."""


def _exo_mass_properties(system: WristExoPlant):
    """(mass_kg, p_BodyCom_m) of each exo body, in the design's body order."""
    plant = system.plant
    context = plant.CreateDefaultContext()
    configure_context(system, context)
    properties = []
    for name in system.design.body_names:
        body = plant.GetBodyByName(name, system.exo)
        properties.append((body.get_mass(context), np.array(body.CalcCenterOfMassInBodyFrame(context))))
    return properties


def _rotation_hand(rud_rad, fe_rad):
    """R_0Hand = Rz(rud) Ry(-fe): the hand body (and the fixed-axis exo hand link)."""
    c3, s3 = np.cos(rud_rad), np.sin(rud_rad)
    c4, s4 = np.cos(fe_rad), np.sin(fe_rad)
    R = np.empty(rud_rad.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 0, 2] = c3 * c4, -s3, -c3 * s4
    R[..., 1, 0], R[..., 1, 1], R[..., 1, 2] = s3 * c4, c3, -s3 * s4
    R[..., 2, 0], R[..., 2, 1], R[..., 2, 2] = s4, 0.0, c4
    return R


def evaluate_kinematic(system: WristExoPlant, motion: WristMotion, *, damping=True):
    """Kinematic level (robot-led): the design's compiled closed form over all samples.

    Hand strap: the cuffs' relative motion and the bushing law (damping optional: the
    quasi-static level leaves it out). Motors: statics of the exo chain against the
    strap's reaction and the links' weight. Forearm: the rigid mount's load.
    """
    if system.mode != "robot-led":
        raise ValueError("the kinematic level needs mode robot-led (human-led has passive "
                         "degrees of freedom: use quasi-static or dynamic)")
    settings = system.settings
    strap = settings.hand_strap
    damping_constants = (np.asarray(strap.force_damping_n_s_per_m()) if damping
                         else np.zeros(3))
    properties = _exo_mass_properties(system)
    n = motion.samples
    hand = StrapLoads(np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3)))
    mount_force = np.empty((n, 3))
    torques = np.empty((n, len(system.exo_joints)))
    system.design.robot_led_kinematics(
        motion, centre_mm=system.exo_centre_mm,
        hand_cuff_m=settings.anthropometry.hand_cuff_mm * 1e-3,
        stiffness_n_per_m=np.asarray(strap.force_stiffness_n_per_m()),
        damping_n_s_per_m=damping_constants, mass_properties=properties,
        gravity_m_s2=np.asarray(settings.gravity_in_forearm_m_s2, dtype=float),
        out=(hand.displacement_m, hand.force_n, hand.torque_nm, torques, mount_force))
    zeros = np.zeros((n, 3))
    forearm = StrapLoads(displacement_m=zeros, force_n=mount_force, torque_nm=zeros)
    exo_angles = system.design.robot_led_joint_angles(motion.rud_rad, motion.fe_rad)
    return EvaluationResult(level="kinematic" if damping else "quasi-static", hand=hand,
                            forearm=forearm, exo_angles_rad=exo_angles,
                            exo_torques_nm=torques, diagnostics={})


def drake_strap_sample(system: WristExoPlant, context, bushing, frame_A, frame_C):
    """Drake's view of one strap in one context: (p_AC_A, force, torque), the force and
    torque on C about Co in A's axes (Drake 1.51 returns them expressed in C)."""
    X_AC = system.plant.CalcRelativeTransform(context, frame_A, frame_C)
    R_AC = X_AC.rotation().matrix()
    F_C_C = bushing.CalcBushingSpatialForceOnFrameC(context)
    return X_AC.translation(), R_AC @ F_C_C.translational(), R_AC @ F_C_C.rotational()


def evaluate_with_drake_per_sample(system: WristExoPlant, motion: WristMotion,
                                   exo_angles_rad=None, exo_rates_rad_s=None,
                                   X_ForearmExoBase=None):
    """Drake's own evaluation, one sample at a time: the oracle for the closed forms.

    Sets every joint in a plant context and asks Drake for the cuffs' relative pose
    (CalcRelativeTransform), the bushing force and the generalized forces the motors
    must supply (inverse dynamics at zero acceleration, minus inertia: statics).
    """
    plant = system.plant
    context = plant.CreateDefaultContext()
    configure_context(system, context)
    if exo_angles_rad is None:
        exo_angles_rad = system.design.robot_led_joint_angles(motion.rud_rad, motion.fe_rad)
        exo_rates_rad_s = system.design.robot_led_joint_angles(motion.rud_rate_rad_s,
                                                               motion.fe_rate_rad_s)
    A, C = system.frame("exo_hand_cuff"), system.frame("human_hand_cuff")
    n = motion.samples
    p = np.empty((n, 3))
    f = np.empty((n, 3))
    t = np.empty((n, 3))
    torques = np.empty((n, len(system.exo_joints)))
    forces = MultibodyForces(plant)
    for i in range(n):
        set_human_joints(system, context, motion.d2_mm[i], motion.rud_rad[i], motion.fe_rad[i],
                         motion.d2_rate_mm_s[i], motion.rud_rate_rad_s[i], motion.fe_rate_rad_s[i])
        set_exo_joints(system, context, exo_angles_rad[i], exo_rates_rad_s[i])
        if X_ForearmExoBase is not None:
            plant.SetFreeBodyPose(context, plant.GetBodyByName(system.design.base_body,
                                                               system.exo), X_ForearmExoBase[i])
        p[i], f[i], t[i] = drake_strap_sample(system, context, system.hand_strap, A, C)
        plant.CalcForceElementsContribution(context, forces)
        # Statics: generalized forces of gravity and straps, without the velocity
        # terms' inertia (Coriolis) which the kinematic level leaves out too.
        generalized = plant.CalcGeneralizedForces(context, forces)
        for j, joint in enumerate(system.exo_joints):
            torques[i, j] = -generalized[joint.velocity_start()]
    hand = StrapLoads(displacement_m=p, force_n=f, torque_nm=t)
    zeros = np.zeros_like(p)
    return EvaluationResult(level="drake-per-sample", hand=hand,
                            forearm=StrapLoads(zeros, zeros, zeros),
                            exo_angles_rad=np.asarray(exo_angles_rad),
                            exo_torques_nm=torques, diagnostics={})
