"""The exception hierarchy: every error hqp_compare raises derives from :class:`HqpCompareError`.

Catch the root to handle anything the package reports; catch a specific class for one layer.
The specific classes also derive from the built-in exception their callers historically caught
(``ValueError`` for bad input, ``RuntimeError`` for a failed run, ``AssertionError`` for a broken
contract), so ``except ValueError`` keeps working. Warnings are shown on one line too
(:func:`format_warning`).
"""

from __future__ import annotations

from pathlib import Path

#: The package's folder: warnings raised from there are the tool's own.
_PACKAGE_DIR = Path(__file__).resolve().parent


def format_warning(message: Warning | str, category: type[Warning], filename: str,
                   lineno: int, line: str | None = None) -> str:  # fmt: skip
    """A :func:`warnings.formatwarning` on one line: the tool's own as ``hqp-compare:
    warning: ...``, another package's with its origin and no source line (the CLI and pool
    workers use it)."""
    ours = Path(filename).resolve().is_relative_to(_PACKAGE_DIR)
    text = (f"hqp-compare: warning: {str(message).removeprefix('hqp_compare: ')}" if ours
            else f"{filename}:{lineno}: {category.__name__}: {message}")  # fmt: skip
    return " ".join(text.split()) + "\n"


class HqpCompareError(Exception):
    """Root of every error raised by hqp_compare; its message is one line for the user."""


class ProblemError(HqpCompareError, ValueError):
    """A step problem is malformed (shapes, non-finite values, inverted bounds)."""


class StrategyError(HqpCompareError, ValueError, TypeError):
    """An unknown strategy, a bad strategy parameter (of the wrong value or type) or an unusable
    plugin."""


class BackendError(HqpCompareError, ValueError):
    """An unknown or unavailable computational backend (``numba``/``numpy``) or QP solver."""


class RobotError(HqpCompareError, ValueError):
    """A robot model or a task on it is malformed (link lengths, frames, targets, gains)."""


class ScenarioError(HqpCompareError, ValueError):
    """A scenario file is malformed; the message names the file and the key."""


class SimulationError(HqpCompareError, RuntimeError):
    """A strategy returned something unusable (wrong shape, NaN) or raised during a run;
    ``step`` is the number of steps completed before (None when unknown)."""

    def __init__(self, message: str, step: int | None = None) -> None:
        super().__init__(message)
        self.step = step


class ResultsError(HqpCompareError, ValueError):
    """A results folder cannot be read or written as asked."""


class ContractError(HqpCompareError, AssertionError):
    """A strategy breaks the contract checked by :mod:`hqp_compare.testing`."""


class UsageError(HqpCompareError, ValueError):
    """A command-line mistake the CLI reports as one line, without a traceback."""
