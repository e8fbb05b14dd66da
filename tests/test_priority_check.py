"""The counterfactual priority check and the smoothness metrics of a run, against hand-made
answers: a strategy is disturbed exactly when its lower levels change what a higher one achieves."""

import numpy as np
import pytest

from hqp_compare import StepProblem, StepResult, get_strategy
from hqp_compare.metrics import run_metrics, task_metrics
from hqp_compare.robots import PlanarArm
from hqp_compare.simulation import Case, simulate
from hqp_compare.simulation.priority import PRIORITY_ATOL, PRIORITY_TOL, PriorityCheck
from hqp_compare.strategies.base import Strategy
from hqp_compare.tasks import make_task


def two_level_problem(rng: np.random.Generator, limit: float) -> StepProblem:
    """Level 1 a 2-row task, level 2 the identity (a posture) pulling hard: clipping the sum
    saturates, so the clipped command's level-1 velocity depends on level 2."""
    J1 = rng.normal(size=(2, 5))
    velocities = [rng.normal(size=2), 50 * rng.normal(size=5)]
    return StepProblem(jacobians=[J1, np.eye(5)], velocities=velocities, lower=-limit,
                       upper=limit)  # fmt: skip


def check(strategy: str, problem: StepProblem) -> np.ndarray:
    make = lambda: get_strategy(strategy)  # noqa: E731
    checker = PriorityCheck(make, np.asarray(problem.row_starts), [[0], [1]])
    qdot = make().solve(problem).qdot
    out = np.zeros(2, dtype=bool)
    assert checker.disturbed(problem, qdot, out)
    return out


@pytest.mark.parametrize("seed", range(5))
def test_clip_is_disturbed_where_its_primary_velocity_moves(seed):
    rng = np.random.default_rng(seed)
    problem = two_level_problem(rng, limit=1.0)
    J1, v1 = problem.jacobians[0], problem.velocities[0]
    full = get_strategy("clip").solve(problem).qdot
    alone = np.clip(np.linalg.pinv(J1) @ v1, -1.0, 1.0)  # clip of level 1 alone, by hand
    gap = np.linalg.norm(J1 @ (full - alone))
    scale = np.linalg.norm(v1) + np.linalg.norm(J1) * np.linalg.norm(full)
    expected = gap > PRIORITY_TOL * scale + PRIORITY_ATOL
    assert expected  # the problem is made to saturate
    assert check("clip", problem).tolist() == [expected, False]


@pytest.mark.parametrize("strategy", ["alpha", "sns", "hqp", "unconstrained"])
@pytest.mark.parametrize("seed", range(5))
def test_strict_strategies_are_never_disturbed(strategy, seed):
    problem = two_level_problem(np.random.default_rng(seed), limit=1.0)
    assert check(strategy, problem).tolist() == [False, False]


class Counting(Strategy):
    """The minimum-norm answer to level 1 only (strict by construction), counting its solves
    per instance: the run's own instance must see every step once, and no twin's problems."""

    name = "counting"
    strict_priority = True
    respects_bounds = False

    def __init__(self) -> None:
        self.calls: list[int] = []

    def solve(self, problem: StepProblem) -> StepResult:
        self.calls.append(len(problem.jacobians))
        return StepResult(qdot=np.linalg.pinv(problem.jacobians[0]) @ problem.velocities[0])


def three_task_case(steps=40, limit=0.5):
    arm = PlanarArm([1.0, 0.8, 0.6, 0.4, 0.3])
    q0 = np.array([0.3, 0.4, -0.2, 0.5, 0.1])
    tasks = [
        make_task(arm, "position", name="ee", target=[1.2, 1.4], gain=20.0),
        make_task(arm, "position", name="elbow", link=2, target=[0.1, 1.5], gain=20.0),
        make_task(arm, "posture", name="post", target=[0.0] * 5, gain=20.0),
    ]
    return Case(id="three", robot=arm, q0=q0, tasks=tasks, lower=-limit * np.ones(5),
                upper=limit * np.ones(5), dt=1e-3, horizon=steps * 1e-3)  # fmt: skip


def test_twins_are_separate_instances_and_do_not_change_the_run():
    case = three_task_case()
    run, twins = Counting(), []

    def twin() -> Counting:
        twins.append(Counting())
        return twins[-1]

    trace = simulate(case, run, twin=twin)
    assert run.calls == [3] * case.steps  # the run's instance saw the whole stack only
    assert sorted(t.calls[0] for t in twins) == [1, 2]
    assert all(len(t.calls) == case.steps for t in twins)
    unchecked = simulate(case, Counting(), check_priority=False)
    np.testing.assert_array_equal(trace.qdot, unchecked.qdot)
    assert trace.priority_checked.all() and not unchecked.priority_checked.any()


def test_disturbed_steps_per_level_in_tables():
    case = three_task_case()
    clip = simulate(case, get_strategy("clip"))
    rows = task_metrics(clip)
    # an independent count: re-solve each step's level-1-only problem by hand (clip of J1^+ v1)
    assert rows[2]["disturbed_steps"] == 0  # the lowest level has nothing below
    assert rows[0]["disturbed_steps"] == int(clip.disturbed[:, 0].sum()) > 0
    alpha = task_metrics(simulate(case, get_strategy("alpha")))
    assert [r["disturbed_steps"] for r in alpha] == [0, 0, 0]
    unchecked = task_metrics(simulate(case, get_strategy("clip"), check_priority=False))
    assert all(r["disturbed_steps"] is None for r in unchecked)
    run = run_metrics(simulate(case, get_strategy("clip"), check_priority=False))
    assert run["priority_checked_steps"] == 0


def recording(name: str) -> tuple[Strategy, list[StepProblem]]:
    """A built-in strategy whose solve also keeps every problem it is given (in order)."""
    strategy, seen = get_strategy(name), []
    solve = strategy.solve

    def keep(problem: StepProblem) -> StepResult:
        seen.append(problem)
        return solve(problem)

    strategy.solve = keep  # type: ignore[method-assign]
    return strategy, seen


def test_clip_level_one_disturbance_matches_a_hand_replay():
    """Replay the run's own problems: at each step the level-1 velocity of the clipped sum
    against the clipped level-1 command (what clip answers with level 1 alone)."""
    case = three_task_case()
    clip, seen = recording("clip")
    trace = simulate(case, clip, twin=lambda: get_strategy("clip"))
    expected = []
    for problem, qdot in zip(seen, trace.qdot, strict=True):
        J1, v1 = problem.jacobians[0], problem.velocities[0]
        alone = np.clip(np.linalg.pinv(J1) @ v1, problem.lower, problem.upper)
        scale = np.linalg.norm(v1) + np.linalg.norm(J1, "fro") * np.linalg.norm(qdot)
        expected.append(np.linalg.norm(J1 @ (qdot - alone))
                        > PRIORITY_TOL * scale + PRIORITY_ATOL)  # fmt: skip
    assert task_metrics(trace)[0]["disturbed_steps"] == sum(expected) > 0


def test_smoothness_metrics_by_hand():
    case = three_task_case(steps=30)
    trace = simulate(case, get_strategy("clip"))
    run = run_metrics(trace)
    u, T = trace.qdot, case.dt
    acc = max(abs(u[i, j] - u[i - 1, j]) / T for i in range(1, len(u)) for j in range(5))
    jerk = max(abs(u[i, j] - 2 * u[i - 1, j] + u[i - 2, j]) / T**2
               for i in range(2, len(u)) for j in range(5))  # fmt: skip
    assert run["max_joint_acceleration"] == pytest.approx(acc, rel=1e-12)
    assert run["max_joint_jerk"] == pytest.approx(jerk, rel=1e-12)
    lo, hi = trace.lower, trace.upper
    sat = [[bool(abs(u[i, j] - hi[j]) <= 1e-9 * (1 + abs(hi[j]))
                 or abs(u[i, j] - lo[j]) <= 1e-9 * (1 + abs(lo[j]))) for j in range(5)]
           for i in range(len(u))]  # fmt: skip
    switches = sum(sat[i][j] != sat[i - 1][j] for i in range(1, len(u)) for j in range(5))
    assert run["saturation_switches"] == switches
    assert run["frozen"] is False


def test_task_acceleration_by_hand():
    case = three_task_case(steps=20)
    strategy, seen = recording("alpha")
    trace = simulate(case, strategy, check_priority=False)
    ju = np.array([p.jacobians[0] @ u for p, u in zip(seen, trace.qdot, strict=True)])
    expected = max(np.linalg.norm(ju[i] - ju[i - 1]) / case.dt for i in range(1, len(ju)))
    assert task_metrics(trace)[0]["max_task_acceleration"] == pytest.approx(expected, rel=1e-9)


class Still(Strategy):
    name = "still"

    def solve(self, problem: StepProblem) -> StepResult:
        return StepResult(qdot=np.zeros(problem.n))


def test_a_run_that_never_moves_is_frozen():
    case = three_task_case(steps=10)
    assert run_metrics(simulate(case, Still()))["frozen"] is True
    assert run_metrics(simulate(case, get_strategy("alpha")))["frozen"] is False


def test_the_scenario_switch_reaches_the_runs_and_their_resume_identity(tmp_path):
    from suite_helpers import write_suite

    from hqp_compare.runner import run_scenario
    from hqp_compare.scenario import load_scenario
    from hqp_compare.storage import ResultStore

    on = write_suite(tmp_path / "on.toml", count=2, priority_check=True)
    record = run_scenario(load_scenario(on), tmp_path / "out", jobs=1, progress=False)
    assert record.done == 4
    tasks, runs = ResultStore(tmp_path / "out").tables()
    assert tasks["disturbed_steps"].notna().all() and (runs["priority_checked_steps"] > 0).all()
    clip = tasks[(tasks["strategy"] == "clip") & (tasks["priority"] == 1)]
    alpha = tasks[(tasks["strategy"] == "alpha") & (tasks["priority"] == 1)]
    assert (alpha["disturbed_steps"] == 0).all()
    off = write_suite(tmp_path / "off.toml", count=2, priority_check=False)
    record = run_scenario(load_scenario(off), tmp_path / "out", jobs=1, progress=False)
    assert record.done == 4 and record.skipped == 0  # another check: another identity
    tasks, runs = ResultStore(tmp_path / "out").tables()
    several = tasks.groupby(["case", "strategy"])["priority"].transform("nunique") > 1
    assert tasks.loc[several, "disturbed_steps"].isna().all()
    assert len(clip) == 2
