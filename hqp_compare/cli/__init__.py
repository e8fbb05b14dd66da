"""Command-line interface: ``hqp-compare VERB ...``; one module per verb in this package.

Each verb module defines ``add_parser(subparsers)`` (registering its sub-parser, with
``set_defaults(func=...)``), and its function takes the parsed arguments and returns an exit code.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import re
import select
import signal
import sys
import threading
import warnings
from collections.abc import Iterator
from typing import NoReturn

from ..errors import HqpCompareError, UsageError, format_warning

#: Verb modules, in the order ``--help`` lists them.
COMMANDS = ("run", "check", "strategies", "robots", "robot", "bench", "report", "verify", "diff")


class _Parser(argparse.ArgumentParser):
    """argparse's parser, with its errors on one line (the usage is behind ``--help``); the
    verbs' parsers are of this class too."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser(commands: tuple[str, ...] = COMMANDS) -> argparse.ArgumentParser:
    """The parser of ``commands`` (default: every verb)."""
    parser = _Parser(
        prog="hqp-compare",
        description="Compare prioritized IK strategies under joint-velocity limits.",
    )
    parser.add_argument("--debug", action="store_true",
                        help="show the full traceback of an unexpected error")  # fmt: skip
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in commands:
        importlib.import_module(f"{__name__}.{name}").add_parser(sub)
    return parser


def comma_list(text: str | None, option: str) -> list[str] | None:
    """The items of a comma-separated option (None when it is not given); a UsageError when
    it is given but names nothing (``--strategies ""`` is no way to say "all")."""
    if text is None:
        return None
    items = [item.strip() for item in text.split(",") if item.strip()]
    if not items:
        raise UsageError(f"{option} is empty: give names separated by commas, or leave it out")
    return items


def _verb(argv: list[str]) -> tuple[str, ...]:
    """The verb of ``argv`` alone when it names one (its first word that is no option: the
    only option before a verb is ``--debug``), so that a command imports only its own module;
    else every verb (``--help``, a mistyped verb)."""
    first = next((a for a in argv if not a.startswith("-")), None)
    return (first,) if first in COMMANDS else COMMANDS


class Terminated(KeyboardInterrupt):
    """SIGTERM (a batch scheduler's stop, ``kill``), met as Ctrl-C is: the runs stop, the
    workers are stopped and every finished run is kept."""


#: Whether SIGTERM arrived in this process (its Terminated may have been swallowed: raised
#: inside a ``__del__`` or a lock's release, it leaves only a later, unrelated error).
_terminated = False


def _terminate(signum: int, frame: object) -> None:
    global _terminated
    _terminated = True
    raise Terminated


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """Raise :class:`Terminated` on SIGTERM in this block (only the main thread can catch a
    signal: elsewhere the block changes nothing)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, _terminate)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``hqp-compare`` console script."""
    argv = sys.argv[1:] if argv is None else argv
    args = build_parser(_verb(argv)).parse_args(argv)
    global _terminated
    _terminated = False
    try:
        with _sigterm_as_interrupt(), _one_line_warnings():
            code = int(args.func(args) or 0)
        return _report_terminated(args.command) if _terminated else code
    except (HqpCompareError, FileNotFoundError) as exc:
        if _terminated:  # e.g. the workers, stopped by the same SIGTERM, "died while starting"
            return _report_terminated(args.command)
        print(f"hqp-compare {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except Terminated:
        return _report_terminated(args.command)
    except KeyboardInterrupt:
        print(
            f"hqp-compare {args.command}: interrupted; finished results are kept", file=sys.stderr
        )
        return 130
    except Exception as exc:  # a bug, not a user's mistake: one line, the traceback on demand
        if _terminated:  # the aftermath of a SIGTERM whose Terminated was swallowed
            return _report_terminated(args.command)
        if isinstance(exc, BrokenPipeError) and _stdout_closed():
            return 141  # the reader of stdout went away (``| head``): nothing to tell it
        missing = _missing_package(exc) if isinstance(exc, ImportError) else None
        if missing is not None:
            print(f"hqp-compare {args.command}: error: {missing}", file=sys.stderr)
            return 2
        if args.debug:
            raise
        print(f"hqp-compare {args.command}: internal error: {type(exc).__name__}: "
              f"{_one_line(exc)} (run with --debug for the traceback)",
              file=sys.stderr)  # fmt: skip
        return 1


def _report_terminated(command: str) -> int:
    print(f"hqp-compare {command}: terminated; finished results are kept", file=sys.stderr)
    return 143


@contextlib.contextmanager
def _one_line_warnings() -> Iterator[None]:
    """Show each warning once per place, on one line
    (:func:`~hqp_compare.errors.format_warning`)."""
    previous = warnings.formatwarning
    with warnings.catch_warnings():
        warnings.simplefilter("default")
        warnings.formatwarning = format_warning
        try:
            yield
        finally:
            warnings.formatwarning = previous


def _stdout_closed() -> bool:
    """Whether stdout is a pipe whose reader went away (POSIX: the pipe polls as an error);
    then stdout goes to the null device (no second error when Python flushes it at exit)."""
    try:
        fd = sys.stdout.fileno()
        poller = select.poll()
        poller.register(fd, select.POLLOUT)
        closed = any(events & select.POLLERR for _, events in poller.poll(0))
    except (AttributeError, OSError, ValueError):  # no poll (Windows), no descriptor
        return False
    if closed:
        with contextlib.suppress(OSError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), fd)
    return closed


#: The pip name of the distributions whose import name differs.
_PIP_NAMES = {"pinocchio": "pin", "example_robot_data": "example-robot-data-loaders",
              "dask": '"hqp_compare[dask]"', "distributed": '"hqp_compare[dask]"'}  # fmt: skip


def _missing_package(exc: ImportError) -> str | None:
    """The one-line error of a package this command needs but is not installed (None for a
    module of this package, a bug, or an ImportError that names no package)."""
    root = _missing_module(exc)
    if not root or root == "hqp_compare":
        return None
    return (f"this needs the Python package {root!r}, which is not installed: pip install "
            f"{_PIP_NAMES.get(root, root)}")  # fmt: skip


def _missing_module(exc: BaseException) -> str:
    """The top-level module that ``exc``, or an ImportError it was raised from, could not
    import; pandas names its optional ones in the message only ("Missing optional dependency
    'tabulate'", "tried using: 'pyarrow'")."""
    cause: BaseException | None = exc
    while cause is not None:
        if isinstance(cause, ModuleNotFoundError) and cause.name:
            return cause.name.split(".")[0]
        cause = cause.__cause__ or cause.__context__
    named = re.search(r"(?:optional dependency|tried using:) '([\w-]+)'", str(exc))
    return named.group(1) if named else ""


def _one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line."""
    return " ".join(str(exc).split()) or type(exc).__name__
