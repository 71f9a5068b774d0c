"""The compiled dynamic stepper (misalign.levels._stepper) against its oracles: Drake's
inverse dynamics state by state, Drake's Simulator over a trial on every registered
design x human model x mount x drive, the quasi-static level on a slow cycle, its own
step-halving estimate, and friction's closed forms."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from conftest import make_case, short_motion
from hypothesis import given, settings
from hypothesis import strategies as st
from pydrake.multibody.tree import MultibodyForces

from misalign.levels._evaluate import evaluate
from misalign.levels._quasistatic import solve_quasi_static
from misalign.levels._readout import read_loads
from misalign.levels._stepper import (
    ERROR_TOLERANCE_M,
    ERROR_TOLERANCE_N,
    describe_step,
    step_dynamics,
)
from misalign.plant.designs import DESIGNS
from misalign.plant.humans import HUMANS
from misalign.plant.tree._dynamics import inverse_dynamics
from misalign.settings._study import StudySettings

NO_GRAVITY = (0.0, 0.0, 0.0)


@pytest.fixture(scope="module")
def motion():
    return short_motion(duration_s=4.0, cycles=1)


def _with(design_name, **fields):
    design = DESIGNS[design_name]
    parameters = dataclasses.replace(design.default_parameters(), **fields)
    return StudySettings(design_parameters={design_name: parameters})


def _drake_inverse_dynamics(case, q, v, a):
    """-CalcInverseDynamics with the force elements' contribution as applied forces."""
    plant, context = case.plant, case.context.Clone()
    forces = MultibodyForces(plant)
    out = np.empty_like(v)
    for i in range(len(q)):
        plant.SetPositions(context, q[i])
        plant.SetVelocities(context, v[i])
        plant.CalcForceElementsContribution(context, forces)
        out[i] = -plant.CalcInverseDynamics(context, a[i], forces)
    return out


def _random_states(case, rng, n):
    plant = case.plant
    q = plant.GetPositions(case.context) + 0.2 * rng.normal(size=(n, plant.num_positions()))
    if case.system.floating_base:
        start = case.system.base_body.floating_positions_start()
        q[:, start : start + 4] /= np.linalg.norm(q[:, start : start + 4], axis=1)[:, None]
    v = rng.normal(size=(n, plant.num_velocities()))
    a = rng.normal(size=(n, plant.num_velocities()))
    return q, v, a


def _compiled_inverse_dynamics(case, q, v, a):
    tree = case.tree
    out = np.empty_like(v)
    bushings = tree.bushings + (np.zeros((1, max(len(tree.bushing_slots), 1), 6)),)
    inverse_dynamics(q, v, a, tree.tree, tree.frames, bushings, tree.inertia,
                     tree.rotational_inertia, tree.gravity, tree.joint_damping, out)  # fmt: skip
    return out


@pytest.mark.parametrize("mount", ["rigid", "strapped"])
@pytest.mark.parametrize("design", ["fixed_axis", "floating_cuff"])
def test_the_stepper_equations_of_motion_are_drakes(motion, design, mount):
    # M(q) a + C(q, v) v - tau(q, v) at random states, velocities and accelerations,
    # against Drake's inverse dynamics: the d'Alembert loads through the statics'
    # projection are the whole mass matrix and velocity product. Round-off only: forces
    # up to ~1e3 N at these random states, so 1e-9 N is a million times the 1e-13 seen.
    case = make_case(design, motion, mode="human-led", mount=mount, strap_model="bushing")
    q, v, a = _random_states(case, np.random.default_rng(7), 12)
    np.testing.assert_allclose(
        _compiled_inverse_dynamics(case, q, v, a),
        _drake_inverse_dynamics(case, q, v, a),
        rtol=0,
        atol=1e-9,
    )


@pytest.mark.slow
@pytest.mark.parametrize("human", sorted(HUMANS))
@pytest.mark.parametrize("mount", ["rigid", "strapped"])
@pytest.mark.parametrize("design", sorted(DESIGNS))
def test_the_equations_of_motion_over_the_registry(motion, design, mount, human):
    case = make_case(
        design, motion, mode="human-led", mount=mount, strap_model="bushing", human=human
    )
    q, v, a = _random_states(case, np.random.default_rng(11), 6)
    np.testing.assert_allclose(
        _compiled_inverse_dynamics(case, q, v, a),
        _drake_inverse_dynamics(case, q, v, a),
        rtol=0,
        atol=1e-9,
    )


def _strap(loads):
    return (
        np.linalg.norm(loads.hand.force_n, axis=1),
        np.linalg.norm(loads.hand.displacement_m, axis=1),
    )


def _against_drake(case, reference_step_s):
    """(force difference N, displacement difference m, passive-path difference, effort
    difference) between the compiled stepper and Drake's Simulator at a fine step."""
    compiled = step_dynamics(case)
    from misalign.levels._dynamic import reference_simulation

    _, reference = reference_simulation(case, reference_step_s)
    f1, d1 = _strap(read_loads(case, compiled))
    f2, d2 = _strap(read_loads(case, reference))
    passive = [j.position_start() for j in case.system.passive_joints]
    return (
        np.abs(f1 - f2).max(),
        np.abs(d1 - d2).max(),
        np.abs(compiled.positions[:, passive] - reference.positions[:, passive]).max(initial=0),
        np.abs(compiled.efforts - reference.efforts).max(initial=0),
        compiled,
    )


def test_the_stepper_follows_drakes_simulator_human_led(motion):
    # Drake at 0.5 ms (a third of its default step) is the reference: its own first-order
    # error there is ~1e-4 N. The compiled stepper at its default 10 ms, second order,
    # estimated ~3e-4 N: 0.01 N and 2 um leave room for both, a fifth of what the
    # issue's bar (0.05 N, 5 um) allows.
    case = make_case("fixed_axis", motion, mode="human-led", strap_model="bushing")
    force, displacement, passive, _, compiled = _against_drake(case, 5e-4)
    assert force < 0.01
    assert displacement < 2e-6
    assert passive < 1e-3  # rad: the exo's idle joints, dragged by the straps
    assert compiled.diagnostics["error_within_tolerance"]


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["human-led", "robot-led"])
@pytest.mark.parametrize("human", sorted(HUMANS))
@pytest.mark.parametrize("mount", ["rigid", "strapped"])
@pytest.mark.parametrize("design", sorted(DESIGNS))
def test_the_stepper_follows_drakes_simulator_over_the_registry(design, mount, human, mode):
    # Two seconds of the protocol per case; Drake at 0.5 ms or half its stability limit
    # where that is smaller (floating_cuff's light stages). These short trials are
    # dominated by the start, where the device is let go at rest while the hand already
    # moves: a transient of milliseconds that the 10 ms step follows to 0.044 N and
    # 2.4 um at worst (active_d2 robot-led; 0.003 N on the 40 s shipped trial). The
    # bars are the issue's, 0.05 N and 5 um; the passive joints' paths to 0.03 rad
    # (floating_cuff's 10-20 g stages swing on their straps in that transient: up to
    # 0.027 rad strapped); motor efforts to the strap's bar, 0.05 N or N m (active_d2's
    # centre slide carries the hand strap's axial force: 0.044 N in that transient).
    motion = short_motion(duration_s=2.0, cycles=1)
    case = make_case(design, motion, mode=mode, mount=mount, strap_model="bushing", human=human)
    force, displacement, passive, effort, _ = _against_drake(case, 5e-4)
    assert force < 0.05
    assert displacement < 5e-6
    assert passive < 0.03
    assert effort < 0.05


@pytest.mark.slow
def test_the_stepper_follows_drakes_simulator_on_contact_patches(motion):
    # Both engines step the patches once per sample (the same discrete law) and differ
    # in the plant's integration only; but an element's switch from static to dynamic
    # friction is a jump, so the slip path converges slowly with the step: against
    # Drake at 0.1 ms, Drake at 0.5 ms is 2.4 um off, the compiled stepper at 1 ms
    # 2.3 um, at its default 5.9 um (t = 3.85 s, outside its error windows). 10 um.
    case = make_case("fixed_axis", motion, mode="human-led", strap_model="patch")
    force, displacement, _, _, _ = _against_drake(case, 5e-4)
    assert force < 0.02
    assert displacement < 1e-5


def test_a_slower_cycle_approaches_the_quasi_static_balance():
    # The dynamic level's difference from the quasi-static balance is the straps'
    # damping and the device's inertia, proportional to the motion's speed and its
    # square: four times slower, at least 2.5 times closer (about 4 expected), and
    # within 2e-3 N at the 80 s cycle. The first 0.2 s are left out: the exo starts at
    # rest while the hand already moves (3.5e-3 N of strap damping at the first sample).
    differences = []
    for period_s in (20.0, 80.0):
        slow = short_motion(duration_s=period_s, cycles=1, sample_rate_hz=25.0)
        case = make_case("fixed_axis", slow, mode="human-led", strap_model="bushing")
        f1, d1 = _strap(read_loads(case, step_dynamics(case)))
        f2, d2 = _strap(read_loads(case, solve_quasi_static(case)))
        after = slow.time_s >= 0.2
        differences.append(np.abs(f1 - f2)[after].max())
    fast, slow_difference = differences
    assert slow_difference < fast / 2.5
    assert slow_difference < 2e-3


@pytest.mark.slow
def test_a_slow_cycle_on_patches_approaches_the_quasi_static_balance():
    slow = short_motion(duration_s=40.0, cycles=1, sample_rate_hz=25.0)
    case = make_case("fixed_axis", slow, mode="human-led", strap_model="patch")
    f1, _ = _strap(read_loads(case, step_dynamics(case)))
    f2, _ = _strap(read_loads(case, solve_quasi_static(case)))
    after = slow.time_s >= 0.2
    # The patches' slip path carries the levels' small differences forward (a
    # path-dependent law): 0.025 N at the end of the cycle, measured.
    assert np.abs(f1 - f2)[after].max() < 0.04


def test_coulomb_friction_sticks_and_slips_at_its_limit(motion):
    # The passive slider's carriage, weightless and springless, with 2 N of Coulomb
    # friction: the strap's axial load exceeds it only while the 30 g carriage breaks
    # away and is accelerated to the slide's speed (0.010, 0.009, 0.009 N over at 10, 5
    # and 2.5 ms steps: physics, not the step), reaches it while sliding, and the
    # carriage does not move while it sticks.
    friction_n = 2.0
    case = make_case(
        "passive_slider",
        motion,
        settings=_with("passive_slider", friction_n=friction_n),
        gravity_in_forearm_m_s2=NO_GRAVITY,
        strap_model="bushing",
    )
    trajectory = step_dynamics(case)
    loads = read_loads(case, trajectory)
    axial = loads.hand.force_n[:, 0]
    assert np.abs(axial).max() <= friction_n + 0.02
    sliding = np.abs(np.abs(axial) - friction_n) < 0.01
    assert 0.1 < sliding.mean() < 0.95
    slide = next(j for j in loads.joints if j.name == "exo_slide").position
    sticking = np.abs(axial) < friction_n - 0.05
    both = sticking[1:] & sticking[:-1]
    assert np.abs(np.diff(slide))[both].max() < 1e-12


def test_the_error_estimate_halves_the_step_until_it_is_within_tolerance(motion):
    # A requested 40 ms step is kept and reported with its (larger) estimate; the default
    # run halves from 10 ms until its estimate is within tolerance.
    coarse_case = make_case(
        "fixed_axis", motion, mode="human-led", strap_model="bushing", time_step_s=0.04
    )
    coarse = step_dynamics(coarse_case)
    assert coarse.diagnostics["step_requested"]
    assert coarse.diagnostics["time_step_s"] == pytest.approx(0.01)  # one per sample
    default = step_dynamics(
        make_case("fixed_axis", motion, mode="human-led", strap_model="bushing")
    )
    d = default.diagnostics
    assert d["error_estimate_n"] <= ERROR_TOLERANCE_N
    assert d["error_estimate_m"] <= ERROR_TOLERANCE_M
    assert "compiled stepper" in describe_step(d)


def test_the_estimate_tracks_the_true_error(motion):
    # On a motion sampled at 25 Hz (40 ms steps), the estimate from halving must be
    # within a factor of three of the difference to a run at a sixteenth of the step.
    sparse = short_motion(duration_s=4.0, cycles=1, sample_rate_hz=25.0)
    runs = {}
    for dt in (0.04, 0.0025):
        case = make_case(
            "fixed_axis", sparse, mode="human-led", strap_model="bushing", time_step_s=dt
        )
        trajectory = step_dynamics(case)
        runs[dt] = (trajectory, _strap(read_loads(case, trajectory)))
    coarse, (f_coarse, _) = runs[0.04]
    _, (f_fine, _) = runs[0.0025]
    start, end = coarse.diagnostics["error_window_s"]
    window = (sparse.time_s >= start) & (sparse.time_s <= end)
    true = np.abs(f_coarse - f_fine)[window].max()
    estimate = coarse.diagnostics["error_estimate_n"]
    assert true / 3 <= estimate <= 3 * true


def test_the_same_case_gives_the_same_bits(motion):
    case = make_case("fixed_axis", motion, mode="human-led", strap_model="patch")
    a, b = step_dynamics(case), step_dynamics(case)
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.velocities, b.velocities)
    np.testing.assert_array_equal(a.patch_path.wrench, b.patch_path.wrench)


def test_robot_led_on_a_rigid_mount_is_the_prescribed_path_exactly(motion):
    # Nothing passive: the states are the path's own and the motors' efforts Drake's
    # inverse dynamics at them (the stepper's rows are its equations of motion).
    case = make_case("fixed_axis", motion, mode="robot-led", strap_model="bushing")
    trajectory = step_dynamics(case)
    q, v = case.prescribed_states()
    np.testing.assert_array_equal(trajectory.positions, q)
    assert trajectory.diagnostics["error_estimate_n"] == 0.0
    assert np.abs(trajectory.efforts).max() > 0.01


def test_the_engine_setting_picks_the_path(motion):
    case = make_case("fixed_axis", motion, mode="human-led", strap_model="bushing", engine="drake")
    assert "engine" not in evaluate(case, "dynamic").diagnostics
    case = make_case("fixed_axis", motion, mode="human-led", strap_model="bushing")
    assert evaluate(case, "dynamic").diagnostics["engine"] == "compiled"


@settings(max_examples=8, deadline=None)
@given(
    amplitude=st.floats(0.2, 1.0),
    damping=st.floats(0.0, 0.5),
)
def test_energy_never_grows_without_a_drive(amplitude, damping):
    # Invariant: with the human still (prescribed at rest) and the exo let go from a
    # displaced pose, BDF2 (A-stable) never adds energy: the strap's stretch never
    # exceeds its first swing's.
    still = short_motion(duration_s=2.0, cycles=1)
    still = dataclasses.replace(
        still,
        rud_rad=np.zeros_like(still.rud_rad),
        fe_rad=np.zeros_like(still.fe_rad),
        rud_rate_rad_s=np.zeros_like(still.rud_rad),
        fe_rate_rad_s=np.zeros_like(still.fe_rad),
        d2_mm=np.full_like(still.d2_mm, still.d2_mm[0]),
        d2_rate_mm_s=np.zeros_like(still.d2_mm),
    )
    case = make_case("fixed_axis", still, mode="human-led", strap_model="bushing")
    from misalign.levels import _stepper

    rollout = _stepper._Rollout(case)
    fe = case.system.plant.GetJointByName("exo_fe")
    rollout.initial_q[fe.position_start()] += np.radians(5.0 * amplitude)
    rollout.initial_v[fe.velocity_start()] = damping
    positions, velocities, outputs, _ = rollout.full(1)
    stretch = outputs[6][:, 1]
    assert np.all(np.isfinite(stretch))
    assert stretch[len(stretch) // 2 :].max() <= stretch[: len(stretch) // 2].max() + 1e-9


def test_a_requested_step_outside_the_tolerance_is_said():
    # The shipped-length trial on contact patches at a requested 10 ms: the estimate
    # (0.045 N, 11 um) is above the tolerance, and the run says so rather than halving.
    trial = short_motion(duration_s=40.0, cycles=10)
    case = make_case("fixed_axis", trial, mode="human-led", strap_model="patch", time_step_s=0.01)
    notes = []
    trajectory = step_dynamics(case, report=notes.append)
    d = trajectory.diagnostics
    assert not d["error_within_tolerance"]
    assert d["error_estimate_n"] > ERROR_TOLERANCE_N or d["error_estimate_m"] > ERROR_TOLERANCE_M
    assert d["time_step_s"] == pytest.approx(0.01)
    assert len(notes) == 1 and "the requested step" in notes[0]
    assert "NOT within" in describe_step(d)


@settings(max_examples=50, deadline=None)
@given(
    ratio=st.floats(0.25, 2.4),
    h=st.floats(1e-4, 0.05),
    c=st.tuples(st.floats(-10, 10), st.floats(-10, 10), st.floats(-10, 10)),
)
def test_variable_step_bdf2_is_exact_on_quadratics(ratio, h, c):
    # BDF2 at a step ratio w (this step over the last) integrates a quadratic exactly:
    # its position and acceleration formulas recover y(t_{n+1}) and y'' from y_n,
    # y_{n-1} and the velocities (the step ratios the start's ladder uses included).
    from misalign.plant.tree._inertia import _bdf

    def y(t):
        return c[0] + c[1] * t + c[2] * t * t

    def dy(t):
        return c[1] + 2 * c[2] * t

    t1, t0 = 0.0, -h / ratio  # t_n, t_{n-1}; t_{n+1} = h
    cq0, cq1, cv, ca0, ca1, ca2 = _bdf(2, ratio)
    assert cq0 * y(t1) + cq1 * y(t0) + cv * h * dy(h) == pytest.approx(y(h), abs=1e-9)
    assert (ca0 * dy(h) + ca1 * dy(t1) + ca2 * dy(t0)) / h == pytest.approx(2 * c[2], abs=1e-6)


@settings(max_examples=30, deadline=None)
@given(
    tau=st.floats(0.0, 1.0),
    span=st.floats(1e-3, 0.5),
    values=st.tuples(*[st.floats(-3, 3)] * 4),
)
def test_the_prescribed_path_is_drakes_cubic_hermite(tau, span, values):
    # The stepper's in-kernel Hermite segment against Drake's PiecewisePolynomial, the
    # Drake engine's path: value, rate and second derivative.
    from pydrake.trajectories import PiecewisePolynomial

    from misalign.plant.tree._inertia import _hermite

    q0, q1, v0, v1 = values
    path = PiecewisePolynomial.CubicHermite([0.0, span], np.array([[q0, q1]]), np.array([[v0, v1]]))
    t = min(tau * span, span * (1 - 1e-12))
    q, qd, qdd = _hermite(t / span, span, q0, q1, v0, v1)
    assert q == pytest.approx(path.value(t)[0, 0], abs=1e-9)
    assert qd == pytest.approx(path.EvalDerivative(t, 1)[0, 0], abs=1e-7)
    assert qdd == pytest.approx(path.EvalDerivative(t, 2)[0, 0], rel=1e-6, abs=1e-4)


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["human-led", "robot-led"])
def test_a_users_cad_design_steps_as_drake_simulates_it(mode):
    # The example URDF exo (examples/wrist_exo, a design file): the stepper reads every
    # plant alike, so the registry's bars hold for a design it has never seen.
    from pathlib import Path

    example = Path(__file__).resolve().parents[1] / "examples" / "wrist_exo" / "wrist_exo.toml"
    motion = short_motion(duration_s=2.0, cycles=1)
    case = make_case(str(example), motion, mode=mode, strap_model="bushing")
    force, displacement, passive, effort, _ = _against_drake(case, 5e-4)
    assert force < 0.05
    assert displacement < 5e-6
    assert passive < 0.03
    assert effort < 0.05
