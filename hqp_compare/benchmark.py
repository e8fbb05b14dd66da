"""Step-time benchmark: every strategy on the paper case, larger random arms and URDF robots.

For each (case, strategy) it simulates ``steps`` closed-loop steps, discards the first
``warmup`` (imports, caches, solver set-up), and reports the median, p95 and p99 of

- the strategy's own step (``strategy.solve`` alone),
- the whole simulated step (task evaluation, problem, strategy, bookkeeping, integration), and
- on the URDF robot cases (panda, talos: :mod:`.bench_robots`), the robot side of the step
  (kinematics, every task's error and Jacobian, the position box), replayed on the run's
  configurations by :func:`~.bench_robots.robot_side_times`; the planar arms' robot side is
  part of one compiled call and is not timed apart (NaN),

all in microseconds, so the cost of a strategy is seen as a 1 kHz loop would see it.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from .bench_robots import ROBOT_CASES, ROBOT_SIDE_TARGETS, robot_side_times
from .robots import PlanarArm
from .simulation import Case, simulate
from .strategies.registry import get_strategy
from .tasks import make_task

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


def bench_strategy(case: Case, name: str, steps: int, warmup: int) -> dict[str, object]:
    """Time one strategy on one case; returns one row of the benchmark table (``robot``: the
    robot's name, ``planar`` for a planar arm)."""
    horizon_case = Case(**{**vars(case), "horizon": (steps + warmup) * case.dt})
    trace = simulate(horizon_case, get_strategy(name), name)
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
    return row


def run_benchmark(
    strategies: list[str],
    paper: Case | None,
    sizes: tuple[int, ...] = SIZES,
    steps: int = 500,
    warmup: int = 50,
    progress=None,
    robots: tuple[str, ...] = tuple(ROBOT_CASES),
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
        Names of :data:`~.bench_robots.ROBOT_CASES` to time.
    progress
        Optional callable ``progress(case_id, strategy)`` called before each measurement.
    """
    cases = ([paper] if paper is not None else []) + [scaling_case(n) for n in sizes]
    cases += [ROBOT_CASES[name]() for name in robots]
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
    **{name: {6: 30.0, 48: 200.0} for name in ("unconstrained", "clip", "uniform", "alpha", "sns")},
    "hqp": {6: 150.0, 48: 1000.0},
}


def targets_table(table: pd.DataFrame) -> pd.DataFrame:
    """Each target that the table can check, with the measured value and whether it is met.

    Checked: median strategy step per :data:`TARGETS` (``n = 6`` on the paper case); the whole
    simulated step of the paper case at most twice the strategy's own step; and, per robot case,
    the median robot side per :data:`~.bench_robots.ROBOT_SIDE_TARGETS`: the median over the
    strategies of each run's median (the same calls on each run's own configurations, so the
    spread between strategies, given in brackets, is the machine's noise).
    """
    rows = []
    for name, by_n in TARGETS.items():
        for n, target in by_n.items():
            case = "paper" if n == 6 else f"n{n}"
            hit = table[(table["strategy"] == name) & (table["case"] == case)]
            if hit.empty:
                continue
            value = float(hit["strategy_median_us"].iloc[0])
            rows.append({"target": f"{name} median step, {case}", "limit": f"<= {target:g} us",
                         "measured": f"{value:.1f} us", "met": value <= target})  # fmt: skip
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
