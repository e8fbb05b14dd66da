"""Tell the user's interrupt from a plugin's: only a SIGINT or SIGTERM that reached this
process's signal handler stops a suite; a ``KeyboardInterrupt`` that plugin code raises itself
is that run's failure.

A worker process ignores SIGINT and a run on a thread other than the main one never meets a
signal, so there every ``KeyboardInterrupt`` is the plugin's. Where the signals are live
(:func:`watch`, around a run in this process), their handlers are wrapped to note the signal
before they raise.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType
from typing import Any

#: Signals whose handler may raise a KeyboardInterrupt (the CLI turns SIGTERM into one).
SIGNALS = (signal.SIGINT, signal.SIGTERM)

_seen = False  # a watched signal arrived in this process


def from_user() -> bool:
    """Whether a watched SIGINT or SIGTERM reached this process's handler."""
    return _seen


def contained(exc: BaseException) -> bool:
    """Whether ``exc``, raised by plugin code, is the failure of its run: any Exception,
    ``SystemExit``, and a ``KeyboardInterrupt`` that no user signal caused."""
    if isinstance(exc, KeyboardInterrupt):
        return not _seen
    return isinstance(exc, (Exception, SystemExit))


def _noting(handler: Any) -> Any:
    def note(signum: int, frame: FrameType | None) -> Any:
        global _seen
        _seen = True
        return handler(signum, frame)

    return note


@contextlib.contextmanager
def watch() -> Iterator[None]:
    """Note the SIGINT and SIGTERM that reach this process in the block (handlers that are
    Python callables only: an ignored signal raises nothing; outside the main thread no
    handler runs), so that :func:`contained` tells them from a plugin's interrupt."""
    global _seen
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.getsignal(s) for s in SIGNALS}
    _seen = False
    for s, handler in previous.items():
        if callable(handler):
            signal.signal(s, _noting(handler))
    try:
        yield
    finally:
        for s, handler in previous.items():
            if callable(handler):
                signal.signal(s, handler)
