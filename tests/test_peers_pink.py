"""pink as a peer of the bench: ``weighted`` and pink give the same command once the
formulations are aligned (:mod:`hqp_compare.bench.peers.pink`), and the bench times pink beside
our strategies, or says in one line why it did not."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from conftest import PAPER  # noqa: E402

from hqp_compare.bench import peers  # noqa: E402
from hqp_compare.bench.benchmark import BENCH_COLUMNS, run_benchmark  # noqa: E402
from hqp_compare.bench.peers import pink as pink_peer  # noqa: E402
from hqp_compare.bench.peers import step_problem  # noqa: E402
from hqp_compare.bench.robots import PANDA_GOAL, PANDA_Q0, panda_case  # noqa: E402
from hqp_compare.cli import main  # noqa: E402
from hqp_compare.strategies.weighted import DEFAULT_WEIGHTS, Weighted  # noqa: E402

#: Largest |qdot_weighted - qdot_pink| [rad/s] accepted. Both solve the same strictly convex QP
#: (``dt^2`` times ours, in pink's displacement units) with daqp, an active-set solver: once
#: the active set is the same, each answer is the solution of one linear system, exact up to
#: rounding, about cond(P) * 1e-16 * |qdot| with cond(P) <= 1e6 here (weights 1e4 .. 1) and
#: |qdot| <= 2.2 rad/s: ~1e-10. pink's primal tolerance is set to 1e-9 rad/s
#: (``pink_peer.PRIMAL_TOL``), so a bound it leaves inactive is crossed by less than that.
#: Observed: 2e-12 on 200 random configurations, 3e-10 on talos's run. A misaligned
#: formulation (costs not square-rooted, a gain per second, pink's default damping) differs
#: by 1e-7 to 1 rad/s (test_a_misaligned_formulation_is_caught).
TOLERANCE = 1e-8


def _configurations(case, count_random: int = 40, count_near: int = 20, seed: int = 25):
    """Seeded Panda configurations: uniform within the position limits (the box is active on
    most), and near the goal (small errors: the box is inactive, the damping shows)."""
    rng = np.random.default_rng(seed)
    robot = case.robot
    lower, upper = robot.position_lower, robot.position_upper
    margin = 0.02 * (upper - lower)
    random = rng.uniform(lower + margin, upper - margin, (count_random, robot.nq))
    goal = np.array(PANDA_Q0) + np.array(PANDA_GOAL)
    near = goal + rng.normal(0.0, 0.01, (count_near, robot.nq))
    return np.vstack([random, near])


def _max_difference(case, step, damping=None) -> tuple[float, int]:
    """``(max |qdot_ours - qdot_pink|, configurations with a bound active in ours)``."""
    ours = Weighted()
    worst, active = 0.0, 0
    for q in _configurations(case):
        problem = step_problem(case, q)
        x = ours.solve(problem).qdot
        active += bool(np.any(np.isclose(x, problem.lower) | np.isclose(x, problem.upper)))
        step.kinematics(q)
        y = step.solve(ours.damping(problem) if damping is None else damping)
        worst = max(worst, float(np.abs(x - y).max()))
    return worst, active


def test_weighted_reproduces_pinks_answer_on_panda_configurations():
    pytest.importorskip("pink")
    case = panda_case()
    worst, active = _max_difference(case, pink_peer.prepare(case))
    assert 10 <= active < 60  # both kinds of configuration: bounds active, and none
    assert worst <= TOLERANCE


@pytest.mark.parametrize("misalignment", ["costs are the weights", "gain per second",
                                          "pink's default damping"])  # fmt: skip
def test_a_misaligned_formulation_is_caught(misalignment):
    pytest.importorskip("pink")
    case = panda_case()
    if misalignment == "costs are the weights":
        step = pink_peer.prepare(case, [w * w for w in DEFAULT_WEIGHTS])
    else:
        step = pink_peer.prepare(case)
    damping = None
    if misalignment == "gain per second":
        for task in step.tasks:
            task.gain /= case.dt
    elif misalignment == "pink's default damping":
        damping = 1e-12
    worst, _ = _max_difference(case, step, damping)
    assert worst > 10 * TOLERANCE


def test_solve_step_matches_weighted_from_scratch():
    pytest.importorskip("pink")
    case = panda_case()
    q = np.array(PANDA_Q0)
    problem = step_problem(case, q)
    ours = Weighted()
    qdot = pink_peer.solve_step(case, q, ours.damping(problem))
    np.testing.assert_allclose(qdot, ours.solve(problem).qdot, rtol=0, atol=TOLERANCE)


def test_the_bench_adds_a_peer_row_beside_ours():
    pytest.importorskip("pink")
    table = run_benchmark(["weighted"], None, (), steps=20, warmup=5, robots=[panda_case()],
                          peers=["pink"])  # fmt: skip
    assert list(table.columns) == [c.name for c in BENCH_COLUMNS]
    assert list(table["strategy"]) == ["weighted", "pink"]
    assert list(table["peer"]) == [False, True]
    row = table.iloc[1]
    assert row["case"] == "panda" and row["failed_steps"] == 0
    assert 0 < row["robot_median_us"] < row["step_median_us"]
    assert 0 < row["strategy_median_us"] < row["step_median_us"]
    assert row["peer_max_diff"] <= TOLERANCE
    assert np.isnan(table.iloc[0]["peer_max_diff"])


def test_the_bench_prints_the_peer_it_timed(capsys):
    pytest.importorskip("pink")
    argv = ["bench", "--steps", "10", "--warmup", "0", "--strategies", "weighted", "--robots",
            "panda", "--sizes", "", "--scenario", str(PAPER)]  # fmt: skip
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert f"- peer pink {pink_peer.version()}: timed on panda" in out
    assert "| pink " in out.split("## Robot side")[1]


def test_a_missing_peer_is_one_line_and_no_row(monkeypatch, capsys):
    reason = "pink is not installed (No module named 'pink'); pip install pin-pink"
    monkeypatch.setattr(pink_peer, "unavailable", lambda: reason)
    assert peers.unavailable("pink") == reason
    argv = ["bench", "--steps", "10", "--warmup", "0", "--strategies", "weighted", "--robots",
            "panda", "--sizes", "", "--scenario", str(PAPER)]  # fmt: skip
    assert main(argv) == 0
    out = capsys.readouterr().out
    lines = [line for line in out.splitlines() if "pink" in line]
    assert lines == [f"- peer pink skipped on panda: {reason}"]


def test_a_case_without_an_aligned_formulation_is_skipped():
    from hqp_compare.bench.benchmark import peer_skip, scaling_case
    from hqp_compare.simulation import Case
    from hqp_compare.tasks import make_task

    case = panda_case()
    assert pink_peer.unsupported(case) is None
    posture = make_task(case.robot, "posture", name="posture", gain=2.0, target=case.q0,
                        target_velocity=np.full(7, 0.1))  # fmt: skip
    moving = Case(**{**vars(case), "tasks": [*case.tasks[:2], posture]})
    reason = pink_peer.unsupported(moving)
    assert reason is not None and "'posture': a moving target" in reason
    assert "no pinocchio robot" in str(pink_peer.unsupported(scaling_case(6)))
    if pink_peer.unavailable() is None:
        assert peer_skip("pink", moving) == reason
        with pytest.raises(ValueError, match="moving target"):
            pink_peer.prepare(moving)
