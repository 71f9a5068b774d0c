"""Dynamic level: Drake's Simulator with inertia, gravity and the compliant straps.

The human wrist follows the recording exactly, whatever the straps push: its bodies are
made very heavy in the simulated plant (``HUMAN_MASS_SCALE``) and driven by an
inverse-dynamics controller with the recording's accelerations as feedforward, so a
10 N strap force moves them by well under a micrometre. (SAP's implicit PD would do the
same but costs a full SAP solve per step, and TAMSI silently ignores PD gains; this
keeps every step free of constraints.) Robot-led, the exo's position-controlled motors
are modelled the same way, as a rigidly prescribed motion, and their torques come
afterwards from Drake's inverse dynamics of the plant with its true masses, straps and
gravity. Human-led, the exo has no motors and is dragged through its straps.

SAP treats bushings explicitly: a light body on a stiff strap is only stable for a time
step below 2/omega_max, omega_max being the highest natural frequency of the
strap-and-link system. ``strap_stability_limit_s`` computes it from Drake's mass matrix
and a finite-difference strap stiffness; the drives, explicit too, add their own limit
(``DRIVE_STABILITY_LIMIT_S``). The step is chosen at half the smaller one, a requested
step above it is refused, and a run whose state stops being finite or whose straps stretch
past any physical amount is reported as diverged, never returned.
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import MultibodyForces, SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import InverseDynamicsController
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from misalign.evaluation import (EvaluationError, EvaluationResult, StrapLoads,
                                 drake_strap_sample)
from misalign.motion import WristMotion
from misalign.plant import (HUMAN_MODEL_URL, WristExoPlant, add_wrist_and_exo,
                            configure_context, make_parser, set_exo_joints, set_exo_masses,
                            set_human_joints)

# The prescribed human's bodies weigh this many times their real mass in the dynamic
# plant; with the controller's 1e4 s^-2 position gain a 10 N strap force then deflects
# the 0.45 kg hand by 10 / (0.45e4 * 1e4) m = 0.2 um.
HUMAN_MASS_SCALE = 1e4
# Inverse-dynamics gains (per unit inertia): a critically damped 100 rad/s loop, far
# inside the explicit limit (omega dt < 2) at millisecond steps.
HUMAN_POSITION_GAIN = 1e4
HUMAN_VELOCITY_GAIN = 200.0
# The drives are explicit (torques from the state at the start of a step): symplectic
# Euler on their critically damped error loop is stable for omega dt < 0.83.
DRIVE_STABILITY_LIMIT_S = 0.83 / np.sqrt(HUMAN_POSITION_GAIN)
# Fraction of the explicit stability limit used when the step is chosen automatically.
STABILITY_SAFETY = 0.5
# A strap stretched this far has left the physics the bushing models (divergence).
DIVERGED_STRETCH_M = 0.05


def _make_heavy(plant, model_instance, context):
    """Scale a prescribed model's bodies by HUMAN_MASS_SCALE in a context."""
    for index in plant.GetBodyIndices(model_instance):
        body = plant.get_body(index)
        inertia = body.CalcSpatialInertiaInBodyFrame(context)
        body.SetSpatialInertiaInBodyFrame(context, SpatialInertia(
            mass=inertia.get_mass() * HUMAN_MASS_SCALE, p_PScm_E=inertia.get_com(),
            G_SP_E=inertia.get_unit_inertia()))


def _controller_plant(models, gravity_m_s2, configure=None):
    """The prescribed models alone, ``models`` a list of (url, body, parent body or None
    for the world) welds: the inverse-dynamics model. Its gravity must be the simulated
    one: on heavy bodies a wrong direction is a big force."""
    plant = MultibodyPlant(0.0)
    parser = make_parser(plant)
    instances = []
    for url, body, parent in models:
        (model,) = parser.AddModels(url=url)
        parent_frame = (plant.world_frame() if parent is None
                        else plant.GetBodyByName(parent).body_frame())
        plant.WeldFrames(parent_frame, plant.GetBodyByName(body, model).body_frame())
        instances.append(model)
    plant.mutable_gravity_field().set_gravity_vector(np.asarray(gravity_m_s2, dtype=float))
    plant.Finalize()
    context = plant.CreateDefaultContext()
    if configure is not None:
        configure(plant, instances, context)
    for model in instances:
        _make_heavy(plant, model, context)
    return plant, context


def _add_inverse_dynamics_drive(builder, controller_model, path, state_port, actuation_port):
    """Drive (heavy) models along ``path`` with inverse dynamics and its accelerations.

    The controller plant's velocities and actuators must be ordered as ``state_port``
    and ``actuation_port`` are: the same models parsed in the same order.
    """
    controller_plant, controller_context = controller_model
    dofs = controller_plant.num_velocities()
    desired_state = builder.AddSystem(TrajectorySource(path, output_derivative_order=1))
    desired_acceleration = builder.AddSystem(TrajectorySource(path.derivative(2)))
    controller = builder.AddSystem(InverseDynamicsController(
        controller_plant, kp=np.full(dofs, HUMAN_POSITION_GAIN), ki=np.zeros(dofs),
        kd=np.full(dofs, HUMAN_VELOCITY_GAIN), has_reference_acceleration=True,
        plant_context=controller_context))
    builder.Connect(state_port, controller.get_input_port_estimated_state())
    builder.Connect(desired_state.get_output_port(), controller.get_input_port_desired_state())
    builder.Connect(desired_acceleration.get_output_port(),
                    controller.get_input_port_desired_acceleration())
    builder.Connect(controller.get_output_port_control(), actuation_port)


def prescribed_path(design, mode, motion):
    """Cubic Hermite path of the prescribed joints through the samples and their rates:
    the human's [d2 (m), rud, fe], robot-led followed by the exo's joints. Robot-led this
    is the plant's whole velocity order (nothing floats)."""
    positions = [motion.d2_mm * 1e-3, motion.rud_rad, motion.fe_rad]
    rates = [motion.d2_rate_mm_s * 1e-3, motion.rud_rate_rad_s, motion.fe_rate_rad_s]
    if mode == "robot-led":
        positions += list(design.robot_led_joint_angles(motion.rud_rad, motion.fe_rad).T)
        rates += list(design.robot_led_joint_angles(motion.rud_rate_rad_s,
                                                    motion.fe_rate_rad_s).T)
    return PiecewisePolynomial.CubicHermite(motion.time_s, np.vstack(positions),
                                            np.vstack(rates))


def build_dynamic_diagram(*, design, mode, settings, exo_centre_mm, time_step_s, motion):
    """Diagram of the plant, the inverse-dynamics drives of the prescribed models and a
    log of the plant state at every sample time; also returns the prescribed path."""
    builder = DiagramBuilder()
    # Unsampled output ports: the drives and the log read the state as it is, without a
    # second, sampled copy of every output (15 % of a step here).
    plant, scene_graph = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=time_step_s, discrete_contact_approximation="sap",
                             use_sampled_output_ports=False),
        builder)
    system = add_wrist_and_exo(plant, design=design, mode=mode, settings=settings,
                               exo_centre_mm=exo_centre_mm)
    time_s = motion.time_s
    gravity = settings.gravity_in_forearm_m_s2
    path = prescribed_path(design, mode, motion)
    human_model = (HUMAN_MODEL_URL, "forearm", None)
    if mode == "robot-led":
        # Position-controlled motors: the exo follows the angles as rigidly as the hand
        # (its motor torques come from Drake's inverse dynamics with its true masses).
        # One drive for both: the plant's full state and actuation are [human, exo].
        def configure(controller_plant, instances, context):
            exo = instances[1]
            design.configure_context(controller_plant, exo, context, centre_mm=exo_centre_mm,
                                     hand_cuff_mm=settings.anthropometry.hand_cuff_mm)
            set_exo_masses(controller_plant, exo, context, design, settings)

        _add_inverse_dynamics_drive(
            builder, _controller_plant([human_model, (design.model_url, design.base_body,
                                                      "forearm")], gravity, configure),
            path, plant.get_state_output_port(), plant.get_actuation_input_port())
    else:
        _add_inverse_dynamics_drive(
            builder, _controller_plant([human_model], gravity), path,
            plant.get_state_output_port(system.human),
            plant.get_actuation_input_port(system.human))
        if plant.num_actuated_dofs(system.exo) > 0:
            # Motors left in (rotor inertia): back-driven, no command.
            idle = builder.AddSystem(ConstantVectorSource(
                np.zeros(plant.num_actuated_dofs(system.exo))))
            builder.Connect(idle.get_output_port(), plant.get_actuation_input_port(system.exo))
    sample_period_s = float(time_s[1] - time_s[0])
    state_log = LogVectorOutput(plant.get_state_output_port(), builder, sample_period_s)
    diagram = builder.Build()
    return diagram, system, scene_graph, state_log, path


def strap_stability_limit_s(system: WristExoPlant, plant_context) -> float:
    """2 / omega_max of the strap springs on the plant's inertia at this configuration.

    K is the finite-difference Jacobian of the straps' generalized forces with respect
    to the velocities' configuration directions; omega_max^2 the largest eigenvalue of
    M^-1 K restricted to the degrees of freedom the straps act on.
    """
    plant = system.plant
    context = plant_context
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
    plant = MultibodyPlant(0.0)
    system = add_wrist_and_exo(plant, design=design, mode=mode, settings=settings,
                               exo_centre_mm=exo_centre_mm)
    context = plant.CreateDefaultContext()
    configure_context(system, context)
    _make_prescribed_heavy(system, context)
    _set_initial_state(system, context, motion)
    return strap_stability_limit_s(system, context)


def _make_prescribed_heavy(system, context):
    """The prescribed models (the human; robot-led also the exo) made heavy."""
    _make_heavy(system.plant, system.human, context)
    if system.mode == "robot-led":
        _make_heavy(system.plant, system.exo, context)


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
                f"time_step_s {requested_s:g} s is above the explicit stability limit "
                f"{limit_s:.4g} s of the straps (2/omega_max) and drives; the "
                "simulation would diverge or, worse, return garbage")
        return requested_s
    return STABILITY_SAFETY * limit_s


def _strap_loads_from_states(system, states, time_s, time_step_s):
    """Drake's strap loads at every logged state; divergence reported by time."""
    plant = system.plant
    context = plant.CreateDefaultContext()
    configure_context(system, context)
    straps = [(system.hand_strap, system.frame("exo_hand_cuff"), system.frame("human_hand_cuff"))]
    if system.forearm_strap is not None:
        straps.append((system.forearm_strap, system.frame("exo_forearm_cuff"),
                       system.frame("human_forearm_cuff")))
    n = states.shape[1]
    loads = [[np.zeros((n, 3)) for _ in range(3)] for _ in straps]
    exo_angles = np.zeros((n, len(system.exo_joints)))
    finite = np.all(np.isfinite(states), axis=0)
    if not np.all(finite):
        first = int(np.argmin(finite))
        raise EvaluationError(f"dynamic simulation diverged at t = {time_s[first]:.3f} s "
                              f"(non-finite state; time step {time_step_s:.3g} s)")
    for i in range(n):
        plant.SetPositionsAndVelocities(context, states[:, i])
        for k, (bushing, frame_A, frame_C) in enumerate(straps):
            loads[k][0][i], loads[k][1][i], loads[k][2][i] = drake_strap_sample(
                system, context, bushing, frame_A, frame_C)
        for j, joint in enumerate(system.exo_joints):
            exo_angles[i, j] = joint.get_angle(context)
    for k, strap in enumerate(("hand", "forearm")[:len(straps)]):
        stretch = np.linalg.norm(loads[k][0], axis=1)
        if np.any(stretch > DIVERGED_STRETCH_M):
            first = int(np.argmax(stretch > DIVERGED_STRETCH_M))
            raise EvaluationError(
                f"dynamic simulation diverged at t = {time_s[first]:.3f} s: {strap} strap "
                f"stretched {1e3 * stretch[first]:.0f} mm (time step {time_step_s:.3g} s)")
    hand = StrapLoads(*loads[0])
    if len(loads) > 1:
        forearm = StrapLoads(*loads[1])
    else:
        zeros = np.zeros((n, 3))
        forearm = StrapLoads(zeros, zeros, zeros)
    return hand, forearm, exo_angles


def simulate(*, design, mode, settings, exo_centre_mm, motion: WristMotion,
             initial_base_pose=None, initial_exo_angles_rad=None,
             check_stability=True) -> EvaluationResult:
    """Dynamic level over the motion's (uniform) time base; loads at every sample.

    ``check_stability=False`` lets a requested step above the stability limit through
    (only to show that divergence is then caught and reported).
    """
    if mode == "robot-led":
        # Both ends of the only strap are prescribed (heavy, driven): no strap mode.
        limit_s = DRIVE_STABILITY_LIMIT_S
    else:
        limit_s = min(DRIVE_STABILITY_LIMIT_S,
                      _probe_limit(design=design, mode=mode, settings=settings,
                                   exo_centre_mm=exo_centre_mm, motion=motion))
    sample_period_s = float(motion.time_s[1] - motion.time_s[0])
    if check_stability or settings.time_step_s is None:
        time_step_s = choose_time_step(limit_s, settings.time_step_s)
    else:
        time_step_s = settings.time_step_s
    # Land on every output sample: an integer number of steps per sample.
    time_step_s = sample_period_s / np.ceil(sample_period_s / time_step_s - 1e-9)
    diagram, system, _, state_log, path = build_dynamic_diagram(
        design=design, mode=mode, settings=settings, exo_centre_mm=exo_centre_mm,
        time_step_s=time_step_s, motion=motion)
    plant = system.plant
    simulator = Simulator(diagram)
    root_context = simulator.get_mutable_context()
    context = plant.GetMyMutableContextFromRoot(root_context)
    configure_context(system, context)
    _make_prescribed_heavy(system, context)
    _set_initial_state(system, context, motion, initial_base_pose, initial_exo_angles_rad)
    simulator.Initialize()
    end_s = float(motion.time_s[-1])
    try:
        simulator.AdvanceTo(end_s)
    except RuntimeError as error:
        raise EvaluationError(
            f"dynamic simulation diverged before t = {root_context.get_time():.3f} s "
            f"(time step {time_step_s:.3g} s): {str(error).splitlines()[0]}") from None
    log = state_log.FindLog(root_context)
    states = log.data()
    if states.shape[1] != motion.samples:
        raise EvaluationError(f"dynamic simulation logged {states.shape[1]} states for "
                              f"{motion.samples} samples")
    hand, forearm, exo_angles = _strap_loads_from_states(system, states, motion.time_s,
                                                         time_step_s)
    exo_torques = np.zeros_like(exo_angles)
    if mode == "robot-led":
        # Robot-led the path spans every velocity: its second derivative is v_dot.
        exo_torques = _motor_torques(system, states,
                                     path.derivative(2).vector_values(motion.time_s))
    diagnostics = {"time_step_s": time_step_s, "stability_limit_s": limit_s,
                   "steps": int(round(end_s / time_step_s))}
    if mode == "human-led":
        diagnostics.update(_base_poses(system, states))
    return EvaluationResult(level="dynamic", hand=hand, forearm=forearm,
                            exo_angles_rad=exo_angles, exo_torques_nm=exo_torques,
                            diagnostics=diagnostics)


def _motor_torques(system, states, accelerations):
    """Robot-led motor torques along the simulated motion: Drake's inverse dynamics of
    the plant with its true masses, straps and gravity included (statics plus inertia)."""
    plant = system.plant
    context = plant.CreateDefaultContext()
    configure_context(system, context)
    forces = MultibodyForces(plant)
    torques = np.zeros((states.shape[1], len(system.exo_joints)))
    for i in range(states.shape[1]):
        plant.SetPositionsAndVelocities(context, states[:, i])
        plant.CalcForceElementsContribution(context, forces)
        generalized = plant.CalcInverseDynamics(context, accelerations[:, i], forces)
        for j, joint in enumerate(system.exo_joints):
            torques[i, j] = generalized[joint.velocity_start()]
    return torques


def _base_poses(system, states):
    """The floating exo base's pose per sample, as the quasi-static level reports it."""
    from scipy.spatial.transform import Rotation
    base = system.plant.GetBodyByName(system.design.base_body, system.exo)
    start = base.floating_positions_start()
    wxyz = states[start:start + 4].T
    translation = states[start + 4:start + 7].T.copy()
    rotation_vector = Rotation.from_quat(wxyz[:, [1, 2, 3, 0]]).as_rotvec()
    return {"base_rotation_vector_rad": rotation_vector, "base_translation_m": translation}
