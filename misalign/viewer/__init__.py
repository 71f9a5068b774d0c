"""The 3D viewer on viser: the scene from SceneGraph, the GUI, runs on a timeline,
recording and offscreen rendering."""

from misalign.util._lazy import lazy_exports

_EXPORTS = {
    "BrowserError": "_browser",
    "DrakeScene": "_scene",
    "StudyScene": "_study_scene",
    "ViewError": "_network",
    "Viewer": "_viewer",
    "check_host": "_network",
    "check_view_outputs": "_offscreen",
    "compute_runs": "_runs",
    "show_runs": "_viewer",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
