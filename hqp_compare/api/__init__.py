"""The Python API: :func:`run` a scenario, :func:`load` a results folder, both giving
:class:`Results` (pandas tables, traces, the report's tables, matplotlib figures)."""

from .loading import load
from .results import Results
from .running import run

__all__ = ["Results", "load", "run"]
