"""The wrist's kinematics: Yu & Xu's modified-DH chain (forward kinematics, exact inverse
kinematics) and its compiled kernels."""

from misalign.util._lazy import lazy_exports

_EXPORTS = {
    "FE_RANGE_DEG": "_chain",
    "RUD_RANGE_DEG": "_chain",
    "R_0L": "_chain",
    "angles_from_sensor_poses": "_chain",
    "conventional_forward_kinematics": "_chain",
    "dh_transform": "_chain",
    "fingertip_position": "_chain",
    "forward_kinematics": "_chain",
    "hand_rotation": "_chain",
    "inverse_kinematics": "_chain",
    "inverse_kinematics_as_printed": "_chain",
    "link_transforms": "_chain",
    "rotation_centre": "_chain",
    "sensor_poses_to_wrist": "_chain",
    "sensor_to_wrist_transform": "_chain",
    "wrist_forward_kinematics": "_kernels",
    "wrist_poses_to_sensor": "_chain",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
