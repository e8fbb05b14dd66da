"""What the fork server of :mod:`hqp_compare.fork_server` imports before it forks a worker: the
worker's modules, and numba's compiler initialised
(:func:`~hqp_compare.kernels.backend.start_compiler`), so that a forked worker only loads or
compiles its kernels. Imported by that server only, which ignores Ctrl-C from here on (the
parent stops it and its workers; Python's server ignores it only once its imports are done, and
a Ctrl-C meanwhile printed a traceback)."""

import signal

signal.signal(signal.SIGINT, signal.SIG_IGN)

from ..kernels.backend import start_compiler  # noqa: E402
from . import worker  # noqa: E402, F401  (imported for the workers forked from here)

start_compiler()
