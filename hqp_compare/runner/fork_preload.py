"""What the fork server of :mod:`.fork_server` imports before it forks a worker: the worker's
modules, and numba's compiler initialised (:func:`~hqp_compare.kernels.backend.start_compiler`),
so that a forked worker only loads or compiles its kernels. Imported by that server only."""

from ..kernels.backend import start_compiler
from . import worker  # noqa: F401  (imported for the workers forked from here)

start_compiler()
