"""The Drake engine: models, the three evaluation levels and their oracles."""

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings as hypothesis_settings, strategies as st
from pydrake.math import RigidTransform, RotationMatrix

from misalign import wrist
from misalign.d2 import ConstantD2
from misalign.designs import design_by_name
from misalign.evaluation import (EvaluationError, evaluate_kinematic,
                                 evaluate_with_drake_per_sample)
from misalign.motion import WristMotion, wrist_motion
from misalign.plant import configure_context, set_human_joints
from misalign.protocol import ProtocolSettings, protocol_trajectory
from misalign.quasistatic import equilibrium_at_start, solve_quasi_static
from misalign.simulation import choose_time_step, simulate

from conftest import make_system

FIXED_AXIS = design_by_name("fixed_axis")
angles_rad = st.floats(min_value=np.radians(-60), max_value=np.radians(70))
rud_angles_rad = st.floats(min_value=np.radians(-20), max_value=np.radians(30))


@pytest.fixture(scope="module")
def robot_led(settings):
    return make_system(settings, "robot-led")


@pytest.fixture(scope="module")
def human_led(settings):
    return make_system(settings, "human-led")


@hypothesis_settings(max_examples=40, deadline=None)
@given(d2_mm=st.floats(min_value=5.0, max_value=30.0), rud=rud_angles_rad, fe=angles_rad,
       a4_mm=st.floats(min_value=150.0, max_value=210.0))
def test_sdf_chain_reproduces_the_dh_forward_kinematics(settings, d2_mm, rud, fe, a4_mm):
    settings = dataclasses.replace(settings, anthropometry=dataclasses.replace(
        settings.anthropometry, a4_mm=a4_mm))
    system = make_system(settings, "robot-led")
    context = system.plant.CreateDefaultContext()
    configure_context(system, context)
    set_human_joints(system, context, d2_mm, rud, fe)
    X_0Fingertip = system.plant.CalcRelativeTransform(
        context, system.plant.world_frame(), system.frame("fingertip")).GetAsMatrix4()
    X_05 = wrist.forward_kinematics(d2_mm, rud, fe, a4_mm)
    # Drake works in metres; 1e-12 m is float round-off on a 0.2 m chain.
    np.testing.assert_allclose(X_0Fingertip[:3, :3], X_05[:3, :3], atol=1e-12)
    np.testing.assert_allclose(1e3 * X_0Fingertip[:3, 3], X_05[:3, 3], atol=1e-9)


def test_robot_led_hand_displacement_is_exactly_the_centre_error(robot_led, protocol_motion):
    result = evaluate_kinematic(robot_led, protocol_motion)
    magnitude_mm = 1e3 * np.linalg.norm(result.hand.displacement_m, axis=1)
    expected_mm = np.abs(protocol_motion.d2_mm - robot_led.exo_centre_mm)
    # Same rotation on both sides cancels exactly; only round-off (1e-12 mm) remains.
    np.testing.assert_allclose(magnitude_mm, expected_mm, rtol=0, atol=1e-12)
    assert expected_mm.max() > 2.0  # the test motion really moves the centre


@hypothesis_settings(max_examples=30, deadline=None)
@given(d2_mm=st.floats(min_value=5.0, max_value=30.0), rud=rud_angles_rad, fe=angles_rad,
       centre_mm=st.floats(min_value=10.0, max_value=25.0))
def test_displacement_magnitude_is_invariant_to_posture(settings, d2_mm, rud, fe, centre_mm):
    """Physical invariant: the fixed-axis strap offset depends on d2 - c only."""
    system = make_system(settings, "robot-led", centre_mm=centre_mm)
    motion = WristMotion(*(np.full(1, v) for v in (0.0, d2_mm, rud, fe, 0.0, 0.0, 0.0)),
                         d2_source="test")
    result = evaluate_kinematic(system, motion)
    assert np.isclose(1e3 * np.linalg.norm(result.hand.displacement_m[0]),
                      abs(d2_mm - centre_mm), rtol=1e-12, atol=1e-12)
    # Stiffness along the limb is the weakest: |f| between the two stiffnesses x |r|.
    k_axial = 1e3 * system.settings.hand_strap.axial_stiffness_n_per_mm
    k_across = 1e3 * system.settings.hand_strap.transverse_stiffness_n_per_mm
    force = np.linalg.norm(result.hand.force_n[0])
    distance = np.linalg.norm(result.hand.displacement_m[0])
    assert k_axial * distance * (1 - 1e-12) <= force <= k_across * distance * (1 + 1e-12)


def test_perfect_alignment_gives_zero_displacement_and_force(robot_led, protocol_motion):
    aligned = wrist_motion(protocol_motion.time_s, protocol_motion.rud_rad,
                           protocol_motion.fe_rad, d2_model=ConstantD2(robot_led.exo_centre_mm))
    result = evaluate_kinematic(robot_led, aligned)
    assert np.all(result.hand.displacement_m == 0.0)
    assert np.all(result.hand.force_n == 0.0)
    drake = evaluate_with_drake_per_sample(robot_led, aligned)
    # Drake's own chain closes to round-off on a 0.08 m lever.
    assert np.abs(drake.hand.displacement_m).max() < 1e-15
    assert np.abs(drake.hand.force_n).max() < 1e-11


def test_vectorised_kinematic_level_equals_drake_per_sample(robot_led, protocol_motion):
    fast = evaluate_kinematic(robot_led, protocol_motion)
    drake = evaluate_with_drake_per_sample(robot_led, protocol_motion)
    # Two implementations of the same arithmetic: agreement to ~1e-12 of the scale.
    np.testing.assert_allclose(fast.hand.displacement_m, drake.hand.displacement_m,
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(fast.hand.force_n, drake.hand.force_n, rtol=0, atol=1e-11)
    np.testing.assert_allclose(fast.hand.torque_nm, drake.hand.torque_nm, rtol=0, atol=1e-13)
    np.testing.assert_allclose(fast.exo_torques_nm, drake.exo_torques_nm, rtol=0, atol=1e-12)
    assert np.abs(drake.hand.force_n).max() > 5.0


def _base_poses(result):
    from scipy.spatial.transform import Rotation
    R = Rotation.from_rotvec(result.diagnostics["base_rotation_vector_rad"]).as_matrix()
    return [RigidTransform(RotationMatrix(R[i]), p)
            for i, p in enumerate(result.diagnostics["base_translation_m"])]


def test_quasi_static_balance_is_an_equilibrium_of_drakes_plant(human_led, protocol_motion):
    result = solve_quasi_static(human_led, protocol_motion)
    every_tenth = slice(None, None, 10)
    at_rest = WristMotion(protocol_motion.time_s[every_tenth],
                          protocol_motion.d2_mm[every_tenth],
                          protocol_motion.rud_rad[every_tenth],
                          protocol_motion.fe_rad[every_tenth],
                          *(np.zeros_like(protocol_motion.time_s[every_tenth]),) * 3,
                          d2_source="test")
    angles = result.exo_angles_rad[every_tenth]
    drake = evaluate_with_drake_per_sample(
        human_led, at_rest, exo_angles_rad=angles, exo_rates_rad_s=np.zeros_like(angles),
        X_ForearmExoBase=_base_poses(result)[every_tenth])
    # Our vectorised bushing law against Drake's LinearBushingRollPitchYaw.
    np.testing.assert_allclose(result.hand.displacement_m[every_tenth],
                               drake.hand.displacement_m, atol=1e-15)
    np.testing.assert_allclose(result.hand.force_n[every_tenth], drake.hand.force_n,
                               atol=1e-11)
    np.testing.assert_allclose(result.hand.torque_nm[every_tenth], drake.hand.torque_nm,
                               atol=1e-13)
    # Drake's generalized forces on the passive joints vanish at our balance: the
    # Newton tolerance is 1e-6 N on forces and 5e-8 N m on moments.
    assert np.abs(drake.exo_torques_nm).max() < 1e-7
    # The hand drags the device: both straps carry load and the exo angles lag.
    assert np.abs(result.forearm.force_n).max() > 1.0
    assert np.abs(result.exo_angles_rad - np.stack(
        [protocol_motion.rud_rad, protocol_motion.fe_rad], axis=1)).max() > 1e-4


def _slow_motion(d2_model):
    # One 10 deg-extension to 30 deg-flexion cycle in 12 s: a slow, smooth motion.
    settings = ProtocolSettings(duration_s=12.0, cycles=1, sample_rate_hz=50.0)
    time_s, rud_deg, fe_deg = protocol_trajectory(settings)
    return wrist_motion(time_s, np.radians(rud_deg), np.radians(fe_deg), d2_model=d2_model)


def test_dynamic_agrees_with_quasi_static_on_a_slow_motion(settings, human_led):
    from conftest import linear_d2
    motion = _slow_motion(linear_d2)
    quasi = solve_quasi_static(human_led, motion)
    base, angles = equilibrium_at_start(settings=settings, design=FIXED_AXIS,
                                        exo_centre_mm=18.0, motion=motion)
    dynamic = simulate(design=FIXED_AXIS, mode="human-led", settings=settings,
                       exo_centre_mm=18.0, motion=motion, initial_base_pose=base,
                       initial_exo_angles_rad=angles)
    # Slow motion: inertia (0.45 kg x < 0.1 m/s^2) and strap damping (20 N s/m x
    # ~2 mm/s) add well under 0.1 N; displacements agree within 20 um.
    np.testing.assert_allclose(dynamic.hand.displacement_m, quasi.hand.displacement_m,
                               atol=20e-6)
    np.testing.assert_allclose(dynamic.hand.force_n, quasi.hand.force_n, atol=0.1)
    np.testing.assert_allclose(dynamic.forearm.force_n, quasi.forearm.force_n, atol=0.1)
    assert np.abs(quasi.hand.force_n).max() > 1.0


def test_dynamic_robot_led_tracks_the_kinematic_level(settings, robot_led):
    from conftest import linear_d2
    motion = _slow_motion(linear_d2)
    kinematic = evaluate_kinematic(robot_led, motion)
    dynamic = simulate(design=FIXED_AXIS, mode="robot-led", settings=settings,
                       exo_centre_mm=18.0, motion=motion)
    # PD tracking of the prescribed joints (1e7 N/m, 1e5 N m/rad) leaves ~1 um.
    np.testing.assert_allclose(dynamic.hand.displacement_m, kinematic.hand.displacement_m,
                               atol=5e-6)
    np.testing.assert_allclose(dynamic.hand.force_n, kinematic.hand.force_n, atol=0.05)


def test_time_step_above_the_strap_stability_limit_is_refused():
    with pytest.raises(ValueError, match="stability"):
        choose_time_step(limit_s=0.005, requested_s=0.006)
    assert choose_time_step(limit_s=0.005) < 0.005


def test_a_diverging_simulation_is_reported(settings):
    from conftest import linear_d2
    motion = _slow_motion(linear_d2)
    unstable = dataclasses.replace(settings, time_step_s=0.02)  # ~3x the limit
    with pytest.raises(EvaluationError, match="diverged"):
        simulate(design=FIXED_AXIS, mode="human-led", settings=unstable,
                 exo_centre_mm=18.0, motion=motion, check_stability=False)


@hypothesis_settings(max_examples=25, deadline=None)
@given(offset_mm=st.floats(min_value=-5.0, max_value=5.0),
       rud=st.floats(min_value=np.radians(-15), max_value=np.radians(25)),
       fe=st.floats(min_value=np.radians(-40), max_value=np.radians(60)),
       gravity_direction=st.tuples(*(st.floats(min_value=-1.0, max_value=1.0),) * 3).filter(
           lambda v: np.linalg.norm(v) > 0.1))
def test_straps_carry_exactly_the_devices_weight_at_balance(settings, offset_mm, rud, fe,
                                                            gravity_direction):
    """Physical invariant: at human-led balance the straps' forces on the limb add up to
    the device's weight, whatever the posture, the misalignment or gravity's direction.
    Drake evaluates the forces (independent of the kernel that found the balance)."""
    gravity = 9.81 * np.asarray(gravity_direction) / np.linalg.norm(gravity_direction)
    settings = dataclasses.replace(settings, gravity_in_forearm_m_s2=tuple(gravity))
    system = make_system(settings, "human-led")
    motion = WristMotion(*(np.full(1, v) for v in (0.0, 18.0 + offset_mm, rud, fe,
                                                   0.0, 0.0, 0.0)), d2_source="test")
    result = solve_quasi_static(system, motion)
    plant = system.plant
    context = plant.CreateDefaultContext()
    configure_context(system, context)
    set_human_joints(system, context, motion.d2_mm[0], rud, fe)
    for joint, angle in zip(system.exo_joints, result.exo_angles_rad[0]):
        joint.set_angle(context, angle)
    plant.SetFreeBodyPose(context, plant.GetBodyByName("exo_base", system.exo),
                          _base_poses(result)[0])
    total_on_limb = np.zeros(3)
    for bushing in (system.hand_strap, system.forearm_strap):
        frame_C = bushing.frameC()
        R_WC = frame_C.CalcPoseInWorld(context).rotation().matrix()
        total_on_limb += R_WC @ bushing.CalcBushingSpatialForceOnFrameC(context).translational()
    weight = sum(getattr(settings.exo, name) for name in
                 ("base_mass_kg", "gimbal_mass_kg", "hand_link_mass_kg")) * gravity
    # Newton stops below 1e-6 N of residual force.
    np.testing.assert_allclose(total_on_limb, weight, atol=5e-6)
