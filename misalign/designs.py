"""Exoskeleton designs: the registry the study, the comparison and the viewer draw from.

A design is an SDFormat model in ``models/`` plus what the engine needs to know about
it: its base body, its joints, how its parameters (joint centre, cuff position) are set
in a plant context, the joint angles it takes when it drives the wrist (robot-led), a
compiled closed form of its cuffs' motion and motor statics for the kinematic level, and
its human-led balance for the quasi-static level. Both are checked against Drake's own
evaluation of the same plant in the tests, so a new design brings them with its tests.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

# The cuff frames turn the body axes so that X runs along the limb, Y is volar
# (palmar) and Z radial: roll by +90 deg about the limb axis.
R_BodyCuff = RotationMatrix.MakeXRotation(np.pi / 2)


class Design:
    """Interface of a design; see FixedAxisDesign for the first one."""

    name: str
    description: str
    model_url: str
    base_body: str
    body_names: tuple
    joint_names: tuple

    def configure_context(self, plant, model_instance, context, *, centre_mm, hand_cuff_mm):
        raise NotImplementedError

    def robot_led_joint_angles(self, rud_rad, fe_rad):
        """Exo joint angles (N, len(joint_names)) when the device drives the wrist."""
        raise NotImplementedError

    def robot_led_kinematics(self, motion, *, centre_mm, hand_cuff_m, stiffness_n_per_m,
                             damping_n_s_per_m, mass_properties, gravity_m_s2, out):
        """Kinematic level's closed form, robot-led: fills ``out`` = (hand displacement,
        hand force, hand torque about the cuff centre, motor torques, mount force)."""
        raise NotImplementedError

    def human_led_balance(self, motion, *, cuffs, centre_mm, settings, mass_properties,
                          moment_scale_m, tolerance, max_iterations, step, out):
        """Quasi-static human-led balance: fills ``out`` = (states (N, 6 + joints),
        hand and forearm strap rows (N, 3, 3), iterations (N,)); returns the first
        sample that did not converge or -1."""
        raise NotImplementedError


class FixedAxisDesign(Design):
    """The fixed-axis 2-DOF wrist exoskeleton that ignores d2.

    Its RUD and FE axes meet at a fixed centre c on the forearm axis and are parallel
    to the human's. Driving its joints with the wrist's angles rotates its hand cuff
    exactly as the hand's cuff rotates, so robot-led the two cuffs never turn relative
    to each other; they are offset by the centre's error alone, (d2 - c) along X0:

        p_AC_A = R_0A^T X0 (d2 - c) = [cos b3 cos b4, -cos b3 sin b4, sin b3] (d2 - c)

    in the cuff axes (axial, normal/palmar, lateral/radial), whatever the cuff's place.
    """

    name = "fixed_axis"
    description = "fixed-axis 2-DOF exoskeleton (RUD + FE about one fixed centre, ignores d2)"
    model_url = "package://misalign/fixed_axis_exo.sdf"
    base_body = "exo_base"
    body_names = ("exo_base", "exo_gimbal", "exo_hand_link")
    joint_names = ("exo_rud", "exo_fe")

    def configure_context(self, plant, model_instance, context, *, centre_mm, hand_cuff_mm):
        X_BaseCentre = RigidTransform([centre_mm * 1e-3, 0.0, 0.0])
        plant.GetFrameByName("centre", model_instance).SetPoseInParentFrame(
            context, X_BaseCentre)
        joint = plant.GetJointByName("exo_rud", model_instance)
        joint.frame_on_parent().SetPoseInParentFrame(context, X_BaseCentre)
        plant.GetFrameByName("hand_cuff", model_instance).SetPoseInParentFrame(
            context, RigidTransform(R_BodyCuff, [hand_cuff_mm * 1e-3, 0.0, 0.0]))

    def robot_led_joint_angles(self, rud_rad, fe_rad):
        return np.stack([rud_rad, fe_rad], axis=-1)

    def robot_led_kinematics(self, motion, *, centre_mm, hand_cuff_m, stiffness_n_per_m,
                             damping_n_s_per_m, mass_properties, gravity_m_s2, out):
        from misalign.kernels import fixed_axis_robot_led
        (m_base, _), (m_gimbal, com_gimbal), (m_link, com_link) = mass_properties
        fixed_axis_robot_led(
            *(np.ascontiguousarray(getattr(motion, name), dtype=float) for name in
              ("d2_mm", "rud_rad", "fe_rad", "d2_rate_mm_s", "rud_rate_rad_s",
               "fe_rate_rad_s")),
            float(centre_mm), float(hand_cuff_m), stiffness_n_per_m, damping_n_s_per_m,
            float(m_link), np.asarray(com_link, dtype=float), float(m_gimbal),
            np.asarray(com_gimbal, dtype=float), float(m_base + m_gimbal + m_link),
            gravity_m_s2, *out)

    def human_led_balance(self, motion, *, cuffs, centre_mm, settings, mass_properties,
                          moment_scale_m, tolerance, max_iterations, step, out):
        from misalign.kernels import fixed_axis_human_led_balance
        anthropometry = settings.anthropometry
        R_hand, p_hand = cuffs["hand_cuff"]
        R_forearm, p_forearm = cuffs["forearm_cuff"]
        return fixed_axis_human_led_balance(
            np.ascontiguousarray(motion.rud_rad, dtype=float),
            np.ascontiguousarray(motion.fe_rad, dtype=float), R_hand, p_hand, R_forearm,
            p_forearm, centre_mm * 1e-3, anthropometry.hand_cuff_mm * 1e-3,
            anthropometry.forearm_cuff_mm * 1e-3,
            np.array([m for m, _ in mass_properties]),
            np.array([c for _, c in mass_properties]),
            np.asarray(settings.gravity_in_forearm_m_s2, dtype=float),
            np.asarray(settings.hand_strap.torque_stiffness_nm_per_rad()),
            np.asarray(settings.hand_strap.force_stiffness_n_per_m()),
            np.asarray(settings.forearm_strap.torque_stiffness_nm_per_rad()),
            np.asarray(settings.forearm_strap.force_stiffness_n_per_m()),
            moment_scale_m, tolerance, max_iterations, step, *out)


DESIGNS = {design.name: design for design in (FixedAxisDesign(),)}


def design_by_name(name) -> Design:
    try:
        return DESIGNS[name]
    except KeyError:
        raise ValueError(f"unknown design {name!r} (known: {', '.join(sorted(DESIGNS))})") from None
