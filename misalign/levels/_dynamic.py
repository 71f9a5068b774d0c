"""Dynamic level: Drake's Simulator with inertia, gravity and the compliant straps.

The prescribed degrees of freedom (the human's joints; the driven motors' too) follow
their path whatever the straps push: each gets a very large reflected rotor inertia
(``PRESCRIBED_INERTIA_SCALE`` times its own diagonal mass-matrix entry) and a
feedforward-plus-PD drive, u = J (a_path + kp e + kd e_dot), so a strap moves it by well
under a micrometre while its real mass still couples to the rest. This works for any
design and mount (a driven exo on a floating base included) and keeps every step free of
constraints (SAP's implicit PD costs a full solve per step; TAMSI ignores PD gains).
The passive degrees of freedom move under the straps, springs, gravity and their own
inertia. Robot-led motor efforts come afterwards from Drake's inverse dynamics of the
plant with its true inertia: the prescribed accelerations from the path, the passive
ones from the equations of motion.

SAP treats bushings explicitly: a light body on a stiff, damped strap is stable only
below a step limit. ``explicit_step_limit_s`` finds it exactly for the linearised straps
(stiffness and damping by finite differences of Drake's generalized forces, Drake's mass
matrix): the largest step at which the semi-implicit Euler step map has spectral radius
at most one. The drives add their own explicit limit. The step is half the smaller one;
a requested step above it is refused, and a run whose state stops being finite or whose
straps stretch past any physical amount is reported as diverged, never returned.
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import MultibodyForces
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, MatrixGain, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from misalign.levels._case import EvaluationError, PlantTrajectory, StudyCase
from misalign.levels._dynamic_patches import (
    add_patch_forces,
    leave_only_damping,
    patch_forces_for,
    patch_wrench_path,
    stiffen_for_the_step_limit,
)
from misalign.levels._quasistatic import rest_at_start
from misalign.levels._readout import read_loads
from misalign.plant._system import actuator_index, add_wrist_and_exo
from misalign.util._errors import InputError, one_line

# Reflected inertia of a prescribed joint, per unit of its own mass-matrix diagonal:
# with kp = 1e4 s^-2 a 1 N m strap moment on the hand (M_dd ~ 4e-3 kg m^2) then moves
# it by 1 / (1e4 * 4e-3 * 1e4) rad = 2.5e-6 rad.
PRESCRIBED_INERTIA_SCALE = 1e4
DRIVE_POSITION_GAIN = 1e4
DRIVE_VELOCITY_GAIN = 200.0
# The drives are explicit (efforts from the state at the start of a step): symplectic
# Euler on their critically damped error loop is stable for omega dt < 0.83.
DRIVE_STABILITY_LIMIT_S = 0.83 / np.sqrt(DRIVE_POSITION_GAIN)
STABILITY_SAFETY = 0.5
# A strap stretched this far has left the physics the bushing models (divergence).
DIVERGED_STRETCH_M = 0.05


def prescribed_joints(system):
    """The joints whose path is prescribed: the human's, then the driven motors."""
    return tuple(system.human_joints) + tuple(system.driven_joints)


def prescribed_path(case: StudyCase):
    """Cubic Hermite path of the prescribed joints (m or rad) through the samples."""
    q, v = case.prescribed_states()
    joints = prescribed_joints(case.system)
    positions = np.array([q[:, j.position_start()] for j in joints])
    rates = np.array([v[:, j.velocity_start()] for j in joints])
    return PiecewisePolynomial.CubicHermite(case.motion.time_s, positions, rates)


def _heavy_inertias(system, context):
    """Reflected inertia for each prescribed joint (kg m^2 or kg)."""
    mass = system.plant.CalcMassMatrix(context)
    return np.array(
        [
            PRESCRIBED_INERTIA_SCALE * mass[j.velocity_start(), j.velocity_start()]
            for j in prescribed_joints(system)
        ]
    )


def _make_prescribed_heavy(system, context, inertias):
    for joint, inertia in zip(prescribed_joints(system), inertias):
        actuator = system.plant.get_joint_actuator(actuator_index(system.plant, joint))
        actuator.SetRotorInertia(context, inertia)
        actuator.SetGearRatio(context, 1.0)


def _linearised_forces(plant, context):
    """(K, D): minus the Jacobians of the force elements' generalized forces (gravity
    left out) with respect to the configuration (along velocity directions) and the
    velocities; joint damping left out of D (SAP treats it implicitly)."""
    nv = plant.num_velocities()
    q0 = plant.GetPositions(context).copy()
    v0 = plant.GetVelocities(context).copy()
    forces = MultibodyForces(plant)

    def elements():
        plant.CalcForceElementsContribution(context, forces)
        return plant.CalcGeneralizedForces(context, forces) - plant.CalcGravityGeneralizedForces(
            context
        )

    base = elements()
    K = np.zeros((nv, nv))
    D = np.zeros((nv, nv))
    step = 1e-7
    for j in range(nv):
        direction = np.zeros(nv)
        direction[j] = 1.0
        plant.SetPositions(context, q0 + step * plant.MapVelocityToQDot(context, direction))
        K[:, j] = -(elements() - base) / step
        plant.SetPositions(context, q0)
        plant.SetVelocities(context, v0 + step * direction)
        D[:, j] = -(elements() - base) / step
        plant.SetVelocities(context, v0)
    damping = np.zeros(nv)
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        if joint.num_velocities():
            start = joint.velocity_start()
            damping[start : start + joint.num_velocities()] = joint.GetDampingVector(context)
    D -= np.diag(damping)
    return K, D


def _spectral_radius(M_inverse_K, M_inverse_D, dt):
    n = M_inverse_K.shape[0]
    identity = np.eye(n)
    step = np.block(
        [
            [identity - dt * dt * M_inverse_K, dt * identity - dt * dt * M_inverse_D],
            [-dt * M_inverse_K, identity - dt * M_inverse_D],
        ]
    )
    return float(np.max(np.abs(np.linalg.eigvals(step))))


def explicit_step_limit_s(plant, context) -> float:
    """The largest step at which explicit straps (stiffness and damping) are stable on
    the plant's inertia at this state (semi-implicit Euler, linearised)."""
    K, D = _linearised_forces(plant, context)
    active = np.flatnonzero(
        np.abs(K).sum(0) + np.abs(K).sum(1) + np.abs(D).sum(0) + np.abs(D).sum(1) > 0
    )
    if len(active) == 0:
        return np.inf
    M = plant.CalcMassMatrix(context)[np.ix_(active, active)]
    M_inverse_K = np.linalg.solve(M, 0.5 * (K + K.T)[np.ix_(active, active)])
    M_inverse_D = np.linalg.solve(M, 0.5 * (D + D.T)[np.ix_(active, active)])
    omega_max = np.sqrt(max(np.max(np.real(np.linalg.eigvals(M_inverse_K))), 1e-300))
    # A slowly diverging physical mode (a slightly negative stiffness of the straps'
    # geometry) grows in continuous time too: only growth beyond it is the integrator's.
    n = len(active)
    continuous = np.block([[np.zeros((n, n)), np.eye(n)], [-M_inverse_K, -M_inverse_D]])
    growth_rate = max(float(np.max(np.real(np.linalg.eigvals(continuous)))), 0.0)
    low, high = 0.0, 2.0 / omega_max
    for _ in range(60):
        middle = 0.5 * (low + high)
        # Eigenvalues of the step map carry round-off of order 1e-9 near 1.
        allowed = 1.0 + 2.0 * growth_rate * middle + 1e-9
        if _spectral_radius(M_inverse_K, M_inverse_D, middle) <= allowed:
            low = middle
        else:
            high = middle
    return low


def choose_time_step(limit_s, requested_s=None):
    """The step to simulate with: the requested one if stable, else a safe fraction."""
    if requested_s is not None:
        if requested_s >= limit_s:
            raise InputError(
                f"time_step_s {requested_s:g} s is above the explicit stability limit "
                f"{limit_s:.4g} s of the straps (stiffness and damping) and drives; the "
                "simulation would diverge or, worse, return garbage"
            )
        return requested_s
    return STABILITY_SAFETY * limit_s


def _drive(builder, system, path, inertias):
    """u = J (a_path + kp (q_path - q) + kd (v_path - v)) on the prescribed joints'
    actuators, zero on the others (idle motors), from Drake's primitives."""
    plant = system.plant
    joints = prescribed_joints(system)
    n, nq, nv = len(joints), plant.num_positions(), plant.num_velocities()
    B = np.zeros((plant.num_actuators(), n))
    select = np.zeros((2 * n, nq + nv))
    for k, joint in enumerate(joints):
        B[int(actuator_index(plant, joint)), k] = 1.0
        select[k, joint.position_start()] = 1.0
        select[n + k, nq + joint.velocity_start()] = 1.0
    BJ = B @ np.diag(inertias)
    gains = np.hstack([DRIVE_POSITION_GAIN * np.eye(n), DRIVE_VELOCITY_GAIN * np.eye(n)])
    desired = builder.AddSystem(TrajectorySource(path, output_derivative_order=1))
    acceleration = builder.AddSystem(TrajectorySource(path.derivative(2)))
    feedforward = builder.AddSystem(MatrixGain(BJ))
    reference = builder.AddSystem(MatrixGain(BJ @ gains))
    feedback = builder.AddSystem(MatrixGain(-BJ @ gains @ select))
    total = builder.AddSystem(Adder(3, plant.num_actuators()))
    builder.Connect(acceleration.get_output_port(), feedforward.get_input_port())
    builder.Connect(desired.get_output_port(), reference.get_input_port())
    builder.Connect(plant.get_state_output_port(), feedback.get_input_port())
    builder.Connect(feedforward.get_output_port(), total.get_input_port(0))
    builder.Connect(reference.get_output_port(), total.get_input_port(1))
    builder.Connect(feedback.get_output_port(), total.get_input_port(2))
    builder.Connect(total.get_output_port(), plant.get_actuation_input_port())


def stability_limit(case: StudyCase, initial_positions) -> float:
    """min(straps' explicit limit, drives' limit) at the first sample."""
    plant = case.plant
    context = case.context.Clone()
    q, v = case.prescribed_states()
    plant.SetPositions(context, initial_positions)
    plant.SetVelocities(context, v[0])
    _make_prescribed_heavy(case.system, context, _heavy_inertias(case.system, context))
    stiffen_for_the_step_limit(case, context)
    return min(DRIVE_STABILITY_LIMIT_S, explicit_step_limit_s(plant, context))


# A run of more steps than this reports its progress (when given somewhere to report).
PROGRESS_STEPS = 50_000


def simulate(case: StudyCase, *, check_stability=True, report=None) -> PlantTrajectory:
    """Dynamic level over the motion's (uniform) time base; the state at every sample.

    The passive degrees of freedom start at rest on the straps (the quasi-static
    balance at the first sample), so the run shows the response to the motion, not the
    device settling. ``check_stability=False`` lets a requested step above the limit
    through (only to show that divergence is then caught and reported).
    """
    # Long: the Simulator's set-up, its stepping with progress and divergence checks,
    # and the logged states' checks, which share the diagram and its contexts.
    settings, motion, system = case.settings, case.motion, case.system
    friction = {
        name: value
        for name, value in case.design.coulomb_friction(case.parameters).items()
        if value > 0
    }
    if friction:
        from misalign.levels._case import LevelError

        # SAP has no Coulomb joint friction and a regularised one would be explicit and
        # stiff: refuse rather than silently simulate without it.
        raise LevelError(
            f"level dynamic does not model Coulomb friction: {case.design.name} has "
            + ", ".join(f"{name} {value:g}" for name, value in friction.items())
            + f" (set it to 0 in [design.{case.design.name}], or use --engine compiled, the "
            "default, or --level quasi-static, where sticking and sliding are modelled)"
        )
    initial, patch_state = rest_at_start(case)
    limit_s = stability_limit(case, initial)
    if check_stability or settings.time_step_s is None:
        time_step_s = choose_time_step(limit_s, settings.time_step_s)
    else:
        time_step_s = settings.time_step_s
    sample_period_s = float(motion.time_s[1] - motion.time_s[0])
    # Land on every output sample: an integer number of steps per sample.
    time_step_s = sample_period_s / np.ceil(sample_period_s / time_step_s - 1e-9)

    builder = DiagramBuilder()
    # Unsampled output ports: the drive and the log read the state as it is.
    plant, _ = AddMultibodyPlant(
        MultibodyPlantConfig(
            time_step=time_step_s,
            discrete_contact_approximation="sap",
            use_sampled_output_ports=False,
        ),
        builder,
    )
    simulated = add_wrist_and_exo(
        plant,
        design=case.design,
        mount=system.mount,
        drive=system.drive,
        gravity_m_s2=settings.gravity_in_forearm_m_s2,
        human_model=system.human_model,
    )
    path = prescribed_path(case)
    probe = plant.CreateDefaultContext()
    case.configure(simulated, probe)
    plant.SetPositions(probe, initial)
    inertias = _heavy_inertias(simulated, probe)
    _drive(builder, simulated, path, inertias)
    patch_bushings = []
    if case.tree.patch_slots:
        _, patch_bushings = patch_forces_for(
            builder, plant, probe, case, sample_period_s, patch_state
        )
    diagram = builder.Build()
    simulator = Simulator(diagram)
    root = simulator.get_mutable_context()
    context = plant.GetMyMutableContextFromRoot(root)
    case.configure(simulated, context)
    leave_only_damping(patch_bushings, context)
    _make_prescribed_heavy(simulated, context, inertias)
    plant.SetPositions(context, initial)
    plant.SetVelocities(context, case.prescribed_states()[1][0])
    end_s = float(motion.time_s[-1])
    steps = int(round(end_s / time_step_s))
    if report is not None and steps > PROGRESS_STEPS:
        _report_progress(simulator, case.design.name, end_s, steps, time_step_s, report)
    simulator.Initialize()
    states = _states_at_samples(simulator, plant, context, motion.time_s, time_step_s)
    finite = np.all(np.isfinite(states), axis=1)
    if not np.all(finite):
        first = int(np.argmin(finite))
        raise EvaluationError(
            f"dynamic simulation diverged at t = {motion.time_s[first]:.3f} s "
            f"(non-finite state; time step {time_step_s:.3g} s): lower "
            "time_step_s or stiffen nothing"
        )
    nq = case.plant.num_positions()
    q, v = states[:, :nq].copy(), states[:, nq:].copy()
    efforts = np.zeros((motion.samples, len(system.motor_joints)))
    patch_path = None
    if case.tree.patch_slots:
        from misalign.plant.tree._patches import walk_patches

        # The readout's patches start where the simulation's did: at rest on the straps.
        patch_path = walk_patches(case.tree, q, compiled=True, state=patch_state)
    trajectory = PlantTrajectory(
        time_s=motion.time_s,
        positions=q,
        velocities=v,
        efforts=efforts,
        level="dynamic",
        patch_path=patch_path,
        diagnostics={
            "time_step_s": time_step_s,
            "stability_limit_s": limit_s,
            "steps": int(round(end_s / time_step_s)),
        },
    )
    _check_stretch(case, trajectory, time_step_s)
    if system.drive == "driven":
        efforts[:] = _motor_efforts(case, q, v, path.derivative(2).vector_values(motion.time_s))
    return trajectory


def reference_simulation(case: StudyCase, step_s: float):
    """(case, trajectory) of Drake's Simulator on the case at ``step_s`` or half its
    explicit stability limit, whichever is smaller: the reference the compiled stepper
    is held to (tests, bench/bench_engine.py)."""
    import dataclasses

    drake_case = dataclasses.replace(
        case, settings=dataclasses.replace(case.settings, engine="drake", time_step_s=None)
    )
    limit = stability_limit(drake_case, drake_case.prescribed_states()[0][0])
    fine = dataclasses.replace(
        drake_case,
        settings=dataclasses.replace(drake_case.settings, time_step_s=min(step_s, 0.5 * limit)),
    )
    return fine, simulate(fine)


def _states_at_samples(simulator, plant, context, time_s, time_step_s):
    """The plant's state at every sample time, advancing to each in turn: what a
    periodic logger would publish there, but one state per sample by construction (a
    logger's count depends on whether the last sample time, in floating point, falls
    just before or after its last period: 3624 states for 3625 samples on a recorded
    segment of 36.24 s)."""
    states = np.empty((len(time_s), plant.num_positions() + plant.num_velocities()))
    states[0] = plant.GetPositionsAndVelocities(context)
    try:
        for k in range(1, len(time_s)):
            simulator.AdvanceTo(float(time_s[k]))
            states[k] = plant.GetPositionsAndVelocities(context)
    except RuntimeError as error:
        raise EvaluationError(
            f"dynamic simulation diverged before t = {simulator.get_context().get_time():.3f} "
            f"s (time step {time_step_s:.3g} s): {one_line(error)}"
        ) from None
    return states


def _report_progress(simulator, name, end_s, steps, time_step_s, report):
    """A note at each quarter of a long run (a Simulator monitor: no extra steps)."""
    from pydrake.systems.framework import EventStatus

    quarters = [0.25 * end_s, 0.5 * end_s, 0.75 * end_s]
    report(
        f"dynamic level, {name}: {steps} steps of {1e3 * time_step_s:.3g} ms for "
        f"{end_s:g} s of motion"
    )

    def monitor(root_context):
        while quarters and root_context.get_time() >= quarters[0]:
            report(
                f"dynamic level, {name}: {100 * quarters.pop(0) / end_s:.0f} % "
                f"(t = {root_context.get_time():.1f} of {end_s:g} s)"
            )
        return EventStatus.Succeeded()

    simulator.set_monitor(monitor)


def _check_stretch(case, trajectory, time_step_s):
    loads = read_loads(case, trajectory)
    straps = [("hand", loads.hand)] + (
        [] if loads.forearm_is_mount else [("forearm", loads.forearm)]
    )
    for name, strap in straps:
        stretch = strap.displacement_magnitude_m
        if np.any(stretch > DIVERGED_STRETCH_M):
            first = int(np.argmax(stretch > DIVERGED_STRETCH_M))
            raise EvaluationError(
                f"dynamic simulation diverged at t = {trajectory.time_s[first]:.3f} s: {name} "
                f"strap stretched {1e3 * stretch[first]:.0f} mm (time step {time_step_s:.3g} s)"
            )


def _motor_efforts(case: StudyCase, q, v, prescribed_accelerations):
    """Motor efforts along the simulated motion from Drake's inverse dynamics with the
    true inertia: prescribed accelerations from the path, the passive ones solved from
    the equations of motion (M a = tau_elements - C v + B u, u = 0 off the motors)."""
    plant, system = case.plant, case.system
    context = case.context.Clone()
    joints = prescribed_joints(system)
    prescribed = np.array([j.velocity_start() for j in joints])
    free = np.setdiff1d(np.arange(plant.num_velocities()), prescribed)
    motors = case.motor_velocity_indices()
    forces = MultibodyForces(plant)
    efforts = np.empty((q.shape[0], len(motors)))
    # Patch straps: their bushings' damping, and the patches' wrenches along the states.
    patches = patch_wrench_path(case, q)
    leave_only_damping([plant.get_force_element(index) for index in patches], context)
    for i in range(q.shape[0]):
        plant.SetPositions(context, q[i])
        plant.SetVelocities(context, v[i])
        plant.CalcForceElementsContribution(context, forces)
        add_patch_forces(plant, context, {k: w[i] for k, w in patches.items()}, forces)
        applied = plant.CalcGeneralizedForces(context, forces) - plant.CalcBiasTerm(context)
        a = np.zeros(plant.num_velocities())
        a[prescribed] = prescribed_accelerations[:, i]
        if len(free):
            M = plant.CalcMassMatrix(context)
            a[free] = np.linalg.solve(
                M[np.ix_(free, free)], applied[free] - M[np.ix_(free, prescribed)] @ a[prescribed]
            )
        efforts[i] = plant.CalcInverseDynamics(context, a, forces)[motors]
    return efforts
