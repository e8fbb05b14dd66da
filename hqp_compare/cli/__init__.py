"""Command-line interface: ``hqp-compare VERB ...``; one module per verb in this package.

Each verb module defines ``add_parser(subparsers)`` (registering its sub-parser, with
``set_defaults(func=...)``), and its function takes the parsed arguments and returns an exit code.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import signal
import sys
import threading
import warnings
from collections.abc import Iterator

from ..errors import HqpCompareError

#: Verb modules, in the order ``--help`` lists them.
COMMANDS = ("run", "strategies", "bench", "report", "verify", "diff")


def build_parser(commands: tuple[str, ...] = COMMANDS) -> argparse.ArgumentParser:
    """The parser of ``commands`` (default: every verb)."""
    parser = argparse.ArgumentParser(
        prog="hqp-compare",
        description="Compare prioritized IK strategies under joint-velocity limits.",
    )
    parser.add_argument("--debug", action="store_true",
                        help="show the full traceback of an unexpected error")  # fmt: skip
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in commands:
        importlib.import_module(f"{__name__}.{name}").add_parser(sub)
    return parser


def _verb(argv: list[str]) -> tuple[str, ...]:
    """The verb of ``argv`` alone when it names one (its first word that is no option: the
    only option before a verb is ``--debug``), so that a command imports only its own module;
    else every verb (``--help``, a mistyped verb)."""
    first = next((a for a in argv if not a.startswith("-")), None)
    return (first,) if first in COMMANDS else COMMANDS


class Terminated(KeyboardInterrupt):
    """SIGTERM (a batch scheduler's stop, ``kill``), met as Ctrl-C is: the runs stop, the
    workers are stopped and every finished run is kept."""


def _terminate(signum: int, frame: object) -> None:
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
    warnings.simplefilter("default")
    try:
        with _sigterm_as_interrupt():
            return int(args.func(args) or 0)
    except (HqpCompareError, FileNotFoundError) as exc:
        print(f"hqp-compare {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except Terminated:
        print(f"hqp-compare {args.command}: terminated; finished results are kept",
              file=sys.stderr)  # fmt: skip
        return 143
    except KeyboardInterrupt:
        print(
            f"hqp-compare {args.command}: interrupted; finished results are kept", file=sys.stderr
        )
        return 130
    except Exception as exc:  # a bug, not a user's mistake: one line, the traceback on demand
        if args.debug:
            raise
        print(f"hqp-compare {args.command}: internal error: {type(exc).__name__}: "
              f"{_one_line(exc)} (run with --debug for the traceback)",
              file=sys.stderr)  # fmt: skip
        return 1


def _one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line."""
    return " ".join(str(exc).split()) or type(exc).__name__
