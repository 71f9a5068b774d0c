"""A local worker process that stops normally exits without the interpreter's teardown.

With Drake's plants, numba's compiled kernels and their modules loaded, a worker
process spent about 0.27 s of CPU in Python's final teardown (freeing every object and
module, which the operating system reclaims at once anyway): 0.3 s at the end of every
study, and on two workers it ran beside the report being written. ``FastExit``, a Dask
worker plugin, arms an exit hook when its worker closes (its ``teardown``, so only on a
normal close): at interpreter exit the hook runs every other ``atexit`` handler
(logging's, Dask's scratch-directory clean-up), flushes stdout and stderr, and ends
the process with status 0, as the normal exit would, minus the teardown (closing a
2-worker cluster: 0.31 s -> 0.03 s). Workers write no files of their own to lose.
Only for the local cluster's workers: a remote cluster's processes are not ours.
"""

from __future__ import annotations

import atexit
import os
import sys

from distributed.diagnostics.plugin import WorkerPlugin


def _exit_without_teardown():
    atexit.unregister(_exit_without_teardown)
    # The handlers registered before this one, in their usual (last-in, first-out) order.
    atexit._run_exitfuncs()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError, AttributeError):
            pass
    os._exit(0)


class FastExit(WorkerPlugin):
    name = "misalign-fast-exit"

    def teardown(self, worker):
        # Registered last, so it runs first at exit and runs the others itself.
        atexit.register(_exit_without_teardown)
