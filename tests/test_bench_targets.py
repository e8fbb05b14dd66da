"""The bench's targets table: each limit checked on every case it names."""

from __future__ import annotations

import pandas as pd

from hqp_compare.bench.benchmark import (
    BENCH_COLUMNS,
    PAPER_TARGETS,
    TARGETS,
    WHOLE_STEP_TARGETS,
    targets_table,
)
from hqp_compare.bench.peers import PEERS


def _table(values: dict[tuple[str, str], float], **columns: dict[tuple[str, str], float]
           ) -> pd.DataFrame:  # fmt: skip
    """Rows of ``(strategy, case) -> strategy median [us]`` with every bench column (NaN, or
    the whole step at 1.5x the strategy's, or as ``columns`` give: column -> values)."""
    rows = []
    for (name, case), us in values.items():
        row: dict[str, object] = {c.name: float("nan") for c in BENCH_COLUMNS}
        robot = case if case in ("panda", "talos") else "planar"
        row.update(case=case, robot=robot, strategy=name, peer=name in PEERS,
                   strategy_median_us=us, step_median_us=1.5 * us)  # fmt: skip
        for column, by_key in columns.items():
            if (name, case) in by_key:
                row[column] = by_key[(name, case)]
        rows.append(row)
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


def test_the_cold_and_p99_targets_of_hqp_read_their_own_columns():
    (_, _, _, cold_limit), (_, _, _, p99_limit) = PAPER_TARGETS
    table = _table({("hqp", "paper"): 8.0},
                   cold_median_us={("hqp", "paper"): cold_limit + 1.0},
                   strategy_p99_us={("hqp", "paper"): p99_limit - 1.0})  # fmt: skip
    rows = targets_table(table).set_index("target")
    cold = rows.loc["hqp cold median step (independent problems), paper"]
    assert cold["measured"] == f"{cold_limit + 1.0:.1f} us" and not bool(cold["met"])
    assert bool(rows.loc["hqp p99 step, paper", "met"]) is True


def test_a_whole_step_target_holds_for_every_bounded_strategy_only():
    limit = WHOLE_STEP_TARGETS["panda"]
    # unconstrained is not bounded: its step does not count
    table = _table({("weighted", "panda"): 10.0, ("hqp", "panda"): 12.0,
                    ("unconstrained", "panda"): 100.0},
                   step_median_us={("weighted", "panda"): limit - 1.0,
                                   ("hqp", "panda"): limit + 2.0,
                                   ("unconstrained", "panda"): 10 * limit})  # fmt: skip
    row = targets_table(table).set_index("target").loc[
        "whole step median, panda, every bounded strategy"]
    assert not bool(row["met"])
    assert row["measured"] == f"{limit + 2.0:.1f} us (hqp; 1 of 2 met)"


def test_our_whole_step_is_compared_with_the_peers_on_the_same_case():
    table = _table({("weighted", "panda"): 3.0, ("placo", "panda"): 3.0},
                   step_median_us={("weighted", "panda"): 20.0, ("placo", "panda"): 50.0})
    rows = targets_table(table).set_index("target")
    row = rows.loc["weighted whole step / placo's, panda"]
    assert row["measured"] == "0.40" and bool(row["met"])
    assert not any("hqp whole step / placo" in t for t in rows.index)  # no hqp row timed
