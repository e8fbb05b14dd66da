"""The seed paper's claims on its own case study (scenarios/paper.toml)."""

import numpy as np
import pandas as pd
import pytest
from conftest import PAPER, ROOT

from hqp_compare.metrics import task_metrics
from hqp_compare.scenario import load_scenario
from hqp_compare.schema import TASK_SCHEMA, TASK_SORT, read_table, table
from hqp_compare.simulation import simulate


@pytest.fixture(scope="module")
def runs():
    scenario = load_scenario(PAPER)
    case = scenario.cases[0]
    return {s.label: simulate(case, s.build(), s.label) for s in scenario.strategies}


def test_paper_scenario_is_the_papers_case():
    case = load_scenario(PAPER).cases[0]
    assert case.robot.n == 6 and np.all(case.robot.link_lengths == 1.0)
    assert [t.gain for t in case.tasks] == [50.0, 200.0, 100.0]
    np.testing.assert_allclose(case.tasks[0].target, [3, 2])
    np.testing.assert_allclose(case.tasks[1].target, [np.pi / 6])
    np.testing.assert_allclose(case.tasks[2].target, [1, 1])
    assert case.tasks[2].link == 2 and case.dt == 1e-3
    np.testing.assert_array_equal(case.upper, 10.0)
    assert not case.robot.is_singular(case.q0)


def test_alpha_serves_the_primary_monotonically_and_converges(runs):
    rows = task_metrics(runs["alpha"])
    assert rows[0]["rise_steps"] == 0
    assert all(r["converged"] for r in rows)
    scales = runs["alpha"].scales
    assert scales[0].min() < 1  # saturation is active at the start...
    np.testing.assert_array_equal(scales[-1], 1.0)  # ...and every scale reaches 1
    # the primary task velocity is alpha_1 v_1 (direction kept) until the task is met
    trace = runs["alpha"]
    active = trace.error_norm[:-1, 0] > trace.tolerances[0]
    assert np.nanmax(trace.direction_error[active, 0]) < 1e-9


def test_clip_breaks_the_primary(runs):
    assert task_metrics(runs["clip"])[0]["rise_steps"] > 0


def test_alpha_primary_is_faster_than_clip_and_uniform(runs):
    """The paper's Fig. 3 vs Fig. 5 comparison, and its Conclusions on uniform scaling."""
    t = {k: task_metrics(v)[0]["convergence_time"] for k, v in runs.items()}
    assert t["alpha"] < t["clip"] and t["alpha"] < t["uniform"]


def test_limited_strategies_keep_the_bounds(runs):
    for name in ("clip", "uniform", "alpha", "hqp"):
        assert np.abs(runs[name].qdot).max() <= 10.0 + 1e-9, name
    assert np.abs(runs["unconstrained"].qdot).max() > 10.0  # the paper's Fig. 2


def test_committed_paper_results_are_reproduced(runs):
    """results/paper/tasks.csv (committed) equals a fresh run, timing columns aside."""
    committed = read_table(ROOT / "results" / "paper" / "tasks.csv", TASK_SCHEMA)
    rows = [row for trace in runs.values() for row in task_metrics(trace)]
    fresh = table(rows, TASK_SCHEMA, TASK_SORT)  # as tasks.csv is written: every schema column
    committed = committed[committed["strategy"].isin(fresh["strategy"])].reset_index(drop=True)
    pd.testing.assert_frame_equal(fresh[committed.columns], committed, check_dtype=False,
                                  rtol=1e-6, atol=1e-9)  # fmt: skip
