"""Every built-in strategy passes the contract of :mod:`hqp_compare.testing`, and the contract
catches deliberately broken strategies."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT

from hqp_compare import StepProblem, StepResult, Strategy
from hqp_compare.strategies import available_strategies, strategy_class
from hqp_compare.testing import (
    DEFAULT_BUDGET,
    ContractError,
    ContractReport,
    check_strategy,
    contract_cases,
    contract_problems,
    run_contract,
)

#: Random problems per check for strategies too slow for the default budget.
BUDGET = {"hqp-cvxpy": 3}

#: Contract checks a built-in is known to break: (name, check) -> (condition, reason). The
#: condition is evaluated on the class, so fixing the strategy's claim makes the test pass.
KNOWN_VIOLATIONS = {
    ("uniform", "priority"): (
        lambda cls: cls.strict_priority,
        "uniform declares strict_priority = True but scales the whole command, primary task "
        "included, by one factor that depends on the lower tasks (its docstring: 'all tasks, "
        "the primary too, are slowed alike'), so adding tasks slows the primary",
    ),
}


def builtin_strategies() -> list[str]:
    """The registered strategies that ship with hqp_compare (not third-party plugins)."""
    return [n for n in available_strategies() if strategy_class(n).__module__.startswith(
        "hqp_compare.")]  # fmt: skip


def _params():
    for name in builtin_strategies():
        for case in contract_cases():
            marks = []
            known = KNOWN_VIOLATIONS.get((name, case.name))
            if known is not None and known[0](strategy_class(name)):
                marks.append(pytest.mark.xfail(reason=known[1], strict=True, raises=ContractError))
            yield pytest.param(name, case, id=f"{name}-{case}", marks=marks)


@pytest.mark.parametrize("name, case", list(_params()))
def test_builtin_strategy_passes_contract(name, case):
    case.run(name, budget=BUDGET.get(name, DEFAULT_BUDGET))


def test_every_builtin_is_parametrized():
    names = {n for n in builtin_strategies()}
    assert {"alpha", "clip", "hqp", "uniform", "unconstrained"} <= names


# -- deliberately broken strategies ----------------------------------------------------------


class Base(Strategy):
    name = "broken"
    description = "deliberately broken, for the tests"

    def solve(self, problem: StepProblem) -> StepResult:
        return StepResult(qdot=np.zeros(problem.n))


class TwiceTheBounds(Base):
    """Claims to respect the box but returns twice the upper bound."""

    def solve(self, problem):
        return StepResult(qdot=2.0 * problem.upper)


class Noisy(Base):
    """A different answer every call."""

    def __init__(self):
        self.rng = np.random.default_rng()

    def solve(self, problem):
        return StepResult(qdot=self.rng.uniform(problem.lower, problem.upper))


class ForgetsNothing(Base):
    """Keeps a running average of its commands and does not clear it in reset()."""

    def __init__(self):
        self.memory = None

    def solve(self, problem):
        target = np.clip(np.linalg.pinv(problem.jacobians[0]) @ problem.velocities[0],
                         problem.lower, problem.upper)  # fmt: skip
        if self.memory is None or self.memory.shape != target.shape:
            self.memory = np.zeros_like(target)
        self.memory = 0.5 * (self.memory + target)
        return StepResult(qdot=self.memory.copy())


class FakeStrict(Base):
    """Claims strict priorities but clips the sum of the tasks' least-squares answers."""

    strict_priority = True

    def solve(self, problem):
        u = sum(np.linalg.pinv(J) @ v for J, v in zip(problem.jacobians, problem.velocities,
                                                       strict=True))  # fmt: skip
        return StepResult(qdot=np.clip(u, problem.lower, problem.upper))


class RaisesOnSingular(Base):
    """Inverts J J^T: raises on rank-deficient Jacobians."""

    def solve(self, problem):
        J, v = problem.jacobians[0], problem.velocities[0]
        if np.linalg.matrix_rank(J) < J.shape[0]:
            raise np.linalg.LinAlgError("Singular matrix")
        u = J.T @ np.linalg.solve(J @ J.T, v)
        return StepResult(qdot=np.clip(u, problem.lower, problem.upper))


class WrongShape(Base):
    def solve(self, problem):
        return StepResult(qdot=np.zeros(problem.n + 1))


class BadScales(Base):
    def solve(self, problem):
        return StepResult(qdot=np.zeros(problem.n), scales=np.full(problem.num_tasks, 2.0))


class Mutates(Base):
    def solve(self, problem):
        problem.lower[:] = 0.0
        return StepResult(qdot=np.zeros(problem.n))


class NeverStill(Base):
    """Always moves at half the upper bound, even when asked to stand still."""

    def solve(self, problem):
        return StepResult(qdot=0.5 * problem.upper)


class NaNOnHuge(Base):
    def solve(self, problem):
        big = max(float(np.max(np.abs(v))) for v in problem.velocities)
        return StepResult(qdot=np.full(problem.n, np.nan if big > 1e5 else 0.0))


class BadParams(Base):
    def __init__(self, gain: float = 1.0):
        self.gain = gain

    def params(self):
        return {"gain": self.gain, "extra": 1}


@pytest.mark.parametrize(
    "cls, check, message",
    [
        (TwiceTheBounds, "bounds", r"qdot\[\d\] = .* is outside \["),
        (TwiceTheBounds, "degenerate", "is outside"),
        (Noisy, "deterministic", "twice gave commands"),
        (ForgetsNothing, "reset", r"after reset\(\), step \d"),
        (FakeStrict, "priority", r"task 1 residual .* strict_priority = True promises"),
        (RaisesOnSingular, "degenerate", r"solve\(\) raised LinAlgError: Singular matrix on "
                                         r"problem 'rank-deficient-primary'"),  # fmt: skip
        (WrongShape, "outputs", r"qdot has shape \(\d+,\), expected"),
        (BadScales, "outputs", r"scales=.* must be finite and in \[0, 1\]"),
        (Mutates, "outputs", "modified the problem's arrays in place"),
        (NeverStill, "standing-still", r"every task asks for zero velocity but \|\|J_1 qdot\|\|"),
        (NaNOnHuge, "degenerate", r"qdot is not finite .* 'huge-velocity'"),
        (BadParams, "params", r"BadParams\(\*\*params\(\)\) raised TypeError"),
    ],
)  # fmt: skip
def test_contract_catches_broken_strategy(cls, check, message):
    with pytest.raises(ContractError, match=message) as info:
        run_contract(cls, check, budget=5)
    assert f"[{check}]" in str(info.value)  # the message names the check and what it means


def test_check_strategy_lists_every_failure_and_reports():
    with pytest.raises(ContractError) as info:
        check_strategy(TwiceTheBounds, budget=5)
    text = str(info.value)
    assert "breaks the contract (bounds, standing-still, degenerate)" in text
    assert "passed: interface, outputs, deterministic" in text
    report = check_strategy(TwiceTheBounds, budget=5, raise_on_failure=False)
    assert isinstance(report, ContractReport) and not report.ok
    assert set(report.failures) == {"bounds", "standing-still", "degenerate"}
    assert "priority" in report.skipped  # strict_priority = False


def test_check_strategy_accepts_names_classes_factories_and_instances():
    for target in ("alpha", strategy_class("alpha"), lambda: strategy_class("alpha")()):
        report = check_strategy(target, budget=3)
        assert report.ok and report.passed[0] == "interface", report
    report = check_strategy(strategy_class("alpha")(damping=0.05), budget=3)
    assert report.ok
    assert check_strategy("alpha", budget=3, damping=0.05, checks=["bounds"]).passed == ["bounds"]
    assert "unconstrained" in str(check_strategy("unconstrained", budget=2))


def test_check_strategy_rejects_bad_arguments():
    with pytest.raises(TypeError, match="not a subclass"):
        check_strategy(int)
    with pytest.raises(TypeError, match="parameters are only accepted"):
        check_strategy(lambda: strategy_class("alpha")(), damping=1.0)
    with pytest.raises(ValueError, match="unknown contract checks"):
        contract_cases(["bounds", "nope"])
    with pytest.raises(ContractError, match="not an hqp_compare.Strategy instance"):
        check_strategy(lambda: object(), budget=1)


def test_contract_problems_are_seeded_and_prefix_stable():
    a, b = contract_problems(5, seed=1), contract_problems(3, seed=1)
    assert [p.id for p in b[:3]] == ["random-0", "random-1", "random-2"]
    for p, q in zip(a[:3], b[:3], strict=True):
        np.testing.assert_array_equal(p.problem.jacobians[0], q.problem.jacobians[0])
    other = contract_problems(1, seed=2)[0].problem.jacobians[0]
    assert other.shape != a[0].problem.jacobians[0].shape or not np.allclose(
        other, a[0].problem.jacobians[0]
    )
    ids = [p.id for p in a]
    assert len(set(ids)) == len(ids) and "zero-columns" in ids and "huge-velocity" in ids


def test_importing_the_kit_does_not_import_pytest():
    code = "import sys, hqp_compare.testing; assert 'pytest' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)
