"""The viewer's pictures: each cuff's contact pressure along the timeline, the instant
drawn (``--time-s``, by default the peak of the headline metric, stated), the camera
framed on the devices, labels that never overlap, loads on stated colour scales, and a
model's own mesh files drawn.

Real viser servers throughout; the slow tests also connect a real headless Chromium
(software WebGL) and check the browser's pixels: the label rectangles the layout
computed are where the browser draws the labels (so they do not overlap on the screen
either), and a mesh file's part is on the screen.
"""

from __future__ import annotations

import struct
import time

import numpy as np
import pytest

from misalign.runs._runner import run_study
from misalign.settings._study import StudySettings
from misalign.viewer import _browser as browser
from misalign.viewer._framing import rects_overlap
from misalign.viewer._viewer import Viewer


@pytest.fixture(scope="module")
def patch_run():
    """fixed_axis with contact-patch straps, robot-led kinematic (the hand strap's
    patch; the forearm is the rigid mount)."""
    (only,) = run_study(StudySettings(design="fixed_axis", strap_model="patch"))
    return only


@pytest.fixture(scope="module")
def pair():
    """Two designs side by side, both at the kinematic level (fast), bushing straps."""
    return run_study(StudySettings(design="fixed_axis,active_d2", strap_model="bushing"))


def started(**kwargs):
    return Viewer(gui=False, **kwargs).start()


# -- the pressure on the cuff ----------------------------------------------------------


def test_the_patch_tracks_are_the_runs_own_pressure_map(patch_run):
    from misalign.viewer._patch_scene import patch_tracks

    (track,) = patch_tracks(patch_run)
    assert track.strap == "hand"
    patch = patch_run.loads.hand.patch
    assert track.pressure_pa.shape == (len(patch_run.motion.time_s), patch.spec.elements)
    # Every element's peak over the trial is the run's pressure map, element for element.
    assert np.allclose(track.pressure_pa.max(axis=0), patch.pressure_map_pa.ravel(), atol=1e-9)


def test_the_cuff_colours_follow_the_element_pressures(patch_run):
    viewer = started(run=patch_run)
    try:
        scene = viewer.scene
        (track,) = scene.tracks
        mesh = scene.patches.meshes[0]
        scale = viewer.scales.pressure
        pressure_kpa = 1e-3 * track.pressure_pa
        # The sample and element of the trial's peak pressure, and a sample far from it.
        peak_sample = int(np.argmax(pressure_kpa.max(axis=1)))
        peak_element = int(np.argmax(pressure_kpa[peak_sample]))
        other = int(np.argmax(np.abs(pressure_kpa - pressure_kpa[peak_sample]).sum(axis=1)))
        assert scale.top == pytest.approx(pressure_kpa.max())
        times = patch_run.plant_trajectory.time_s
        viewer.set_time(times[peak_sample])
        at_peak = np.array(mesh.batched_colors)
        assert np.array_equal(at_peak, scale.colours(pressure_kpa[peak_sample]))
        assert tuple(at_peak[peak_element]) == scale.top_colour
        viewer.set_time(times[other])
        elsewhere = np.array(mesh.batched_colors)
        assert np.array_equal(elsewhere, scale.colours(pressure_kpa[other]))
        # The colours differ where the pressures do (by more than a colour step), and
        # stay where they do not.
        step = scale.top / 255
        changed = np.abs(pressure_kpa[other] - pressure_kpa[peak_sample]) > 2 * step
        same = pressure_kpa[other] == pressure_kpa[peak_sample]
        assert changed.any()
        assert np.all(np.any(elsewhere[changed] != at_peak[changed], axis=1))
        assert np.array_equal(elsewhere[same], at_peak[same])
        # The ring sits on the exo hand cuff, in the case's frame.
        cuff = scene.system.frames["exo_hand_cuff"].CalcPoseInWorld(scene.context)
        assert np.allclose(scene.patches.frames[0].position, cuff.translation(), atol=1e-6)
        # The scale is stated in the legend and the panel-independent text.
        assert any(f"{scale.top:.2f} kPa" in line for line in viewer.legend_lines())
    finally:
        viewer.close()


# -- the instant -------------------------------------------------------------------------


def test_the_default_instant_is_the_headline_peak_and_is_stated(pair, patch_run):
    viewer = started(runs=pair)
    try:
        worst = max(pair, key=lambda run: run.metrics["hand_force_peak_n"])
        peak_time = worst.metrics["hand_force_peak_time_s"]
        assert viewer.time_s == pytest.approx(peak_time)
        first = viewer.legend_lines()[0]
        assert first.startswith(f"t = {peak_time:.2f} s: the peak hand-strap force of fixed_axis")
        assert f"{worst.metrics['hand_force_peak_n']:.2f} N" in first
        # The hand label of that case shows the peak.
        scene = viewer.scenes[[run.design.name for run in pair].index(worst.design.name)]
        assert scene.hand_label.text == f"hand {worst.metrics['hand_force_peak_n']:.1f} N"
        assert viewer._legend.text.split("\n")[0] == first
    finally:
        viewer.close()
    asked = started(run=patch_run, time_s=2.0)
    try:
        peak = patch_run.metrics["hand_force_peak_time_s"]
        assert asked.time_s == 2.0
        assert asked.legend_lines()[0] == (
            f"t = 2.00 s (the peak hand-strap force, "
            f"{patch_run.metrics['hand_force_peak_n']:.2f} N, is at {peak:.2f} s)"
        )
    finally:
        asked.close()


def test_time_s_is_the_flag_and_time_its_old_name():
    from misalign.cli._view import build_argument_parser

    parser = build_argument_parser()
    assert parser.parse_args(["--time-s", "2.5"]).time == 2.5
    assert parser.parse_args(["--time", "1.5"]).time == 1.5
    assert parser.parse_args([]).time is None
    assert "peak of the headline metric" in parser.format_help().replace("\n", " ").replace(
        "  ", " "
    )


# -- the camera, the labels, the force scale ---------------------------------------------


def test_the_camera_frames_every_device(pair):
    viewer = started(runs=pair)
    try:
        camera = viewer.camera
        width, height = camera.window
        states = viewer._frame_states(viewer.time_s)
        points = np.vstack([scene.device_points(state) for scene, state in states])
        u, v, depth = camera.project(points)
        assert np.all(depth > 0)
        assert u.min() >= 0 and u.max() <= width and v.min() >= 0 and v.max() <= height
        # Not small in a corner: the devices span most of the window one way and sit
        # about its middle.
        span = max((u.max() - u.min()) / width, (v.max() - v.min()) / height)
        assert span > 0.6, span
        assert abs(0.5 * (u.min() + u.max()) - width / 2) < 0.15 * width
        # Each case takes its share of the height.
        for scene, state in states:
            _, v_case, _ = camera.project(scene.device_points(state))
            assert (v_case.max() - v_case.min()) / height > 0.2
        # Every browser's first camera is this one.
        assert np.allclose(viewer.server.initial_camera.position, camera.position)
        assert np.allclose(viewer.server.initial_camera.look_at, camera.look_at)
    finally:
        viewer.close()


def assert_apart(rects, window):
    width, height = window
    keys = sorted(rects)
    for key in keys:
        x0, y0, x1, y1 = rects[key]
        assert 0 <= x0 < x1 <= width and 0 <= y0 < y1 <= height, (key, rects[key])
    for i, a in enumerate(keys):
        for b in keys[i + 1 :]:
            assert not rects_overlap(rects[a], rects[b]), (a, rects[a], b, rects[b])


def test_labels_never_overlap_along_the_timeline(pair):
    viewer = started(runs=pair)
    try:
        expected = 1 + len(pair) * 4  # the legend; per case name, hand, forearm, centre
        for time_s in (viewer.time_s, 0.0, 2.0, 7.3, viewer.duration_s):
            viewer.set_time(time_s)
            rects = viewer.label_rects()
            assert len(rects) == expected
            assert_apart(rects, viewer.camera.window)
            assert all(p.free for p in viewer._placements.values())
        # Hiding a part leaves its labels out of the layout.
        viewer.set_visible("markers", False)
        assert len(viewer.label_rects()) == expected - len(pair)
        assert_apart(viewer.label_rects(), viewer.camera.window)
    finally:
        viewer.close()


def test_forces_are_coloured_on_one_stated_scale(pair):
    viewer = started(runs=pair)
    try:
        scale = viewer.scales.force
        largest = max(
            float(np.max(strap.force_magnitude_n))
            for run in pair
            for strap in (run.loads.hand, run.loads.forearm)
        )
        assert scale.top == pytest.approx(largest)
        assert f"0 N light grey to {largest:.2f} N black" in viewer.legend_lines()[1]
        for scene, run in zip(viewer.scenes, pair):
            i = scene.index
            for arrow, strap in (
                (scene.hand_arrow, run.loads.hand),
                (scene.forearm_arrow, run.loads.forearm),
            ):
                expected = scale.colour(np.linalg.norm(strap.force_n[i]))
                assert tuple(np.asarray(arrow.colors).reshape(-1, 3)[0]) == expected
        # The strongest strap of the trial is the scale's end.
        assert scale.colour(largest) == scale.top_colour
    finally:
        viewer.close()


def test_colour_bars_are_pasted_where_the_legend_says(pair):
    from misalign.viewer._offscreen import paste_colour_bars

    viewer = started(runs=pair)
    try:
        image = np.full((800, 1280, 3), 255, np.uint8)
        bars = viewer.colour_bars()
        assert len(bars) == 1  # bushing straps: the force scale only
        paste_colour_bars(image, bars)
        x, y, bar = bars[0]
        assert np.array_equal(image[y : y + bar.shape[0], x : x + bar.shape[1]], bar)
        legend = viewer.label_rects()["legend"]
        assert legend[0] < x and x + bar.shape[1] <= legend[2] and legend[1] <= y <= legend[3]
    finally:
        viewer.close()


# -- the user's meshes -------------------------------------------------------------------

TETRAHEDRON = np.array([[0, 0, 0], [0.02, 0, 0], [0, 0.02, 0], [0, 0, 0.02]], float)
FACES = [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)]


def write_binary_stl(path, vertices=TETRAHEDRON, faces=FACES):
    with open(path, "wb") as f:
        f.write(b"\0" * 80 + struct.pack("<I", len(faces)))
        for a, b, c in faces:
            f.write(struct.pack("<12fH", 0, 0, 0, *vertices[a], *vertices[b], *vertices[c], 0))


def test_stl_and_obj_files_are_read(tmp_path):
    from misalign.viewer._meshes import MeshReadError, read_obj, read_stl

    write_binary_stl(tmp_path / "t.stl")
    vertices, faces = read_stl((tmp_path / "t.stl").read_bytes())
    assert len(vertices) == 4 and faces.shape == (4, 3)
    assert np.allclose(np.sort(vertices, axis=0), np.sort(TETRAHEDRON, axis=0))
    ascii_stl = "solid t\n" + "".join(
        "facet normal 0 0 0\nouter loop\n"
        + "".join(f"vertex {' '.join(map(str, TETRAHEDRON[k]))}\n" for k in face)
        + "endloop\nendfacet\n"
        for face in FACES
    )
    a_vertices, a_faces = read_stl(ascii_stl.encode())
    assert np.allclose(np.sort(a_vertices, axis=0), np.sort(vertices, axis=0))
    assert a_faces.shape == (4, 3)
    obj = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1/1 2/2 3/3 4/4\n"
    o_vertices, o_faces = read_obj(obj)
    assert o_vertices.shape == (4, 3) and o_faces.tolist() == [[0, 1, 2], [0, 2, 3]]
    with pytest.raises(MeshReadError):
        read_stl(b"not a mesh at all")


def mesh_model(tmp_path, colour="0.1 0.8 0.1 1"):
    """A plant with SceneGraph of one body whose visual is an STL file, scaled."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    write_binary_stl(tmp_path / "part.stl")
    (tmp_path / "part.sdf").write_text(
        f"""<?xml version="1.0"?>
<sdf version="1.9"><model name="user_exo"><link name="shell">
  <inertial><mass>0.1</mass></inertial>
  <visual name="cad_part"><pose>0.01 0 0 0 0 0</pose>
    <geometry><mesh><uri>part.stl</uri><scale>2 1 1</scale></mesh></geometry>
    <material><diffuse>{colour}</diffuse></material></visual>
</link></model></sdf>"""
    )
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    Parser(plant).AddModels(str(tmp_path / "part.sdf"))
    plant.Finalize()
    return builder, plant, scene_graph


def test_a_mesh_file_in_a_model_is_drawn(tmp_path):
    import contextlib
    import io

    import viser

    from misalign.viewer._scene import DrakeScene

    _builder, plant, scene_graph = mesh_model(tmp_path)
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(port=0, verbose=False)
    try:
        scene = DrakeScene(server.scene, plant, scene_graph, root="/user")
        node = scene.node("user_exo", "shell")
        (mesh,) = node.shapes
        assert type(mesh).__name__ == "MeshHandle"
        assert mesh.name.startswith("/user/user_exo/shell/") and "cad_part" in mesh.name
        assert server.scene.get_handle_by_name(mesh.name) is mesh
        # The file's triangles, scaled as the model says, placed at the visual's pose,
        # in its colour.
        assert np.array(mesh.faces).shape == (4, 3)
        assert np.allclose(np.array(mesh.vertices).max(axis=0), [0.04, 0.02, 0.02])
        assert np.allclose(mesh.position, [0.01, 0, 0])
        assert tuple(mesh.color) == (26, 204, 26)
        assert scene.mesh_vertex_count == 4
        # Its bounding box frames the camera like any shape's.
        assert np.allclose(node.points.min(axis=0), [0.01, 0, 0])
        assert np.allclose(node.points.max(axis=0), [0.05, 0.02, 0.02])
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()


# -- in a real browser --------------------------------------------------------------------


@pytest.fixture(scope="module")
def chromium():
    try:
        return browser.find_chromium()
    except browser.BrowserError as error:
        pytest.fail(f"{error} (the viewer tests need a real headless Chromium)")


def settled_render(client, height, width, timeout_s=120.0):
    """A render that two in a row agree on, with something drawn."""
    deadline = time.monotonic() + timeout_s
    previous = None
    while True:
        image = client.get_render(height, width, timeout=60)
        drawn = np.mean(np.any(image < 245, axis=-1)) > 0.005
        if drawn and previous is not None and np.array_equal(image, previous):
            return image.astype(int)
        assert time.monotonic() < deadline, "the render did not settle"
        previous = image if drawn else None


def test_a_headless_client_renders_at_a_fixed_pixel_ratio():
    # viser lowers an adaptive pixel ratio after a few seconds of slow (SwiftShader)
    # frames: two renders compared pixel for pixel must not straddle that.
    live = browser.LiveClient("http://127.0.0.1:8080")
    assert live.url == "http://127.0.0.1:8080/?fixedDpr=1"
    assert browser.fixed_pixel_ratio_url("http://h:1/?a=b&fixedDpr=2", 1.5) == (
        "http://h:1/?a=b&fixedDpr=1.5"
    )
    assert browser.LiveClient("http://h:1/", pixel_ratio=None).url == "http://h:1/"


@pytest.mark.slow
def test_the_browser_draws_the_labels_in_their_rectangles(chromium):
    """Every design side by side: the pixels a label changes lie in the rectangle the
    layout gave it (so, the rectangles being apart, no two labels overlap on the
    screen), and every rectangle has its label's pixels. The renders compared are at
    one resolution (the client's pixel ratio is fixed: ``LiveClient``), or every edge
    of the scene would count as a label's."""
    runs = run_study(StudySettings(design="all", strap_model="bushing"))
    viewer = started(runs=runs)
    live = None
    try:
        # Laid out for the render's window, as a PNG is.
        viewer._render_camera = viewer.camera
        viewer.set_time(viewer.time_s)
        width, height = viewer.camera.window
        rects = viewer.label_rects()
        assert_apart(rects, (width, height))
        assert len(rects) == 1 + 4 * len(runs)
        live = browser.LiveClient(viewer.url, window=(width, height)).start()
        client = browser.wait_for_client(viewer.server, timeout_s=60, browser=live)
        shown = settled_render(client, height, width)
        labels = [viewer._legend]
        for scene in viewer.scenes:
            labels += [scene.label, scene.hand_label, scene.forearm_label, scene.centre_label]
            scene.leaders.visible = False
        shown = settled_render(client, height, width)
        for label in labels:
            label.visible = False
        hidden = settled_render(client, height, width)
        changed = np.any(np.abs(shown - hidden) > 24, axis=-1)
        inside = np.zeros_like(changed)
        margin = 3
        for key, (x0, y0, x1, y1) in rects.items():
            box = changed[int(y0) : int(np.ceil(y1)), int(x0) : int(np.ceil(x1))]
            assert box.sum() > 15, f"no label drawn in {key}'s rectangle {rects[key]}"
            inside[
                max(int(y0) - margin, 0) : int(np.ceil(y1)) + margin,
                max(int(x0) - margin, 0) : int(np.ceil(x1)) + margin,
            ] = True
        outside = int((changed & ~inside).sum())
        assert outside <= 0.01 * changed.sum(), (outside, int(changed.sum()))
    finally:
        if live is not None:
            live.close()
        viewer.close()


@pytest.mark.slow
def test_the_browser_shows_a_mesh_file(chromium, tmp_path):
    import contextlib
    import io

    import viser

    from misalign.viewer._scene import DrakeScene

    _builder, plant, scene_graph = mesh_model(tmp_path, colour="0.1 0.8 0.1 1")
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(port=0, verbose=False)
    live = None
    try:
        DrakeScene(server.scene, plant, scene_graph, root="/user")
        server.initial_camera.position = (0.09, 0.09, 0.09)
        server.initial_camera.look_at = (0.03, 0.007, 0.007)
        live = browser.LiveClient(f"http://127.0.0.1:{server.get_port()}", window=(640, 400))
        live.start()
        client = browser.wait_for_client(server, timeout_s=60, browser=live)
        image = settled_render(client, 400, 640)
        R, G, B = image[..., 0], image[..., 1], image[..., 2]
        green = (G > 100) & (G - R > 50) & (G - B > 50)
        assert green.sum() > 500, int(green.sum())
    finally:
        if live is not None:
            live.close()
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()
