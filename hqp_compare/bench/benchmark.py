"""Step-time benchmark: every strategy on the paper case, larger random arms and URDF robots.

For each (case, strategy) it simulates ``steps`` closed-loop steps, discards the first
``warmup`` (imports, caches, solver set-up), and reports the median, p95 and p99 of

- the strategy's own step (``strategy.solve`` alone),
- the whole simulated step (task evaluation, problem, strategy, bookkeeping, integration), and
- for the QP strategies on daqp, the *floor*: the bare ``daqp.solve`` calls on the QPs of the
  step, summed over its levels (:func:`floor_timer`), and ``vs_floor``, the median strategy
  step over the median floor (the cost of everything around the solver),
- on the URDF robot cases (panda, talos, any model or URDF: :mod:`.robots`), the robot
  side of the step (kinematics, every task's error and Jacobian, the position box), replayed
  on the run's configurations by :func:`~.robots.robot_side_times`; the planar arms'
  robot side is part of one compiled call and is not timed apart (NaN),

all in microseconds, so the cost of a strategy is seen as a 1 kHz loop would see it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Hashable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from ..problem import StepProblem, StepResult
from ..robots import PlanarArm
from ..simulation import Case, simulate
from ..strategies.base import Strategy
from ..strategies.hqp_daqp import HQPDaqp
from ..strategies.qp_strategy import QPStrategy
from ..strategies.registry import get_strategy
from ..tasks import make_task
from .robots import ROBOT_CASES, ROBOT_SIDE_TARGETS, robot_case, robot_side_times

#: Arm sizes of the scaling study.
SIZES = (6, 12, 24, 48)
#: Strategies left out by default: slow oracles that no robot would run.
ORACLES = ("hqp-cvxpy",)


def scaling_case(n: int, seed: int = 0) -> Case:
    """A reachable 4-task case on an ``n``-link arm (total reach 6 m, like the paper's).

    Tasks: end-effector position > end-effector orientation > position of the end of link
    ``n // 3`` > posture; targets from the forward kinematics of a second random configuration
    (so they can all be met), gains 50, 200, 100, 10; ``|qdot| <= 10`` rad/s; T = 1 ms.
    """
    rng = np.random.default_rng([seed, n])
    arm = PlanarArm(np.full(n, 6.0 / n))
    q0, goal = (rng.uniform(-0.6, 0.6, n) for _ in range(2))
    mid = max(1, n // 3)
    tasks = [
        make_task(arm, "position", name="ee", target=arm.point(goal, n), gain=50.0),
        make_task(arm, "orientation", name="phi", target=goal.sum(), gain=200.0),
        make_task(arm, "position", name="mid", link=mid, target=arm.point(goal, mid), gain=100.0),
        make_task(arm, "posture", name="posture", target=goal, gain=10.0),
    ]
    limit = np.full(n, 10.0)
    return Case(id=f"n{n}", robot=arm, q0=q0, tasks=tasks, lower=-limit, upper=limit,
                dt=1e-3, horizon=1.0)  # fmt: skip


#: One bare ``daqp.solve`` call: ``(H, f, A, bupper, blower, sense, keyword settings)``.
DaqpCall = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                 dict[str, Any]]  # fmt: skip


def _recording(name: str, calls: list[DaqpCall]) -> Strategy | None:
    """A new instance of strategy ``name`` that appends the daqp calls of its solver path to
    ``calls`` (see :func:`floor_timer`), or None if it does not solve QPs with daqp."""
    strategy = get_strategy(name)
    if isinstance(strategy, HQPDaqp):
        if strategy.warm_start:
            return None
        hier: HQPDaqp = strategy
        run_hier = hier._run

        def record_hier(key: tuple, A: np.ndarray, bupper: np.ndarray, blower: np.ndarray,
                        warm: bool) -> tuple[np.ndarray | None, int]:  # fmt: skip
            H, f, sense, breaks = hier._constants(key)
            calls.append((H, f, A.copy(), bupper.copy(), blower.copy(), sense,
                          {"break_points": breaks}))  # fmt: skip
            return run_hier(key, A, bupper, blower, warm)

        hier._run = record_hier  # type: ignore[method-assign]
        return hier
    if not (isinstance(strategy, QPStrategy) and strategy.solver == "daqp"):
        return None
    params: dict[str, Any] = {**strategy.params(), "warm_start": False}
    cold: QPStrategy = type(strategy)(**params)
    qp = cold.qp
    run_qp = qp._run

    def record_qp(slot: Hashable, P: np.ndarray, q: np.ndarray, C: np.ndarray | None,
                  lb: np.ndarray, ub: np.ndarray, warm: bool) -> tuple:  # fmt: skip
        A = np.zeros((0, q.shape[0])) if C is None else np.ascontiguousarray(C)
        calls.append((P.copy(), q.copy(), A.copy(), ub.copy(), lb.copy(),
                      np.zeros(lb.shape[0], dtype=np.intc), qp.options))  # fmt: skip
        return run_qp(slot, P, q, C, lb, ub, warm)

    qp._run = record_qp  # type: ignore[method-assign]
    return cold


def floor_timer(name: str) -> Callable[[StepProblem], float] | None:
    """For a QP strategy on daqp (``hqp``, ``weighted``, ``hqp-daqp``): a function giving, for
    a step problem, the summed wall time [s] of *bare* ``daqp.solve`` calls on the QPs that
    the step solves (every level of the cascade; the one weighted QP; the one hierarchical
    call), i.e. what the step would cost with nothing around the solver. None for the others.

    The QPs are those of the strategy's solver path (``warm_start=False``: every QP goes to the
    solver, none is answered from the previous step's active set), recorded at the solver call
    and solved again, bare, with the same arrays.
    """
    calls: list[DaqpCall] = []
    strategy = _recording(name, calls)
    if strategy is None:
        return None
    import daqp

    clock = time.perf_counter

    def floor(problem: StepProblem) -> float:
        calls.clear()
        strategy.solve(problem)
        total = 0.0
        for H, f, A, bupper, blower, sense, options in calls:
            start = clock()
            daqp.solve(H, f, A, bupper, blower, sense.copy(), **options)
            total += clock() - start
        return total

    return floor


def bench_strategy(case: Case, name: str, steps: int, warmup: int) -> dict[str, object]:
    """Time one strategy on one case; returns one row of the benchmark table (``robot``: the
    robot's name, ``planar`` for a planar arm). For the QP strategies on daqp, the same run is
    replayed untimed to time the bare solver calls of each step (:func:`floor_timer`):
    ``floor_median_us`` and ``vs_floor``, the strategy's median step over it."""
    horizon_case = Case(**{**vars(case), "horizon": (steps + warmup) * case.dt})
    trace = simulate(horizon_case, get_strategy(name), name, check_priority=False)
    planar = isinstance(case.robot, PlanarArm)
    times = {"strategy": trace.step_time, "step": trace.total_time,
             "robot": None if planar else robot_side_times(horizon_case, trace)}  # fmt: skip
    row: dict[str, object] = {
        "case": case.id,
        "robot": "planar" if planar else getattr(case.robot, "name", type(case.robot).__name__),
        "n": case.robot.nv,
        "tasks": len(case.tasks),
        "strategy": name,
    }
    for label, values in times.items():
        for q, tag in ((50, "median"), (95, "p95"), (99, "p99")):
            row[f"{label}_{tag}_us"] = (
                np.nan if values is None else float(np.percentile(values[warmup:] * 1e6, q))
            )
    row["failed_steps"] = int(trace.failed[warmup:].sum())
    row["floor_median_us"] = row["vs_floor"] = np.nan
    median_step = float(np.percentile(trace.step_time[warmup:] * 1e6, 50))
    timer = floor_timer(name)
    if timer is not None:
        strategy = get_strategy(name)
        solve = strategy.solve
        floors: list[float] = []

        def timed_floor(problem: StepProblem) -> StepResult:
            floors.append(timer(problem))
            return solve(problem)

        strategy.solve = timed_floor  # type: ignore[method-assign]
        simulate(horizon_case, strategy, name, check_priority=False)
        floor = float(np.median(np.array(floors[warmup:]) * 1e6))
        row["floor_median_us"] = floor
        row["vs_floor"] = median_step / floor if floor > 0 else np.nan
    return row


def run_benchmark(
    strategies: list[str],
    paper: Case | None,
    sizes: tuple[int, ...] = SIZES,
    steps: int = 500,
    warmup: int = 50,
    progress=None,
    robots: Sequence[str | Case] = tuple(ROBOT_CASES),
) -> pd.DataFrame:
    """The benchmark table, in case order (paper, arms by size, robots), then strategy.

    Parameters
    ----------
    strategies
        Registered names (or specs) to time.
    paper
        The paper case (from ``scenarios/paper.toml``), or None to skip it.
    sizes
        Arm sizes of :func:`scaling_case`.
    robots
        Robot cases to time, or their names for :func:`~.robots.robot_case` (a named
        case, an example-robot-data robot or a URDF path).
    progress
        Optional callable ``progress(case_id, strategy)`` called before each measurement.
    """
    cases = ([paper] if paper is not None else []) + [scaling_case(n) for n in sizes]
    cases += [r if isinstance(r, Case) else robot_case(r) for r in robots]
    rows = []
    for case in cases:
        for name in strategies:
            if progress is not None:
                progress(case.id, name)
            rows.append(bench_strategy(case, name, steps, warmup))
    return pd.DataFrame(rows)


def robot_side_table(table: pd.DataFrame) -> pd.DataFrame:
    """The rows of the URDF robot cases: robot side, strategy and whole step [us]."""
    columns = ["case", "n", "tasks", "strategy", "robot_median_us", "robot_p95_us",
               "robot_p99_us", "strategy_median_us", "step_median_us"]  # fmt: skip
    return table.loc[table["robot"] != "planar", columns].reset_index(drop=True)


def growth_table(table: pd.DataFrame) -> pd.DataFrame:
    """Per strategy: median strategy step at the smallest and largest random arm, and the
    fitted exponent ``b`` of ``t ~ n^b`` over the random arms (least squares in log-log)."""
    scaled = table[(table["robot"] == "planar") & (table["case"] != "paper")]
    rows = []
    for name, group in scaled.groupby("strategy", sort=True):
        group = group.sort_values("n")
        n, t = group["n"].to_numpy(float), group["strategy_median_us"].to_numpy(float)
        slope = float(np.polyfit(np.log(n), np.log(t), 1)[0]) if len(n) > 1 else np.nan
        rows.append({
            "strategy": name,
            f"median_us_n{int(n[0])}": t[0],
            f"median_us_n{int(n[-1])}": t[-1],
            "ratio": t[-1] / t[0],
            "exponent": slope,
        })  # fmt: skip
    return pd.DataFrame(rows)


#: Median step-time targets [us] on a 2-core machine: strategy -> {n: target}.
TARGETS: dict[str, dict[int, float]] = {
    **{name: {6: 30.0, 48: 200.0} for name in ("unconstrained", "clip", "uniform", "alpha")},
    "sns": {6: 8.0, 48: 200.0},
    "sns-optimal": {6: 8.0},
    "hqp": {6: 25.0, 48: 200.0},
    "weighted": {6: 10.0},
    "hqp-daqp": {6: 20.0},
}


def targets_table(table: pd.DataFrame) -> pd.DataFrame:
    """Each target that the table can check, with the measured value and whether it is met.

    Checked: median strategy step per :data:`TARGETS` (``n = 6``: the paper case and the
    random 6-joint arm); the whole
    simulated step of the paper case at most twice the strategy's own step; and, per robot case,
    the median robot side per :data:`~.robots.ROBOT_SIDE_TARGETS`: the median over the
    strategies of each run's median (the same calls on each run's own configurations, so the
    spread between strategies, given in brackets, is the machine's noise).
    """
    rows = []
    for name, by_n in TARGETS.items():
        for n, target in by_n.items():
            for case in ("paper", "n6") if n == 6 else (f"n{n}",):
                hit = table[(table["strategy"] == name) & (table["case"] == case)]
                if hit.empty:
                    continue
                value = float(hit["strategy_median_us"].iloc[0])
                rows.append({"target": f"{name} median step, {case}",
                             "limit": f"<= {target:g} us", "measured": f"{value:.1f} us",
                             "met": value <= target})  # fmt: skip
    for _, row in table[table["case"] == "paper"].iterrows():
        ratio = row["step_median_us"] / row["strategy_median_us"]
        rows.append({"target": f"{row['strategy']} whole step / strategy step, paper",
                     "limit": "<= 2", "measured": f"{ratio:.2f}", "met": ratio <= 2.0})  # fmt: skip
    for robot, target in ROBOT_SIDE_TARGETS.items():
        medians = table.loc[table["robot"] == robot, "robot_median_us"]
        if medians.empty:
            continue
        value = float(medians.median())
        rows.append({"target": f"robot side median step, {robot} (median over strategies)",
                     "limit": f"<= {target:g} us",
                     "measured": f"{value:.1f} us ({medians.min():.1f}-{medians.max():.1f})",
                     "met": value <= target})  # fmt: skip
    return pd.DataFrame(rows, columns=["target", "limit", "measured", "met"])
