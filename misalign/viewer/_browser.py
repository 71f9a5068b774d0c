"""Headless Chromium for offscreen frames and browser tests: no display needed.

WebGL runs in software (SwiftShader). Every launch gets a fresh, temporary profile
(--user-data-dir) that is deleted afterwards, and every process is killed on exit. A
client kept connected renders at a fixed pixel ratio (``fixed_pixel_ratio_url``): viser
would lower it part-way through a sequence of renders.

    screenshot_url(url, "frame.png")            # one frame of a page
    screenshot_html(html_text, "frame.png")     # a self-contained page, from disk
    with LiveClient(url) as browser: ...        # a browser kept connected (tests)
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
import time
import urllib.parse
from pathlib import Path

import numpy as np

from misalign.util._files import atomic_output

CHROMIUM_CANDIDATES = (
    "/usr/bin/chromium",
    "/usr/bin/chromium-browser",
    "/usr/bin/google-chrome",
    "/usr/bin/google-chrome-stable",
)
# Software WebGL, no network side traffic, no first-run UI.
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--hide-scrollbars",
    "--mute-audio",
)
WINDOW = (1280, 800)
# Virtual time for the page to load the viewer and draw: viser's client decodes the
# embedded scene, builds it and renders within this budget under SwiftShader.
VIRTUAL_TIME_BUDGET_MS = 6000
# viser's client lowers its renderer's pixel ratio (to 0.875, then 0.75 of the window's)
# after 2.5 s of consecutive frames below ~38 FPS, which SwiftShader's always are while
# renders are asked for: a headless client's renders would change resolution part-way
# through a sequence of them (every edge of the scene moves between two renders meant to
# differ only in a label; a PNG settles at whichever resolution it reached). The page's
# ``fixedDpr`` parameter turns that off; this is headless Chromium's own ratio.
HEADLESS_PIXEL_RATIO = 1.0


class BrowserError(RuntimeError):
    """Chromium is missing or failed; the message says which and how to fix it."""


def find_chromium() -> str:
    override = os.environ.get("MISALIGN_CHROMIUM")
    candidates = ((override,) if override else ()) + CHROMIUM_CANDIDATES
    for candidate in candidates:
        if candidate and Path(candidate).is_file() and os.access(candidate, os.X_OK):
            return candidate
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found:
        return found
    raise BrowserError(
        "headless Chromium not found (looked for /usr/bin/chromium and "
        "chromium on PATH; set MISALIGN_CHROMIUM to override). On Debian: "
        "apt-get install -y chromium"
    )


def _command(profile, *extra, window=WINDOW):
    return [
        find_chromium(),
        *CHROMIUM_FLAGS,
        f"--user-data-dir={profile}",
        f"--window-size={window[0]},{window[1]}",
        *extra,
    ]


def screenshot_url(url, path, *, attempts=2, **options) -> Path:
    """Render url with headless Chromium and write a PNG to path.

    A launch that hangs (seen rarely with SwiftShader) is killed and retried once.
    """
    for attempt in range(attempts):
        try:
            return _screenshot_once(url, path, **options)
        except BrowserError as error:
            if "timed out" not in str(error) or attempt == attempts - 1:
                raise


def _screenshot_once(
    url, path, *, window=WINDOW, budget_ms=VIRTUAL_TIME_BUDGET_MS, timeout_s=40.0, log=None
) -> Path:
    path = Path(path).resolve()
    path.parent.mkdir(parents=True, exist_ok=True)
    with (
        tempfile.TemporaryDirectory(prefix="misalign-chromium-") as profile,
        atomic_output(path) as target,
    ):
        command = _command(
            profile,
            f"--screenshot={target}",
            f"--virtual-time-budget={int(budget_ms)}",
            url,
            window=window,
        )
        if log is not None:
            command[1:1] = ["--enable-logging=stderr", "--v=0"]
        try:
            done = subprocess.run(command, capture_output=True, timeout=timeout_s, text=True)
        except subprocess.TimeoutExpired:
            raise BrowserError(
                f"headless Chromium timed out after {timeout_s:.0f} s rendering {url}"
            ) from None
        if log is not None:
            log.append(done.stderr)
        if not target.exists() or target.stat().st_size == 0:
            tail = "\n".join(done.stderr.strip().splitlines()[-5:])
            raise BrowserError(
                f"headless Chromium wrote no screenshot of {url} (exit {done.returncode}): {tail}"
            )
    return path


def screenshot_html(html, path, **options) -> Path:
    """Write html (a self-contained page) to a temporary file and screenshot it."""
    with tempfile.TemporaryDirectory(prefix="misalign-page-") as directory:
        page = Path(directory) / "page.html"
        page.write_text(html, encoding="utf-8")
        return screenshot_url(page.as_uri(), path, **options)


def fixed_pixel_ratio_url(url, ratio=HEADLESS_PIXEL_RATIO) -> str:
    """url of a viser page with its renderer's pixel ratio fixed at ``ratio`` (viser's
    ``fixedDpr`` query parameter; any other parameter kept)."""
    parts = urllib.parse.urlsplit(url)
    query = [
        (key, value)
        for key, value in urllib.parse.parse_qsl(parts.query, keep_blank_values=True)
        if key != "fixedDpr"
    ]
    query.append(("fixedDpr", f"{float(ratio):g}"))
    return urllib.parse.urlunsplit(
        parts._replace(path=parts.path or "/", query=urllib.parse.urlencode(query))
    )


class LiveClient:
    """A headless Chromium kept open on a URL (e.g. a live viser server); kill on exit.

    ``pixel_ratio``: the viser page's renderer pixel ratio, fixed (``None``: viser's
    adaptive one, which drops under SwiftShader while renders are taken)."""

    def __init__(self, url, *, window=WINDOW, log_console=False, pixel_ratio=HEADLESS_PIXEL_RATIO):
        self.url = url if pixel_ratio is None else fixed_pixel_ratio_url(url, pixel_ratio)
        self.window = window
        self.log_console = log_console
        self.process = None
        self._profile = None
        self._log = None

    def start(self):
        self._profile = tempfile.TemporaryDirectory(prefix="misalign-chromium-")
        extra = ["--remote-debugging-port=0"]
        if self.log_console:
            extra += ["--enable-logging=stderr", "--v=0"]
        self._log = tempfile.TemporaryFile()
        self.process = subprocess.Popen(
            _command(self._profile.name, *extra, self.url, window=self.window),
            stdout=subprocess.DEVNULL,
            stderr=self._log,
            start_new_session=True,
        )
        return self

    def log(self) -> str:
        self._log.seek(0)
        return self._log.read().decode(errors="replace")

    def alive(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def close(self):
        if self.process is not None:
            if self.process.poll() is None:
                try:
                    os.killpg(self.process.pid, 15)
                except ProcessLookupError:
                    pass
                try:
                    self.process.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    os.killpg(self.process.pid, 9)
                    self.process.wait(timeout=5)
            self.process = None
        if self._log is not None:
            self._log.close()
            self._log = None
        if self._profile is not None:
            self._profile.cleanup()
            self._profile = None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.close()


def wait_for_client(server, timeout_s=30.0, browser=None):
    """The first viser client to connect to server (a ClientHandle)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        clients = server.get_clients()
        if clients:
            return next(iter(clients.values()))
        if browser is not None and not browser.alive():
            raise BrowserError(
                "headless Chromium exited before connecting: " + browser.log()[-800:]
            )
        time.sleep(0.1)
    raise BrowserError(f"no browser connected to the viewer within {timeout_s:.0f} s")


# A render may take this many times as long as the browser took to connect, and never
# less than the floor: Chromium's start-up and its software WebGL slow down alike on a
# loaded machine, so the connection measures the machine as it is now.
RENDER_TIME_PER_CONNECT = 20.0
RENDER_TIMEOUT_FLOOR_S = 20.0


def render_live(server, url, *, height=800, width=1280, timeout_s=60.0):
    """Pixels (height, width, 3) of a live viser scene, rendered by a headless Chromium
    client (software WebGL) through viser's own ``get_render``.

    The first renders can precede the scene's arrival; renders repeat until the image
    shows something and two in a row agree (the scene has settled). ``timeout_s`` bounds
    the connection; each render's time and the settling's then scale with how long the
    connection took (``RENDER_TIME_PER_CONNECT``) and with the scene's size (its nodes),
    so a slow machine or a large comparison is given the time it needs.
    """
    started = time.monotonic()
    with LiveClient(url, window=(width, height)) as client_browser:
        client = wait_for_client(server, timeout_s=timeout_s, browser=client_browser)
        connect_s = time.monotonic() - started
        # Private to viser (no public count of the scene's nodes): the scene's size.
        nodes = max(1, len(getattr(server.scene, "_handle_from_node_name", {}) or {}))
        render_s = max(RENDER_TIMEOUT_FLOOR_S, RENDER_TIME_PER_CONNECT * connect_s) * max(
            1.0, nodes / 100.0
        )
        deadline = time.monotonic() + 4 * render_s
        previous = None
        while True:
            image = client.get_render(height, width, timeout=render_s)
            drawn = np.mean(np.any(image < 245, axis=-1)) > 0.005
            if drawn and previous is not None and np.array_equal(image, previous):
                return image
            if time.monotonic() > deadline:
                raise BrowserError(
                    f"the scene did not settle in a headless render of {url} "
                    f"within {4 * render_s:.0f} s (the browser took {connect_s:.1f} s "
                    "to connect)"
                )
            previous = image if drawn else None
