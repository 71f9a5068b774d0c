"""The 3D viewer, in a real headless Chromium (Debian's chromium, software WebGL).

Nothing here is skipped: without Chromium the browser tests FAIL, naming the fix.

Colour tests classify pixels. The SDF colours are skin (0.93, 0.74, 0.62) drawn
see-through over a white background and exo blue (0.15, 0.35, 0.8); shading moves
them by tens of levels, so the classes are wide bands that the other colours in the
scene (orange gimbal, red/green markers, white background, grey labels) stay out of:

* skin-like: R > 150, B > 90, 20 < R - B < 110, R >= G > B
* exo blue:  B > 120, B - R > 60, B - G > 30

A class is "present" above 300 pixels (the default view covers ~4000 skin and ~1000
blue pixels at 640x400 even before lighting has loaded, ~20000+ at 1280x800).
"""

from __future__ import annotations

import functools
import http.server
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from misalign import browser
from misalign.settings import StudySettings
from misalign.study import run_study
from misalign.view import (ViewError, Viewer, check_host, main, port_is_free)

PRESENT = 300
RENDER = (400, 640)
# A page that is playing back animates every virtual frame, which SwiftShader makes
# slow: a small window and a short virtual time budget (enough to load and draw,
# measured ~7 s wall) instead of the still-frame defaults (~60 s wall otherwise).
PLAYBACK_SHOT = dict(window=(640, 400), budget_ms=800)
# Under SwiftShader a playing page sometimes has not drawn its first frame when the
# virtual time runs out; longer budgets are tried before the test gives up.
PLAYBACK_BUDGETS_MS = (800, 1600, 3200)


def shoot_playback(url, path, log=None):
    """Screenshot a playing page, with growing time budgets until both chains show."""
    for budget_ms in PLAYBACK_BUDGETS_MS:
        attempt_log = [] if log is not None else None
        shot = dict(PLAYBACK_SHOT, budget_ms=budget_ms)
        image = read_png(browser.screenshot_url(url, path, log=attempt_log, **shot))
        skin, blue = classify(image)
        if skin > PRESENT and blue > PRESENT:
            break
    if log is not None:
        log.extend(attempt_log)
    return image


def classify(image):
    image = np.asarray(image)[..., :3].astype(int)
    if image.max() <= 1:                      # matplotlib float PNGs
        image = (np.asarray(image) * 255).astype(int)
    R, G, B = image[..., 0], image[..., 1], image[..., 2]
    skin = (R > 150) & (B > 90) & (R - B > 20) & (R - B < 110) & (G > B) & (R >= G)
    blue = (B > 120) & (B - R > 60) & (B - G > 30)
    return int(skin.sum()), int(blue.sum())


def read_png(path):
    import matplotlib.image
    return (matplotlib.image.imread(str(path))[..., :3] * 255).astype(int)


def not_blank(image):
    image = np.asarray(image)[..., :3]
    return float(image.std()) > 5.0 and len(np.unique(image.reshape(-1, 3), axis=0)) > 50


@pytest.fixture(scope="module")
def chromium():
    try:
        return browser.find_chromium()
    except browser.BrowserError as error:
        pytest.fail(f"{error} (the viewer tests need a real headless Chromium)")


@pytest.fixture(scope="module")
def run():
    return run_study(StudySettings(design="fixed_axis"))


@pytest.fixture(scope="module")
def live(chromium, run):
    """A started Viewer with a headless Chromium connected to it."""
    viewer = Viewer(run=run).start()
    client_browser = browser.LiveClient(viewer.url).start()
    try:
        client = browser.wait_for_client(viewer.server, timeout_s=30, browser=client_browser)
        yield viewer, client
    finally:
        client_browser.close()
        viewer.close()


def render_until_both(client, timeout_s=30.0):
    """Render until both colours show (the first frames can precede lighting)."""
    deadline = time.monotonic() + timeout_s
    while True:
        image = client.get_render(*RENDER, timeout=20)
        skin, blue = classify(image)
        if (skin > PRESENT and blue > PRESENT) or time.monotonic() > deadline:
            return image


def test_chromium_is_installed(chromium):
    assert os.access(chromium, os.X_OK)


def test_scene_is_the_models_illustration_geometry(run):
    from pydrake.geometry import Role
    viewer = Viewer(run=run, gui=False).start()
    try:
        scene = viewer.scene
        keys = set(scene.drake.nodes)
        assert {"human_wrist/forearm", "human_wrist/hand", "human_wrist/carpus",
                "fixed_axis_exo/exo_base", "fixed_axis_exo/exo_gimbal",
                "fixed_axis_exo/exo_hand_link"} <= keys
        shapes = sum(len(node.shapes) for node in scene.drake.nodes.values())
        # human: forearm, centre marker, palm, fingers; exo: shell, post, gimbal, plate
        assert shapes == 8
        # Poses follow the plant: the hand moves between samples, the forearm does not.
        a, b = scene.frame_state(0), scene.frame_state(250)
        assert np.allclose(a["poses"]["human_wrist/forearm"][1],
                           b["poses"]["human_wrist/forearm"][1])
        assert not np.allclose(a["poses"]["human_wrist/hand"][0],
                               b["poses"]["human_wrist/hand"][0])
        # The human centre marker is at (d2, 0, 0).
        assert np.allclose(a["human_centre"], [run.motion.d2_mm[0] * 1e-3, 0, 0])
        assert np.allclose(a["exo_centre"], [run.exo_centre_mm * 1e-3, 0, 0])
        del Role
    finally:
        viewer.close()


def test_live_page_renders_human_and_exo(live):
    viewer, client = live
    viewer.set_time(2.0)
    skin, blue = classify(render_until_both(client))
    assert skin > PRESENT, f"no skin-coloured pixels ({skin})"
    assert blue > PRESENT, f"no exo-blue pixels ({blue})"


def test_hiding_the_exo_changes_the_pixels(live):
    viewer, client = live
    viewer.set_time(2.0)
    shown = render_until_both(client)
    viewer.set_visible("exo", False)
    try:
        hidden = client.get_render(*RENDER, timeout=20)
    finally:
        viewer.set_visible("exo", True)
    assert classify(hidden)[1] < classify(shown)[1] / 5, "exo still drawn when hidden"
    assert np.abs(hidden.astype(int) - shown).mean() > 1.0


def test_moving_the_time_slider_changes_the_pixels(live):
    viewer, client = live
    viewer._time_slider.value = 0.0          # what a user's drag does, server side
    before = render_until_both(client)
    viewer._time_slider.value = 2.0          # 10 deg ext -> ~30 deg flexion at 2 s
    assert viewer.time_s == pytest.approx(2.0)
    after = client.get_render(*RENDER, timeout=20)
    assert np.abs(after.astype(int) - before).mean() > 1.0


def test_recompute_with_stiffer_straps_redraws(live):
    import dataclasses
    viewer, _ = live
    viewer.set_time(2.0)
    label_before = viewer.scene.hand_label.text
    settings = viewer.run.settings
    stiffer = dataclasses.replace(settings, hand_strap=dataclasses.replace(
        settings.hand_strap, axial_stiffness_n_per_mm=4 * settings.hand_strap.axial_stiffness_n_per_mm,
        transverse_stiffness_n_per_mm=4 * settings.hand_strap.transverse_stiffness_n_per_mm))
    try:
        viewer.recompute(stiffer)
        assert viewer.scene.hand_label.text != label_before
        assert viewer.scene.hand_label.text.startswith("hand ")
    finally:
        viewer.recompute(settings)


def test_self_contained_html_renders_from_disk(chromium, run, tmp_path):
    with Viewer(run=run, gui=False) as viewer:
        page = viewer.record_html(fps=10, start_s=1.5, end_s=2.5)
    assert "__VISER_EMBED_DATA__" in page
    html = tmp_path / "out.html"
    html.write_text(page)
    log = []
    image = shoot_playback(html.as_uri(), tmp_path / "html.png", log=log)
    assert not_blank(image)
    skin, blue = classify(image)
    assert skin > PRESENT and blue > PRESENT, (skin, blue)
    assert "Embedded data loaded" in log[0]


def test_png_cli_writes_a_frame_with_both_chains(chromium, tmp_path):
    out = tmp_path / "frame.png"
    assert main(["--design", "fixed_axis", "--png", str(out), "--time", "2.0"]) == 0
    image = read_png(out)
    assert not_blank(image)
    skin, blue = classify(image)
    assert skin > PRESENT and blue > PRESENT, (skin, blue)


def test_recording_plays_in_viser_static_viewer(chromium, run, tmp_path):
    import viser
    with Viewer(run=run, gui=False) as viewer:
        data = viewer.record(fps=10, start_s=1.5, end_s=2.5)
    root = tmp_path / "site"
    root.mkdir()
    shutil.copy(Path(viser.__file__).parent / "client" / "build" / "index.html", root)
    (root / "rec.viser").write_bytes(data)
    handler = functools.partial(_QuietHandler, directory=str(root))
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=httpd.serve_forever, daemon=True)
    thread.start()
    try:
        url = f"http://127.0.0.1:{httpd.server_address[1]}/index.html?playbackPath=/rec.viser"
        image = shoot_playback(url, tmp_path / "rec.png")
    finally:
        httpd.shutdown()
        httpd.server_close()
    skin, blue = classify(image)
    assert skin > PRESENT and blue > PRESENT, (skin, blue)


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


def test_non_loopback_host_refused_unless_explicit(run):
    with pytest.raises(ViewError, match="non-loopback"):
        Viewer(run=run, host="0.0.0.0")
    with pytest.raises(ViewError):
        check_host("192.168.1.10", explicit=False)
    assert check_host("0.0.0.0", explicit=True) == "0.0.0.0"
    assert check_host("127.0.0.1", explicit=False) == "127.0.0.1"
    assert check_host("::1", explicit=False) == "::1"


def test_close_frees_the_port(run):
    viewer = Viewer(run=run).start()
    port = viewer.port
    assert not port_is_free(port)
    viewer.close()
    assert port_is_free(port), f"port {port} still bound after close()"


def test_ctrl_c_stops_the_server_and_frees_the_port():
    process = subprocess.Popen(
        [sys.executable, "-m", "misalign.view", "--design", "fixed_axis", "--port", "0"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        url = None
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            line = process.stdout.readline()
            if not line:
                break
            if line.startswith("misalign viewer: http://"):
                url = line.split()[2]
                break
        assert url and url.startswith("http://127.0.0.1:"), "no URL printed"
        port = int(url.rsplit(":", 1)[1])
        assert not port_is_free(port)
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=20) == 0
        assert port_is_free(port)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
