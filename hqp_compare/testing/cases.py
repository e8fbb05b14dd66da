"""The contract's cases: each of the nine checks with its name and meaning, runnable alone (one
pytest test per case: ``@pytest.mark.parametrize("case", contract_cases(), ids=str)``)."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

from ..errors import ContractError, UsageError
from ..strategies.base import Strategy
from . import checks
from .problem_set import DEFAULT_BUDGET, DEFAULT_SEED, ContractProblem, contract_problems
from .report import format_failures
from .subject import Failure, Subject, make_subject


@dataclass(frozen=True)
class ContractCase:
    """One check of the contract; ``str(case)`` is its name (handy as a pytest id).

    Attributes
    ----------
    name
        Short name, e.g. ``"bounds"``.
    description
        What the check means.
    """

    name: str
    description: str
    _check: Callable[[Subject, list[ContractProblem]], list[str]] = field(repr=False)
    _applies: Callable[[Strategy], str | None] | None = field(default=None, repr=False)

    def __str__(self) -> str:
        return self.name

    def evaluate(
        self,
        strategy: object,
        *,
        budget: int = DEFAULT_BUDGET,
        seed: int = DEFAULT_SEED,
        **params: object,
    ) -> tuple[list[str], str | None]:
        """Run the check; returns ``(failures, skip_reason)`` instead of raising."""
        subject = strategy if isinstance(strategy, Subject) else make_subject(strategy, params)
        return evaluate(self, subject, contract_problems(budget, seed))

    def run(
        self,
        strategy: object,
        *,
        budget: int = DEFAULT_BUDGET,
        seed: int = DEFAULT_SEED,
        **params: object,
    ) -> None:
        """Run the check; raise :class:`ContractError` if it fails (a no-op when it does not
        apply, e.g. ``bounds`` for a strategy that does not claim to respect them)."""
        subject = strategy if isinstance(strategy, Subject) else make_subject(strategy, params)
        fails, _ = evaluate(self, subject, contract_problems(budget, seed))
        if fails:
            message = format_failures(subject.label, {self.name: fails},
                                      {self.name: self.description})  # fmt: skip
            raise ContractError(message)


def evaluate(
    case: ContractCase, subject: Subject, problems: list[ContractProblem]
) -> tuple[list[str], str | None]:
    """``(failures, skip_reason)`` of ``case`` for ``subject`` on ``problems``."""
    try:
        if case._applies is not None:
            reason = case._applies(subject.make())
            if reason is not None:
                return [], reason
        return case._check(subject, problems), None
    except Failure as exc:
        return [str(exc)], None


_CASES = (
    ContractCase(
        "interface",
        "name and description are non-empty str, strict_priority and respects_bounds are bool, "
        "params() is a dict with str keys, reset() and repr() work",
        checks.check_interface,
    ),
    ContractCase(
        "outputs",
        "on every problem solve() returns a StepResult whose qdot has shape (n,) and is finite, "
        "whose scales are None or one value in [0, 1] per task, with a bool `failed` and a str "
        "`message`, and leaves the problem's arrays unchanged",
        checks.check_outputs,
    ),
    ContractCase(
        "bounds",
        "lower <= qdot <= upper on every problem (relative tolerance BOUND_TOL); checked only "
        "for respects_bounds = True",
        checks.check_bounds,
        checks.applies_bounds,
    ),
    ContractCase(
        "deterministic",
        "solving the same problem twice (without reset) gives the same qdot, and so does a "
        "second, fresh instance",
        checks.check_deterministic,
    ),
    ContractCase(
        "reset",
        "a 5-step sequence of slowly varying problems gives the same commands after reset(), "
        "even when other problems were solved in between",
        checks.check_reset,
    ),
    ContractCase(
        "priority",
        "for every task k, ||J_k qdot - v_k|| with the whole stack is no larger than with "
        "tasks 1..k alone (relative tolerance PRIORITY_TOL); checked only for "
        "strict_priority = True",
        checks.check_priority,
        checks.applies_priority,
    ),
    ContractCase(
        "standing-still",
        "when every task asks for zero velocity, J_k qdot = 0 for every task (qdot = 0 or a "
        "pure null-space motion)",
        checks.check_standing_still,
    ),
    ContractCase(
        "degenerate",
        "rank-deficient and zero Jacobians, joints that move nothing, 1e-10 and 1e6 velocities, "
        "near-singular and overdetermined tasks, a 1e-6 box: no exception, valid outputs and, "
        "for respects_bounds = True, the box holds",
        checks.check_degenerate,
    ),
    ContractCase(
        "params",
        "type(s)(**s.params()) builds an equivalent strategy: same params(), same commands",
        checks.check_params,
    ),
)


def contract_cases(names: Iterable[str] | None = None) -> list[ContractCase]:
    """The checks of the contract (all, or those called ``names``), in a stable order.

    Raises
    ------
    UsageError
        If a name is not one of the checks.
    """
    if names is None:
        return list(_CASES)
    by_name = {c.name: c for c in _CASES}
    wanted = list(names)
    unknown = [n for n in wanted if n not in by_name]
    if unknown:
        raise UsageError(f"unknown contract checks {unknown}; known: {', '.join(by_name)}")
    return [by_name[n] for n in wanted]
