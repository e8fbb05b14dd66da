"""Arrays without reference counts, for the arrays a kernel's hot loop cuts into views.

numba counts the references of every array view a kernel makes and of every array argument of
a compiled call, with an atomic increment and decrement of the array's owner (its NRT
meminfo). A kernel that cuts its work space into views and hands them to helpers does
hundreds of these per call: about a quarter of the SNS kernel's time. :func:`unowned` gives a view
of the same memory with no owner (numba's ``carray``), so that neither it nor the views cut
from it are counted.

The price is the lifetime: nothing keeps the memory of an unowned view alive. Kernels make
unowned views of their arguments only, which their caller holds for the whole call (an array
the kernel allocated itself would be freed after the last use of its own name, its views still
in use), and never return one (it would reach Python as an array of borrowed memory).

On the numpy path (a kernel's ``py_func``) :func:`unowned` is the identity. numba gets its
implementation from :func:`register`, called before the first kernel compiles.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np


def unowned(a: np.ndarray) -> np.ndarray:
    """``a`` itself on the numpy path; compiled, the same C-contiguous, aligned memory without
    an owner (an array of another layout is returned as it is, counted). Only for a kernel's
    argument, never returned: see the module's notes."""
    return a


@functools.cache
def register() -> None:
    """Register the numba implementation of :func:`unowned` (once)."""
    import numba
    from numba import types
    from numba.extending import intrinsic, overload

    @intrinsic
    def data_pointer(typingctx: Any, arr: Any) -> Any:
        """The data pointer of ``arr``, typed as a pointer to its dtype."""

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            return context.make_array(signature.args[0])(context, builder, args[0]).data

        return types.CPointer(arr.dtype)(arr), codegen

    # (numba compares the implementation's signature with this one's, annotations included)
    @overload(unowned, inline="always")
    def unowned_impl(a):
        if isinstance(a, types.Array) and a.layout == "C" and a.aligned:
            return lambda a: numba.carray(data_pointer(a), a.shape)  # type: ignore[call-arg]
        return lambda a: a
