"""Exoskeleton designs: the registry the study, the comparison and the viewer draw from.

A design is an SDFormat model in ``models/`` plus what the engine needs to know about
it: its base body, its joints, how its parameters (joint centre, cuff position) are set
in a plant context, the joint angles it takes when it drives the wrist (robot-led), and
a vectorised closed form of its cuffs' relative motion for the kinematic level. The
closed form is checked against Drake's own per-sample evaluation of the same plant in
the tests, so a new design brings both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

R_BodyCuff = RotationMatrix.MakeXRotation(np.pi / 2)


@dataclass(frozen=True)
class CuffMotion:
    """Motion of a limb cuff frame C relative to the exo cuff frame A, per sample.

    ``p_AC_A_m``: position of Co from Ao expressed in A (N, 3), metres;
    ``v_AC_A_m_s``: time derivative of those components (N, 3), m/s;
    ``R_AC``: relative rotation (N, 3, 3), or None when it is the identity;
    ``w_AC_A_rad_s``: relative angular velocity expressed in A (N, 3), or None for zero.
    """

    p_AC_A_m: np.ndarray
    v_AC_A_m_s: np.ndarray
    R_AC: np.ndarray | None = None
    w_AC_A_rad_s: np.ndarray | None = None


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

    def exo_kinematics(self, R_0Base, p_0Base_m, angles_rad, *, centre_mm, hand_cuff_mm,
                       forearm_cuff_mm, coms_m):
        """Poses of the exo's cuff frames, its bodies' centres of mass and its joint axes
        for a floating base (R_0Base (N,3,3), p_0Base_m (N,3)) and joint angles (N,2).

        Returns a dict: ``forearm_cuff`` and ``hand_cuff`` as (R_0A, p_0A), ``coms``
        (one (N,3) per body in body_names order) and ``joints``, one (axis_0 (N,3),
        point_0 (N,3), indices of the bodies it carries) per joint in joint_names order.
        """
        centre = R_0Base[..., :, 0] * (centre_mm * 1e-3) + p_0Base_m
        R_0Gimbal = np.matmul(R_0Base, _rotation_z(angles_rad[:, 0]))
        R_0Link = np.matmul(R_0Gimbal, _rotation_y(-angles_rad[:, 1]))
        R_forearm_cuff = np.stack([R_0Base[..., 0], R_0Base[..., 2], -R_0Base[..., 1]], axis=-1)
        p_forearm_cuff = p_0Base_m - R_0Base[..., :, 0] * (forearm_cuff_mm * 1e-3)
        R_hand_cuff = np.stack([R_0Link[..., 0], R_0Link[..., 2], -R_0Link[..., 1]], axis=-1)
        p_hand_cuff = centre + R_0Link[..., :, 0] * (hand_cuff_mm * 1e-3)
        com_base, com_gimbal, com_link = coms_m
        coms = (p_0Base_m + R_0Base @ com_base, centre + R_0Gimbal @ com_gimbal,
                centre + R_0Link @ com_link)
        joints = ((R_0Base[..., :, 2], centre, (1, 2)), (-R_0Gimbal[..., :, 1], centre, (2,)))
        return {"forearm_cuff": (R_forearm_cuff, p_forearm_cuff),
                "hand_cuff": (R_hand_cuff, p_hand_cuff), "coms": coms, "joints": joints,
                "strap_bodies": {"forearm_cuff": 0, "hand_cuff": 2}}


def _rotation_z(angle):
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros(angle.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s, s, c, 1.0
    return R


def _rotation_y(angle):
    c, s = np.cos(angle), np.sin(angle)
    R = np.zeros(angle.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 2], R[..., 2, 0], R[..., 2, 2], R[..., 1, 1] = c, s, -s, c, 1.0
    return R


DESIGNS = {design.name: design for design in (FixedAxisDesign(),)}


def design_by_name(name) -> Design:
    try:
        return DESIGNS[name]
    except KeyError:
        raise ValueError(f"unknown design {name!r} (known: {', '.join(sorted(DESIGNS))})") from None
