"""Step-time benchmark: every strategy on the paper case, larger random arms and URDF robots.

For each (case, strategy) it simulates ``steps`` closed-loop steps, discards the first
``warmup`` (imports, caches, solver set-up), and reports the median, p95 and p99 of

- the strategy's own step (``strategy.solve`` alone),
- the whole simulated step (task evaluation, problem, strategy, bookkeeping, integration),
- the strategy's step *cold*: the same problems solved one by one from a fresh state
  (:func:`cold_times`; no previous step to warm-start from, as on independent problems),
- for the QP strategies on daqp, the *floor*: the bare ``daqp.solve`` calls on the QPs of the
  step, summed over its levels (:func:`floor_timer`), and ``vs_floor``, the median strategy
  step over the median floor (the cost of everything around the solver),
- on the URDF robot cases (panda, talos, any model or URDF: :mod:`.robots`), the robot
  side of the step (kinematics, every task's error and Jacobian, the position box), replayed
  on the run's configurations by :func:`~.robots.robot_side_times`; the planar arms'
  robot side is part of one compiled call and is not timed apart (NaN),

all in microseconds, so the cost of a strategy is seen as a 1 kHz loop would see it. On the
robot cases, the installed *peers* (other libraries, :mod:`.peers`) are timed beside them on
the configurations of a run of the strategy they are aligned with (:func:`bench_peer`), in rows
marked ``peer``. The columns of the table are :data:`BENCH_COLUMNS`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Hashable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from ..problem import StepProblem, StepResult
from ..robots import PlanarArm
from ..schema import Column
from ..simulation import Case, simulate
from ..strategies.base import Strategy
from ..strategies.hqp_daqp import HQPDaqp
from ..strategies.qp_strategy import QPStrategy
from ..strategies.registry import get_strategy
from ..strategies.weighted import Weighted
from ..tasks import make_task
from .peers import PEERS, PeerError, peer_module, step_problem
from .robots import ROBOT_CASES, ROBOT_SIDE_TARGETS, robot_case, robot_side_times

#: Arm sizes of the scaling study.
SIZES = (6, 12, 24, 48)
#: Strategies left out by default: slow oracles that no robot would run.
ORACLES = ("hqp-cvxpy",)


def _times(label: str, what: str) -> tuple[Column, ...]:
    return tuple(Column(f"{label}_{tag}_us", "float64", f"{name} of {what} [us]")
                 for tag, name in (("median", "median"), ("p95", "95th percentile"),
                                   ("p99", "99th percentile")))  # fmt: skip


#: The columns of the benchmark table (``bench.csv``), in order. A peer's row
#: (:func:`bench_peer`): ``strategy`` its name, ``strategy_*`` its solve (pink: its task
#: errors and Jacobians, its QP, its solver; placo: ``KinematicsSolver.solve``), ``robot_*``
#: its kinematics update, ``step_*`` its whole step (placo: with the targets moved in Python).
BENCH_COLUMNS: tuple[Column, ...] = (
    Column("case", "string", "case id: paper, n<joints> (random arm), a robot case"),
    Column("robot", "string", "the robot's name, planar for a planar arm"),
    Column("n", "int64", "velocity coordinates"),
    Column("tasks", "int64", "tasks of the case"),
    Column("strategy", "string", "strategy name, or a peer's name"),
    Column("peer", "bool", "the row times a peer (another library), not one of ours"),
    *_times("strategy", "the strategy's own step (a peer's solve)"),
    *_times("step", "the whole simulated step (a peer's whole step)"),
    *_times("robot", "the robot side of the step (a peer's kinematics; NaN on planar arms)"),
    *_times("cold", "the strategy's step on the same problems, each solved from a fresh state "
            "(no previous step to warm-start from; NaN for a peer)"),
    Column("failed_steps", "int64", "timed steps whose solve failed"),
    Column("floor_median_us", "float64", "median of the bare daqp calls of a step [us]"),
    Column("vs_floor", "float64", "median strategy step over floor_median_us"),
    Column("peer_max_diff", "float64",
           "a peer: max |qdot_peer - qdot_twin| [rad/s] over the timed steps, twin the strategy "
           "it is aligned with (NaN for ours)"),
)  # fmt: skip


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
    times["cold"] = cold_times(horizon_case, name)
    row = _row(case, name, False, times, warmup)
    row["failed_steps"] = int(trace.failed[warmup:].sum())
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


def cold_times(case: Case, name: str) -> np.ndarray:
    """Wall time [s] of ``strategy.solve`` on each step problem of a run of ``name`` on
    ``case``, each solved after ``strategy.reset()``: what a step costs with no previous step
    (no warm start, no cached factor), as on independent problems. Shape ``(N,)``."""
    problems: list[StepProblem] = []
    recorder = get_strategy(name)
    solve = recorder.solve

    def recorded(problem: StepProblem) -> StepResult:
        problems.append(problem)
        return solve(problem)

    recorder.solve = recorded  # type: ignore[method-assign]
    simulate(case, recorder, name, check_priority=False)
    strategy = get_strategy(name)
    clock = time.perf_counter
    times = np.empty(len(problems))
    for i, problem in enumerate(problems):
        strategy.reset()
        start = clock()
        strategy.solve(problem)
        times[i] = clock() - start
    return times


def _row(case: Case, name: str, peer: bool, times: dict[str, np.ndarray | None],
         warmup: int) -> dict[str, object]:  # fmt: skip
    """A table row of ``name`` on ``case``: its identity and the percentiles of ``times``
    (label -> seconds per step, None: NaN), the other columns NaN."""
    planar = isinstance(case.robot, PlanarArm)
    row: dict[str, object] = {c.name: np.nan for c in BENCH_COLUMNS}
    row.update({
        "case": case.id,
        "robot": "planar" if planar else getattr(case.robot, "name", type(case.robot).__name__),
        "n": case.robot.nv,
        "tasks": len(case.tasks),
        "strategy": name,
        "peer": peer,
    })  # fmt: skip
    for label, values in times.items():
        for q, tag in ((50, "median"), (95, "p95"), (99, "p99")):
            row[f"{label}_{tag}_us"] = (
                np.nan if values is None else float(np.percentile(values[warmup:] * 1e6, q))
            )
    return row


def peer_skip(name: str, case: Case) -> str | None:
    """Why peer ``name`` is not timed on ``case`` (one line), or None when it is: the peer is
    not installed, or the case is a planar arm or has no aligned formulation in it."""
    if name not in PEERS:
        return f"unknown peer (known: {', '.join(PEERS)})"
    module = peer_module(name)
    reason: str | None = module.unavailable()
    if reason is None:
        reason = module.unsupported(case)
    return reason


def bench_peer(case: Case, name: str, steps: int, warmup: int) -> dict[str, object]:
    """Time peer ``name`` (:data:`~.peers.PEERS`) on ``case``: one row of the table.

    The peer's twin (the strategy of ours whose formulation it is aligned with, ``weighted``
    for pink) is run on ``case``; at each configuration ``q_i`` of that run, the twin's step
    problem is rebuilt untimed (for the damping the peer is given, ``Weighted.damping``), then
    the peer times its kinematics update at each ``q_i`` and its solve (its ``time_steps``,
    ``time.perf_counter``; in its own process for a peer in an environment of its own).
    ``peer_max_diff``: the largest ``|qdot_peer - qdot_i|`` [rad/s] over the timed steps (the
    same problems: solver tolerance); a step the peer raises on is failed (NaN command, not in
    ``peer_max_diff``). The peer must be available and the case supported (:func:`peer_skip`
    is None); a PeerError when the peer's process fails.
    """
    spec, module = PEERS[name], peer_module(name)
    twin = get_strategy(spec.twin)
    if not isinstance(twin, Weighted):  # the one formulation a peer is aligned with yet
        raise TypeError(f"peer {name!r}: twin {spec.twin!r} is no weighted QP")
    horizon_case = Case(**{**vars(case), "horizon": (steps + warmup) * case.dt})
    trace = simulate(horizon_case, twin, spec.twin, check_priority=False)
    N = trace.qdot.shape[0]
    Q = trace.q[:N]
    dampings = np.array([twin.damping(step_problem(case, Q[i], i * case.dt,
                                                   trace.qdot[i - 1] if i else None))
                         for i in range(N)])  # fmt: skip
    qdot, kinematics, solve, whole = module.time_steps(case, Q, dampings, twin.weights)
    row = _row(case, name, True, {"strategy": solve, "step": whole, "robot": kinematics},
               warmup)  # fmt: skip
    failed = ~np.isfinite(qdot[warmup:]).all(axis=1)
    row["failed_steps"] = int(failed.sum())
    diff = np.abs(qdot[warmup:] - trace.qdot[warmup:N])[~failed]
    row["peer_max_diff"] = float(diff.max()) if diff.size else np.nan
    return row


def median_of_rounds(rows: Sequence[dict[str, object]]) -> dict[str, object]:
    """One row from the rows of the same measurement in several rounds: each time column's
    (``*_us``) and ``vs_floor``'s median over the rounds, the most failed steps and the largest
    ``peer_max_diff`` of any round, the identity columns of the first."""
    out = dict(rows[0])
    for name in out:
        values = [row[name] for row in rows]
        if name.endswith("_us") or name == "vs_floor":
            out[name] = float(np.median(np.asarray(values, dtype=float)))
        elif name == "failed_steps":
            out[name] = max(int(v) for v in values)  # type: ignore[call-overload]
        elif name == "peer_max_diff":
            out[name] = float(np.max(np.asarray(values, dtype=float)))
    return out


def run_benchmark(
    strategies: list[str],
    paper: Case | None,
    sizes: tuple[int, ...] = SIZES,
    steps: int = 500,
    warmup: int = 50,
    progress=None,
    robots: Sequence[str | Case] = tuple(ROBOT_CASES),
    peers: Sequence[str] = (),
    skipped=None,
    rounds: int = 1,
) -> pd.DataFrame:
    """The benchmark table (:data:`BENCH_COLUMNS`), in case order (paper, arms by size,
    robots), then strategy, then peer. With ``rounds`` > 1 every measurement of a case is
    made that many times, the strategies and peers taken in turn in each round (a burst of
    load on the machine then moves one round of a measurement, not all of it), and each cell
    is the median over the rounds (:func:`median_of_rounds`).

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
    peers
        Peers (:data:`~.peers.PEERS`) to time on the robot cases (:func:`bench_peer`).
    skipped
        Optional callable ``skipped(peer, case_id, reason)`` called for each robot case a
        peer is not timed on (:func:`peer_skip`).
    """
    cases = ([paper] if paper is not None else []) + [scaling_case(n) for n in sizes]
    cases += [r if isinstance(r, Case) else robot_case(r) for r in robots]
    rows = []
    for case in cases:
        timed: list[str] = []  # the peers timed on this case
        candidates = () if isinstance(case.robot, PlanarArm) else peers  # pinocchio libraries
        for name in candidates:
            reason = peer_skip(name, case)
            if reason is None:
                timed.append(name)
            elif skipped is not None:
                skipped(name, case.id, reason)
        measured: dict[tuple[str, bool], list[dict[str, object]]] = {}
        for _ in range(rounds):
            for name in strategies:
                if progress is not None:
                    progress(case.id, name)
                measured.setdefault((name, False), []).append(
                    bench_strategy(case, name, steps, warmup))  # fmt: skip
            for name in list(timed):
                if progress is not None:
                    progress(case.id, f"peer {name}")
                try:
                    measured.setdefault((name, True), []).append(
                        bench_peer(case, name, steps, warmup))  # fmt: skip
                except PeerError as exc:  # its process failed: said, not fatal to the others
                    timed.remove(name)
                    measured.pop((name, True), None)
                    if skipped is not None:
                        skipped(name, case.id, str(exc))
        rows += [median_of_rounds(found) for found in measured.values()]
    columns = [c.name for c in BENCH_COLUMNS]
    return pd.DataFrame(rows, columns=columns).astype({c.name: c.dtype for c in BENCH_COLUMNS})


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


#: Targets on the paper case: (what, strategy, column, limit [us]).
PAPER_TARGETS: tuple[tuple[str, str, str, float], ...] = (
    ("cold median step (independent problems)", "hqp", "cold_median_us", 30.0),
    ("p99 step", "hqp", "strategy_p99_us", 50.0),
)
#: Median whole simulated step [us] per robot case, for every bounded strategy.
WHOLE_STEP_TARGETS: dict[str, float] = {"panda": 20.0, "talos": 80.0}
#: Median strategy step [us] per robot case for a group of strategies.
ROBOT_STRATEGY_TARGETS: dict[str, tuple[tuple[str, ...], float]] = {
    "talos": (("unconstrained", "clip", "uniform", "alpha"), 30.0),
}
#: Our whole step over a peer's, on the problems the peer solves too.
PEER_RATIO_TARGETS: dict[str, tuple[tuple[str, ...], float]] = {
    "placo": (("weighted", "hqp"), 0.5),
}


def targets_table(table: pd.DataFrame) -> pd.DataFrame:
    """Each target that the table can check, with the measured value and whether it is met.

    Checked: median strategy step per :data:`TARGETS` (``n = 6``: the paper case and the
    random 6-joint arm); the whole simulated step of the paper case at most twice the
    strategy's own step; :data:`PAPER_TARGETS`; per robot case, the whole step of every bounded
    strategy (:data:`WHOLE_STEP_TARGETS`), the strategy step of
    :data:`ROBOT_STRATEGY_TARGETS`, our whole step against a peer's
    (:data:`PEER_RATIO_TARGETS`, when the peer was timed), and the median robot side per
    :data:`~.robots.ROBOT_SIDE_TARGETS`: the median over the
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
    ours = table[~table["peer"].astype(bool)] if "peer" in table else table  # not the peers'
    for label, name, column, limit in PAPER_TARGETS:
        hit = ours[(ours["strategy"] == name) & (ours["case"] == "paper")]
        if not hit.empty:
            value = float(hit[column].iloc[0])
            rows.append({"target": f"{name} {label}, paper", "limit": f"<= {limit:g} us",
                         "measured": f"{value:.1f} us", "met": value <= limit})  # fmt: skip
    for robot, limit in WHOLE_STEP_TARGETS.items():
        hit = ours[(ours["robot"] == robot) & ~ours["strategy"].isin(("unconstrained",
                                                                      *ORACLES))]  # fmt: skip
        if hit.empty:
            continue
        worst = hit.loc[hit["step_median_us"].idxmax()]
        rows.append({"target": f"whole step median, {robot}, every bounded strategy",
                     "limit": f"<= {limit:g} us",
                     "measured": f"{worst['step_median_us']:.1f} us ({worst['strategy']}; "
                                 f"{int((hit['step_median_us'] <= limit).sum())} of "
                                 f"{len(hit)} met)",
                     "met": bool((hit["step_median_us"] <= limit).all())})  # fmt: skip
    for robot, (names, limit) in ROBOT_STRATEGY_TARGETS.items():
        hit = ours[(ours["robot"] == robot) & ours["strategy"].isin(names)]
        if hit.empty:
            continue
        worst = float(hit["strategy_median_us"].max())
        rows.append({"target": f"strategy median step, {robot}: {', '.join(names)}",
                     "limit": f"<= {limit:g} us", "measured": f"{worst:.1f} us (slowest)",
                     "met": worst <= limit})  # fmt: skip
    peers = table[table["peer"].astype(bool)] if "peer" in table else table.iloc[:0]
    for peer, (names, ratio) in PEER_RATIO_TARGETS.items():
        for _, theirs in peers[peers["strategy"] == peer].iterrows():
            mine = ours[(ours["case"] == theirs["case"]) & ours["strategy"].isin(names)]
            for _, row in mine.iterrows():
                value = row["step_median_us"] / theirs["step_median_us"]
                rows.append({"target": f"{row['strategy']} whole step / {peer}'s, "
                                       f"{theirs['case']}",
                             "limit": f"<= {ratio:g}", "measured": f"{value:.2f}",
                             "met": value <= ratio})  # fmt: skip
    for robot, target in ROBOT_SIDE_TARGETS.items():
        medians = ours.loc[ours["robot"] == robot, "robot_median_us"]
        if medians.empty:
            continue
        value = float(medians.median())
        rows.append({"target": f"robot side median step, {robot} (median over strategies)",
                     "limit": f"<= {target:g} us",
                     "measured": f"{value:.1f} us ({medians.min():.1f}-{medians.max():.1f})",
                     "met": value <= target})  # fmt: skip
    return pd.DataFrame(rows, columns=["target", "limit", "measured", "met"])
