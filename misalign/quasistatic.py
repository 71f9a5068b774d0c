"""Quasi-static level: the passive exo solved for force balance at every sample at once.

Human-led, the exo's base floats on the forearm strap and its joints are free, so at
each sample its 8 degrees of freedom (base rotation vector and translation, two joint
angles) settle where the two straps' springs and the device's weight balance: zero net
force and moment on the device and zero moment about each joint axis. All samples are
solved together by a damped Newton iteration on (N, 8) arrays with a finite-difference
Jacobian, starting from the aligned pose; a sample that does not converge is reported
by index, never returned. Rates are ignored: this is the limit of a slow motion, which
the dynamic level approaches (tested).
"""

from __future__ import annotations

import numpy as np

from misalign.bushing import (apply, apply_transpose, bushing_stiffness_wrench,
                              rotation_from_vector)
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
    R_forearm = np.broadcast_to(np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]), (n, 3, 3))
    p_forearm = np.zeros((n, 3))
    p_forearm[:, 0] = -anthropometry.forearm_cuff_mm * 1e-3
    R_hand = _rotation_hand(motion.rud_rad, motion.fe_rad)
    R_hand_cuff = np.stack([R_hand[..., 0], R_hand[..., 2], -R_hand[..., 1]], axis=-1)
    p_hand_cuff = R_hand[..., 0] * (anthropometry.hand_cuff_mm * 1e-3)
    p_hand_cuff[:, 0] += motion.d2_mm * 1e-3
    return {"forearm_cuff": (R_forearm, p_forearm), "hand_cuff": (R_hand_cuff, p_hand_cuff)}


class _Balance:
    """Residual of the device's equilibrium for stacked samples."""

    def __init__(self, system: WristExoPlant, motion: WristMotion):
        settings = system.settings
        self.system = system
        self.design = system.design
        self.settings = settings
        self.gravity = np.asarray(settings.gravity_in_forearm_m_s2)
        properties = _exo_mass_properties(system)
        self.masses = [m for m, _ in properties]
        self.coms = [c for _, c in properties]
        self.human = human_cuff_poses(motion, settings.anthropometry)
        self.straps = {"forearm_cuff": settings.forearm_strap, "hand_cuff": settings.hand_strap}

    def loads(self, x, rows):
        """Strap loads and the exo's kinematics for states x (M, 8) at sample rows."""
        anthropometry = self.settings.anthropometry
        R_0Base = rotation_from_vector(x[:, 0:3])
        kinematics = self.design.exo_kinematics(
            R_0Base, x[:, 3:6], x[:, 6:8], centre_mm=self.system.exo_centre_mm,
            hand_cuff_mm=anthropometry.hand_cuff_mm,
            forearm_cuff_mm=anthropometry.forearm_cuff_mm, coms_m=self.coms)
        straps = {}
        for name, strap in self.straps.items():
            R_0A, p_0A = kinematics[name]
            R_0C, p_0C = self.human[name][0][rows], self.human[name][1][rows]
            R_AC = np.matmul(np.swapaxes(R_0A, -1, -2), R_0C)
            p_AC_A = apply_transpose(R_0A, p_0C - p_0A)
            f_A, t_A, p_ABo_A = bushing_stiffness_wrench(
                R_AC, p_AC_A, strap.torque_stiffness_nm_per_rad(),
                strap.force_stiffness_n_per_m())
            straps[name] = (R_0A, p_0A, p_AC_A, f_A, t_A, p_ABo_A)
        return kinematics, straps

    def residual(self, x, rows):
        kinematics, straps = self.loads(x, rows)
        bodies = len(self.masses)
        # Per body: force (M,3) and moment about the world origin (M,3).
        force = [np.zeros((len(x), 3)) for _ in range(bodies)]
        moment = [np.zeros((len(x), 3)) for _ in range(bodies)]
        for b in range(bodies):
            weight = self.masses[b] * self.gravity
            force[b] = force[b] + weight
            moment[b] = moment[b] + np.cross(kinematics["coms"][b], weight)
        for name, (R_0A, p_0A, p_AC_A, f_A, t_A, p_ABo_A) in straps.items():
            b = kinematics["strap_bodies"][name]
            on_exo = -apply(R_0A, f_A)
            point = p_0A + apply(R_0A, p_ABo_A)
            force[b] = force[b] + on_exo
            moment[b] = moment[b] + np.cross(point, on_exo) - apply(R_0A, t_A)
        total_force = sum(force)
        total_moment = sum(moment)
        residuals = [total_force, total_moment / MOMENT_SCALE_M]
        for axis, point, carried in kinematics["joints"]:
            f = sum(force[b] for b in carried)
            m = sum(moment[b] for b in carried)
            about_point = m - np.cross(point, f)
            residuals.append(np.sum(about_point * axis, axis=1, keepdims=True) / MOMENT_SCALE_M)
        return np.concatenate(residuals, axis=1)


def solve_quasi_static(system: WristExoPlant, motion: WristMotion) -> EvaluationResult:
    """Quasi-static level: human-led balance solve, or robot-led statics."""
    if system.mode == "robot-led":
        from misalign.evaluation import evaluate_kinematic
        return evaluate_kinematic(system, motion, damping=False)
    balance = _Balance(system, motion)
    n = motion.samples
    rows = np.arange(n)
    joints = len(system.exo_joints)
    dof = 6 + joints
    x = np.zeros((n, dof))
    x[:, 6:] = system.design.robot_led_joint_angles(motion.rud_rad, motion.fe_rad)
    active = rows
    iterations = 0
    eye = FINITE_DIFFERENCE_STEP * np.eye(dof)
    for iterations in range(1, MAX_ITERATIONS + 1):
        xa = x[active]
        r = balance.residual(xa, active)
        done = np.max(np.abs(r), axis=1) < TOLERANCE_N
        if np.all(done):
            active = active[:0]
            break
        active, xa, r = active[~done], xa[~done], r[~done]
        m = len(active)
        # Forward differences, all directions stacked into one evaluation.
        stacked = (xa[None, :, :] + eye[:, None, :]).reshape(dof * m, dof)
        r_stacked = balance.residual(stacked, np.tile(active, dof)).reshape(dof, m, dof)
        jacobian = np.transpose((r_stacked - r[None]) / FINITE_DIFFERENCE_STEP, (1, 2, 0))
        try:
            step = np.linalg.solve(jacobian, -r[..., None])[..., 0]
        except np.linalg.LinAlgError:
            raise EvaluationError("quasi-static solve: singular equilibrium Jacobian "
                                  f"near sample {int(active[0])}") from None
        x[active] = xa + step
    else:
        bad = int(active[0])
        raise EvaluationError(f"quasi-static solve did not converge at sample {bad} "
                              f"(t = {motion.time_s[bad]:.3f} s) after {MAX_ITERATIONS} "
                              "iterations")
    if not np.all(np.isfinite(x)):
        raise EvaluationError("quasi-static solve produced non-finite states")
    _, straps = balance.loads(x, rows)

    def strap(name):
        _, _, p_AC_A, f_A, t_A, _ = straps[name]
        return StrapLoads(displacement_m=p_AC_A, force_n=f_A,
                          torque_nm=t_A + np.cross(-0.5 * p_AC_A, f_A))

    return EvaluationResult(level="quasi-static", hand=strap("hand_cuff"),
                            forearm=strap("forearm_cuff"), exo_angles_rad=x[:, 6:],
                            exo_torques_nm=np.zeros((n, joints)),
                            diagnostics={"newton_iterations": iterations,
                                         "base_rotation_vector_rad": x[:, 0:3],
                                         "base_translation_m": x[:, 3:6]})


def equilibrium_at_start(*, settings, design, exo_centre_mm, motion: WristMotion):
    """(X_WorldExoBase, exo angles) of the device at rest on its straps at sample 0.

    The dynamic level starts from here, so it shows the response to the motion rather
    than the device settling onto its straps.
    """
    from pydrake.math import RigidTransform, RotationMatrix
    from pydrake.multibody.plant import MultibodyPlant

    from misalign.motion import WristMotion as Motion
    from misalign.plant import add_wrist_and_exo
    system = add_wrist_and_exo(MultibodyPlant(0.0), design=design, mode="human-led",
                               settings=settings, exo_centre_mm=exo_centre_mm)
    first = Motion(*(np.asarray(getattr(motion, f))[:1] for f in
                     ("time_s", "d2_mm", "rud_rad", "fe_rad", "d2_rate_mm_s",
                      "rud_rate_rad_s", "fe_rate_rad_s")), d2_source=motion.d2_source)
    result = solve_quasi_static(system, first)
    R = rotation_from_vector(result.diagnostics["base_rotation_vector_rad"])[0]
    X = RigidTransform(RotationMatrix(R), result.diagnostics["base_translation_m"][0])
    return X, result.exo_angles_rad[0]
