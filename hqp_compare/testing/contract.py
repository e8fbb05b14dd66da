"""Running the contract against a strategy: :func:`check_strategy` and :func:`run_contract`."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from ..errors import ContractError, UsageError
from .cases import ContractCase, contract_cases, evaluate
from .problem_set import DEFAULT_BUDGET, DEFAULT_SEED, contract_problems
from .report import ContractReport
from .subject import make_subject


def check_strategy(
    strategy: object,
    *,
    budget: int = DEFAULT_BUDGET,
    seed: int = DEFAULT_SEED,
    checks: Iterable[str] | None = None,
    raise_on_failure: bool = True,
    **params: object,
) -> ContractReport:
    """Run the whole contract (or the ``checks`` named) against a strategy.

    Parameters
    ----------
    strategy
        A registry name or ad hoc ``'file.py:Class'`` spec, a Strategy subclass, a zero-argument
        callable returning a fresh instance, or an instance (then reused for every check, so
        the ``deterministic`` check cannot compare two instances).
    budget
        Number of random problems per check (all degenerate problems are always used); lower
        it for slow strategies.
    seed
        Seed of the random problems.
    checks
        Names of the checks to run (default: all, see :func:`contract_cases`).
    raise_on_failure
        Raise :class:`ContractError` listing every failure (default) rather than return a
        report with ``ok = False``.
    **params
        Keyword parameters of the strategy, for a name, spec or class.

    Raises
    ------
    ContractError
        If a check fails and ``raise_on_failure`` is true.
    UsageError
        If ``budget < 0`` or a check name is unknown.
    StrategyError
        If ``strategy`` cannot be turned into instances (unknown name, bad parameters).
    """
    if budget < 0:
        raise UsageError(f"budget must be >= 0, got {budget}")
    subject = make_subject(strategy, params)
    problems = contract_problems(budget, seed)
    report = ContractReport(subject.label, problems=len(problems))
    for case in contract_cases(checks):
        report.descriptions[case.name] = case.description
        fails, skip = evaluate(case, subject, problems)
        if skip is not None:
            report.skipped[case.name] = skip
        elif fails:
            report.failures[case.name] = fails
        else:
            report.passed.append(case.name)
    if raise_on_failure and not report.ok:
        raise ContractError(str(report))
    return report


def run_contract(
    strategy: object,
    case: ContractCase | str | None = None,
    *,
    budget: int = DEFAULT_BUDGET,
    seed: int = DEFAULT_SEED,
    **params: Any,
) -> ContractReport:
    """Run one check (a :class:`ContractCase` or its name) or, with ``case=None``, all of them;
    raise :class:`ContractError` on failure. For pytest::

        @pytest.mark.parametrize("case", contract_cases(), ids=str)
        def test_contract(case):
            run_contract(MyStrategy, case)
    """
    names = None if case is None else [case.name if isinstance(case, ContractCase) else case]
    return check_strategy(strategy, budget=budget, seed=seed, checks=names, **params)
