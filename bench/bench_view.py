"""Viewer speed: one frame update (all bodies, arrows, labels) against a bare viser
pose update of one node, measured in the same run; and the offscreen PNG.

    python bench/bench_view.py [--frames 400] [--no-png]

Prints milliseconds and ratios; asserts nothing (timing belongs here, not in tests).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np


def per_call_ms(function, count):
    start = time.perf_counter()
    for k in range(count):
        function(k)
    return 1e3 * (time.perf_counter() - start) / count


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--frames", type=int, default=400)
    parser.add_argument("--no-png", action="store_true")
    arguments = parser.parse_args()

    from misalign.settings import StudySettings
    from misalign.study import run_study
    from misalign.view import Viewer

    run = run_study(StudySettings(design="fixed_axis"))
    viewer = Viewer(run=run).start()
    try:
        n = arguments.frames
        times = np.linspace(0.0, viewer.duration_s, n)
        bare = viewer.server.scene.add_frame("/bench/bare", show_axes=False)

        def bare_update(k):
            bare.wxyz = (np.cos(k * 1e-3), 0.0, 0.0, np.sin(k * 1e-3))
            bare.position = (1e-4 * k, 0.0, 0.0)

        bare_ms = per_call_ms(bare_update, n)
        compute_ms = per_call_ms(lambda k: viewer.scene.frame_state(
            viewer.scene.sample_index(times[k])), n)
        frame_ms = per_call_ms(lambda k: viewer.set_time(times[k], plot=False), n)
        plot_ms = per_call_ms(lambda k: viewer._update_plot_cursor(
            viewer.scene.sample_index(times[k])), max(n // 4, 1))
        playback_ms = per_call_ms(lambda k: viewer.set_time(times[k]), n)
        bodies = len(viewer.scene.drake.nodes)
        print(f"bare viser pose update, 1 node:        {bare_ms:8.3f} ms  (baseline)")
        print(f"frame compute (Drake poses, forces):   {compute_ms:8.3f} ms  "
              f"x{compute_ms / bare_ms:6.1f}")
        print(f"frame update, {bodies} bodies + 3 arrows + 3 labels: {frame_ms:8.3f} ms  "
              f"x{frame_ms / bare_ms:6.1f}  ({frame_ms / 16.7:.1%} of a 60 Hz frame)")
        print(f"plot cursor update ({viewer._plot.data[0].size} points): {plot_ms:8.3f} ms  "
              f"x{plot_ms / bare_ms:6.1f}  (throttled to 10 Hz during playback)")
        print(f"playback tick (frame + throttled plot): {playback_ms:8.3f} ms  "
              f"x{playback_ms / bare_ms:6.1f}")
    finally:
        viewer.close()

    if not arguments.no_png:
        from misalign.view import main as view_main
        with tempfile.TemporaryDirectory() as directory:
            out = Path(directory) / "frame.png"
            start = time.perf_counter()
            view_main(["--design", "fixed_axis", "--png", str(out), "--time", "2.0"])
            png_s = time.perf_counter() - start
        study_start = time.perf_counter()
        run_study(StudySettings(design="fixed_axis"))
        study_s = time.perf_counter() - study_start
        print(f"offscreen PNG of the default scene, end to end: {png_s:6.2f} s  "
              f"(the study alone {study_s:.2f} s, x{png_s / study_s:.1f}; budget 30 s)")


if __name__ == "__main__":
    main()
