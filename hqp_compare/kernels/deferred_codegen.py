"""Machine code only for the kernels that are called: numba's helpers keep their LLVM IR only.

numba compiles every function a kernel calls as a library of its own and links that library's
LLVM IR into each caller, where it is optimized and inlined again; the caller's machine code
holds the callee's. Yet numba also turns each callee's library into machine code when it is
finalized, and writes that code to the on-disk cache, though no caller runs it: a kernel called
only from other kernels (``jit(internal=True)``) has no Python entry point. Without it, compiling
the largest kernel families takes 10-24 % less CPU, a first paper run 5-17 % less
(``docs/pitfalls.md#numba-compile-cache``).

:func:`install` makes numba's JIT libraries emit machine code only when a pointer to a function
they define is asked for: a kernel with a Python wrapper when it is compiled or loaded, never an
internal helper. A library that got none is cached as LLVM bitcode (numba's own ``bitcode``
kind, which its loader takes), one with machine code as before. Two kinds of library get
machine code at once, as numba gives it: one loaded from the cache as object code, and one
taking part in a recursion (it refers to a function not compiled yet, or defines one another
module refers to so), which numba resolves only on modules with machine code. numba's runtime
library is built before the patch. The IR a caller links is the helper's optimized module as it
was before code generation, so the callers' machine code differs from numba's own (which links
the module after code generation has rewritten it); the floating-point operations do not, as
long as no function sets ``fastmath`` (none of this package does): LLVM may then not reorder
or fuse them. The run arrays of the committed cases are the same to the bit, and
``tests/test_deferred_codegen.py`` compares a small call tree's, a mutual recursion included.
numba's ``NUMBA_DUMP_OPTIMIZED`` and ``NUMBA_DUMP_ASSEMBLY`` print nothing for a library
without machine code.

This patches private parts of numba's ``numba.core.codegen`` (``JITCodeLibrary`` and
``JITCPUCodegen``), whose shape was checked for the versions in :data:`VERIFIED`; under another
numba nothing is patched and numba compiles as it always does. It applies to every function
numba compiles in the process once the first kernel compiles, a plugin's own included.
"""

from __future__ import annotations

import functools
import importlib
import weakref
from typing import Any

#: The numba versions (major, minor) whose ``numba.core.codegen`` this module was checked on.
VERIFIED = ((0, 68),)


def numba_version() -> tuple[int, int]:
    """The installed numba's (major, minor)."""
    major, minor = importlib.import_module("numba").__version__.split(".")[:2]
    return int(major), int(minor)


@functools.cache
def install() -> bool:
    """Defer machine code for numba's JIT libraries until a pointer into one is asked for (once
    per process); whether it did (False under a numba not in :data:`VERIFIED`)."""
    if numba_version() not in VERIFIED:
        return False
    codegen: Any = importlib.import_module("numba.core.codegen")
    lock = importlib.import_module("numba.core.compiler_lock").global_compiler_lock
    with lock:
        if getattr(codegen.JITCodeLibrary, "_hqp_deferred", False):  # (the cache was cleared)
            return True
        # numba's runtime library first, with numba's own machine code: the resolution of
        # unresolved symbols asks it for a pointer in the middle of another module's emission
        registry = importlib.import_module("numba.core.registry")
        runtime = importlib.import_module("numba.core.runtime")
        runtime.rtsys.initialize(registry.cpu_target.target_context)
        _patch(codegen, lock)
    return True


def _patch(codegen: Any, lock: Any) -> None:
    """Replace four methods of ``numba.core.codegen``'s JIT library and code generator."""
    library: Any = codegen.JITCodeLibrary
    finalize_final_module = library._finalize_final_module
    serialize_object = library.serialize_using_object_code
    set_env = codegen.JITCPUCodegen.set_env
    unresolved_prefix = codegen.RuntimeLinker.PREFIX
    #: Environments of functions whose library has no machine code yet, by global's name (weak:
    #: an environment nothing else holds any more needs no pointer).
    waiting_envs: dict[str, weakref.ref] = {}

    def takes_part_in_recursion(self: Any) -> bool:
        """Whether ``self``'s module refers to a function not compiled yet (numba's unresolved
        symbols of a recursion), or defines one that another module refers to so: numba
        resolves both only on modules with machine code."""
        module = self._final_module
        if any(gv.name.startswith(unresolved_prefix) for gv in module.global_variables):
            return True
        waiting = self._codegen._rtlinker._unresolved
        return bool(waiting) and any(fn.name in waiting for fn in module.functions
                                     if not fn.is_declaration)  # fmt: skip

    def deferred_finalize(self: Any) -> None:
        loaded = getattr(self, "_compiled_object", None) is not None  # object code from the cache
        if loaded or takes_part_in_recursion(self):
            finalize_final_module(self)
            return
        self._finalize_dynamic_globals()
        self._verify_declare_only_symbols()
        # numba's object-cache hook finds the library by this (name-mangled) attribute
        self._final_module._CPUCodeLibrary__library = weakref.proxy(self)
        self._finalized = True
        self._hqp_emit_pending = True

    def emit(self: Any) -> None:
        """The machine code of ``self``'s module, as numba's own finalization makes it."""
        with lock:
            if not self.__dict__.pop("_hqp_emit_pending", False):
                return
            cleanup = self._codegen._add_module(self._final_module)
            if cleanup:
                weakref.finalize(self, cleanup)
            self._finalize_specific()
            engine = self._codegen._engine
            for name in [name for name in waiting_envs if engine.is_symbol_defined(name)]:
                env = waiting_envs.pop(name)()
                if env is not None:
                    set_env(self._codegen, name, env)

    def get_pointer_to_function(self: Any, name: str) -> int:
        self._ensure_finalized()
        if self.__dict__.get("_hqp_emit_pending"):
            try:
                defined = not self._final_module.get_function(name).is_declaration
            except NameError:
                defined = False
            if defined:
                emit(self)
        engine = self._codegen._engine
        return engine.get_function_address(name) if engine.is_symbol_defined(name) else 0

    def serialize_using_object_code(self: Any) -> tuple:
        self._ensure_finalized()
        if self.__dict__.get("_hqp_emit_pending"):
            return self.serialize_using_bitcode()
        return serialize_object(self)

    def deferred_set_env(self: Any, env_name: str, env: Any) -> None:
        if self._engine.is_symbol_defined(env_name):
            set_env(self, env_name, env)
        else:  # set once a module holding the global has machine code
            waiting_envs[env_name] = weakref.ref(env)

    library._finalize_final_module = deferred_finalize
    library.get_pointer_to_function = get_pointer_to_function
    library.serialize_using_object_code = serialize_using_object_code
    codegen.JITCPUCodegen.set_env = deferred_set_env
    library._hqp_deferred = True
