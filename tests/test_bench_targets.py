"""The bench's targets table: each limit checked on every case it names."""

from __future__ import annotations

import pandas as pd

from hqp_compare.bench.benchmark import TARGETS, targets_table


def _table(values: dict[tuple[str, str], float]) -> pd.DataFrame:
    rows = [{"case": case, "robot": "planar", "strategy": name, "strategy_median_us": us,
             "step_median_us": 1.5 * us, "robot_median_us": float("nan")}
            for (name, case), us in values.items()]  # fmt: skip
    return pd.DataFrame(rows)


def test_a_six_joint_target_holds_on_the_paper_case_and_the_six_joint_arm():
    limit = TARGETS["sns-optimal"][6]
    table = _table({("sns-optimal", "paper"): limit - 1.0, ("sns-optimal", "n6"): limit + 0.5,
                    ("sns-optimal", "n12"): 1e6})  # fmt: skip
    rows = targets_table(table).set_index("target")
    assert bool(rows.loc["sns-optimal median step, paper", "met"]) is True
    assert bool(rows.loc["sns-optimal median step, n6", "met"]) is False
    assert rows.loc["sns-optimal median step, n6", "measured"] == f"{limit + 0.5:.1f} us"
    assert not any("n12" in t for t in rows.index)  # no target at n = 12


def test_a_large_arm_target_is_checked_on_its_own_size_only():
    table = _table({("hqp", "n48"): 150.0, ("hqp", "paper"): 10.0, ("hqp", "n6"): 11.0})
    rows = targets_table(table).set_index("target")
    assert rows.loc["hqp median step, n48", "limit"] == f"<= {TARGETS['hqp'][48]:g} us"
    assert {"hqp median step, paper", "hqp median step, n6", "hqp median step, n48"} <= set(
        rows.index
    )
