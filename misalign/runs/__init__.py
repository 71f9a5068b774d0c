"""Studies and comparisons as a library: one case pipeline per run, its files (tables,
summary, plots) and the comparison table."""

from misalign.util._lazy import lazy_exports

_EXPORTS = {
    "INPUT_ERRORS": "_runner",
    "OutputError": "_output",
    "Selection": "_selection",
    "StudyError": "_recording",
    "StudyRun": "_runner",
    "check_output_directory": "_output",
    "format_metrics": "_runner",
    "format_table": "_comparison",
    "load_study_trajectory": "_recording",
    "run_case": "_runner",
    "run_study": "_runner",
    "versions": "_runner",
    "write_comparison": "_comparison",
    "write_study": "_runner",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
