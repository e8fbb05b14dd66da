"""Lexicographic verification of strategies against the ``hqp-cvxpy`` oracle.

For a strategy ``S`` and a step problem, the residual of level ``k`` is

    r_k(S) = ||J_k qdot_S - v_k||_2,

and its *lexicographic gap* to the oracle is ``g_k = r_k(S) - r_k(oracle)``. The exact cascade
(``hqp``) has ``g_k ~ 0`` on every level; a strategy that sacrifices a higher level for a lower one
(``weighted``) has ``g_1 > 0`` somewhere and possibly ``g_k < 0`` below; strategies that ignore
the bounds (``unconstrained``) can have ``g_k < 0`` everywhere. :func:`verify` runs strategies and
the oracle on seeded random problems (:func:`~.problem_generators.random_problems`, degenerate
kinds included) and returns one row per strategy and level with the max and median gap;
:func:`residual_table` returns the per-problem data behind it. The CLI verb ``hqp-compare verify``
prints the summary.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import pandas as pd

from ..problem import StepProblem
from ..strategies.base import Strategy
from ..strategies.hqp_inequalities import level_objectives
from ..strategies.registry import StrategyError, available_strategies, get_strategy
from .problem_generators import ALL_KINDS, KINDS, random_problems

#: Name of the oracle strategy.
ORACLE = "hqp-cvxpy"


def task_residuals(problem: StepProblem, qdot: np.ndarray) -> np.ndarray:
    """``||J_k qdot - v_k||_2`` for every level ``k``, shape ``(p,)``; on a problem with
    inequality rows, ``sqrt(||J_k qdot - v_k||^2 + ||w_k||^2)`` with ``w_k`` the rows'
    violations (:func:`~.strategies.hqp_inequalities.level_objectives`)."""
    if problem.has_inequalities:
        return level_objectives(problem, qdot)
    return np.array(
        [
            np.linalg.norm(J @ qdot - v)
            for J, v in zip(problem.jacobians, problem.velocities, strict=True)
        ]
    )


def _bound_violation(problem: StepProblem, qdot: np.ndarray) -> float:
    return float(max(np.max(problem.lower - qdot), np.max(qdot - problem.upper), 0.0))


def residual_table(
    strategies: dict[str, Strategy],
    problems: Sequence[tuple[str, StepProblem]],
    oracle: Strategy,
    progress: Callable[[str], None] | None = None,
) -> pd.DataFrame:
    """Per-problem, per-level residuals of each strategy and of the oracle.

    Every strategy is ``reset()`` once, then solves the problems in order. A strategy that raises
    on a problem, or returns a command of the wrong shape or with NaN or infinity, gets ``error``
    set (and NaN residuals) for it instead of stopping the run. A level
    is ``comparable`` when the oracle did not fail and every oracle level above it is exact (the
    oracle's ``last_certified``, see :class:`~.strategies.hqp_cvxpy.HQPCvxpy`): below a level the
    oracle solved only to its interior-point tolerance, a tiny slack there can buy a lot lower
    down, so the gaps say nothing.

    Returns
    -------
    pandas.DataFrame
        One row per (strategy, problem, level): ``strategy, problem, kind, level, task,
        residual, oracle_residual, gap, failed, oracle_failed, comparable, error,
        bound_violation, applicable``; ``applicable`` is False (and ``error`` says why, the
        residuals NaN) for a strategy without ``handles_inequalities`` on a problem with
        inequality rows: recorded, not solved.
    """
    oracle.reset()
    reference = []
    for _, problem in problems:
        result = oracle.solve(problem)
        certified = getattr(oracle, "last_certified", None)
        certified = [True] * problem.num_tasks if certified is None else list(certified)
        certified = (certified + [False] * problem.num_tasks)[: problem.num_tasks]
        # level k is comparable when every oracle level above it is exact (certified)
        above = np.concatenate(([True], np.cumprod(certified[: problem.num_tasks - 1]) > 0))
        reference.append((task_residuals(problem, result.qdot), result.failed, above))
    records = []
    for label, strategy in strategies.items():
        if progress is not None:
            progress(label)
        strategy.reset()
        for i, ((kind, problem), (r_oracle, oracle_failed, comparable)) in enumerate(
            zip(problems, reference, strict=True)
        ):
            error = ""
            applicable = strategy.handles_inequalities or not problem.has_inequalities
            if not applicable:  # recorded, not solved: its answer would ignore the rows
                error = "not applicable: the strategy takes no inequality rows"
                r = np.full(problem.num_tasks, np.nan)
                failed, violation = False, np.nan
            else:
                try:
                    result = strategy.solve(problem)
                    qdot = np.asarray(result.qdot, dtype=float)
                    if qdot.shape != (problem.n,) or not np.isfinite(qdot).all():
                        raise ValueError(f"returned qdot={qdot!r}: expected {problem.n} finite "
                                         "values")  # fmt: skip
                    r = task_residuals(problem, qdot)
                    failed = bool(result.failed)
                    violation = _bound_violation(problem, qdot)
                except Exception as exc:  # a broken strategy is reported, not fatal
                    error = f"{type(exc).__name__}: {exc}"
                    r = np.full(problem.num_tasks, np.nan)
                    failed, violation = True, np.nan
            for k in range(problem.num_tasks):
                records.append({
                    "strategy": label, "problem": i, "kind": kind, "level": k + 1,
                    "task": problem.task_name(k), "residual": r[k],
                    "oracle_residual": r_oracle[k], "gap": r[k] - r_oracle[k],
                    "failed": failed, "oracle_failed": oracle_failed,
                    "comparable": bool(comparable[k]) and not oracle_failed, "error": error,
                    "bound_violation": violation, "applicable": applicable,
                })  # fmt: skip
    return pd.DataFrame.from_records(records)


#: Relative size ``|gap| / (1 + r_oracle)`` above which two residuals count as different.
GAP_TOL = 1e-6


def lexicographic_verdicts(table: pd.DataFrame, tolerance: float = GAP_TOL) -> pd.DataFrame:
    """Where each strategy first differs from the oracle on each problem, and in which direction.

    Levels are compared in priority order; the first level with ``|gap| > tolerance (1 + r_k)``
    decides: ``worse`` (the strategy's residual is larger there) or ``better`` (smaller: the
    strategy left the box, or the oracle is inexact there); ``equal`` if no comparable level
    differs. Gaps *below* the first differing level say nothing about priorities (a level that
    gives up some residual frees the levels below) and are not judged.

    Returns
    -------
    pandas.DataFrame
        One row per (strategy, problem): ``strategy, problem, kind, verdict, level`` (the first
        differing level, 0 for ``equal``).
    """
    rows = []
    for (label, problem), group in table.groupby(["strategy", "problem"], sort=False):
        group = group.sort_values("level")
        if group["oracle_failed"].iloc[0] or (group["error"] != "").any():
            continue
        verdict, level = "equal", 0
        for k, gap, r_oracle, comparable in zip(
            group["level"], group["gap"], group["oracle_residual"], group["comparable"], strict=True
        ):
            if not comparable:
                break
            if abs(gap) > tolerance * (1.0 + r_oracle):
                verdict, level = ("worse" if gap > 0 else "better"), int(k)
                break
        rows.append({"strategy": label, "problem": problem, "kind": group["kind"].iloc[0],
                     "verdict": verdict, "level": level})  # fmt: skip
    return pd.DataFrame.from_records(rows, columns=["strategy", "problem", "kind", "verdict",
                                                    "level"])  # fmt: skip


def summarize_gaps(table: pd.DataFrame, tolerance: float = GAP_TOL) -> pd.DataFrame:
    """Per strategy and level: max and median lexicographic gap over the problems.

    Only comparable rows (see :func:`residual_table`) where the strategy did not raise enter the
    gaps; the others are counted in ``not_comparable`` (oracle failed or inexact above) and
    ``errors``.

    Returns
    -------
    pandas.DataFrame
        ``strategy, level, problems, max_gap, median_gap, first_worse, first_better,
        failed_steps, errors, not_applicable, not_comparable, max_bound_violation``
        (``not_applicable``: problems with inequality rows the strategy takes not).
        ``first_worse`` and
        ``first_better`` count the problems whose first level differing from the oracle by more
        than ``tolerance (1 + r_oracle)`` is this level (:func:`lexicographic_verdicts`);
        ``failed_steps`` counts problems with ``failed``.
    """
    verdicts = lexicographic_verdicts(table, tolerance)
    rows = []
    for (label, level), group in table.groupby(["strategy", "level"], sort=False):
        usable = group[group["comparable"] & (group["error"] == "")]
        # tables made before the column existed: every row applicable
        applicable = group.get("applicable", pd.Series(True, index=group.index)).astype(bool)
        mine = verdicts[(verdicts["strategy"] == label) & (verdicts["level"] == level)]
        rows.append({
            "strategy": label,
            "level": int(level),
            "problems": len(usable),
            "max_gap": usable["gap"].max() if len(usable) else np.nan,
            "median_gap": usable["gap"].median() if len(usable) else np.nan,
            "first_worse": int((mine["verdict"] == "worse").sum()),
            "first_better": int((mine["verdict"] == "better").sum()),
            "failed_steps": int(group["failed"].sum()),
            "errors": int(((group["error"] != "") & applicable).sum()),
            "not_applicable": int((~applicable).sum()),
            "not_comparable": int((~group["comparable"]).sum()),
            "max_bound_violation": group["bound_violation"].max(),
        })  # fmt: skip
    return pd.DataFrame.from_records(rows)


def verify(
    strategies: Sequence[str] | None = None,
    problems: int = 100,
    seed: int = 0,
    oracle: str = ORACLE,
    kinds: Sequence[str] = KINDS,
    tolerance: float = GAP_TOL,
    progress: Callable[[str], None] | None = None,
) -> pd.DataFrame:
    """Lexicographic gaps of registered strategies to the oracle on seeded random problems.

    Parameters
    ----------
    strategies
        Registry names (or ``file.py:Class`` specs), each built with default parameters; default
        every registered strategy except the oracle itself.
    problems
        Number of random problems (:func:`~.problem_generators.random_problems`, kinds in
        turn).
    seed
        Seed of the problems.
    oracle
        Name of the reference strategy (default ``"hqp-cvxpy"``).
    kinds
        Problem kinds to use (default all of :data:`~.problem_generators.KINDS`; the kinds with
        inequality rows, :data:`~.problem_generators.INEQUALITY_KINDS`, on request).
    tolerance
        Relative gap above which a level counts as different (``first_worse``/``first_better``).
    progress
        Called with each strategy name before it runs.

    Returns
    -------
    pandas.DataFrame
        :func:`summarize_gaps` of the run: one row per strategy and level.

    Raises
    ------
    StrategyError
        Unknown strategy or oracle name, or bad ``problems``/``kinds``.
    """
    if problems < 1:
        raise StrategyError(f"the number of problems must be >= 1, got {problems}")
    bad = [k for k in kinds if k not in ALL_KINDS]
    if bad or not kinds:
        raise StrategyError(f"unknown problem kinds {bad}; choose from {', '.join(ALL_KINDS)}")
    names = list(strategies) if strategies else [s for s in available_strategies() if s != oracle]
    if not names:
        raise StrategyError("no strategy to verify")
    built = {name: get_strategy(name) for name in names}
    reference = get_strategy(oracle)
    if not (tolerance > 0):
        raise StrategyError(f"the gap tolerance must be > 0, got {tolerance}")
    table = residual_table(built, random_problems(problems, seed, kinds), reference, progress)
    return summarize_gaps(table, tolerance)
