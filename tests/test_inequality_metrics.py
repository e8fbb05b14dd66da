"""The inequality metrics (metrics/inequality_metrics.py): the envelope by hand, an exact solver
never beyond it on a curved boundary, a solver ignoring the rows beyond it for as long as it is
outside, and the verdict counting a violated higher-level inequality as disturbed."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from test_verdict import H, level, ranks, tables, why

from hqp_compare.metrics.inequality_metrics import (
    DAMPER_TOL,
    counted_violations,
    envelope,
    excess,
    inequality_rows,
    row_history,
)
from hqp_compare.metrics.sweep import ranking
from hqp_compare.robots import PlanarArm
from hqp_compare.simulation.case import Case
from hqp_compare.simulation.clik import simulate
from hqp_compare.strategies.registry import get_strategy
from hqp_compare.tasks import make_task


def test_envelope_by_hand():
    g, T = 100.0, 0.01  # g T = 1: an inside row's next violation is its remainder alone
    d = np.array([[0.5], [0.0], [-0.2], [-0.1], [0.3]])
    r = np.array([[0.01], [-0.02], [0.0], [0.005]])
    tol = [T * DAMPER_TOL * (1 + g * abs(x)) for x in d[:-1, 0]]
    W = envelope(d, r, g, T)[:, 0]
    # inside: max(0, -(1 - gT) d + |r| + T delta); outside: max(0, 1 - gT) W + |r| + T delta
    expected = [0.0, 0.01 + tol[0], 0.02 + tol[1], 0.0 + tol[2], 0.005 + tol[3]]
    assert W == pytest.approx(expected, rel=1e-12, abs=1e-15)
    g2 = 50.0  # g T = 0.5: half of an inside distance is kept, half of the envelope carried
    W2 = envelope(d, r, g2, T)[:, 0]
    tol2 = [T * DAMPER_TOL * (1 + g2 * abs(x)) for x in d[:-1, 0]]
    w1 = max(0.0, -0.25 + 0.01 + tol2[0])
    w2 = max(0.0, 0.0 + 0.02 + tol2[1])
    w3 = 0.5 * w2 + tol2[2]
    w4 = 0.5 * w3 + 0.005 + tol2[3]
    assert W2 == pytest.approx([0.0, w1, w2, w3, w4], rel=1e-12, abs=1e-15)


def test_excess_marks_a_row_beyond_either_side():
    s = np.array([[0.0], [-0.3], [0.5], [1.4]])  # bounds [-0.2, 1.2]
    c = np.zeros((3, 1))  # no commanded motion: the whole move is "remainder" but for step 2
    c[2] = 0.9 / 0.1  # step 2 commanded exactly its move: no remainder to excuse it
    beyond, bound = excess(s, c, np.array([-0.2]), np.array([1.2]), 1.0, 0.1)
    assert beyond.tolist() == [False, False, False, True]
    # W_1 = -(1 - g T) d_0 + |r_0| + T delta_0 = -0.9 * 0.2 + 0.3 + 0.1 * 1e-7 * 1.2
    assert bound[1] == pytest.approx(0.120000012, rel=1e-12) and bound[3] < 1e-6


@pytest.fixture(scope="module")
def disc_case() -> Case:
    """The paper arm's end effector from (3.95, 2.53) to (3, 2) m with its last link kept out
    of a disc on the way (scenarios/paper-obstacle.toml, 0.3 s)."""
    arm = PlanarArm([1.0] * 6)
    disc = make_task(arm, "keep_out", name="disc", link=6, centre=[3.45, 2.25], radius=0.15,
                     link_radius=0.02, margin=0.01, gain=200.0, tolerance=1e-3)  # fmt: skip
    ee = make_task(arm, "position", name="ee", gain=50.0, tolerance=1e-3, target=[3.0, 2.0])
    q0 = np.array([np.pi / 2, -0.4, -0.4, -0.4, -0.4, -0.4])
    return Case("disc", arm, q0, [disc, ee], np.full(6, -10.0), np.full(6, 10.0), 0.001, 0.3)


def test_an_exact_cascade_stays_in_its_envelope_and_a_blind_one_does_not(disc_case):
    exact = simulate(disc_case, get_strategy("hqp"), "hqp")
    row = inequality_rows(disc_case, exact)["disc"]
    s, c = row_history(disc_case, 0, exact)
    lo = 200.0 * (0.01 - s[:-1, 0])
    assert np.all(c[:, 0] >= lo - 1e-7 * (1 + np.abs(lo)))  # every damper kept
    assert np.min(s[:, 0]) < 0.02  # the disc was in the way: within 1 cm of the margin
    assert row["violation_time"] == 0.0 and row["max_violation"] <= row["violation_bound"]
    # a buffer of 0 makes no row a candidate: the projection never activates the disc
    blind = simulate(disc_case, get_strategy("alpha", activation_buffer=0.0), "blind")
    row = inequality_rows(disc_case, blind)["disc"]
    s, _ = row_history(disc_case, 0, blind)
    outside = (s[1:, 0] < 0.01).sum() * disc_case.dt  # the time it was inside the disc+margin
    assert row["max_violation"] == pytest.approx(0.01 - s[:, 0].min())
    assert 0 < row["violation_time"] <= outside + 1e-12
    # beyond the envelope most of that time (entering, a step's remainder can excuse it)
    assert row["violation_time"] >= 0.5 * outside > 0


def test_counted_violations_and_the_verdict():
    tasks = pd.DataFrame({"case": ["c"] * 3, "strategy": ["s"] * 3, "priority": [1, 2, 3],
                          "disturbed_steps": [0, 0, 0],
                          "violation_time": [0.01, np.nan, 0.02]})  # fmt: skip
    # the lowest level has nothing below it to blame
    assert counted_violations(tasks).tolist() == [1.0, 0.0, 0.0]
    spec = {"hqp": [level((0.3, 0), (0.5, 0))] * 3, "sns": [level((0.2, 0), (0.4, 0))] * 3}
    tasks, runs = tables(spec)
    tasks["violation_time"] = np.where((tasks["strategy"] == "sns") & (tasks["priority"] == 1)
                                       & (tasks["case"] == "c01"), 0.004, np.nan)  # fmt: skip
    rank = ranking(tasks, runs, [], H, order=["hqp", "sns"])
    assert ranks(rank) == {"hqp": 1, "sns": 2}  # faster, but it let its inequality out
    assert ("priority 1: undisturbed in 2/3, converged 3/3, median 0.2 s, an inequality "
            "violated beyond its envelope in 1/3") in why(rank, "sns")
    tasks["violation_time"] = np.where(tasks["strategy"] == "sns", 0.0, np.nan)
    assert ranks(ranking(tasks, runs, [], H, order=["hqp", "sns"])) == {"sns": 1, "hqp": 2}


def test_the_suite_report_tabulates_the_inequalities_only_when_there_are_some(tmp_path):
    from hqp_compare.reporting.suite_report import inequality_table, write_suite_report

    spec = {"hqp": [level((0.3, 0), (0.5, 0))] * 3, "sns": [level((0.2, 0), (0.4, 0))] * 3}
    tasks, runs = tables(spec)
    manifest = {"scenario": {"name": "h", "cases": 3, "settings": {"horizon": H},
                             "strategies": [{"label": "hqp"}, {"label": "sns"}]}}  # fmt: skip
    write_suite_report(tmp_path, tasks, runs, manifest, H, figures=False)
    assert "## Inequality tasks" not in (tmp_path / "report.md").read_text()
    top = tasks["priority"] == 1  # t1 is an inequality: sns leaves its envelope in c01
    tasks.loc[top, "max_violation"] = [0.0, 0.0, 0.0, 1e-3, 4e-3, 2e-3]
    tasks.loc[top, "violation_bound"] = [0.0, 0.0, 0.0, 1e-3, 1e-3, 2e-3]
    tasks.loc[top, "violation_time"] = [0.0, 0.0, 0.0, 0.0, 0.02, 0.0]
    tasks.loc[top, "violation_disturbed_steps"] = [0, 0, 0, 0, 3, 0]
    table = inequality_table(tasks, ["sns", "hqp"])
    assert table.to_dict("records") == [
        {"task": "t1", "strategy": "sns", "runs": 3, "beyond_runs": 1, "max_violation": 4e-3,
         "violation_bound": 2e-3, "violation_time_max_s": 0.02, "violation_disturbed_steps": 3},
        {"task": "t1", "strategy": "hqp", "runs": 3, "beyond_runs": 0, "max_violation": 0.0,
         "violation_bound": 0.0, "violation_time_max_s": 0.0, "violation_disturbed_steps": 0},
    ]  # fmt: skip
    write_suite_report(tmp_path, tasks, runs, manifest, H, figures=False)
    assert "## Inequality tasks: largest violation" in (tmp_path / "report.md").read_text()
