"""The user's main module and the worker processes.

A spawned worker (or one forked from the runner's fork server, prepared alike) first runs the
parent's ``__main__`` file (as ``__mp_main__``), so that the classes defined there unpickle. A
script read from stdin (``python - <<EOF``) has no file (``__file__ == "<stdin>"``):
:func:`spawnable_main` hides that name while workers start, and they start without it;
:func:`without_main` hides the main module altogether (a process that needs none). A script
that calls :func:`hqp_compare.run` outside ``if __name__ == "__main__":`` would start a pool in
every worker that imports it:
:func:`leave_if_importing_main` ends such a worker at once, silently, and the parent's one line
(:class:`~hqp_compare.runner.process_pool._Pool`) names the missing guard.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import sys
import types
from collections.abc import Iterator


@contextlib.contextmanager
def spawnable_main() -> Iterator[None]:
    """In this block, processes spawned here do not run a ``__main__`` that names no file."""
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if (main is None or path is None or getattr(main, "__spec__", None) is not None
            or os.path.isfile(path)):  # fmt: skip
        yield
        return
    del main.__file__
    try:
        yield
    finally:
        main.__file__ = path


@contextlib.contextmanager
def without_main() -> Iterator[None]:
    """In this block, processes spawned or forked here run no ``__main__`` at all."""
    main = sys.modules.get("__main__")
    sys.modules["__main__"] = types.ModuleType("__main__")
    try:
        yield
    finally:
        if main is None:
            del sys.modules["__main__"]
        else:
            sys.modules["__main__"] = main


def importing_main() -> bool:
    """Whether this process is a spawned worker still running its parent's main module."""
    return bool(getattr(multiprocessing.current_process(), "_inheriting", False))


def leave_if_importing_main() -> None:
    """End this process silently if it is a worker importing its parent's unguarded script."""
    if importing_main():
        raise SystemExit(1)
