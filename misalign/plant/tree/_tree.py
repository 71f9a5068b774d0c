"""The kinematic tree of a configured plant, read once into flat arrays for compiled loops.

``kinematic_tree(system, context)`` reads from the MultibodyPlant and the context that
holds a study's parameters: every body in topological order with its inboard joint
(type, axis, frame offsets), mass and centre of mass; the frames of interest and every
LinearBushingRollPitchYaw (straps and a design's springs) with its constants; joint
damping; gravity. Nothing is re-typed from the SDF files, so a new design needs no code
here. The compiled functions in ``misalign.plant.tree._kernels`` walk these arrays for every
sample; ``misalign.levels._oracle`` checks them against Drake's own per-sample evaluation.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.multibody.tree import BodyIndex, ForceElementIndex, LinearBushingRollPitchYaw

from misalign.plant.tree import _kernels as tree_kernels
from misalign.plant.tree import _vectorised
from misalign.plant.tree._kernels import FLOATING, PRISMATIC, REVOLUTE, WELD
from misalign.plant.tree._patches import (  # noqa: F401 (frame_poses re-exported)
    PatchPath,
    by_bushing_slot,
    frame_poses,
    walk_patches,
)
from misalign.util._errors import InputError

JOINT_TYPES = {
    "weld": WELD,
    "revolute": REVOLUTE,
    "prismatic": PRISMATIC,
    "quaternion_floating": FLOATING,
}


@dataclass(frozen=True)
class KinematicTree:
    body_slots: dict  # BodyIndex -> slot in topological order
    tree: tuple  # parent, joint_type, ..., R_MB, p_MB, fixed, plain (see kernels)
    frames: tuple  # frame_body, R_BF, p_BF, [frames the loads need]
    frame_slots: dict  # FrameIndex -> slot
    # frame A slots, frame C slots, constants (k012 d012 kxyz dxyz), and per slot the
    # index of the contact patch that replaces its law (-1: the bushing's own law).
    bushings: tuple
    bushing_slots: dict  # ForceElementIndex -> slot
    inertia: tuple  # mass, com_B
    joint_damping: np.ndarray  # (nv,) viscous damping per velocity
    gravity: np.ndarray
    nq: int
    nv: int
    # The straps whose law is a contact patch (misalign.plant.straps): their specs, the
    # kernels' arrays of them and the bushing slot each replaces.
    patch_specs: tuple = ()
    patches: tuple = ()
    patch_slots: tuple = ()
    # (bodies, 3, 3) rotational inertia about each body's centre of mass, in its frame:
    # what the dynamic stepper needs beyond the statics' masses and centres.
    rotational_inertia: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 3)))

    def frame(self, frame) -> int:
        return self.frame_slots[frame.index()]

    def body(self, body) -> int:
        return self.body_slots[body.index()]

    def bushing(self, bushing) -> int:
        return self.bushing_slots[bushing.index()]


def _pose_arrays(X):
    return X.rotation().matrix(), X.translation()


def kinematic_tree(system, context, patches=None) -> KinematicTree:
    """Read the configured plant into a KinematicTree (see the module docstring).

    ``patches``: {bushing element: misalign.plant.straps.PatchSpec} for the straps whose
    law is a contact patch rather than their bushing's."""
    from misalign.plant.straps._patch import patch_arrays

    plant = system.plant
    slots, tree, inertia, rotational = _bodies(plant, context)
    bushing_elements = _computed_force_elements(plant)
    frames, frame_slots = _frames(system, context, slots, bushing_elements)
    bushing_slots = {e.index(): k for k, e in enumerate(bushing_elements)}
    patches = dict(patches or {})
    patch_of = np.full(len(bushing_elements), -1, dtype=np.int64)
    patch_slots = tuple(bushing_slots[element.index()] for element in patches)
    for k, slot in enumerate(patch_slots):
        patch_of[slot] = k
    specs = tuple(patches.values())
    bushings = _bushings(context, frame_slots, bushing_elements)
    for slot in patch_slots:
        # The patch is the strap's elasticity and friction; its bushing keeps the damping.
        bushings[2][slot, [0, 1, 2, 6, 7, 8]] = 0.0
    return KinematicTree(
        body_slots=slots,
        tree=tree,
        frames=frames,
        frame_slots=frame_slots,
        bushings=bushings + (patch_of,),
        bushing_slots=bushing_slots,
        patch_specs=specs,
        patches=patch_arrays(specs),
        patch_slots=patch_slots,
        inertia=inertia,
        rotational_inertia=rotational,
        joint_damping=_joint_damping(plant, context),
        gravity=np.array(plant.gravity_field().gravity_vector(), dtype=float),
        nq=plant.num_positions(),
        nv=plant.num_velocities(),
    )


def _computed_force_elements(plant):
    """The plant's bushings, after refusing (by name) any force element or constraint the
    compiled tree does not compute: it models gravity and LinearBushingRollPitchYaw
    (and joint damping) only, and a spring it left out once put a motor's effort
    1.05 N m off Drake's without a word."""
    from pydrake.multibody.tree import UniformGravityFieldElement

    bushings = []
    for i in range(plant.num_force_elements()):
        element = plant.get_force_element(ForceElementIndex(i))
        if isinstance(element, LinearBushingRollPitchYaw):
            bushings.append(element)
        elif not isinstance(element, UniformGravityFieldElement):
            raise InputError(
                f"force element {type(element).__name__} (#{i}) is not modelled by the "
                "compiled tree (gravity and LinearBushingRollPitchYaw are): remove it from "
                "the model, or model it as a bushing"
            )
    if plant.num_constraints():
        raise InputError(
            f"the plant has {plant.num_constraints()} constraint(s) (closed loops, "
            "couplers), which the compiled tree does not model"
        )
    return bushings


def _bodies(plant, context):
    """(body slots, the tree's arrays, (mass, com), rotational inertia about the centre
    of mass): bodies ordered by depth, so a parent's slot always comes before its
    children's."""
    world = plant.world_body().index()
    inboard = {}
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        inboard[joint.child_body().index()] = joint

    def depth(body_index):
        d = 0
        while body_index != world:
            body_index = inboard[body_index].parent_body().index()
            d += 1
        return d

    bodies = sorted(
        (BodyIndex(i) for i in range(plant.num_bodies()) if BodyIndex(i) != world),
        key=lambda b: (depth(b), int(b)),
    )
    slots = {b: k for k, b in enumerate(bodies)}
    nb = len(bodies)
    parent = np.full(nb, -1, dtype=np.int64)
    joint_type = np.zeros(nb, dtype=np.int64)
    joint_q = np.zeros(nb, dtype=np.int64)
    joint_v = np.zeros(nb, dtype=np.int64)
    axis = np.zeros((nb, 3))
    R_PF = np.empty((nb, 3, 3))
    p_PF = np.empty((nb, 3))
    R_MB = np.empty((nb, 3, 3))
    p_MB = np.empty((nb, 3))
    mass = np.empty(nb)
    com = np.empty((nb, 3))
    rotational = np.empty((nb, 3, 3))
    fixed = np.zeros(nb, dtype=np.bool_)
    plain = np.zeros(nb, dtype=np.int64)
    for k, b in enumerate(bodies):
        joint = inboard[b]
        kind = JOINT_TYPES.get(joint.type_name())
        if kind is None:
            raise InputError(
                f"joint {joint.name()}: type {joint.type_name()} is not supported "
                "(weld, revolute, prismatic and floating joints are)"
            )
        parent[k] = slots.get(joint.parent_body().index(), -1)
        # Welded (through welds) to the world: never moves.
        fixed[k] = kind == WELD and (parent[k] < 0 or fixed[parent[k]])
        joint_type[k] = kind
        joint_q[k] = joint.position_start()
        joint_v[k] = joint.velocity_start()
        X_PF = joint.frame_on_parent().CalcPoseInBodyFrame(context)
        if kind == WELD:
            X_PF = X_PF @ joint.X_FM()
        elif kind == REVOLUTE:
            axis[k] = joint.revolute_axis()
        elif kind == PRISMATIC:
            axis[k] = joint.translation_axis()
        X_MB = joint.frame_on_child().CalcPoseInBodyFrame(context).inverse()
        R_PF[k], p_PF[k] = _pose_arrays(X_PF)
        R_MB[k], p_MB[k] = _pose_arrays(X_MB)
        # Exactly unrotated joint frames let the kernels skip rotation products.
        identity = np.eye(3)
        plain[k] = (1 if np.array_equal(R_PF[k], identity) else 0) | (
            2 if np.array_equal(R_MB[k], identity) and not p_MB[k].any() else 0
        )
        inertia = plant.get_body(b).CalcSpatialInertiaInBodyFrame(context)
        mass[k] = inertia.get_mass()
        com[k] = inertia.get_com()
        c = com[k]
        # About Bo to about the centre of mass (parallel axes).
        rotational[k] = inertia.CalcRotationalInertia().CopyToFullMatrix3() - mass[k] * (
            np.dot(c, c) * np.eye(3) - np.outer(c, c)
        )
    tree = (parent, joint_type, joint_q, joint_v, axis, R_PF, p_PF, R_MB, p_MB, fixed, plain)
    return slots, tree, (mass, com), rotational


def _frames(system, context, slots, bushing_elements):
    """((frame body slots, R_BF, p_BF, [hot]), frame index -> slot). The frames the loads
    need come first (bushings, the rigid mount's cuff): the kernels update only those
    ``hot`` ones per sample; the rest are for drawing."""
    world = system.plant.world_body().index()
    frames = {}
    for element in bushing_elements:
        for frame in (element.frameA(), element.frameC()):
            frames.setdefault(frame.index(), frame)
    frames.setdefault(system.frame("exo_forearm_cuff").index(), system.frame("exo_forearm_cuff"))
    hot = len(frames)
    for frame in system.frames.values():
        frames.setdefault(frame.index(), frame)
    frame_list = list(frames.values())
    frame_body = np.empty(len(frame_list), dtype=np.int64)
    R_BF = np.empty((len(frame_list), 3, 3))
    p_BF = np.empty((len(frame_list), 3))
    for k, frame in enumerate(frame_list):
        if frame.body().index() == world:
            raise InputError(f"frame {frame.name()}: frames on the world body are not supported")
        frame_body[k] = slots[frame.body().index()]
        R_BF[k], p_BF[k] = _pose_arrays(frame.CalcPoseInBodyFrame(context))
    frame_slots = {frame.index(): k for k, frame in enumerate(frame_list)}
    return (frame_body, R_BF, p_BF, np.array([hot], dtype=np.int64)), frame_slots


def _bushings(context, frame_slots, bushing_elements):
    """(frame A slots, frame C slots, (N, 12) constants: torque stiffness and damping,
    force stiffness and damping) of the plant's bushings."""
    bushing_A = np.array(
        [frame_slots[e.frameA().index()] for e in bushing_elements], dtype=np.int64
    )
    bushing_C = np.array(
        [frame_slots[e.frameC().index()] for e in bushing_elements], dtype=np.int64
    )
    constants = np.array(
        [
            np.concatenate(
                [
                    e.GetTorqueStiffnessConstants(context),
                    e.GetTorqueDampingConstants(context),
                    e.GetForceStiffnessConstants(context),
                    e.GetForceDampingConstants(context),
                ]
            )
            for e in bushing_elements
        ]
    ).reshape(len(bushing_elements), 12)
    return bushing_A, bushing_C, constants


def _joint_damping(plant, context) -> np.ndarray:
    damping = np.zeros(plant.num_velocities())
    for index in plant.GetJointIndices():
        joint = plant.get_joint(index)
        if joint.num_velocities() > 0:
            start = joint.velocity_start()
            damping[start : start + joint.num_velocities()] = joint.GetDampingVector(context)
    return damping


@dataclass(frozen=True)
class StateLoads:
    """What one pass over a set of states gives (see ``evaluate_states``)."""

    positions: np.ndarray
    velocities: np.ndarray
    generalized: np.ndarray  # (N, nv)
    displacement: np.ndarray  # (N, straps, 3) p_AoCo_A
    force: np.ndarray  # (N, straps, 3) on C, in A
    torque: np.ndarray  # (N, straps, 3) on C about Co, in A
    root_force: np.ndarray  # (N, 3) subtree load in the frame's axes (or zeros)
    root_moment: np.ndarray  # (N, 3) about the frame's origin
    # Contact-patch straps (KinematicTree.patch_slots order): their path's outputs.
    patches: PatchPath | None = None


# Fewer samples than this: numpy's pass (misalign.plant.tree._vectorised, 1-3 ms per
# thousand samples on the shipped designs) rather than the compiled one (0.5-1 ms per
# thousand, after about 6 s of compilation at the first run after an install). A
# default study's 4001 samples then need no compilation on a fresh machine or a fresh
# Dask worker; long recordings pay it once and gain it back.
COMPILED_SAMPLES = 20_000


def evaluate_states(
    tree: KinematicTree,
    q,
    v,
    bushing_slots=(),
    *,
    root_slot=-1,
    frame_slot=0,
    velocities=None,
    with_velocity=True,
    compiled: bool | None = None,
    patch_path: PatchPath | None = None,
) -> StateLoads:
    """One pass over the states: generalized forces (of every velocity, or of the
    indices in ``velocities`` only), the listed bushings' loads and (``root_slot`` >= 0)
    the static load on a subtree, about and in a frame.

    ``compiled``: the numba pass (True) or numpy's (False); by default the compiled one
    from ``COMPILED_SAMPLES`` samples on. The choice rests on the number of samples
    only, so the same states give the same output on a first run and on later ones.
    """
    q, v = _states(tree, q, v)
    n, count = q.shape[0], len(bushing_slots)
    generalized = np.empty((n, tree.nv))
    displacement = np.empty((n, count, 3))
    force = np.empty((n, count, 3))
    torque = np.empty((n, count, 3))
    root_force = np.zeros((n, 3))
    root_moment = np.zeros((n, 3))
    wanted = np.ones(tree.nv, dtype=np.bool_)
    if velocities is not None:
        wanted[:] = False
        wanted[np.asarray(velocities, dtype=np.int64)] = True
    if compiled is None:
        compiled = n >= COMPILED_SAMPLES
    if tree.patch_slots and patch_path is None:
        patch_path = walk_patches(tree, q, compiled=compiled)
    given = patch_path.wrench if tree.patch_slots else np.zeros((1, 1, 6))
    if tree.patch_slots:
        # The kernels read a patch strap's wrench by bushing slot.
        given = by_bushing_slot(tree, given)
    run = tree_kernels.evaluate_states if compiled else _vectorised.evaluate_states
    run(
        q,
        v,
        with_velocity,
        tree.tree,
        tree.frames,
        tree.bushings + (given,),
        tree.inertia,
        tree.gravity,
        tree.joint_damping,
        np.asarray(bushing_slots, dtype=np.int64),
        int(root_slot),
        int(frame_slot),
        wanted,
        generalized,
        displacement,
        force,
        torque,
        root_force,
        root_moment,
    )
    return StateLoads(
        positions=q,
        velocities=v,
        generalized=generalized,
        displacement=displacement,
        force=force,
        torque=torque,
        root_force=root_force,
        root_moment=root_moment,
        patches=patch_path,
    )


def generalized_forces(tree: KinematicTree, q, v, *, with_velocity=True):
    """(N, nv) generalized forces of gravity, bushings and joint damping at each state."""
    return evaluate_states(tree, q, v, with_velocity=with_velocity).generalized


def bushing_readout(tree: KinematicTree, q, v, bushing_slots, *, with_velocity=True):
    """p_AoCo_A, force on C, torque on C about Co (in A) of each listed bushing:
    three (N, len(bushing_slots), 3) arrays."""
    loads = evaluate_states(tree, q, v, bushing_slots, with_velocity=with_velocity)
    return loads.displacement, loads.force, loads.torque


def _states(tree, q, v):
    q = np.ascontiguousarray(np.atleast_2d(q), dtype=float)
    v = np.ascontiguousarray(np.atleast_2d(v), dtype=float)
    if q.shape != (q.shape[0], tree.nq) or v.shape != (q.shape[0], tree.nv):
        raise ValueError(
            f"states must be (N, {tree.nq}) positions and (N, {tree.nv}) "
            f"velocities, got {q.shape} and {v.shape}"
        )
    return q, v
