"""The numba/numpy backend switch and :func:`jit`, the one wrapper of every compiled function.

Which path a strategy runs is chosen by its ``backend`` parameter (``"numba"`` or ``"numpy"``;
``None``: the module default), and the module default by :func:`set_backend`, the context
manager :func:`use_backend`, or the environment variable ``HQP_COMPARE_BACKEND`` (read at import,
so spawned worker processes inherit it); ``"numba"`` when numba is installed, else ``"numpy"``.

Importing this module does not import numba: availability is looked up with
:func:`importlib.util.find_spec`, and numba is imported the first time a kernel is compiled.
"""

from __future__ import annotations

import contextlib
import contextvars
import functools
import hashlib
import importlib
import importlib.util
import os
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from ..errors import BackendError

#: Whether numba is installed (without it everything runs on the numpy reference path).
NUMBA_AVAILABLE = importlib.util.find_spec("numba") is not None
#: The backend names.
BACKENDS = ("numba", "numpy")
#: Environment variable holding the module default backend of new processes.
BACKEND_ENV_VAR = "HQP_COMPARE_BACKEND"


def _check_backend(name: str) -> str:
    if name not in BACKENDS:
        raise BackendError(f"backend must be one of {BACKENDS}, got {name!r}")
    if name == "numba" and not NUMBA_AVAILABLE:
        raise BackendError("backend 'numba' needs numba: pip install numba (or use 'numpy')")
    return name


def _env_backend() -> str:
    name = os.environ.get(BACKEND_ENV_VAR, "").strip().lower()
    if not name:
        return "numba" if NUMBA_AVAILABLE else "numpy"
    if name == "numba" and not NUMBA_AVAILABLE:
        return "numpy"  # asked for but not installed: the reference path still works
    return _check_backend(name)


_default_backend = _env_backend()
#: The backend of the innermost :func:`use_backend` block running in this thread (or task),
#: None outside one: a context variable, so that blocks in other threads neither see it nor,
#: ending in another order, restore the wrong one.
_block_backend: contextvars.ContextVar[str | None] = contextvars.ContextVar(
    "hqp_compare_backend", default=None)  # fmt: skip


def get_backend() -> str:
    """The backend in effect here, ``"numba"`` or ``"numpy"``: the innermost
    :func:`use_backend` block's in this thread, else the module default."""
    return _block_backend.get() or _default_backend


def set_backend(name: str) -> None:
    """Set the module-default backend (``"numba"`` or ``"numpy"``) for this process."""
    global _default_backend
    _default_backend = _check_backend(name)


@contextlib.contextmanager
def use_backend(name: str) -> Iterator[None]:
    """Run a block with another backend, e.g. ``with use_backend("numpy"):``; only this thread
    (or task) sees it, and the backend in effect before comes back at the block's end."""
    token = _block_backend.set(_check_backend(name))
    try:
        yield
    finally:
        _block_backend.reset(token)


def resolve_backend(name: str | None) -> str:
    """A strategy's ``backend`` parameter, validated; ``None`` means the one in effect
    (:func:`get_backend`)."""
    return get_backend() if name is None else _check_backend(name)


def __getattr__(name: str) -> Any:
    """``backend.numba``: the numba module, imported on first access."""
    if name == "numba" and NUMBA_AVAILABLE:
        return importlib.import_module("numba")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: The files of :mod:`hqp_compare.qp` that hold kernels (the warm starts of the QP strategies,
#: the certificate, the one-variable QP) or the constants they read.
QP_KERNEL_SOURCES = (
    "active_set.py", "cascade.py", "certify.py", "one_variable.py", "tolerances.py",
)  # fmt: skip


@functools.cache
def _package_fingerprint() -> str:
    """SHA-256 of the sources of :mod:`hqp_compare.kernels` and :data:`QP_KERNEL_SOURCES`, and of
    the versions of numpy and llvmlite: numba keys its cache on its own version, the Python
    version and the CPU, not on numpy's, whose version its typing of numpy calls may depend on,
    nor on llvmlite's, whose bitcode the helpers' libraries are cached as (a package built with
    its kernels compiled, :mod:`hqp_compare.install`, may meet others at run time)."""
    versions = [importlib.import_module(m).__version__ for m in ("numpy", "llvmlite")]
    digest = hashlib.sha256(" ".join(versions).encode())
    here = Path(__file__).parent
    for path in [*sorted(here.glob("*.py")), *(here.parent / "qp" / f for f in QP_KERNEL_SOURCES)]:
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _stamp_with_package_sources(dispatcher: Any) -> None:
    """Key the on-disk cache of ``dispatcher`` on the sources of this package too.

    numba invalidates a cached kernel when its own file changes only, but the cached machine
    code also holds the kernels it calls and the constants it reads (tolerances, status codes),
    which live in other files of this package (and of :data:`QP_KERNEL_SOURCES`). numba has no
    public hook for this: the stamp is its private ``_cache._cache_file._source_stamp``
    (``tests/test_kernels.py`` checks it).
    """
    cache_file = getattr(getattr(dispatcher, "_cache", None), "_cache_file", None)
    if cache_file is not None:  # None: not cached (no writable cache location)
        cache_file._source_stamp = (cache_file._source_stamp, _package_fingerprint())


#: LLVM optimisation levels below numba's default (3) for the kernels whose compilation costs
#: most, where the steps lose nothing measurable (bench medians on the 2-core machine; CPU of
#: compiling a family in a 3-step run): ``QUICK_OPT`` for the warm starts of ``hqp`` and
#: ``weighted`` (``hqp`` 13.5-14 -> 12 s; its steps -2 % on the paper case to +2 % at n = 48,
#: TALOS +0.6 %), ``LEAN_OPT`` for SNS (9 -> 8.3 s) and the projection kernel (4.5 -> 3.8 s with
#: the CLIK step), whose steps stay within 2 % (at level 1 they lose 2-9 %).
QUICK_OPT = 1
LEAN_OPT = 2

#: The one-line notice printed on stderr (a terminal) when a process first compiles a kernel.
COMPILE_NOTICE = "hqp-compare: compiling kernels (first run only) ..."

#: Whether this process prints :data:`COMPILE_NOTICE` itself (not a pool worker: its parent
#: prints one line for all of its workers).
_notice_here = True


def silence_compile_notice() -> None:
    """Leave :data:`COMPILE_NOTICE` to the parent of this (worker) process."""
    global _notice_here
    _notice_here = False


@functools.cache
def _announce_compilation() -> None:
    """Print :data:`COMPILE_NOTICE` on stderr when numba first compiles in this process and
    stderr is a terminal (a person waiting; piped or captured output stays as it was).

    numba triggers its ``numba:compile`` event only on a cache miss (loading a cached kernel
    compiles nothing), so a warm run prints nothing. Called once, on numba's first import by
    :attr:`Kernel.compiled`.
    """
    event = importlib.import_module("numba.core.event")

    class Notice(event.Listener):  # type: ignore[name-defined]
        shown = False

        def on_start(self, ev: Any) -> None:
            if not self.shown:
                self.shown = True
                if _notice_here and sys.stderr is not None and sys.stderr.isatty():
                    print(COMPILE_NOTICE, file=sys.stderr, flush=True)

        def on_end(self, ev: Any) -> None:
            pass

    event.register("numba:compile", Notice())


def _one(x: int) -> int:
    return x + 1


#: Whether :func:`start_compiler` initialised numba's compiler in this process (or in the
#: fork server it was forked from).
_compiler_started = False


def start_compiler() -> None:
    """Import numba and initialise its compiler (about 0.4 s: its typing and lowering
    registries) by compiling a trivial function, once per process, so that the first kernel
    only loads or compiles itself; nothing without numba or when this process's default is
    numpy. Only a head start: an error (a numba that does not import) is left for the first
    kernel to meet, and to report."""
    global _compiler_started
    if NUMBA_AVAILABLE and get_backend() == "numba" and not _compiler_started:
        with contextlib.suppress(Exception):
            importlib.import_module("numba").njit(cache=False)(_one)(1)
            _compiler_started = True


class Kernel:
    """A function in the numba-compatible subset of numpy, compiled by numba on first use.

    ``kernel(*args)`` runs :attr:`compiled` (an ``internal`` kernel, which has no Python
    wrapper, its :attr:`py_func`); :attr:`py_func` is the function itself, i.e. the numpy path
    of the same source. Kernels call each other by name: numba types a
    :class:`Kernel` as its compiled dispatcher (``_numba_type_``). The on-disk cache of a kernel
    is keyed on its own file and on the sources of :mod:`hqp_compare.kernels` and
    :data:`QP_KERNEL_SOURCES`: a kernel reads constants and calls kernels from these files only.
    """

    def __init__(self, fn: Callable[..., Any], internal: bool = False,
                 opt: int | None = None) -> None:  # fmt: skip
        functools.update_wrapper(self, fn)
        #: The undecorated function.
        self.py_func = fn
        #: Called from other kernels only: compiled without a Python wrapper (faster).
        self.internal = internal
        #: LLVM optimisation level of this kernel's compilations, the kernels it calls compiled
        #: with it included (None: numba's, ``NUMBA_OPT``, 3 by default).
        self.opt = opt

    @functools.cached_property
    def compiled(self) -> Any:
        """The numba dispatcher (``cache=True``, numpy's error model), or :attr:`py_func`
        without numba; call it directly in hot loops to skip this wrapper's call."""
        if not NUMBA_AVAILABLE:
            return self.py_func
        numba = importlib.import_module("numba")
        _announce_compilation()
        importlib.import_module(f"{__package__}.unowned").register()
        importlib.import_module(f"{__package__}.deferred_codegen").install()
        importlib.import_module(f"{__package__}.cache_lock").install()
        options: dict[str, bool | str] = {"nogil": True, "error_model": "numpy"}
        if self.internal:
            options.update(no_cpython_wrapper=True, no_cfunc_wrapper=True)
        try:
            dispatcher = numba.njit(cache=True, **options)(self.py_func)
        except RuntimeError:  # no writable cache location: compile in every process instead
            return _at_opt_level(numba.njit(cache=False, **options)(self.py_func), self.opt)
        _stamp_with_package_sources(dispatcher)
        return _at_opt_level(dispatcher, self.opt)

    def typed_for(self, *args: Any) -> Callable[..., Any]:
        """The compilation for the numba types of ``args`` (compiled, or loaded from the cache,
        now), called without the dispatcher, which types every argument of every call (about
        0.03 us an array): for a hot loop whose calls always pass arguments of these types
        (the same dtypes, dimensions and layouts). Nothing checks that: a call with other
        types reads its arrays wrongly. :attr:`py_func` without numba; not for an
        ``internal`` kernel."""
        compiled = self.compiled
        if compiled is self.py_func:
            return compiled
        typeof = importlib.import_module("numba").typeof
        return compiled.compile(tuple(typeof(a) for a in args))

    @property
    def _numba_type_(self) -> Any:
        return self.compiled._numba_type_

    def __call__(self, *args: Any) -> Any:
        if self.internal:  # compiled without a Python wrapper: from Python, its source runs
            return self.py_func(*args)
        return self.compiled(*args)

    def __repr__(self) -> str:
        return f"<kernel {self.py_func.__module__}.{self.py_func.__qualname__}>"


def _at_opt_level(dispatcher: Any, level: int | None) -> Any:
    """``dispatcher``, its compilations run at LLVM optimisation level ``level`` (numba's
    ``config.OPT``, read each time a module is optimised, set for the compilation and restored,
    under numba's compiler lock): the kernels it calls that compile with it take that level too.
    ``level`` None: unchanged. A kernel loaded from the cache is what its compilation made."""
    if level is None:
        return dispatcher
    config: Any = importlib.import_module("numba.core.config")
    lock = importlib.import_module("numba.core.compiler_lock").global_compiler_lock
    compile_ = dispatcher.compile

    def compile(sig: Any) -> Any:
        with lock:
            previous = config.OPT
            config.OPT = type(previous)(level)
            try:
                return compile_(sig)
            finally:
                config.OPT = previous

    dispatcher.compile = compile
    return dispatcher


def jit(fn: Callable[..., Any] | None = None, *, internal: bool = False,
        opt: int | None = None) -> Any:  # fmt: skip
    """Decorator making ``fn`` a :class:`Kernel`: ``@jit``, ``@jit(internal=True)``, and
    ``opt`` the LLVM optimisation level of its compilations (default numba's)."""
    if fn is None:
        return functools.partial(Kernel, internal=internal, opt=opt)
    return Kernel(fn, internal, opt)
