"""Errors of the public API: the package's own, raised from the public call.

:func:`public` wraps an API function so that a :class:`~hqp_compare.errors.HqpCompareError`
from inside the package reaches the caller with its one-line message and a traceback that
starts at the call, not in the frames of the internals that found the problem.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import ParamSpec, TypeVar

from ..errors import HqpCompareError

P = ParamSpec("P")
R = TypeVar("R")


def public(function: Callable[P, R]) -> Callable[P, R]:
    """``function``, raising the package's errors without their internal chain."""

    @functools.wraps(function)
    def call(*args: P.args, **kwargs: P.kwargs) -> R:
        try:
            return function(*args, **kwargs)
        except HqpCompareError as exc:
            raise exc.with_traceback(None) from None

    return call
