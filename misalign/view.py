"""Interactive 3D viewer of a misalign study: the human wrist and the exoskeleton
drawn from the Drake models' own geometry, the two rotation centres, the misalignment
between them and the strap forces, over the recorded motion.

Starts a viser server on 127.0.0.1 and prints its URL; open it in a browser. The
panel has a time slider with play/pause and speed, a design, d2-model, mode, level
and strap-stiffness controls that re-run the study and redraw, and a plot of strap
force over time with markers at the current time. Ctrl-C stops the server.

Markers (world frame = the paper's {0}: X distal along the forearm, Y ulnar, Z volar;
the view's up is opposite gravity):
  red sphere      the human wrist's rotation centre, moving along X with d2
  green sphere    the exoskeleton's fixed joint centre
  magenta arrow   misalignment: from the exo centre to the human centre
  orange arrow    hand strap force on the hand, at the hand cuff (5 mm per N)
  cyan arrow      forearm strap force on the forearm (robot-led: the mount load)

Offscreen (no display needed):
  --record out.viser   a viser recording (play it with viser's static viewer)
  --html out.html      one self-contained HTML file that plays from disk
  --png out.png        one rendered frame at --time T (headless Chromium)

Example:
    python -m misalign.view --design fixed_axis
    python -m misalign.view --design fixed_axis --mode human-led --level quasi-static
    python -m misalign.view --design fixed_axis --png frame.png --time 2.0
"""

from __future__ import annotations

import argparse
import dataclasses
import ipaddress
import os
import socket
import sys
import threading
import time
from pathlib import Path

import numpy as np

LOOPBACK_HOST = "127.0.0.1"
FORCE_SCALE_M_PER_N = 0.01           # arrow length: 10 mm per newton
# Millimetre misalignments vanish next to a 25 cm arm: draw the vector this many times
# longer (the label gives the true length).
MISALIGNMENT_DRAWN_SCALE = 10.0
HUMAN_OPACITY = 0.8                  # see-through skin so the centres show
# Force arrows start this far dorsal of the cuff centre (outside the exo plate).
ARROW_DORSAL_OFFSET_M = 0.045
RECORD_FPS = 25.0
PLOT_POINTS = 400                    # plot decimated to this many samples
PLOT_UPDATE_S = 0.1                  # plot cursor refresh, wall-clock seconds
PLAY_TICK_S = 1.0 / 30.0
COLORS = {
    "exo_centre": (30, 170, 60),
    "misalignment": (200, 30, 200),
    "hand_force": (245, 120, 20),
    "forearm_force": (20, 190, 210),
}


class ViewError(ValueError):
    """Bad viewer request (e.g. a non-loopback host not asked for explicitly)."""


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_host(host: str, explicit: bool) -> str:
    """The host to bind: loopback unless a non-loopback one was asked for explicitly."""
    if not is_loopback(host) and not explicit:
        raise ViewError(f"refusing to bind the viewer to non-loopback address {host!r}: "
                        "anyone on the network could connect; pass --host explicitly "
                        "(allow_remote=True) to serve beyond this machine")
    return host


def _up_direction(gravity):
    g = np.asarray(gravity, dtype=float)
    norm = np.linalg.norm(g)
    return (0.0, 0.0, 1.0) if norm == 0 else tuple(-g / norm)


class StudyScene:
    """The drawn state of one StudyRun: plant, SceneGraph adapter, markers, arrows."""

    def __init__(self, server, run, *, root="/study"):
        from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
        from pydrake.systems.framework import DiagramBuilder

        from misalign.designs import design_by_name
        from misalign.plant import add_wrist_and_exo, configure_context
        from misalign.scene import DrakeScene

        self.run = run
        settings = run.settings
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        self.system = add_wrist_and_exo(plant, design=design_by_name(settings.design),
                                        mode=settings.mode, settings=settings,
                                        exo_centre_mm=run.exo_centre_mm)
        self.plant = plant
        self.context = plant.CreateDefaultContext()
        configure_context(self.system, self.context)
        self.human_name = plant.GetModelInstanceName(self.system.human)
        self.exo_name = plant.GetModelInstanceName(self.system.exo)
        self.drake = DrakeScene(server.scene, plant, scene_graph, root=f"{root}/bodies",
                                opacity_by_model={self.human_name: HUMAN_OPACITY})
        self.base_body = plant.GetBodyByName(self.system.design.base_body, self.system.exo)
        self.base_poses = self._base_poses()
        scene = server.scene
        self.exo_centre = scene.add_icosphere(f"{root}/markers/exo_centre", radius=0.005,
                                              color=COLORS["exo_centre"])
        arrow = dict(shaft_radius=0.0015, head_radius=0.004, head_length=0.008)
        self.misalignment = scene.add_arrows(f"{root}/markers/misalignment",
                                             points=np.zeros((1, 2, 3), np.float32),
                                             colors=COLORS["misalignment"], **arrow)
        self.centre_label = scene.add_label(f"{root}/markers/centre_label", "",
                                            anchor="bottom-left", font_screen_scale=0.8)
        force_arrow = dict(shaft_radius=0.002, head_radius=0.005, head_length=0.01)
        self.hand_arrow = scene.add_arrows(f"{root}/forces/hand",
                                           points=np.zeros((1, 2, 3), np.float32),
                                           colors=COLORS["hand_force"], **force_arrow)
        self.forearm_arrow = scene.add_arrows(f"{root}/forces/forearm",
                                              points=np.zeros((1, 2, 3), np.float32),
                                              colors=COLORS["forearm_force"], **force_arrow)
        self.hand_label = scene.add_label(f"{root}/forces/hand_label", "",
                                          anchor="bottom-center")
        self.forearm_label = scene.add_label(f"{root}/forces/forearm_label", "",
                                             anchor="bottom-center")
        self.root = root
        self.index = None

    # -- poses ---------------------------------------------------------------------
    def _base_poses(self):
        """(R (N,3,3), p (N,3)) of the floating exo base, or None when welded."""
        run = self.run
        if self.system.mode != "human-led":
            return None
        # Both human-led levels report the floating base's pose per sample.
        from scipy.spatial.transform import Rotation
        diagnostics = run.result.diagnostics
        return (Rotation.from_rotvec(np.asarray(diagnostics["base_rotation_vector_rad"])).as_matrix(),
                np.asarray(diagnostics["base_translation_m"]))

    def sample_index(self, time_s) -> int:
        t = self.run.motion.time_s
        i = int(np.searchsorted(t, time_s))
        i = min(max(i, 0), len(t) - 1)
        if i > 0 and abs(t[i - 1] - time_s) <= abs(t[i] - time_s):
            i -= 1
        return i

    def set_sample(self, i):
        """Put the plant context at sample i (human joints, exo joints, exo base)."""
        from pydrake.math import RigidTransform, RotationMatrix

        from misalign.plant import set_exo_joints, set_human_joints
        motion, result = self.run.motion, self.run.result
        set_human_joints(self.system, self.context, motion.d2_mm[i], motion.rud_rad[i],
                         motion.fe_rad[i])
        set_exo_joints(self.system, self.context, result.exo_angles_rad[i])
        if self.base_poses is not None:
            R, p = self.base_poses
            self.plant.SetFreeBodyPose(self.context, self.base_body,
                                       RigidTransform(RotationMatrix(R[i]), p[i]))

    def frame_state(self, i):
        """Everything drawn at sample i, computed (no messages sent)."""
        self.set_sample(i)
        context, frames = self.context, self.system.frames
        result, motion = self.run.result, self.run.motion
        state = {"poses": self.drake.poses(context)}
        human_centre = frames["carpus"].CalcPoseInWorld(context).translation()
        exo_centre = frames["exo_centre"].CalcPoseInWorld(context).translation()
        state["human_centre"], state["exo_centre"] = human_centre, exo_centre
        state["misalignment_mm"] = 1e3 * np.linalg.norm(human_centre - exo_centre)
        state["d2_mm"] = float(motion.d2_mm[i])
        for name, loads, cuff in (("hand", result.hand, "exo_hand_cuff"),
                                  ("forearm", result.forearm, "exo_forearm_cuff")):
            X_0A = frames[cuff].CalcPoseInWorld(context)
            R_0A = X_0A.rotation().matrix()
            force_0 = R_0A @ np.asarray(loads.force_n[i])
            # Cuff Y is palmar: start the arrow on the dorsal side, over the strap.
            origin = X_0A.translation() - ARROW_DORSAL_OFFSET_M * R_0A[:, 1]
            state[name] = (origin, force_0, float(np.linalg.norm(force_0)))
        return state

    def apply(self, state):
        """Send one frame: body poses, markers, arrows, labels."""
        for key, (wxyz, position) in state["poses"].items():
            frame = self.drake.nodes[key].frame
            frame.wxyz = wxyz
            frame.position = position
        human, exo = state["human_centre"], state["exo_centre"]
        self.exo_centre.position = exo
        drawn_tip = exo + MISALIGNMENT_DRAWN_SCALE * (human - exo)
        self.misalignment.points = np.array([[exo, drawn_tip]], dtype=np.float32)
        self.centre_label.position = human + np.array([0.0, 0.0, 0.012])
        self.centre_label.text = (f"d2 {state['d2_mm']:.1f} mm, misalignment "
                                  f"{state['misalignment_mm']:.1f} mm "
                                  f"(drawn x{MISALIGNMENT_DRAWN_SCALE:g})")
        forearm_name = "forearm" if self.system.mode == "human-led" else "forearm mount"
        for name, arrow, label, text in (
                ("hand", self.hand_arrow, self.hand_label, "hand"),
                ("forearm", self.forearm_arrow, self.forearm_label, forearm_name)):
            origin, force, magnitude = state[name]
            tip = origin + FORCE_SCALE_M_PER_N * force
            arrow.points = np.array([[origin, tip]], dtype=np.float32)
            label.position = tip
            label.text = f"{text} {magnitude:.1f} N"

    def show(self, i):
        self.apply(self.frame_state(i))
        self.index = i

    def set_visible(self, which, visible):
        if which == "human":
            self.drake.set_visible(self.human_name, visible)
        elif which == "exo":
            self.drake.set_visible(self.exo_name, visible)
        elif which == "forces":
            for handle in (self.hand_arrow, self.forearm_arrow, self.hand_label,
                           self.forearm_label):
                handle.visible = visible
        elif which == "markers":
            for handle in (self.exo_centre, self.misalignment, self.centre_label):
                handle.visible = visible
        else:
            raise ValueError(f"unknown part {which!r}")

    def remove(self):
        self.drake.remove()
        for handle in (self.exo_centre, self.misalignment, self.centre_label,
                       self.hand_arrow, self.forearm_arrow, self.hand_label,
                       self.forearm_label):
            handle.remove()


class Viewer:
    """A viser server showing one study; usable from tests and scripts.

        viewer = Viewer(settings).start()     # or Viewer(run=run)
        viewer.url; viewer.set_time(2.0); viewer.recompute(new_settings)
        viewer.close()                        # frees the port
    """

    def __init__(self, settings=None, *, run=None, host=LOOPBACK_HOST, port=0,
                 allow_remote=False, gui=True, verbose=False):
        from misalign.study import run_study
        self.host = check_host(host, allow_remote)
        self.port = port
        self.gui_enabled = gui
        self.verbose = verbose
        if run is None:
            from misalign.settings import StudySettings
            run = run_study(settings or StudySettings())
        self.run = run
        self._run_study = run_study
        self.server = None
        self.scene = None
        self.time_s = float(run.motion.time_s[0])
        self._lock = threading.RLock()
        self._closed = threading.Event()
        self._play_thread = None
        self._plot = None
        self._plot_updated = 0.0
        self._status = None
        self.last_error = None

    # -- life cycle ----------------------------------------------------------------
    def start(self):
        import viser
        self.server = viser.ViserServer(host=self.host, port=self.port,
                                        verbose=self.verbose)
        self.port = self.server.get_port()
        self.server.scene.set_up_direction(_up_direction(
            self.run.settings.gravity_in_forearm_m_s2))
        self._set_camera()
        self.scene = StudyScene(self.server, self.run)
        self.scene.show(self.scene.sample_index(self.time_s))
        if self.gui_enabled:
            self._build_gui()
            self._play_thread = threading.Thread(target=self._play_loop, daemon=True,
                                                 name="misalign-view-play")
            self._play_thread.start()
        return self

    @property
    def url(self):
        host = self.host if self.host not in ("0.0.0.0", "::") else LOOPBACK_HOST
        return f"http://{host}:{self.port}"

    def close(self):
        """Stop the server and its threads; the port is free when this returns."""
        self._closed.set()
        if self._play_thread is not None:
            self._play_thread.join(timeout=2.0)
            self._play_thread = None
        if self.server is not None:
            server, self.server = self.server, None
            server.stop()

    def __enter__(self):
        return self.start() if self.server is None else self

    def __exit__(self, *exc):
        self.close()

    def _set_camera(self):
        # Look at the wrist from the dorsal (exo) side, from above and distal.
        up = np.array(_up_direction(self.run.settings.gravity_in_forearm_m_s2))
        camera = self.server.initial_camera
        look_at = np.array([-0.02, 0.0, -0.02])
        camera.look_at = look_at
        camera.position = look_at + np.array([0.08, 0.0, -0.24]) + 0.14 * up
        camera.up = tuple(up)

    # -- time ----------------------------------------------------------------------
    @property
    def duration_s(self):
        t = self.run.motion.time_s
        return float(t[-1] - t[0])

    def set_time(self, time_s, *, plot=True):
        """Show the scene at time_s (nearest sample): one batch of pose messages."""
        with self._lock:
            self.time_s = float(time_s)
            i = self.scene.sample_index(self.time_s)
            with self.server.atomic():
                self.scene.show(i)
            slider = getattr(self, "_time_slider", None)
            if slider is not None and slider.value != self.time_s:
                slider.value = self.time_s   # its callback sees time_s and returns
            if plot and self._plot is not None:
                now = time.perf_counter()
                if now - self._plot_updated >= PLOT_UPDATE_S:
                    self._update_plot_cursor(i)
                    self._plot_updated = now
            return i

    def set_visible(self, which, visible):
        with self._lock:
            self.scene.set_visible(which, visible)

    # -- recompute -----------------------------------------------------------------
    def recompute(self, settings):
        """Re-run the study with new settings and redraw (the scene is rebuilt)."""
        run = self._run_study(settings)
        with self._lock:
            self.run = run
            visibility = self._visibility() if self.gui_enabled and self._status else None
            self.scene.remove()
            self.scene = StudyScene(self.server, run)
            if visibility:
                for which, visible in visibility.items():
                    self.scene.set_visible(which, visible)
            if self.gui_enabled and self._status is not None:
                self._time_slider.max = max(self.duration_s, 1e-3)
                self._refresh_plot()
                self._status.content = self._status_text()
            self.set_time(min(self.time_s, float(run.motion.time_s[-1])))
        return run

    # -- offscreen -----------------------------------------------------------------
    def record(self, fps=RECORD_FPS, start_s=None, end_s=None) -> bytes:
        """A viser recording of the motion at fps (real time), as bytes."""
        serializer = self._serializer_over(fps, start_s, end_s)
        return serializer.serialize()

    def record_html(self, fps=RECORD_FPS, start_s=None, end_s=None) -> str:
        return self._serializer_over(fps, start_s, end_s).as_html()

    def frame_html(self, time_s) -> str:
        """A self-contained page of the single frame at time_s."""
        with self._lock:
            self.set_time(time_s, plot=False)
            serializer = self.server.get_scene_serializer()
            return serializer.as_html()

    def _serializer_over(self, fps, start_s, end_s):
        t = self.run.motion.time_s
        start_s = float(t[0]) if start_s is None else float(start_s)
        end_s = float(t[-1]) if end_s is None else float(end_s)
        frames = np.arange(start_s, end_s + 0.5 / fps, 1.0 / fps)
        with self._lock:
            self.set_time(frames[0], plot=False)
            serializer = self.server.get_scene_serializer()
            for k, frame_time in enumerate(frames):
                if k:
                    serializer.insert_sleep(1.0 / fps)
                    self.set_time(frame_time, plot=False)
            serializer.insert_sleep(1.0 / fps)
        return serializer

    # -- GUI -----------------------------------------------------------------------
    def _visibility(self):
        return {which: box.value for which, box in self._show_boxes.items()}

    def _status_text(self):
        run = self.run
        peak_hand = float(np.max(np.linalg.norm(run.result.hand.force_n, axis=1)))
        peak_forearm = float(np.max(np.linalg.norm(run.result.forearm.force_n, axis=1)))
        error = f"\n\n**error:** {self.last_error}" if self.last_error else ""
        return (f"**{run.settings.design}**, {run.settings.mode}, {run.settings.level}; "
                f"d2 model {run.d2_model_name}; exo centre {run.exo_centre_mm:.1f} mm. "
                f"Peak strap force: hand {peak_hand:.2f} N, forearm {peak_forearm:.2f} N."
                f"{error}")

    def _build_gui(self):
        from misalign.d2 import D2_MODEL_NAMES
        from misalign.designs import DESIGNS
        from misalign.settings import LEVELS, MODES
        gui = self.server.gui
        settings = self.run.settings
        t = self.run.motion.time_s
        step = float(np.min(np.diff(t))) if len(t) > 1 else 0.01
        with gui.add_folder("Time"):
            self._time_slider = gui.add_slider("time (s)", min=float(t[0]),
                                               max=max(float(t[-1]), float(t[0]) + step),
                                               step=step, initial_value=self.time_s)
            self._play = gui.add_checkbox("play", initial_value=False)
            self._speed = gui.add_slider("speed", min=0.1, max=4.0, step=0.1,
                                         initial_value=1.0)
        with gui.add_folder("Study"):
            models = list(D2_MODEL_NAMES)
            if settings.d2_model not in models:
                models.append(settings.d2_model)
            self._design = gui.add_dropdown("design", tuple(sorted(DESIGNS)),
                                            initial_value=settings.design)
            self._d2_model = gui.add_dropdown("d2 model", tuple(models),
                                              initial_value=settings.d2_model)
            self._mode = gui.add_dropdown("mode", tuple(MODES), initial_value=settings.mode)
            self._level = gui.add_dropdown("level", tuple(LEVELS),
                                           initial_value=settings.level)
            self._stiffness = {}
            for strap in ("hand_strap", "forearm_strap"):
                values = getattr(settings, strap)
                for field, label in (("axial_stiffness_n_per_mm", "axial"),
                                     ("transverse_stiffness_n_per_mm", "transverse")):
                    self._stiffness[(strap, field)] = gui.add_number(
                        f"{strap.split('_')[0]} {label} N/mm", min=0.01, max=1000.0,
                        step=0.01, initial_value=float(getattr(values, field)))
        with gui.add_folder("Show"):
            self._show_boxes = {which: gui.add_checkbox(which, initial_value=True)
                                for which in ("human", "exo", "forces", "markers")}
        self._status = gui.add_markdown(self._status_text())
        self._refresh_plot()

        @self._time_slider.on_update
        def _(_event):
            if self._time_slider.value != self.time_s:
                self.set_time(self._time_slider.value)

        for which, box in self._show_boxes.items():
            box.on_update(lambda _event, which=which, box=box:
                          self.set_visible(which, box.value))

        def on_study_change(_event):
            self._recompute_from_gui()

        for control in (self._design, self._d2_model, self._mode, self._level,
                        *self._stiffness.values()):
            control.on_update(on_study_change)

    def _settings_from_gui(self):
        settings = self.run.settings
        mode, level = self._mode.value, self._level.value
        if mode == "human-led" and level == "kinematic":
            level = "quasi-static"        # kinematic is robot-led only
            self._level.value = level     # (its callback recomputes with it)
        straps = {}
        for strap in ("hand_strap", "forearm_strap"):
            changes = {field: float(self._stiffness[(strap, field)].value)
                       for (name, field) in self._stiffness if name == strap}
            straps[strap] = dataclasses.replace(getattr(settings, strap), **changes)
        return dataclasses.replace(settings, design=self._design.value,
                                   d2_model=self._d2_model.value, mode=mode, level=level,
                                   **straps)

    def _recompute_from_gui(self):
        try:
            settings = self._settings_from_gui()
            if settings == self.run.settings:
                return
            self._status.content = "recomputing..."
            self.last_error = None
            self.recompute(settings)
        except Exception as error:  # shown in the panel, the old scene stays
            self.last_error = str(error).splitlines()[0] if str(error) else repr(error)
            self._status.content = self._status_text()

    def _plot_data(self, cursor_index):
        run = self.run
        t = run.motion.time_s
        stride = max(1, int(np.ceil(len(t) / PLOT_POINTS)))
        rows = np.arange(0, len(t), stride)
        hand = np.linalg.norm(run.result.hand.force_n, axis=1)[rows]
        forearm = np.linalg.norm(run.result.forearm.force_n, axis=1)[rows]
        k = int(np.argmin(np.abs(t[rows] - t[cursor_index])))
        cursor_hand = np.full(len(rows), np.nan)
        cursor_forearm = np.full(len(rows), np.nan)
        cursor_hand[k], cursor_forearm[k] = hand[k], forearm[k]
        return (t[rows].astype(float), hand, forearm, cursor_hand, cursor_forearm)

    def _refresh_plot(self):
        from viser import uplot
        if self._plot is not None:
            self._plot.remove()
        i = self.scene.sample_index(self.time_s)
        hex_of = lambda rgb: "#%02x%02x%02x" % rgb  # noqa: E731
        series = (uplot.Series(label="t (s)"),
                  uplot.Series(label="hand N", stroke=hex_of(COLORS["hand_force"]), width=2),
                  uplot.Series(label="forearm N", stroke=hex_of(COLORS["forearm_force"]),
                               width=2),
                  uplot.Series(label="now hand", stroke="#000000", width=0,
                               points={"show": True, "size": 9}),
                  uplot.Series(label="now forearm", stroke="#000000", width=0,
                               points={"show": True, "size": 9}))
        self._plot = self.server.gui.add_uplot(self._plot_data(i), series,
                                               title="strap force |F| (N)", aspect=1.6)

    def _update_plot_cursor(self, i):
        self._plot.data = self._plot_data(i)

    def _play_loop(self):
        last = time.perf_counter()
        while not self._closed.wait(PLAY_TICK_S):
            now = time.perf_counter()
            elapsed, last = now - last, now
            if not self._play.value or self.server is None:
                continue
            t = self.run.motion.time_s
            new_time = self.time_s + elapsed * float(self._speed.value)
            if new_time > t[-1]:
                new_time = float(t[0])
            try:
                self._time_slider.value = round(new_time, 6)
            except Exception:  # server stopping underneath us
                if self._closed.is_set():
                    return
                raise


# -- command line ------------------------------------------------------------------

def add_view_arguments(parser):
    """Add --view/--record/--html/--png/--time/--host/--port to a study parser."""
    group = parser.add_argument_group("viewer")
    group.add_argument("--view", action="store_true",
                       help="after the study, serve the 3D viewer (see python -m "
                            "misalign.view) until Ctrl-C")
    group.add_argument("--record", nargs="?", const=True, default=None, metavar="FILE",
                       help="write a viser recording of the motion (default: "
                            "recording.viser beside the study's outputs)")
    group.add_argument("--html", default=None, metavar="FILE",
                       help="write one self-contained HTML file that plays the motion")
    group.add_argument("--png", default=None, metavar="FILE",
                       help="write one rendered frame at --time (headless Chromium)")
    group.add_argument("--time", type=float, default=None, metavar="S",
                       help="time of the --png frame and of the viewer's first frame, s")
    _add_server_arguments(group)
    return parser


def _add_server_arguments(group):
    group.add_argument("--host", default=None,
                       help="address to serve on (default 127.0.0.1: this machine only). "
                            "A non-loopback address such as 0.0.0.0 lets anyone on the "
                            "network connect, so it is used only when given here")
    group.add_argument("--port", type=int, default=8080,
                       help="port to serve on (0: any free port; if taken, the next free "
                            "one is used and printed)")


def write_offscreen(viewer, *, record=None, html=None, png=None, time_s=None,
                    fps=RECORD_FPS, report=print):
    """Write the requested offscreen outputs from a started Viewer; returns paths."""
    written = []
    if record:
        path = Path(record)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(viewer.record(fps=fps))
        written.append(path)
    if html:
        path = Path(html)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(viewer.record_html(fps=fps), encoding="utf-8")
        written.append(path)
    if png:
        from PIL import Image

        from misalign.browser import render_live
        path = Path(png)
        path.parent.mkdir(parents=True, exist_ok=True)
        viewer.set_time(viewer.time_s if time_s is None else time_s, plot=False)
        # A live headless client renders the canvas alone (no page overlays); its
        # start-up is far steadier than Chromium's --screenshot with virtual time.
        image = render_live(viewer.server, viewer.url)
        partial = path.with_name(f".{path.name}.partial")
        Image.fromarray(image).save(partial, format="PNG")
        os.replace(partial, path)
        written.append(path)
    for path in written:
        report(f"wrote {path}")
    return written


def serve_forever(viewer, report=print):
    """Block until Ctrl-C (or SIGTERM), then close the viewer (port freed)."""
    import signal
    previous = signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt))
    try:
        report(f"misalign viewer: {viewer.url}  (Ctrl-C to stop)")
        sys.stdout.flush()
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        signal.signal(signal.SIGTERM, previous)
        viewer.close()
        report("misalign viewer: stopped")


def handle_view_arguments(arguments, run, out_dir, report=print, fps=RECORD_FPS):
    """For python -m misalign.study: act on --view/--record/--html/--png after a run.

    ``--record`` without a file writes ``out_dir/recording.viser``. Returns the paths
    written; with --view it blocks until Ctrl-C.
    """
    wants = arguments.view or arguments.record or arguments.html or arguments.png
    if not wants:
        return []
    record = arguments.record
    if record is True:
        record = Path(out_dir) / "recording.viser"
    explicit = arguments.host is not None
    host = arguments.host or LOOPBACK_HOST
    if arguments.view:
        viewer = Viewer(run=run, host=host, port=arguments.port, allow_remote=explicit)
    else:
        viewer = Viewer(run=run, port=0, gui=False)
    if arguments.time is not None:
        viewer.time_s = arguments.time
    viewer.start()
    try:
        written = write_offscreen(viewer, record=record, html=arguments.html,
                                  png=arguments.png, time_s=arguments.time, fps=fps,
                                  report=report)
    except BaseException:
        viewer.close()
        raise
    if arguments.view:
        serve_forever(viewer, report=report)
    else:
        viewer.close()
    return written


def build_argument_parser():
    from misalign.study import build_argument_parser as study_parser
    from misalign.study import OneLineErrorParser
    parser = OneLineErrorParser(prog="python -m misalign.view", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                parents=[study_parser()], conflict_handler="resolve")
    parser.add_argument("--record", default=None, metavar="FILE.viser",
                        help="write a viser recording of the motion and exit")
    parser.add_argument("--html", default=None, metavar="FILE.html",
                        help="write a self-contained HTML player of the motion and exit")
    parser.add_argument("--png", default=None, metavar="FILE.png",
                        help="write one rendered frame (headless Chromium) and exit")
    parser.add_argument("--time", type=float, default=None, metavar="S",
                        help="time of the --png frame and of the viewer's first frame, s")
    parser.add_argument("--fps", type=float, default=RECORD_FPS,
                        help=f"frames per second of --record/--html (default {RECORD_FPS:g})")
    _add_server_arguments(parser)
    parser.set_defaults(view=None)
    return parser


def main(argv=None):
    from misalign.study import INPUT_ERRORS, one_line, run_from_arguments

    parser = build_argument_parser()
    arguments = parser.parse_args(argv)

    def fail(message):
        print(f"{parser.prog}: error: {message}", file=sys.stderr)
        return 2

    def notice(message):
        print(f"{parser.prog}: note: {message}", file=sys.stderr)

    explicit = arguments.host is not None
    host = arguments.host or LOOPBACK_HOST
    offscreen = bool(arguments.record or arguments.html or arguments.png)
    try:
        if not offscreen:
            check_host(host, explicit)
        run = run_from_arguments(arguments, report=notice)
    except (*INPUT_ERRORS, ViewError) as error:
        return fail(one_line(error))

    # This command serves the live viewer unless it was asked for files only.
    arguments.view = not offscreen
    try:
        handle_view_arguments(arguments, run, out_dir=Path.cwd(), fps=arguments.fps)
    except (ViewError, OSError, RuntimeError) as error:
        return fail(one_line(error))
    return 0


def port_is_free(port, host=LOOPBACK_HOST) -> bool:
    """True when (host, port) can be bound now (used by the tests and the CLI help)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        try:
            probe.bind((host, port))
        except OSError:
            return False
        return True


if __name__ == "__main__":
    sys.exit(main())
