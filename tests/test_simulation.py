"""The CLIK simulator and the metrics, on cases with closed-form answers."""

import re

import numpy as np
import pytest

from hqp_compare import StepResult, get_strategy
from hqp_compare.kernels.backend import use_backend
from hqp_compare.metrics import convergence_index, run_metrics, task_metrics
from hqp_compare.robots import PlanarArm
from hqp_compare.schema import RUN_SCHEMA, RUN_SORT, row_problem, table
from hqp_compare.simulation import Case, SimulationError, clik, simulate
from hqp_compare.simulation.clik import all_finite
from hqp_compare.strategies.base import Strategy
from hqp_compare.tasks import make_task


def posture_case(rate=0.0, limit=100.0, steps=200, gain=20.0):
    arm = PlanarArm([1.0, 1.0, 1.0])
    task = make_task(arm, "posture", name="post", target=[0.5, -0.2, 0.1], gain=gain,
                     target_velocity=[rate] * 3)  # fmt: skip
    return Case(id="posture", robot=arm, q0=np.zeros(3), tasks=[task], lower=-limit * np.ones(3),
                upper=limit * np.ones(3), dt=1e-3, horizon=steps * 1e-3)  # fmt: skip


@pytest.mark.parametrize("rate", [0.0, 0.7])
def test_euler_clik_posture_error_is_geometric(rate):
    """J = I: e_{i+1} = e_i + T (rate - (rate + lambda e_i)) = (1 - lambda T) e_i, exactly."""
    case = posture_case(rate=rate)
    trace = simulate(case, get_strategy("unconstrained"))
    e0 = np.linalg.norm(case.tasks[0].error(case.robot.configuration(case.q0), 0.0))
    expected = e0 * (1 - 20.0 * 1e-3) ** np.arange(case.steps + 1)
    np.testing.assert_allclose(trace.error_norm[:, 0], expected, rtol=1e-9)
    # continuous-time rate of ||e||: -lambda ||e|| (feed-forward cancels the target's motion)
    np.testing.assert_allclose(trace.error_rate[:, 0], -20.0 * expected[:-1], rtol=1e-9)
    np.testing.assert_allclose(trace.direction_error[:, 0], 0.0, atol=1e-7)


def test_convergence_time_and_metrics_closed_form():
    case = posture_case(steps=600)
    trace = simulate(case, get_strategy("clip"))
    e0 = np.linalg.norm([0.5, -0.2, 0.1])
    k = int(np.ceil(np.log(1e-3 / e0) / np.log(1 - 0.02)))  # first step with e0 (0.98)^k <= tol
    row = task_metrics(trace)[0]
    assert row["converged"] and row["convergence_time"] == pytest.approx(k * 1e-3)
    assert row["rise_steps"] == 0 and row["inversion_steps"] == 0
    assert row["iae"] == pytest.approx(1e-3 * e0 * (1 - 0.98**600) / 0.02, rel=1e-9)
    run = run_metrics(trace)
    assert run["max_bound_violation"] == 0 and run["saturated_fraction"] == 0
    assert run["failed_steps"] == 0 and run["steps"] == 600


def test_saturation_and_bound_violation_metrics():
    case = posture_case(limit=1.0, steps=50)  # lambda e0 = 10 rad/s > 1: saturated at first
    clip = run_metrics(simulate(case, get_strategy("clip")))
    assert clip["saturated_fraction"] == 1.0 and clip["max_bound_violation"] == 0.0
    free = run_metrics(simulate(case, get_strategy("unconstrained")))
    assert free["max_bound_violation"] == pytest.approx(20.0 * 0.5 * 0.98**0 - 1.0)


def test_convergence_index():
    assert convergence_index(np.array([3, 2, 0.5, 0.1, 0.05]), 0.2) == 3
    assert convergence_index(np.array([0.1, 0.3, 0.1]), 0.2) == 2
    assert convergence_index(np.array([0.1, 0.1]), 0.2) == 0
    assert convergence_index(np.array([0.1, 0.3]), 0.2) is None


class Fixed(Strategy):
    """Always commands the same joint velocity (a deliberately bad strategy)."""

    name = "fixed"

    def __init__(self, qdot):
        self.qdot = np.asarray(qdot, dtype=float)

    def solve(self, problem):
        return StepResult(qdot=self.qdot)


def test_rise_and_inversion_counts():
    arm = PlanarArm([1.0, 1.0])
    # task 1: angle of link 1 (q1) toward +1; task 2: q1 + q2 toward -1.
    t1 = make_task(arm, "orientation", name="t1", link=1, target=1.0, gain=1.0)
    t2 = make_task(arm, "orientation", name="t2", target=-1.0, gain=1.0)
    case = Case(id="c", robot=arm, q0=np.zeros(2), tasks=[t1, t2], lower=-np.ones(2),
                upper=np.ones(2), dt=1e-3, horizon=0.01)  # fmt: skip
    # qdot = [-1, 0] moves q1 away from +1 (task 1 rises) while task 2's error falls
    rows = task_metrics(simulate(case, Fixed([-1.0, 0.0])))
    assert rows[0]["rise_steps"] == 10 and rows[0]["inversion_steps"] == 10
    assert rows[1]["rise_steps"] == 0
    # qdot = [0, 1]: task 1 untouched (rate 0, not a rise), task 2 rises with no inversion
    rows = task_metrics(simulate(case, Fixed([0.0, 1.0])))
    assert rows[0]["rise_steps"] == 0
    assert rows[1]["rise_steps"] == 10 and rows[1]["inversion_steps"] == 0


def test_bad_strategy_output_is_reported():
    with pytest.raises(SimulationError, match="expected 3 finite values"):
        simulate(posture_case(), Fixed([np.nan] * 3))
    with pytest.raises(SimulationError, match="expected 3 finite values"):
        simulate(posture_case(), Fixed([0.0, 0.0]))


class Spy(Strategy):
    """Records the problems it is given and commands a fixed velocity."""

    name = "spy"

    def __init__(self, qdot):
        self.qdot = np.asarray(qdot, dtype=float)
        self.problems = []

    def solve(self, problem):
        self.problems.append(problem)
        return StepResult(qdot=self.qdot, scales=1.0 / np.arange(1.0, problem.num_tasks + 1))


def test_tasks_of_equal_priority_form_one_level():
    arm = PlanarArm([1.0, 1.0, 1.0])
    t1 = make_task(arm, "orientation", name="a", link=1, target=1.0, gain=1.0)
    t2 = make_task(arm, "orientation", name="b", link=2, target=0.5, gain=2.0)
    t3 = make_task(arm, "posture", name="post", target=[-1.0, 0.0, 0.0], gain=1.0)
    case = Case(id="c", robot=arm, q0=np.zeros(3), tasks=[t1, t2, t3], lower=-np.ones(3),
                upper=np.ones(3), dt=1e-3, horizon=0.003, priorities=[1, 1, 2])  # fmt: skip
    spy = Spy([-1.0, 0.0, 0.0])
    trace = simulate(case, spy)
    problem = spy.problems[0]
    assert problem.num_tasks == 2 and problem.row_starts.tolist() == [0, 2, 5]
    np.testing.assert_array_equal(problem.jacobians[0], [[1.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    assert problem.names == ("a+b", "post") and problem.gains is None  # gains differ in a level
    # scales are per level, reported per task; a and b share level 1
    np.testing.assert_array_equal(trace.scales[0], [1.0, 1.0, 0.5])
    rows = task_metrics(trace)
    assert [r["priority"] for r in rows] == [1, 1, 2]
    # qdot = [-1, 0, 0] raises both level-1 errors while the posture's falls: an inversion for
    # each level-1 task, and a's rise is not an inversion "against" b (same level)
    assert rows[0]["inversion_steps"] == 3 and rows[1]["inversion_steps"] == 3
    with pytest.raises(ValueError, match="priorities"):
        Case(id="c", robot=arm, q0=np.zeros(3), tasks=[t1, t2, t3], lower=-np.ones(3),
             upper=np.ones(3), dt=1e-3, horizon=0.003, priorities=[2, 1, 1])  # fmt: skip


def test_per_step_box_is_applied_recorded_and_measured():
    calls = []

    class Shrinking:  # a StepBox: [lower, upper] / (1 + calls)
        project, given_up = False, None

        def reset(self):
            calls.clear()

        def box(self, q, previous_qdot, lower, upper, dt):
            calls.append(q.copy())
            scale = 1.0 / (1 + len(calls))
            return lower * scale, upper * scale

    case = posture_case(limit=1.0, steps=4)
    case.step_box = Shrinking()
    spy = Spy([0.4, 0.0, 0.0])
    trace = simulate(case, spy)
    assert len(calls) == 4
    np.testing.assert_allclose([p.upper[0] for p in spy.problems], [1 / 2, 1 / 3, 1 / 4, 1 / 5])
    assert trace.upper.shape == (4, 3)
    np.testing.assert_allclose(calls[1], [0.4e-3, 0.0, 0.0])  # the box sees each step's q
    # 0.4 is inside the first two boxes and 0.4 - 1/4, 0.4 - 1/5 outside the last two
    assert run_metrics(trace)["max_bound_violation"] == pytest.approx(0.2)
    frame = trace.to_frame()
    np.testing.assert_allclose(frame["qdot_max[joint1]"].iloc[:4], [1 / 2, 1 / 3, 1 / 4, 1 / 5])


@pytest.mark.parametrize(("scales", "message"), [
    ([1.0], "expected 2 values in [0, 1], one per priority level"),
    ([1.0, 0.5, 0.5], "expected 2 values in [0, 1], one per priority level"),
    ([1.0, 1.5], "the scale 1.5 for priority level 2 at step 0"),
    ([-0.1, 1.0], "the scale -0.1 for priority level 1 at step 0"),
])  # fmt: skip
def test_scales_outside_the_unit_interval_or_of_another_size_are_refused(scales, message):
    arm = PlanarArm([1.0, 1.0, 1.0])
    tasks = [make_task(arm, "orientation", name="a", link=1, target=1.0, gain=1.0),
             make_task(arm, "posture", name="post", target=[0.0, 0.0, 0.0], gain=1.0)]
    case = Case(id="c", robot=arm, q0=np.zeros(3), tasks=tasks, lower=-np.ones(3),
                upper=np.ones(3), dt=1e-3, horizon=0.003)  # fmt: skip

    class Scaled(Spy):
        def solve(self, problem):
            return StepResult(qdot=self.qdot, scales=np.array(scales))

    with pytest.raises(SimulationError, match=re.escape(message)) as info:
        simulate(case, Scaled([0.0, 0.0, 0.0]), "scaled")
    assert info.value.step == 0


def test_a_softened_step_is_noted_in_the_run_not_failed():
    """``weighted`` from a state already in violation: link 1 starts 0.15 m inside a disc with
    gain 20, so ``C qdot >= 20 * 0.15`` while the box gives at most ``sum_j |C_j|``: each such
    step is solved with the row softened, not failed, and the run notes it."""
    arm = PlanarArm([1.0, 1.0, 1.0])
    disc = make_task(arm, "keep_out", name="disc", link=1, centre=[0.5, 0.05], radius=0.2,
                     gain=20.0)  # fmt: skip
    hand = make_task(arm, "position", name="hand", target=[1.0, 2.0], gain=2.0)
    case = Case("violated", arm, np.zeros(3), [disc, hand], -np.ones(3), np.ones(3), 0.01, 1.0)
    trace = simulate(case, get_strategy("weighted"))
    # the damper side beyond the box's reach, from the task alone (the box is +-1)
    beyond = np.array([disc.bounds(arm.configuration(q), 0.0)[0][0]
                       > np.abs(disc.jacobian(arm.configuration(q))).sum() * (1 + 1e-6)
                       for q in trace.q[:-1]])  # fmt: skip
    assert 10 <= beyond.sum() < beyond.size - 10  # the violated stretch, then the feasible one
    np.testing.assert_array_equal(trace.noted, beyond)
    assert not trace.failed.any()
    row = run_metrics(trace)
    assert row["failed_steps"] == 0 and row["error"] == ""
    assert row["noted_steps"] == beyond.sum()
    assert len(trace.notes) == 1 and row["notes"] == trace.notes[0]  # one distinct message
    assert "infeasible together" in row["notes"] and "soft" in row["notes"]
    quiet = run_metrics(simulate(posture_case(steps=20), get_strategy("weighted")))
    assert quiet["noted_steps"] == 0 and quiet["notes"] == ""


def test_a_run_row_written_before_the_notes_is_still_a_row():
    row = run_metrics(simulate(posture_case(steps=5), get_strategy("alpha")))
    old = {k: v for k, v in row.items() if k not in ("noted_steps", "notes")}
    assert row_problem(row, RUN_SCHEMA) is None and row_problem(old, RUN_SCHEMA) is None
    runs = table([row, {**old, "case": "old"}], RUN_SCHEMA, RUN_SORT)
    assert runs["noted_steps"].isna().tolist() == [True, False]
    assert runs["notes"].isna().tolist() == [True, False]
    assert row_problem({**row, "error": None}, RUN_SCHEMA) is not None  # others stay strict


def test_all_finite_sees_nan_and_inf_and_not_overflow():
    """The simulator's finiteness check of a command: ``u . u`` first, entry by entry only
    when it overflowed (finite entries whose squares overflow are still finite)."""
    assert all_finite(np.array([0.0, -1.0, 3.0]))
    assert all_finite(np.array([1e200, -1e300]))
    for bad in (np.nan, np.inf, -np.inf):
        u = np.array([1.0, 2.0, 3.0])
        u[1] = bad
        assert not all_finite(u)
    assert not all_finite(np.array([1e200, np.nan]))


def test_the_velocities_of_constant_feeds_are_the_per_task_ones_to_the_bit(monkeypatch):
    """With no trajectory, every row's ``sigma_dot_des + lambda e`` comes from two calls on the
    stacked errors; the same run with the per-task expression gives the same bits."""
    arm = PlanarArm([1.0, 0.8, 0.6, 0.4])
    tasks = [make_task(arm, "position", name="tip", target=[1.2, 1.1], gain=7.0),
             make_task(arm, "orientation", name="angle", target=[0.4], gain=3.0),
             make_task(arm, "posture", name="posture", target=[0.1, 0.2, -0.3, 0.4])]  # fmt: skip
    case = Case("feeds", arm, np.array([0.3, 0.4, 0.5, 0.6]), tasks, np.full(4, -2.0),
                np.full(4, 2.0), dt=0.01, horizon=0.5)  # fmt: skip
    with use_backend("numpy"):  # the tasks' own methods (no fused planar kernel)
        stacked = simulate(case, get_strategy("weighted"), check_priority=False)
        monkeypatch.setattr(clik, "_constant_feed", lambda task: False)
        per_task = simulate(case, get_strategy("weighted"), check_priority=False)
    assert stacked.q.tobytes() == per_task.q.tobytes()
    assert stacked.qdot.tobytes() == per_task.qdot.tobytes()
    assert stacked.task_velocity_norm.tobytes() == per_task.task_velocity_norm.tobytes()
