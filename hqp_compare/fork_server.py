"""Where the runner's worker processes come from: a process's first pool spawns its workers;
from its second pool on they are forked from a fork server that has already imported what a
worker needs (:func:`worker_context`); the plugin check's process is forked from that server
when it runs, else spawned (:func:`running_context`).

A spawned worker imports numpy, numba (and scipy, numba's BLAS check) and this package, and
initialises numba's compiler before its first run: about 1.3-1.5 s of CPU, at every pool start.
With Python's ``forkserver`` start method that is done once per process: the server imports
:mod:`hqp_compare.runner.fork_preload`, and each worker is a fork of it (milliseconds), then
prepared as a spawned one is (the parent's ``sys.path``, working folder and main module, imported as
``__mp_main__``). The first pool spawns all the same: its workers import side by side, while
a server would import alone before the first fork (about 0.5-1 s more for a single run, such
as the CLI's); the server starts with the second pool, which waits for its imports about as
long as for spawned workers, and every later pool starts in milliseconds (a notebook's or a
test suite's many runs; a pool of another size or a crash's retry within one run).

A fork inherits what the server took when it started, where a spawned worker takes the
parent's present state:

- the environment: each worker takes the parent's current one (:func:`environment`, applied
  by :func:`take_environment` in :func:`~hqp_compare.runner.worker.init_worker`), but the
  modules the server imported have already read theirs, and the dynamic loader its ``LD_*``.
  A pool forks only while the variables of :data:`IMPORT_TIME_VARIABLES` are those the server
  started with; otherwise it spawns.
- the standard output and error: a pool forks only while they are the files the server
  started with (:func:`inherited_state`); a redirection since (``capfd``, a notebook's
  capture of the file descriptors) makes it spawn.
- the package itself: before Python 3.12.8 and 3.13.1 the server imports ``hqp_compare`` from
  its own ``sys.path`` (the working folder, not a script's folder, nor a path the parent
  added), which may find another copy than the parent's; later Pythons use the parent's
  ``sys.path`` of the server's start. A fork of each new server therefore first reports the
  file of its ``hqp_compare`` (:func:`_same_package`); if it is not the parent's, the pools
  spawn. Edits to the package's own source after the server started reach spawned workers
  only (a plugin's module is imported by each worker, forked or not).
- CPU affinity and resource limits: the server's.

Where the ``forkserver`` method does not exist (Windows) or the server was started by
someone else (its imports and environment unknown), every pool spawns; so does a process
``fork()``ed from one that started the server (:func:`_forget`).
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.forkserver
import os
import sys
import threading
from typing import Any

from .kernels.backend import BACKEND_ENV_VAR
from .main_module import without_main

#: Environment variables (the names that start so) read when the server's modules are
#: imported or its libraries loaded: numba's configuration, numpy's, the BLAS and OpenMP
#: libraries' threads, the dynamic loader's, Python's own, this package's backend.
IMPORT_TIME_VARIABLES = ("NUMBA_", "NPY_", "OMP_", "OPENBLAS_", "MKL_", "KMP_", "GOMP_",
                         "BLIS_", "LD_", "PYTHON", BACKEND_ENV_VAR)  # fmt: skip

#: How long [s] the probe forked from a new server may take to report its package, once the
#: server (which imports first, about 1-2 s) has forked it.
PROBE_WAIT = 60.0

_lock = threading.Lock()
#: Whether this process set the server's preload (before anyone started it).
_configured = False
#: ``(pid, inherited state, same package)`` of the server as this process last saw it start.
_server: tuple[int, tuple, bool] | None = None
#: Pools whose workers this process started.
_pools = 0


def import_time_variables() -> dict[str, str]:
    """This process's environment variables of :data:`IMPORT_TIME_VARIABLES`."""
    return {k: v for k, v in os.environ.items() if k.startswith(IMPORT_TIME_VARIABLES)}


def environment() -> dict[str, str]:
    """This process's environment, for a worker to take as its own."""
    return dict(os.environ)


def take_environment(environ: dict[str, str]) -> None:
    """In a worker: make ``environ`` (its parent's :func:`environment`) this process's own."""
    if environ != os.environ:
        os.environ.clear()
        os.environ.update(environ)


def _stream_files() -> tuple[tuple[int, int] | None, ...]:
    """``(device, inode)`` of this process's standard output and error (None: closed)."""
    files: list[tuple[int, int] | None] = []
    for fd in (1, 2):
        try:
            st = os.fstat(fd)
        except OSError:
            files.append(None)
        else:
            files.append((st.st_dev, st.st_ino))
    return tuple(files)


def inherited_state() -> tuple:
    """What a worker forked from the server takes from it rather than from this process:
    :func:`import_time_variables` and the files of the standard output and error."""
    return import_time_variables(), _stream_files()


def worker_context(preload: str) -> Any:
    """The multiprocessing context of the next pool's workers: ``spawn`` for this process's
    first pool; then the fork server's (importing the module ``preload`` before it forks)
    where it holds this process's :func:`inherited_state` and package (started now, or again
    if it died, from this process), else ``spawn``."""
    global _pools, _configured
    with _lock:
        _pools += 1
        if _pools == 1 or "forkserver" not in multiprocessing.get_all_start_methods():
            return multiprocessing.get_context("spawn")
        server = multiprocessing.forkserver._forkserver
        if not _configured:
            if getattr(server, "_forkserver_pid", None) is not None:
                # someone else's server: its imports and environment are unknown
                return multiprocessing.get_context("spawn")
            server.set_forkserver_preload([preload])
            _configured = True
        return _checked(server, start=True)


def running_context() -> Any:
    """The fork server's context where this process started it, it runs and holds this
    process's :func:`inherited_state` and package, else ``spawn``; never starts a server (a
    single process to start, such as the plugin check's, is no quicker waiting for one)."""
    with _lock:
        server = multiprocessing.forkserver._forkserver
        if not _configured or getattr(server, "_forkserver_pid", None) is None:
            return multiprocessing.get_context("spawn")
        return _checked(server, start=False)


def _checked(server: Any, start: bool) -> Any:
    """The fork server's context if it holds this process's :func:`inherited_state` and
    package (``start``: started first if it is not running, or died), else ``spawn``."""
    global _server
    spawn = multiprocessing.get_context("spawn")
    forkserver = multiprocessing.get_context("forkserver")
    try:
        if start:
            server.ensure_running()  # starts it if need be; it imports in the background
        pid = getattr(server, "_forkserver_pid", None)
        if pid is None:
            return spawn
        if _server is None or _server[0] != pid:
            _server = (pid, inherited_state(), _same_package(forkserver))
    except (OSError, EOFError):  # it could not start, or died while it imported
        return spawn
    if not _server[2] or _server[1] != inherited_state():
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
    probe starts without the main module (it needs none: an unguarded script would stop it,
    and a script importing from another copy would fail in it); its start waits for the
    server's imports, and other threads see an empty ``__main__`` meanwhile."""
    receive, send = forkserver.Pipe(duplex=False)
    probe = forkserver.Process(target=exec, args=(_REPORT_PACKAGE, {"send": send}), daemon=True,
                               name="hqp_compare fork server probe")  # fmt: skip
    try:
        with without_main():
            probe.start()
        send.close()
        if not receive.poll(PROBE_WAIT):
            return False
        file = receive.recv()
    except (EOFError, OSError):  # the server or the probe died
        return False
    finally:
        send.close()
        receive.close()
        if probe.is_alive():
            probe.kill()
        if probe.pid is not None:
            probe.join()
    return isinstance(file, str) and os.path.realpath(file) == package_file()


def _forget() -> None:
    """In a ``fork()``ed child: the server is its parent's (its pid is not the child's to
    wait for), so the child's pools spawn; a lock held at the fork is not the child's."""
    global _configured, _server, _lock
    _configured, _server, _lock = False, None, threading.Lock()


os.register_at_fork(after_in_child=_forget)
