"""What a contract run found: :class:`ContractReport`, and the message of a broken contract."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

#: At most this many failures are listed per check.
MAX_LISTED = 5


@dataclass
class ContractReport:
    """Outcome of :func:`~hqp_compare.testing.check_strategy`.

    Attributes
    ----------
    strategy
        Label of the strategy checked.
    passed
        Names of the checks that passed.
    skipped
        Checks that do not apply, with the reason (e.g. ``"strict_priority = False"``).
    failures
        Failed checks, each with its failure messages.
    problems
        Number of problems solved per check.
    descriptions
        What each check run means, by name (quoted next to its failures).
    """

    strategy: str
    passed: list[str] = field(default_factory=list)
    skipped: dict[str, str] = field(default_factory=dict)
    failures: dict[str, list[str]] = field(default_factory=dict)
    problems: int = 0
    descriptions: dict[str, str] = field(default_factory=dict, repr=False)

    @property
    def ok(self) -> bool:
        """True when no check failed."""
        return not self.failures

    def __str__(self) -> str:
        if self.failures:
            return format_failures(
                self.strategy, self.failures, self.descriptions, self.passed, self.skipped
            )
        skipped = "".join(f"; skipped {k} ({v})" for k, v in self.skipped.items())
        return (
            f"strategy {self.strategy!r} passes the contract on {self.problems} problems: "
            f"{', '.join(self.passed)}{skipped}"
        )


def format_failures(
    label: str,
    failures: Mapping[str, Sequence[str]],
    descriptions: Mapping[str, str],
    passed: Sequence[str] = (),
    skipped: Mapping[str, str] | None = None,
) -> str:
    """The message of a broken contract: each failed check with its meaning and (at most
    :data:`MAX_LISTED`) failures, then the checks passed and skipped."""
    lines = [f"strategy {label!r} breaks the contract ({', '.join(failures)}):"]
    for name, msgs in failures.items():
        meaning = f" -- {descriptions[name]}" if name in descriptions else ""
        lines.append(f"  [{name}]{meaning}")
        lines.extend(f"    - {m}" for m in msgs[:MAX_LISTED])
        if len(msgs) > MAX_LISTED:
            lines.append(f"    ... and {len(msgs) - MAX_LISTED} more")
    if passed:
        lines.append(f"  passed: {', '.join(passed)}")
    if skipped:
        lines.append("  skipped: " + ", ".join(f"{k} ({v})" for k, v in skipped.items()))
    return "\n".join(lines)
