"""The kinematic tree read from a MultibodyPlant and its compiled loops (kinematics, strap
forces, statics)."""

from misalign.util._lazy import lazy_exports

_EXPORTS = {
    "BLOCK": "_kinematics",
    "CHUNKS": "_kinematics",
    "JOINT_TYPES": "_tree",
    "KinematicTree": "_tree",
    "StateLoads": "_tree",
    "bushing_readout": "_tree",
    "evaluate_states": "_kinematics",
    "fast": "_math",
    "fill_columns": "_kernels",
    "frame_poses": "_kinematics",
    "generalized_forces": "_tree",
    "kinematic_tree": "_tree",
    "load_compiled_kernels": "_kernels",
    "quasi_static_balance": "_statics",
    "rotation_vector_to_quaternion": "_math",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
