"""Where the runner's worker processes come from: a process's first pool spawns its workers;
from its second pool on they are forked from a fork server that has already imported what a
worker needs.

A spawned worker imports numpy, numba (and scipy, numba's BLAS check) and this package, and
initialises numba's compiler before its first run: about 1-1.5 s of CPU, at every pool start.
With Python's ``forkserver`` start method that is done once per process: the server imports
:mod:`.fork_preload`, and each worker is a fork of it (milliseconds), then prepared as a
spawned one is (the parent's ``sys.path``, working folder and main module, imported as
``__mp_main__``). The first pool spawns all the same: its workers import side by side, while
a server would import alone before the first fork (0.5-1 s more for a single run, such as the
CLI's); the server starts with the second pool, which waits for its imports about as long as
for spawned workers, and every later pool starts in milliseconds (a notebook's or a test
suite's many runs).

A fork inherits what the server read when it started, where a spawned worker reads the
parent's current state:

- the environment: each worker takes the parent's current one (:func:`environment`, applied
  by :func:`~.worker.init_worker`), but the modules the server imported have already read
  theirs. A pool therefore forks only while the variables read at import
  (:data:`IMPORT_TIME_PREFIXES`: numba's configuration, this package's backend, the BLAS
  threads) are those the server started with; otherwise it spawns.
- the standard streams: those of the parent when the server started.
- the package itself: the server imports ``hqp_compare`` from its own ``sys.path`` (the
  working folder's, not a script's folder, nor a path the parent added at run time), which may
  find another copy than the parent's. A fork of a new server therefore first reports the
  file of its ``hqp_compare`` (:func:`_same_package`); if it is not the parent's, every pool
  spawns.

Where the ``forkserver`` method does not exist (Windows) or the server was started by
someone else (its imports and environment unknown), every pool spawns.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.forkserver
import os
import sys
from typing import Any

from ..main_module import without_main

#: Environment variables read when the server's modules are imported (numba's ``NUMBA_*``
#: configuration, :data:`~hqp_compare.kernels.backend.BACKEND_ENV_VAR`, the BLAS libraries'
#: threads): a change of any of them after the server started makes the pools spawn.
IMPORT_TIME_PREFIXES = ("NUMBA_", "HQP_COMPARE_", "OMP_", "OPENBLAS_", "MKL_", "PYTHON")

#: The module the server imports before it forks.
PRELOAD = "hqp_compare.runner.fork_preload"

#: How long [s] the first fork of a new server may take to report its package (the server
#: imports first: about 1-2 s).
PROBE_WAIT = 60.0

#: ``(pid, import-time variables, same package)`` of the server as this module last saw it
#: start.
_started: tuple[int, dict[str, str], bool] | None = None
#: Pools whose workers this process started.
_pools = 0


def import_time_variables() -> dict[str, str]:
    """This process's environment variables that modules read when imported."""
    return {k: v for k, v in os.environ.items() if k.startswith(IMPORT_TIME_PREFIXES)}


def environment() -> dict[str, str]:
    """This process's environment, for a worker to take as its own."""
    return dict(os.environ)


def worker_context() -> Any:
    """The multiprocessing context of the next pool's workers: ``spawn`` for this process's
    first pool; then the fork server's where it holds this process's import-time variables
    (started now, or again if it died, with this process's environment), else ``spawn``."""
    global _started, _pools
    _pools += 1
    spawn = multiprocessing.get_context("spawn")
    if _pools == 1 or "forkserver" not in multiprocessing.get_all_start_methods():
        return spawn
    server = multiprocessing.forkserver._forkserver
    if _started is None:
        if getattr(server, "_forkserver_pid", None) is not None:
            return spawn  # someone else's server: its imports and environment are unknown
        server.set_forkserver_preload([PRELOAD])
    server.ensure_running()  # returns at once: the server imports while the pool prepares
    pid = getattr(server, "_forkserver_pid", None)
    if pid is None:
        return spawn
    forkserver = multiprocessing.get_context("forkserver")
    if _started is None or _started[0] != pid:
        _started = (pid, import_time_variables(), _same_package(forkserver))
    if not _started[2] or _started[1] != import_time_variables():
        return spawn
    return forkserver


def package_file() -> str:
    """The file of the ``hqp_compare`` package this process runs."""
    return os.path.realpath(sys.modules["hqp_compare"].__file__ or "")


#: What the probe forked from a new server runs (by ``exec``: unpickling a function of this
#: package there could import a copy without it): it sends the file of the ``hqp_compare``
#: the server imported (None: none).
_REPORT_PACKAGE = ("import sys\n"
                   "send.send(getattr(sys.modules.get('hqp_compare'), '__file__', None))\n")


def _same_package(forkserver: Any) -> bool:
    """Whether a process forked from the server runs this process's ``hqp_compare``. The
    probe is started without the main module (it needs none: an unguarded script would stop
    it, and a script importing from another copy would fail in it)."""
    receive, send = forkserver.Pipe(duplex=False)
    with without_main():
        probe = forkserver.Process(target=exec, args=(_REPORT_PACKAGE, {"send": send}),
                                   daemon=True, name="hqp_compare fork server probe")  # fmt: skip
        probe.start()
    send.close()
    try:
        if not receive.poll(PROBE_WAIT):
            return False
        file = receive.recv()
    except (EOFError, OSError):  # it died
        return False
    finally:
        receive.close()
        if probe.is_alive():
            probe.kill()
        probe.join()
    return isinstance(file, str) and os.path.realpath(file) == package_file()
