"""Dynamic level: Drake's Simulator with inertia, gravity and the compliant straps.

The human joints follow the recorded motion through stiff PD control (SAP's implicit PD
actuators; TAMSI would silently ignore the gains), so the hand moves as recorded
whatever the straps push. Robot-led, the exo motors track the same angles the same way;
human-led, the exo has no motors and is dragged through its straps.

SAP treats bushings explicitly: a light body on a stiff strap is only stable for a time
step below 2/omega_max, omega_max being the highest natural frequency of the
strap-and-link system. ``strap_stability_limit_s`` computes it from Drake's mass matrix
and a finite-difference strap stiffness; the step is chosen below it, a requested step
above it is refused, and a run whose state stops being finite or whose straps stretch
past any physical amount is reported as diverged, never returned.
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.plant import (AddMultibodyPlant, MultibodyPlantConfig)
from pydrake.multibody.tree import MultibodyForces, PdControllerGains
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from misalign.evaluation import (EvaluationError, EvaluationResult, StrapLoads,
                                 _spatial_force_in_A)
from misalign.motion import WristMotion
from misalign.plant import (WristExoPlant, add_wrist_and_exo, configure_context,
                            set_exo_joints, set_human_joints)

# Stiff enough that strap loads of ~10 N move the prescribed joints by ~1 um / 10 urad,
# far below the millimetres being measured; SAP's implicit PD keeps them stable.
HUMAN_PRISMATIC_GAINS = (1e7, 1e4)
REVOLUTE_GAINS = (1e5, 1e2)
# Fraction of the explicit stability limit used when the step is chosen automatically.
STABILITY_SAFETY = 0.5
# A strap stretched this far has left the physics the bushing models (divergence).
DIVERGED_STRETCH_M = 0.05


def build_dynamic_diagram(*, design, mode, settings, exo_centre_mm, time_step_s, motion):
    """Diagram of the plant with PD-driven joints fed by the motion's desired states."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=time_step_s, discrete_contact_approximation="sap"),
        builder)
    system = add_wrist_and_exo(plant, design=design, mode=mode, settings=settings,
                               exo_centre_mm=exo_centre_mm)
    for index in plant.GetJointActuatorIndices():
        actuator = plant.get_joint_actuator(index)
        gains = (HUMAN_PRISMATIC_GAINS if actuator.joint().name() == "d2"
                 else REVOLUTE_GAINS)
        actuator.set_controller_gains(PdControllerGains(p=gains[0], d=gains[1]))
    time_s = motion.time_s
    human_desired = np.vstack([motion.d2_mm * 1e-3, motion.rud_rad, motion.fe_rad,
                               motion.d2_rate_mm_s * 1e-3, motion.rud_rate_rad_s,
                               motion.fe_rate_rad_s])
    source = builder.AddSystem(TrajectorySource(
        PiecewisePolynomial.FirstOrderHold(time_s, human_desired)))
    builder.Connect(source.get_output_port(), plant.get_desired_state_input_port(system.human))
    if mode == "robot-led":
        angles = design.robot_led_joint_angles(motion.rud_rad, motion.fe_rad)
        rates = design.robot_led_joint_angles(motion.rud_rate_rad_s, motion.fe_rate_rad_s)
        exo_source = builder.AddSystem(TrajectorySource(
            PiecewisePolynomial.FirstOrderHold(time_s, np.vstack([angles.T, rates.T]))))
        builder.Connect(exo_source.get_output_port(),
                        plant.get_desired_state_input_port(system.exo))
    diagram = builder.Build()
    return diagram, system, scene_graph


def strap_stability_limit_s(system: WristExoPlant, plant_context) -> float:
    """2 / omega_max of the strap springs on the plant's inertia at this configuration.

    K is the finite-difference Jacobian of the straps' generalized forces with respect
    to the velocities' configuration directions; omega_max^2 the largest eigenvalue of
    M^-1 K restricted to the degrees of freedom the straps act on.
    """
    plant = system.plant
    context = plant_context.Clone() if hasattr(plant_context, "Clone") else plant_context
    q0 = plant.GetPositions(context).copy()
    v_zero = np.zeros(plant.num_velocities())
    plant.SetVelocities(context, v_zero)
    forces = MultibodyForces(plant)

    def strap_generalized_forces():
        plant.CalcForceElementsContribution(context, forces)
        generalized = plant.CalcGeneralizedForces(context, forces)
        return generalized - plant.CalcGravityGeneralizedForces(context)

    base = strap_generalized_forces()
    stiffness = np.zeros((plant.num_velocities(), plant.num_velocities()))
    step = 1e-6
    for j in range(plant.num_velocities()):
        v = v_zero.copy()
        v[j] = 1.0
        qdot = plant.MapVelocityToQDot(context, v)
        plant.SetPositions(context, q0 + step * qdot)
        stiffness[:, j] = -(strap_generalized_forces() - base) / step
        plant.SetPositions(context, q0)
    mass = plant.CalcMassMatrix(context)
    active = np.flatnonzero(np.abs(stiffness).sum(axis=0) + np.abs(stiffness).sum(axis=1) > 0)
    if len(active) == 0:
        return np.inf
    K = 0.5 * (stiffness + stiffness.T)[np.ix_(active, active)]
    M = mass[np.ix_(active, active)]
    omega_squared = np.max(np.real(np.linalg.eigvals(np.linalg.solve(M, K))))
    return 2.0 / np.sqrt(max(omega_squared, 1e-300))


def _probe_limit(*, design, mode, settings, exo_centre_mm, motion):
    from pydrake.multibody.plant import MultibodyPlant
    plant = MultibodyPlant(0.0)
    system = add_wrist_and_exo(plant, design=design, mode=mode, settings=settings,
                               exo_centre_mm=exo_centre_mm)
    context = plant.CreateDefaultContext()
    configure_context(system, context)
    _set_initial_state(system, context, motion)
    return strap_stability_limit_s(system, context)


def _set_initial_state(system, context, motion, X_ForearmExoBase=None, exo_angles_rad=None):
    set_human_joints(system, context, motion.d2_mm[0], motion.rud_rad[0], motion.fe_rad[0],
                     motion.d2_rate_mm_s[0], motion.rud_rate_rad_s[0], motion.fe_rate_rad_s[0])
    angles = (exo_angles_rad if exo_angles_rad is not None else
              system.design.robot_led_joint_angles(motion.rud_rad[:1], motion.fe_rad[:1])[0])
    rates = system.design.robot_led_joint_angles(motion.rud_rate_rad_s[:1],
                                                 motion.fe_rate_rad_s[:1])[0]
    set_exo_joints(system, context, angles, rates)
    if X_ForearmExoBase is not None:
        base = system.plant.GetBodyByName(system.design.base_body, system.exo)
        system.plant.SetFreeBodyPose(context, base, X_ForearmExoBase)


def choose_time_step(limit_s, requested_s=None):
    """The step to simulate with: the requested one if stable, else a safe fraction."""
    if requested_s is not None:
        if requested_s >= limit_s:
            raise ValueError(
                f"time_step_s {requested_s:g} s is above the straps' explicit stability "
                f"limit {limit_s:.4g} s (2/omega_max); SAP would return garbage")
        return requested_s
    return STABILITY_SAFETY * limit_s


def simulate(*, design, mode, settings, exo_centre_mm, motion: WristMotion,
             initial_base_pose=None, initial_exo_angles_rad=None,
             check_stability=True) -> EvaluationResult:
    """Dynamic level over the motion's time base; strap loads read at every sample.

    ``check_stability=False`` lets a requested step above the stability limit through
    (only to show that divergence is then caught and reported).
    """
    limit_s = _probe_limit(design=design, mode=mode, settings=settings,
                           exo_centre_mm=exo_centre_mm, motion=motion)
    sample_period_s = float(np.min(np.diff(motion.time_s)))
    if check_stability or settings.time_step_s is None:
        time_step_s = choose_time_step(limit_s, settings.time_step_s)
    else:
        time_step_s = settings.time_step_s
    # Land on every output sample: an integer number of steps per sample.
    time_step_s = sample_period_s / np.ceil(sample_period_s / time_step_s)
    diagram, system, _ = build_dynamic_diagram(
        design=design, mode=mode, settings=settings, exo_centre_mm=exo_centre_mm,
        time_step_s=time_step_s, motion=motion)
    plant = system.plant
    simulator = Simulator(diagram)
    root_context = simulator.get_mutable_context()
    context = plant.GetMyMutableContextFromRoot(root_context)
    configure_context(system, context)
    _set_initial_state(system, context, motion, initial_base_pose, initial_exo_angles_rad)
    simulator.Initialize()

    straps = [(system.hand_strap, system.frame("exo_hand_cuff"), system.frame("human_hand_cuff"))]
    if system.forearm_strap is not None:
        straps.append((system.forearm_strap, system.frame("exo_forearm_cuff"),
                       system.frame("human_forearm_cuff")))
    n = motion.samples
    loads = [[np.zeros((n, 3)) for _ in range(3)] for _ in straps]
    exo_angles = np.zeros((n, len(system.exo_joints)))
    exo_torques = np.zeros((n, len(system.exo_joints)))
    for i, time_s in enumerate(motion.time_s):
        if i > 0:
            try:
                simulator.AdvanceTo(time_s)
            except RuntimeError as error:
                raise EvaluationError(
                    f"dynamic simulation diverged at t = {time_s:.3f} s (time step "
                    f"{time_step_s:.3g} s): {str(error).splitlines()[0]}") from None
        state = plant.GetPositionsAndVelocities(context)
        if not np.all(np.isfinite(state)):
            raise EvaluationError(f"dynamic simulation diverged at t = {time_s:.3f} s "
                                  f"(non-finite state; time step {time_step_s:.3g} s)")
        for k, (bushing, frame_A, frame_C) in enumerate(straps):
            p = plant.CalcRelativeTransform(context, frame_A, frame_C).translation()
            if np.linalg.norm(p) > DIVERGED_STRETCH_M:
                raise EvaluationError(
                    f"dynamic simulation diverged at t = {time_s:.3f} s: strap stretched "
                    f"{1e3 * np.linalg.norm(p):.0f} mm (time step {time_step_s:.3g} s)")
            loads[k][0][i] = p
            loads[k][1][i], loads[k][2][i] = _spatial_force_in_A(system, context, bushing,
                                                                 frame_A, frame_C)
        for j, joint in enumerate(system.exo_joints):
            exo_angles[i, j] = joint.get_angle(context)
        if mode == "robot-led":
            exo_torques[i] = plant.get_net_actuation_output_port(system.exo).Eval(context)
    hand = StrapLoads(*loads[0])
    if len(loads) > 1:
        forearm = StrapLoads(*loads[1])
    else:
        zeros = np.zeros((n, 3))
        forearm = StrapLoads(zeros, zeros, zeros)
    return EvaluationResult(level="dynamic", hand=hand, forearm=forearm,
                            exo_angles_rad=exo_angles, exo_torques_nm=exo_torques,
                            diagnostics={"time_step_s": time_step_s,
                                         "stability_limit_s": limit_s,
                                         "steps": int(round(motion.time_s[-1] / time_step_s))})
