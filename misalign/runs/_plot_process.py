"""The study's plot drawn by a helper process started at launch.

matplotlib's import and its first text (fonts) cost a single study about 0.4 s, as much
as its engine. ``PlotProcess()`` starts ``python -m misalign.runs._plot_process`` at once: it
imports matplotlib and sets up its fonts on the second core while the study loads its
trajectory, builds its plant and runs; called like ``plot_strap_loads(path, columns,
title)``, it sends the columns down a pipe and waits for the PNG. The same matplotlib
draws the same bytes as in-process. Anything wrong with the helper (it could not start,
died, or answered otherwise) falls back to drawing in this process, so the plot never
depends on it; ``close()`` ends it (the command does, in a ``finally``).
"""

from __future__ import annotations

import pickle
import subprocess
import sys

READY = b"ok\n"


class PlotProcess:
    def __init__(self):
        try:
            self.process = subprocess.Popen(
                [sys.executable, "-m", "misalign.runs._plot_process"], stdin=subprocess.PIPE,
                stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
        except OSError:
            self.process = None

    def __call__(self, path, columns, title):
        self.start(path, columns, title)()

    def start(self, path, columns, title):
        """Send the plot to the helper and return ``finish()``, which waits for the PNG
        (or draws it here if the helper failed) and says whether the helper drew it: the
        caller writes its other files in between, while the helper draws."""
        from misalign.runs._strap_plot import draw_strap_loads, plotted_series
        # Decimated here: the pipe carries a few thousand points, not the recording.
        series = plotted_series(columns)
        process, self.process = self.process, None
        sent = False
        if process is not None:
            try:
                pickle.dump((str(path), series, str(title)), process.stdin,
                            protocol=pickle.HIGHEST_PROTOCOL)
                process.stdin.close()
                sent = True
            except (OSError, ValueError, pickle.PicklingError):
                _end(process)

        def finish():
            drawn = False
            if sent:
                try:
                    drawn = process.stdout.read() == READY and process.wait() == 0
                except (OSError, ValueError):
                    drawn = False
                finally:
                    _end(process)
            if not drawn:
                draw_strap_loads(path, series, title)
            return drawn

        return finish

    def close(self):
        process, self.process = self.process, None
        if process is not None:
            _end(process)


def _end(process):
    for stream in (process.stdin, process.stdout):
        try:
            stream.close()
        except OSError:
            pass
    if process.poll() is None:
        process.kill()
        process.wait()


def main() -> int:
    """The helper: import matplotlib, warm it up on a placeholder figure and an empty
    frame, then plot the one payload read from stdin on that frame and answer ``ok`` on
    stdout."""
    import io

    from misalign.runs._strap_plot import StrapLoadsFigure, draw_strap_loads, placeholder_series

    # While the study runs: a whole figure once on placeholder data (the first draw pays
    # for fonts, tick and legend machinery, about twice a later draw's cost), then the
    # frame the study's plot will be drawn on.
    draw_strap_loads(io.BytesIO(), placeholder_series(), "warm")
    frame = StrapLoadsFigure()
    frame.draw_frame()
    try:
        path, series, title = pickle.load(sys.stdin.buffer)
    except (EOFError, pickle.UnpicklingError):
        return 1  # the study ended without a plot to draw
    frame.draw(path, series, title)
    sys.stdout.buffer.write(READY)
    sys.stdout.buffer.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
