"""One writer at a time for numba's on-disk cache indexes, across processes.

numba saves a compiled kernel by reading its index (one file per function: which data file
holds which signature), adding the new signature under the first free data-file number, writing
the index back, then the data file. Two processes that save two signatures of the same function
at once can both read the index before either writes it, both take number 1, and leave an index
naming one signature whose data file holds the other's machine code, which a later process
loads for it. The runner's compile stage and the install's compile
(:mod:`hqp_compare.install`) compile kernel families in parallel processes, which share helper
kernels. :func:`install` makes numba's save hold an exclusive ``flock`` on a lock file in the
cache folder for the read, the index's write and the data's write; loads need none (numba
replaces each file whole). Without ``fcntl`` (Windows) it patches nothing.
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import os
from collections.abc import Iterator
from typing import Any

#: The lock file, one per cache folder (``__pycache__``).
LOCK_NAME = "hqp_compare-numba-cache.lock"


@contextlib.contextmanager
def folder_lock(folder: str) -> Iterator[None]:
    """Hold an exclusive ``flock`` on :data:`LOCK_NAME` in ``folder`` (created if missing;
    closing it releases the lock). A lock file this process may not open (another user's, in
    a shared cache folder) leaves the save unlocked, as numba's own is."""
    fcntl = importlib.import_module("fcntl")
    try:
        handle = open(os.path.join(folder, LOCK_NAME), "a")  # closed by the with below
    except OSError:
        yield
        return
    with handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        yield


@functools.cache
def install() -> bool:
    """Patch numba's ``IndexDataCacheFile.save`` (once per process) to run under
    :func:`folder_lock`; whether it did (not without ``fcntl``)."""
    try:
        importlib.import_module("fcntl")
    except ImportError:
        return False
    cache_file = importlib.import_module("numba.core.caching").IndexDataCacheFile
    save = cache_file.save

    def locked_save(self: Any, key: Any, data: Any) -> None:
        with folder_lock(self._cache_path):
            save(self, key, data)

    cache_file.save = locked_save
    return True
