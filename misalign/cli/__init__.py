"""The commands: argument definitions, the one-line error policy, and the bodies of python -m misalign.study, misalign.view and misalign.fit. The library never imports this layer."""

from misalign.util._lazy import lazy_exports

_EXPORTS = {
    "COLUMN_RANGES": "_fit",
    "InputError": "_fit",
    "LOOPBACK_HOST": "_common",
    "MAX_FPS": "_view",
    "MIN_SAMPLES": "_fit",
    "MIN_SPAN_DEG": "_fit",
    "OneLineErrorParser": "_common",
    "PLOT_PROCESS_VARIABLE": "_study",
    "POLYNOMIAL_NAMES": "_fit",
    "PROGRAM": "_fit",
    "RATIONAL_NAMES": "_fit",
    "RECORDING_FLAGS": "_common",
    "SINGLE_STUDY_FLAGS": "_study_files",
    "add_recording_arguments": "_common",
    "add_server_arguments": "_common",
    "add_study_arguments": "_common",
    "build_argument_parser": "_study",
    "build_parser": "_fit",
    "check_frame_time": "_common",
    "check_no_single_study_flags": "_study_files",
    "check_port_number": "_common",
    "check_workers": "_study_files",
    "default_out_dir": "_study",
    "default_workers": "_study_files",
    "design_help": "_common",
    "design_list": "_common",
    "format_report": "_fit",
    "human_help": "_common",
    "interruptible": "_common",
    "one_line": "_common",
    "recording_from_arguments": "_common",
    "reporter": "_common",
    "run": "_fit",
    "run_study_file": "_study_files",
    "settings_from_arguments": "_common",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
