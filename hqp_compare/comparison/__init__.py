"""Comparison of two results folders of one scenario, run by run (``hqp-compare diff``).

Use from Python::

    from hqp_compare.comparison import compare, load_folder, parse_rule
    c = compare(load_folder("before"), load_folder("after"), [parse_rule("success<-0.05")])
    c.tasks, c.runs, c.regressions, c.failures     # pandas tables, and why it fails

Modules: :mod:`.folders` (reading a folder), :mod:`.pairing` (matching runs by identity),
:mod:`.metrics` (what is compared and how), :mod:`.rules` (the ``--fail-on`` grammar),
:mod:`.compare` (the comparison and its regressions), :mod:`.markdown` (the report).
"""

from .compare import Comparison, compare
from .folders import ResultsFolder, load_folder
from .markdown import render_markdown
from .metrics import METRICS, Metric
from .rules import Rule, parse_rule

__all__ = [
    "METRICS",
    "Comparison",
    "Metric",
    "ResultsFolder",
    "Rule",
    "compare",
    "load_folder",
    "parse_rule",
    "render_markdown",
]
