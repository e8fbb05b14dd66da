"""Command-line interface: ``hqp-compare VERB ...``; one module per verb in this package.

Each verb module defines ``add_parser(subparsers)`` (registering its sub-parser, with
``set_defaults(func=...)``), and its function takes the parsed arguments and returns an exit code.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings

from ..errors import HqpCompareError, UsageError

#: Verb modules, in the order ``--help`` lists them.
COMMANDS = ("run", "strategies", "bench", "report", "verify")


CLIError = UsageError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hqp-compare",
        description="Compare prioritized IK strategies under joint-velocity limits.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        importlib.import_module(f"{__name__}.{name}").add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``hqp-compare`` console script."""
    args = build_parser().parse_args(argv)
    warnings.simplefilter("default")
    try:
        return int(args.func(args) or 0)
    except (HqpCompareError, FileNotFoundError) as exc:
        print(f"hqp-compare {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            f"hqp-compare {args.command}: interrupted; finished results are kept", file=sys.stderr
        )
        return 130
