"""One study case: a design on a wrist motion, its plant context and what every level shares.

``prepare_case`` resolves the design's parameters for the study (e.g. an optimised
centre), takes the cached plant of (human, design, mount, drive, gravity), writes the
study's parameters into a fresh context and reads the kinematic tree from it. The levels
(``kinematic``, ``quasistatic``, ``simulation``) all return a ``PlantTrajectory``: the
plant's positions, velocities and motor efforts over time, which ``readout`` turns into
loads. The prescribed part of every state (the human model's joints from the motion,
the driven motors' from the design's drive law) is built here once.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from misalign.plant._system import WristExoSystem, configure_context, system_for
from misalign.plant.straps._calibration import strap_patches
from misalign.plant.tree._tree import KinematicTree, kinematic_tree
from misalign.trajectory.motion import WristMotion
from misalign.util._errors import InputError


class LevelError(InputError):
    """A level asked of a case it cannot evaluate (e.g. kinematic with passive DOFs)."""


class EvaluationError(RuntimeError):
    """Numerical trouble: a solve that did not converge, a diverging simulation."""


@dataclass(frozen=True)
class PlantTrajectory:
    """What every level returns: the plant's state and motor efforts at each sample."""

    time_s: np.ndarray
    positions: np.ndarray  # (N, nq), Drake's order
    velocities: np.ndarray  # (N, nv)
    efforts: np.ndarray  # (N, motors): N m (revolute) or N (prismatic)
    level: str
    diagnostics: dict = field(default_factory=dict)
    # The compiled pass a level already made over exactly these states (a
    # misalign.plant.tree._tree.StateLoads), so that the readout does not repeat it.
    state_loads: object = None
    # The straps' contact patches along the path, when a level stepped them itself
    # (a misalign.plant.tree._tree.PatchPath; None: the readout steps them).
    patch_path: object = None


@dataclass
class StudyCase:
    design: object
    settings: object
    parameters: object
    centre_mm: float
    preparation: object
    system: WristExoSystem
    context: object
    tree: KinematicTree
    motion: WristMotion
    law: dict
    # The human model's joints over the motion (joint name -> (positions, rates), SI),
    # where its centre is at neutral (mm along X0) and at every sample ((N, 3) in {0}).
    human_law: dict
    neutral_centre_mm: float
    human_centre_mm: np.ndarray

    @property
    def plant(self):
        return self.system.plant

    @property
    def human_model(self):
        return self.system.human_model

    def configure(self, system: WristExoSystem, context):
        """Write this case's parameters into a context of ``system``: this case's plant
        or another built from the same models (a simulation's, the viewer's)."""
        configure_context(
            system,
            context,
            self.settings,
            self.parameters,
            centre_mm=self.centre_mm,
            neutral_centre_mm=self.neutral_centre_mm,
        )

    @property
    def centre_offset_mm(self):
        """(N,) the human's centre minus the exo's fixed centre along X0, mm."""
        return self.human_centre_mm[:, 0] - self.centre_mm

    def prescribed_states(self, *, with_rates=True):
        """(q, v) over the samples: the human's joints from the motion and the driven
        motors' from the drive law; passive coordinates at their neutral guesses
        (motor joints passive: the law's angles; others 0; a floating base aligned)."""
        plant, motion = self.plant, self.motion
        q_default = np.array(plant.GetPositions(self.context), dtype=float)
        for joint in self.system.exo_joints:
            q_default[joint.position_start()] = 0.0
        if self.system.floating_base:
            start = self.system.base_body.floating_positions_start()
            q_default[start : start + 7] = [1.0, 0, 0, 0, 0, 0, 0]
        q_columns, v_columns = [], []
        for joint in self.system.human_joints:
            values, rates = self.human_law[joint.name()]
            q_columns.append((joint, values, 1.0))
            v_columns.append((joint, rates, 1.0))
        driven = {int(j.index()) for j in self.system.driven_joints}
        for joint in self.system.motor_joints:
            values, rates = self.law[joint.name()]
            q_columns.append((joint, values, 1.0))
            if int(joint.index()) in driven:
                v_columns.append((joint, rates, 1.0))
        if not with_rates:
            v_columns = []
        q = _filled(
            motion.samples, q_default, [(j.position_start(), a, k) for j, a, k in q_columns]
        )
        v = _filled(
            motion.samples,
            np.zeros(plant.num_velocities()),
            [(j.velocity_start(), a, k) for j, a, k in v_columns],
        )
        return q, v

    def motor_velocity_indices(self):
        return np.array([j.velocity_start() for j in self.system.motor_joints], dtype=np.int64)

    def motor_efforts(self, generalized):
        """(N, motors) what driven motors supply: minus the generalized force the rest of
        the plant leaves on their rows; zero when the motors are off (passive)."""
        efforts = -generalized[:, self.motor_velocity_indices()]
        if self.system.drive != "driven":
            efforts = np.zeros_like(efforts)
        return efforts


def _filled(n, default_row, columns):
    """(n, len(default_row)) rows of ``default_row`` with columns (index, (n,) values,
    scale) written in, in one compiled pass."""
    from misalign.plant.tree._kernels import fill_columns

    out = np.empty((n, len(default_row)))
    if not columns:
        out[:] = default_row
        return out
    sources = tuple(
        np.ascontiguousarray(np.broadcast_to(np.asarray(values, dtype=float), (n,)))
        for _, values, _ in columns
    )
    fill_columns(
        out,
        np.asarray(default_row, dtype=float),
        sources,
        np.array([index for index, _, _ in columns], dtype=np.int64),
        np.array([scale for _, _, scale in columns], dtype=float),
    )
    return out


def case_with(design, settings, motion, preparation) -> StudyCase:
    """A case from already resolved parameters (what an optimiser's candidates use)."""
    system = system_for(
        design,
        settings.resolved_mount,
        settings.drive,
        settings.gravity_in_forearm_m_s2,
        human=settings.human,
    )
    context = system.plant.CreateDefaultContext()
    neutral_centre_mm = neutral_centre_of(motion, preparation.centre_mm)
    configure_context(
        system,
        context,
        settings,
        preparation.parameters,
        centre_mm=preparation.centre_mm,
        neutral_centre_mm=neutral_centre_mm,
    )
    human = system.human_model
    human_law = human.joint_law(motion, neutral_centre_mm=neutral_centre_mm)
    law = design.drive_law(
        motion, preparation.parameters, centre_mm=preparation.centre_mm, **preparation.law_inputs
    )
    missing = [j.name() for j in system.motor_joints if j.name() not in law]
    if missing:
        raise InputError(
            f"design {design.name}: its drive law gives no motion for motor "
            f"joint(s) {', '.join(missing)}"
        )
    return StudyCase(
        design=design,
        settings=settings,
        parameters=preparation.parameters,
        centre_mm=preparation.centre_mm,
        preparation=preparation,
        system=system,
        context=context,
        tree=kinematic_tree(system, context, strap_patches(system, settings)),
        motion=motion,
        law=law,
        human_law=human_law,
        neutral_centre_mm=neutral_centre_mm,
        human_centre_mm=human.centre_path_mm(motion, neutral_centre_mm=neutral_centre_mm),
    )


def neutral_centre_of(motion, exo_centre_mm) -> float:
    """Where the human's centre sits at neutral (mm along X0): the motion's, or, for a
    motion made without one, the exo's centre (aligned at neutral)."""
    if motion.neutral_d2_mm is not None:
        return float(motion.neutral_d2_mm)
    return float(exo_centre_mm)
