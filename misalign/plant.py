"""Drake MultibodyPlant of the human wrist strapped to an exoskeleton design.

The human model (``models/human_wrist.sdf``) is the paper's chain: the forearm welded to
the world (the world frame *is* the paper's {0}), a prismatic d2 along X0, revolute RUD
and FE, the hand. The design's model is added beside it and joined through compliant
cuffs, ``LinearBushingRollPitchYaw`` force elements between each exo cuff frame (A) and
the limb's cuff frame (C):

* robot-led: the exo base is welded to the forearm, its joints are driven; only the
  hand strap is compliant.
* human-led: the exo joints are passive and its base floats on a forearm strap.

Geometry and inertia from the study settings (a4, cuff positions, exo centre, masses)
are plant parameters: ``configure_context`` writes them into a context, so the SDF files
stay the single description of the mechanism and are never edited per study.
"""

from __future__ import annotations

import importlib.resources
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import LinearBushingRollPitchYaw, SpatialInertia

from misalign.designs import Design, R_BodyCuff
from misalign.settings import StrapSettings, StudySettings

HUMAN_MODEL_URL = "package://misalign/human_wrist.sdf"
HUMAN_JOINT_NAMES = ("d2", "rud", "fe")



def models_directory() -> str:
    """Directory of the shipped SDFormat files, from a checkout or an installed wheel."""
    return str(importlib.resources.files("misalign.models"))


def make_parser(plant: MultibodyPlant) -> Parser:
    """A Parser that resolves ``package://misalign/...`` to the shipped models."""
    parser = Parser(plant)
    if not parser.package_map().Contains("misalign"):
        parser.package_map().Add("misalign", models_directory())
    return parser


@dataclass
class WristExoPlant:
    """Handles into one finalized plant of the human wrist and an exoskeleton."""

    plant: MultibodyPlant
    design: Design
    mode: str
    settings: StudySettings
    exo_centre_mm: float
    human: object
    exo: object
    human_joints: tuple
    exo_joints: tuple
    hand_strap: LinearBushingRollPitchYaw
    forearm_strap: LinearBushingRollPitchYaw | None
    frames: dict

    def frame(self, name):
        return self.frames[name]


def _add_strap(plant, frame_A, frame_C, strap: StrapSettings):
    return plant.AddForceElement(LinearBushingRollPitchYaw(
        frame_A, frame_C,
        torque_stiffness_constants=np.array(strap.torque_stiffness_nm_per_rad()),
        torque_damping_constants=np.array(strap.torque_damping_nm_s_per_rad()),
        force_stiffness_constants=np.array(strap.force_stiffness_n_per_m()),
        force_damping_constants=np.array(strap.force_damping_n_s_per_m())))


def add_wrist_and_exo(plant: MultibodyPlant, *, design: Design, mode: str,
                      settings: StudySettings, exo_centre_mm: float) -> WristExoPlant:
    """Parse the human and the design into ``plant``, join them, and finalize it."""
    parser = make_parser(plant)
    (human,) = parser.AddModels(url=HUMAN_MODEL_URL)
    (exo,) = parser.AddModels(url=design.model_url)
    forearm = plant.GetBodyByName("forearm", human)
    plant.WeldFrames(plant.world_frame(), forearm.body_frame())
    exo_base = plant.GetBodyByName(design.base_body, exo)
    human_joints = tuple(plant.GetJointByName(name, human) for name in HUMAN_JOINT_NAMES)
    exo_joints = tuple(plant.GetJointByName(name, exo) for name in design.joint_names)

    rotor_inertia = settings.exo.joint_rotor_inertia_kg_m2
    if mode == "robot-led":
        plant.WeldFrames(forearm.body_frame(), exo_base.body_frame())
    else:
        for joint in exo_joints:
            joint.set_default_damping(settings.exo.joint_damping_nm_s_per_rad)
            if rotor_inertia == 0.0:
                # Passive joints: no motors at all.
                plant.RemoveJointActuator(plant.get_joint_actuator(_actuator_index(plant, joint)))
    if rotor_inertia > 0.0:
        # A geared motor left in the device: its reflected inertia stays, and human-led
        # it is back-driven with no command (zero actuation, see misalign.simulation).
        for joint in exo_joints:
            actuator = plant.get_joint_actuator(_actuator_index(plant, joint))
            actuator.set_default_rotor_inertia(rotor_inertia)
            actuator.set_default_gear_ratio(1.0)
    frames = {
        "human_hand_cuff": plant.GetFrameByName("hand_cuff", human),
        "human_forearm_cuff": plant.GetFrameByName("forearm_cuff", human),
        "fingertip": plant.GetFrameByName("fingertip", human),
        "exo_hand_cuff": plant.GetFrameByName("hand_cuff", exo),
        "exo_forearm_cuff": plant.GetFrameByName("forearm_cuff", exo),
        "exo_centre": plant.GetFrameByName("centre", exo),
        "hand": plant.GetBodyByName("hand", human).body_frame(),
        "carpus": plant.GetBodyByName("carpus", human).body_frame(),
    }
    hand_strap = _add_strap(plant, frames["exo_hand_cuff"], frames["human_hand_cuff"],
                            settings.hand_strap)
    forearm_strap = None
    if mode == "human-led":
        forearm_strap = _add_strap(plant, frames["exo_forearm_cuff"],
                                   frames["human_forearm_cuff"], settings.forearm_strap)
    plant.mutable_gravity_field().set_gravity_vector(
        np.array(settings.gravity_in_forearm_m_s2))
    plant.Finalize()
    return WristExoPlant(plant=plant, design=design, mode=mode, settings=settings,
                         exo_centre_mm=exo_centre_mm, human=human, exo=exo,
                         human_joints=human_joints, exo_joints=exo_joints,
                         hand_strap=hand_strap, forearm_strap=forearm_strap, frames=frames)


def _actuator_index(plant, joint):
    for index in plant.GetJointActuatorIndices():
        if plant.get_joint_actuator(index).joint().index() == joint.index():
            return index
    raise KeyError(f"joint {joint.name()} has no actuator")


def _scale_mass(body, context, mass_kg):
    default = body.default_spatial_inertia()
    scaled = SpatialInertia(mass=mass_kg, p_PScm_E=default.get_com(),
                            G_SP_E=default.get_unit_inertia())
    body.SetSpatialInertiaInBodyFrame(context, scaled)


def configure_context(system: WristExoPlant, context):
    """Write the study's geometry and masses into a plant context (plant parameters)."""
    plant, anthropometry = system.plant, system.settings.anthropometry
    m = 1e-3
    system.frames["fingertip"].SetPoseInParentFrame(
        context, RigidTransform(R_BodyCuff, [anthropometry.a4_mm * m, 0, 0]))
    system.frames["human_hand_cuff"].SetPoseInParentFrame(
        context, RigidTransform(R_BodyCuff, [anthropometry.hand_cuff_mm * m, 0, 0]))
    system.frames["human_forearm_cuff"].SetPoseInParentFrame(
        context, RigidTransform(R_BodyCuff, [-anthropometry.forearm_cuff_mm * m, 0, 0]))
    system.frames["exo_forearm_cuff"].SetPoseInParentFrame(
        context, RigidTransform(R_BodyCuff, [-anthropometry.forearm_cuff_mm * m, 0, 0]))
    system.design.configure_context(plant, system.exo, context,
                                    centre_mm=system.exo_centre_mm,
                                    hand_cuff_mm=anthropometry.hand_cuff_mm)
    set_exo_masses(plant, system.exo, context, system.design, system.settings)


def set_exo_masses(plant, exo, context, design, settings: StudySettings):
    """The exo bodies' masses from the settings (inertia scaled with the mass)."""
    masses = settings.exo
    for body_name, mass_kg in zip(design.body_names,
                                  (masses.base_mass_kg, masses.gimbal_mass_kg,
                                   masses.hand_link_mass_kg)):
        _scale_mass(plant.GetBodyByName(body_name, exo), context, mass_kg)


def set_human_joints(system: WristExoPlant, context, d2_mm, rud_rad, fe_rad,
                     d2_rate_mm_s=0.0, rud_rate_rad_s=0.0, fe_rate_rad_s=0.0):
    """Set the human chain's joint positions and rates (mm, rad) in a plant context."""
    d2, rud, fe = system.human_joints
    d2.set_translation(context, d2_mm * 1e-3)
    d2.set_translation_rate(context, d2_rate_mm_s * 1e-3)
    rud.set_angle(context, rud_rad)
    rud.set_angular_rate(context, rud_rate_rad_s)
    fe.set_angle(context, fe_rad)
    fe.set_angular_rate(context, fe_rate_rad_s)


def set_exo_joints(system: WristExoPlant, context, angles_rad, rates_rad_s=(0.0, 0.0)):
    for joint, angle, rate in zip(system.exo_joints, angles_rad, rates_rad_s):
        joint.set_angle(context, angle)
        joint.set_angular_rate(context, rate)
