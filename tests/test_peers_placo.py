"""placo as a peer of the bench, in an environment of its own
(:mod:`hqp_compare.bench.peers.placo`): ``weighted`` and placo give the same command once the
formulations are aligned. The agreement tests run when a Python with placo is named by
``$HQP_COMPARE_PEER_PYTHON`` (e.g. ``/tmp/placo-venv/bin/python``) or placo imports here; the
others always."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pinocchio")

from hqp_compare.bench.peers import placo as placo_peer  # noqa: E402
from hqp_compare.bench.peers import step_problem  # noqa: E402
from hqp_compare.bench.robots import PANDA_GOAL, PANDA_Q0, panda_case, talos_case  # noqa: E402
from hqp_compare.strategies.weighted import Weighted  # noqa: E402

#: Largest |qdot_weighted - qdot_placo| [rad/s] accepted: both solve the same strictly convex
#: QP with an active-set method (eiquadprog, daqp), each answer exact up to rounding once the
#: active set is found (cond(P) * 1e-16 * |qdot| ~ 1e-10 here). Observed: 2e-12 on these 60
#: configurations; a gain not moved per step differs by ~1 rad/s.
TOLERANCE = 1e-8


def _needs_placo() -> None:
    reason = placo_peer.unavailable()
    if reason is not None:
        pytest.skip(reason)


def _configurations(case, seed: int = 7) -> np.ndarray:
    """40 uniform within the limits (bounds active), 20 near the goal (none active)."""
    rng = np.random.default_rng(seed)
    lower, upper = case.robot.position_lower, case.robot.position_upper
    margin = 0.02 * (upper - lower)
    goal = np.array(PANDA_Q0) + np.array(PANDA_GOAL)
    return np.vstack([rng.uniform(lower + margin, upper - margin, (40, 7)),
                      goal + rng.normal(0.0, 0.01, (20, 7))])  # fmt: skip


def test_weighted_reproduces_placos_answer_on_panda_configurations():
    _needs_placo()
    case = panda_case()
    Q = _configurations(case)
    ours = Weighted()
    problems = [step_problem(case, q) for q in Q]
    expected = np.array([ours.solve(p).qdot for p in problems])
    dampings = np.array([ours.damping(p) for p in problems])
    qdot, kinematics, solve, step = placo_peer.time_steps(case, Q, dampings)
    assert np.all(kinematics > 0) and np.all(solve > 0) and np.all(step > kinematics + solve)
    active = [np.any(np.isclose(x, p.lower) | np.isclose(x, p.upper))
              for x, p in zip(expected, problems, strict=True)]  # fmt: skip
    assert 10 <= sum(active) < 60
    assert np.abs(qdot - expected).max() <= TOLERANCE


def test_a_gain_not_moved_per_step_is_caught(monkeypatch):
    """The agreement test can fail: with our gains x 1/dt (placo's whole error per step)."""
    _needs_placo()
    case = panda_case()
    Q = _configurations(case)[40:]
    ours = Weighted()
    problems = [step_problem(case, q) for q in Q]
    expected = np.array([ours.solve(p).qdot for p in problems])
    for task in case.tasks:
        monkeypatch.setattr(task, "gain", 1.0 / case.dt)
    qdot, *_ = placo_peer.time_steps(case, Q, np.array([ours.damping(p) for p in problems]))
    assert np.abs(qdot - expected).max() > 100 * TOLERANCE


def test_a_floating_base_robot_is_not_a_placo_case():
    reason = placo_peer.unsupported(talos_case())
    assert reason is not None and "fixed-base" in reason
    assert placo_peer.unsupported(panda_case()) is None


def test_without_a_placo_python_the_reason_says_how_to_get_one(monkeypatch):
    import importlib.util

    monkeypatch.delenv(placo_peer.PYTHON_VARIABLE, raising=False)
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "placo" else real(name, *a))  # fmt: skip
    reason = placo_peer.unavailable()
    assert reason is not None and "--peer-python" in reason and "pip install placo" in reason
    monkeypatch.setenv(placo_peer.PYTHON_VARIABLE, "/nonexistent/python")
    reason = placo_peer.unavailable()
    assert reason is not None and "/nonexistent/python" in reason


def test_the_bench_times_placo_given_its_python(monkeypatch, capsys):
    _needs_placo()
    from conftest import PAPER

    from hqp_compare.bench.benchmark import run_benchmark
    from hqp_compare.cli import main

    executable = placo_peer.python()
    monkeypatch.setenv(placo_peer.PYTHON_VARIABLE, "")  # restored after the CLI sets it
    argv = ["bench", "--steps", "20", "--warmup", "5", "--strategies", "weighted", "--robots",
            "panda", "--sizes", "", "--scenario", str(PAPER), "--peers", "placo",
            "--peer-python", str(executable)]  # fmt: skip
    assert main(argv) == 0
    assert f"- peer placo {placo_peer.version()}: timed on panda" in capsys.readouterr().out
    table = run_benchmark(["weighted"], None, (), steps=20, warmup=5, robots=[panda_case()],
                          peers=["placo"])  # fmt: skip
    row = table.iloc[1]
    assert row["strategy"] == "placo" and row["peer"] and row["failed_steps"] == 0
    assert row["robot_median_us"] + row["strategy_median_us"] < row["step_median_us"]
    assert row["peer_max_diff"] <= TOLERANCE
