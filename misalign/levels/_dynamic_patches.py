"""The straps' contact patches in Drake's Simulator: a LeafSystem that applies each
patch's wrench to the limb and the exo, stepping the patches' stick-slip state at every
sample of the motion (misalign.plant.straps._patch), as the other levels and the
compiled stepper do: a patch's law is then the same whatever the plant's time step.

Each patch strap's bushing stays in the plant with its damping only (its stiffness is
zeroed in the simulated context): the patch carries the strap's elasticity, pressure and
friction, the bushing its viscous damping, as at the other levels. The wrench is
computed from the state at the start of a step and held over it (SAP treats applied
forces explicitly, as it does bushings); the step limit counts the patch at its
small-load stiffness (``equivalent_bushing_stiffness``).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import BasicVector, LeafSystem

from misalign.plant.straps._patch import equivalent_bushing_stiffness, patch_step


class PatchForces(LeafSystem):
    """Input: the plant's body poses; output: the patches' spatial forces on the bodies;
    discrete state: every element's anchor (3) and regime (1)."""

    def __init__(self, plant, context, tree, bushings, sample_period_s, state):
        super().__init__()
        self._patches = tree.patches
        self._straps = []
        for bushing in bushings:
            A, C = bushing.frameA(), bushing.frameC()
            self._straps.append(
                (
                    A.body().index(),
                    C.body().index(),
                    A.CalcPoseInBodyFrame(context),
                    C.CalcPoseInBodyFrame(context),
                )
            )
        anchors, regimes = state
        self._shape = anchors.shape
        initial = np.concatenate([anchors.ravel(), regimes.ravel().astype(float)])
        self._state = self.DeclareDiscreteState(BasicVector(initial))
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()])
        )
        self.DeclareAbstractOutputPort(
            "spatial_forces",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._forces,
        )
        self.DeclarePeriodicDiscreteUpdateEvent(sample_period_s, 0.0, self._commit)

    @property
    def poses_input(self):
        return self._poses

    def _unpack(self, vector):
        count = int(np.prod(self._shape))
        anchors = np.array(vector[:count]).reshape(self._shape)
        regimes = np.rint(vector[count:]).astype(np.int64).reshape(self._shape[:2])
        return anchors, regimes

    def _poses_AC(self, context):
        """(patches, 12) X_AC and the world poses of each strap's frames A and C."""
        poses = self._poses.Eval(context)
        X_AC = np.zeros((len(self._straps), 12))
        frames = []
        for k, (body_A, body_C, X_BA, X_BC) in enumerate(self._straps):
            X_WA = poses[int(body_A)] @ X_BA
            X_WC = poses[int(body_C)] @ X_BC
            X = X_WA.inverse() @ X_WC
            X_AC[k, :9] = X.rotation().matrix().ravel()
            X_AC[k, 9:] = X.translation()
            frames.append((X_WA, X_WC))
        return X_AC, frames

    def _wrenches(self, context, commit):
        anchors, regimes = self._unpack(context.get_discrete_state(self._state).value())
        X_AC, frames = self._poses_AC(context)
        wrench = np.zeros((len(self._straps), 6))
        patch_step(X_AC, self._patches, anchors, regimes, wrench, commit)
        return wrench, frames, anchors, regimes

    def _forces(self, context, output):
        wrench, frames, _, _ = self._wrenches(context, commit=False)
        poses = self._poses.Eval(context)
        forces = []
        for (body_A, body_C, _, X_BC), (X_WA, X_WC), w in zip(self._straps, frames, wrench):
            R_WA = X_WA.rotation()
            force_W, moment_W = R_WA @ w[:3], R_WA @ w[3:]
            on_limb = ExternallyAppliedSpatialForce()
            on_limb.body_index = body_C
            on_limb.p_BoBq_B = X_BC.translation()
            on_limb.F_Bq_W = SpatialForce(moment_W, force_W)
            on_exo = ExternallyAppliedSpatialForce()
            on_exo.body_index = body_A
            # The reaction at the same point, Co, expressed in the exo body.
            on_exo.p_BoBq_B = poses[int(body_A)].inverse() @ X_WC.translation()
            on_exo.F_Bq_W = SpatialForce(-moment_W, -force_W)
            forces.extend([on_limb, on_exo])
        output.set_value(forces)

    def _commit(self, context, discrete_state):
        _, _, anchors, regimes = self._wrenches(context, commit=True)
        discrete_state.get_mutable_vector(self._state).SetFromVector(
            np.concatenate([anchors.ravel(), regimes.ravel().astype(float)])
        )


def patch_bushing_indices(case):
    """The ForceElementIndex of each patch strap's bushing, in the tree's patch order (the
    same in every plant built from the case's models)."""
    by_slot = {slot: index for index, slot in case.tree.bushing_slots.items()}
    return [by_slot[slot] for slot in case.tree.patch_slots]


def stiffen_for_the_step_limit(case, context):
    """Give each patch strap's bushing the patch's small-load stiffness in ``context``,
    so that the explicit step limit counts it."""
    for index, spec in zip(patch_bushing_indices(case), case.tree.patch_specs):
        k_xyz, k_rpy = equivalent_bushing_stiffness(spec)
        bushing = case.plant.get_force_element(index)
        bushing.SetForceStiffnessConstants(context, np.array(k_xyz))
        bushing.SetTorqueStiffnessConstants(context, np.array(k_rpy))


def patch_forces_for(builder, plant, context, case, sample_period_s, state):
    """Add the PatchForces of the case's patch straps to a diagram of ``plant`` (built from
    the case's models, ``context`` configured): their bushings keep only their damping,
    the system is wired between the plant's poses and its applied forces."""
    bushings = [plant.get_force_element(index) for index in patch_bushing_indices(case)]
    forces = builder.AddSystem(
        PatchForces(plant, context, case.tree, bushings, sample_period_s, state)
    )
    builder.Connect(plant.get_body_poses_output_port(), forces.poses_input)
    builder.Connect(forces.get_output_port(), plant.get_applied_spatial_force_input_port())
    return forces, bushings


def leave_only_damping(bushings, context):
    """Zero the stiffness of the patch straps' bushings in a plant's context."""
    for bushing in bushings:
        bushing.SetForceStiffnessConstants(context, np.zeros(3))
        bushing.SetTorqueStiffnessConstants(context, np.zeros(3))


def patch_spatial_forces(plant, context, bushing, wrench):
    """[(body, p_BoCo_W, spatial force in W)]: a patch's wrench (force on the limb and
    moment about Co, in A) on the limb's body and, opposite, the exo's, at Co."""
    X_WA = bushing.frameA().CalcPoseInWorld(context)
    p_WCo = bushing.frameC().CalcPoseInWorld(context).translation()
    R_WA = X_WA.rotation().matrix()
    force_W, moment_W = R_WA @ wrench[:3], R_WA @ wrench[3:]
    out = []
    for body, sign in ((bushing.frameC().body(), 1.0), (bushing.frameA().body(), -1.0)):
        p_WBo = body.EvalPoseInWorld(context).translation()
        out.append((body, p_WCo - p_WBo, SpatialForce(sign * moment_W, sign * force_W)))
    return out


def add_patch_forces(plant, context, wrenches, forces):
    """Add {bushing index: (6,) wrench} of the patch straps into MultibodyForces."""
    for index, wrench in wrenches.items():
        bushing = plant.get_force_element(index)
        for body, p_BoCo_W, spatial in patch_spatial_forces(plant, context, bushing, wrench):
            body.AddInForce(context, p_BoCo_W, spatial, plant.world_frame(), forces)


def patch_wrench_path(case, positions) -> dict:
    """{bushing index: (N, 6) wrench} of the case's patches walked along the states."""
    if not case.tree.patch_slots:
        return {}
    from misalign.plant.tree._patches import walk_patches

    path = walk_patches(case.tree, positions, compiled=True)
    return {index: path.wrench[:, k] for k, index in enumerate(patch_bushing_indices(case))}
