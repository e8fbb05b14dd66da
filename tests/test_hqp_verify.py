"""The verification module and the ``hqp-compare verify`` verb."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from hqp_compare import StepProblem, StepResult, Strategy, StrategyError, get_strategy
from hqp_compare.cli import main
from hqp_compare.testing.problem_generators import KINDS, random_problem, random_problems
from hqp_compare.testing.verification import (
    lexicographic_verdicts,
    residual_table,
    summarize_gaps,
    verify,
)

COLUMNS = [
    "strategy", "level", "problems", "max_gap", "median_gap", "first_worse", "first_better",
    "failed_steps", "errors", "not_applicable", "not_comparable", "max_bound_violation",
]  # fmt: skip


def test_verify_ranks_the_strategies():
    table = verify(["hqp", "weighted", "unconstrained"], problems=26, seed=1)
    assert list(table.columns) == COLUMNS
    hqp = table[table["strategy"] == "hqp"]
    assert (hqp["first_worse"] == 0).all() and (hqp["first_better"] == 0).all()
    assert hqp["max_gap"].abs().max() < 1e-5 and (hqp["max_bound_violation"] == 0).all()
    weighted = table[table["strategy"] == "weighted"]
    assert weighted.loc[weighted["level"] == 1, "first_worse"].item() > 0  # the leak
    free = table[table["strategy"] == "unconstrained"]
    assert free["max_bound_violation"].max() > 0  # it ignores the box ...
    assert free.loc[free["level"] == 1, "first_better"].item() > 0  # ... so it does "better"


class _NaN(Strategy):
    """Returns NaN where the oracle's answer would be."""

    name = "nan-probe"

    def solve(self, problem: StepProblem) -> StepResult:
        return StepResult(np.full(problem.n, np.nan))


def test_a_strategy_returning_nan_counts_as_failed_not_usable():
    problems = random_problems(4, seed=5)
    table = residual_table({"nan": _NaN()}, problems, get_strategy("hqp-cvxpy"))
    assert table["error"].str.contains("finite values").all()
    assert table["failed"].all()
    summary = summarize_gaps(table)
    assert (summary["problems"] == 0).all() and summary["errors"].sum() == len(table)


def test_random_problems_are_seeded_and_cover_every_kind():
    a, b = random_problems(2 * len(KINDS), seed=3), random_problems(2 * len(KINDS), seed=3)
    assert [k for k, _ in a] == list(KINDS) * 2
    for (_, p), (_, q) in zip(a, b, strict=True):
        assert all(np.array_equal(x, y) for x, y in zip(p.jacobians, q.jacobians, strict=True))
    with pytest.raises(ValueError, match="unknown problem kind"):
        random_problem(np.random.default_rng(0), "nonsense")


def test_verdicts_stop_at_the_first_differing_level():
    rows = []
    for level, gap in [(1, 1e-3), (2, -5.0)]:  # worse at 1, "better" below: a priority loss
        rows.append({"strategy": "s", "problem": 0, "kind": "generic", "level": level,
                     "task": "t", "residual": 1.0 + gap, "oracle_residual": 1.0, "gap": gap,
                     "failed": False, "oracle_failed": False, "comparable": True, "error": "",
                     "bound_violation": 0.0})  # fmt: skip
    table = pd.DataFrame(rows)
    verdicts = lexicographic_verdicts(table)
    assert verdicts[["verdict", "level"]].values.tolist() == [["worse", 1]]
    summary = summarize_gaps(table)
    assert summary["first_worse"].tolist() == [1, 0] and summary["first_better"].tolist() == [0, 0]


def test_verify_rejects_bad_arguments():
    with pytest.raises(StrategyError, match="unknown strategy"):
        verify(["no-such-strategy"], problems=2)
    with pytest.raises(StrategyError, match=">= 1"):
        verify(["hqp"], problems=0)
    with pytest.raises(StrategyError, match="kinds"):
        verify(["hqp"], problems=2, kinds=["bogus"])


def test_cli_prints_the_table(capsys, tmp_path):
    out = tmp_path / "gaps.csv"
    code = main(["verify", "--problems", "13", "--seed", "2", "--strategies", "hqp,weighted",
                 "--csv", str(out)])  # fmt: skip
    assert code == 0
    text = capsys.readouterr().out
    assert "lexicographic gaps to hqp-cvxpy on 13 random problems" in text
    assert "| strategy" in text and "max_gap" in text and "median_gap" in text
    assert list(pd.read_csv(out).columns) == COLUMNS


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--problems", "0"], "--problems must be between 1 and"),
        (["--strategies", "nope", "--problems", "2"], "unknown strategy 'nope'"),
        (["--kinds", "bogus"], "--kinds: unknown kinds"),
        (["--tolerance", "-1"], "--tolerance must be a finite number > 0"),
    ],
)
def test_cli_errors_are_one_line(capsys, argv, message):
    assert main(["verify", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and err.startswith("hqp-compare verify: error:")
