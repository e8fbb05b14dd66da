"""Regression rules (``hqp-compare diff --fail-on RULE``).

Grammar: ``METRIC OP THRESHOLD``, with ``OP`` ``>`` or ``<`` and ``THRESHOLD`` a signed number,
relative when it ends with ``%`` (of the value in A) and absolute otherwise (in the metric's
unit): ``convergence_time>+5%``, ``max_bound_violation>+1e-6``, ``success<-0.05``,
``rise_steps>+2``, ``step_time>+20%``. A rule fires for a group (strategy and task, or strategy
for run metrics) when the change from A to B of the metric's statistic is strictly beyond the
threshold; a missing change (no pair with both values) never fires.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import pandas as pd

from ..errors import UsageError
from .metrics import METRICS

_RULE = re.compile(
    r"\s*(?P<metric>[A-Za-z_][A-Za-z0-9_]*)\s*(?P<op>[<>])\s*"
    r"(?P<value>[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)\s*(?P<percent>%?)\s*"
)

#: How a malformed rule is told.
GRAMMAR = "METRIC>+X%, METRIC>+X, METRIC<-X% or METRIC<-X (e.g. convergence_time>+5%)"


@dataclass(frozen=True)
class Rule:
    """A parsed rule: it fires where the change of ``metric`` is beyond ``threshold`` in the
    direction ``op``; a relative rule compares the relative change (``threshold`` a fraction)."""

    text: str
    metric: str
    op: str
    threshold: float
    relative: bool

    def fires(self, changes: pd.DataFrame) -> pd.Series:
        """Where the rule fires on rows with ``change`` and ``relative`` (False where the
        metric is another or its change is missing)."""
        value = changes["relative" if self.relative else "change"].astype(float)
        beyond = value > self.threshold if self.op == ">" else value < self.threshold
        return beyond & (changes["metric"] == self.metric)


def parse_rule(text: str) -> Rule:
    """The :class:`Rule` written ``text``; a one-line UsageError for a malformed rule or an
    unknown metric."""
    match = _RULE.fullmatch(text)
    if match is None:
        raise UsageError(f"rule {text!r} is malformed: write {GRAMMAR}")
    metric = match["metric"]
    if metric not in METRICS:
        raise UsageError(f"rule {text!r}: unknown metric {metric!r} (one of "
                         f"{', '.join(METRICS)})")  # fmt: skip
    value = float(match["value"])
    percent = bool(match["percent"])
    return Rule(text.strip(), metric, match["op"], value / 100 if percent else value, percent)
