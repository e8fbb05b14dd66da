"""Step-time benchmark: every strategy on the paper case and on larger random arms.

For each (arm, strategy) it simulates ``steps`` closed-loop steps, discards the first ``warmup``
(imports, caches, solver set-up), and reports the median, p95 and p99 of

- the strategy's own step (``strategy.solve`` alone), and
- the whole simulated step (task evaluation, problem, strategy, bookkeeping, integration),

both in microseconds, so the cost of a strategy is seen as a 1 kHz loop would see it.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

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
    """Time one strategy on one case; returns one row of the benchmark table."""
    horizon_case = Case(**{**vars(case), "horizon": (steps + warmup) * case.dt})
    trace = simulate(horizon_case, get_strategy(name), name)
    own = trace.step_time[warmup:] * 1e6
    whole = trace.total_time[warmup:] * 1e6
    row: dict[str, object] = {
        "case": case.id,
        "n": case.robot.nv,
        "tasks": len(case.tasks),
        "strategy": name,
    }
    for label, values in (("strategy", own), ("step", whole)):
        for q, tag in ((50, "median"), (95, "p95"), (99, "p99")):
            row[f"{label}_{tag}_us"] = float(np.percentile(values, q))
    row["failed_steps"] = int(trace.failed[warmup:].sum())
    return row


def run_benchmark(
    strategies: list[str],
    paper: Case | None,
    sizes: tuple[int, ...] = SIZES,
    steps: int = 500,
    warmup: int = 50,
    progress=None,
) -> pd.DataFrame:
    """The benchmark table, sorted by case then strategy.

    Parameters
    ----------
    strategies
        Registered names (or specs) to time.
    paper
        The paper case (from ``scenarios/paper.toml``), or None to skip it.
    sizes
        Arm sizes of :func:`scaling_case`.
    progress
        Optional callable ``progress(case_id, strategy)`` called before each measurement.
    """
    cases = ([paper] if paper is not None else []) + [scaling_case(n) for n in sizes]
    rows = []
    for case in cases:
        for name in strategies:
            if progress is not None:
                progress(case.id, name)
            rows.append(bench_strategy(case, name, steps, warmup))
    return pd.DataFrame(rows)


def growth_table(table: pd.DataFrame) -> pd.DataFrame:
    """Per strategy: median strategy step at the smallest and largest random arm, and the
    fitted exponent ``b`` of ``t ~ n^b`` over the random arms (least squares in log-log)."""
    scaled = table[table["case"] != "paper"]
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

    Checked: median strategy step per :data:`TARGETS` (``n = 6`` on the paper case), and the
    whole simulated step of the paper case at most twice the strategy's own step.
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
    return pd.DataFrame(rows, columns=["target", "limit", "measured", "met"])
