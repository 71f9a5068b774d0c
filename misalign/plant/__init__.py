"""The plant layer: the Drake MultibodyPlant of a human wrist model and an exoskeleton
design joined by straps, the design and human registries, and the kinematic tree
compiled from the plant."""

from misalign.util._lazy import lazy_exports

_EXPORTS = {
    "DRIVES": "_system",
    "R_BodyCuff": "_frames",
    "WristExoSystem": "_system",
    "add_wrist_and_exo": "_system",
    "configure_context": "_system",
    "cuff_pose": "_frames",
    "load_settings": "_settings",
    "make_parser": "_system",
    "models_directory": "_system",
    "system_for": "_system",
    "validate_settings": "_settings",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
