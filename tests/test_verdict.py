"""The verdict (metrics/verdict.py) on hand-made tables where it and the old rule (success rates
of every level, then median times) disagree; every expectation computed by hand."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from hqp_compare.metrics.sweep import Axis, ranking, ranking_wide
from hqp_compare.metrics.verdict import (
    ALPHA,
    MIN_PAIRED_CASES,
    RELATIVE_TOLERANCE,
    holm,
    paired_test,
)
from hqp_compare.schema import RUN_COLUMNS, RUN_SCHEMA, TASK_COLUMNS, TASK_SCHEMA

NAN = np.nan
H, STEPS = 1.0, 1000  # T = H / steps = 1 ms
FAILED = "failed"
SCALE = "limits.velocity_scale"

#: One run: per level (charged time, or NaN when unconverged; disturbed steps, or None when
#: not checked), or FAILED.
Run = tuple[tuple[float, int | None], ...] | str


def tables(
    spec: dict[str, list[Run]],
    *,
    steps: int = STEPS,
    frozen: dict[str, set[int]] | None = None,
    extra: dict[str, object] | None = None,
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """tasks and runs of ``spec`` (strategy -> its runs, case ``c<i>`` for the i-th), with the
    priority-check columns; ``frozen``: strategy -> indices of its frozen runs; ``extra``:
    columns given to every row (a sweep point)."""
    frozen, extra = frozen or {}, extra or {}
    tasks, runs = [], []
    for strategy, cases in spec.items():
        for i, run in enumerate(cases):
            case, failed = f"c{i:02d}", run == FAILED
            levels = [] if failed else run
            n_levels = len(next(r for r in cases if r != FAILED))
            for k in range(n_levels):
                t, d = (NAN, None) if failed else levels[k]
                tasks.append({"case": case, "strategy": strategy, "task": f"t{k + 1}",
                              "priority": k + 1, "converged": not math.isnan(t),
                              "convergence_time": t, "rise_steps": None if failed else 0,
                              "disturbed_steps": d, **extra})  # fmt: skip
            runs.append({"case": case, "strategy": strategy,
                         "status": "error" if failed else "ok", "steps": steps,
                         "failed_steps": 0, "error": "boom" if failed else "",
                         "frozen": i in frozen.get(strategy, set()), **extra})  # fmt: skip
    task_frame = pd.DataFrame(tasks, columns=[*TASK_COLUMNS, *extra])
    run_frame = pd.DataFrame(runs, columns=[*RUN_COLUMNS, *extra])
    return (task_frame.astype({c.name: c.dtype for c in TASK_SCHEMA}),
            run_frame.astype({c.name: c.dtype for c in RUN_SCHEMA}))  # fmt: skip


def ranks(rank: pd.DataFrame) -> dict[str, int]:
    return dict(zip(rank["variant"], rank["rank"], strict=True))


def why(rank: pd.DataFrame, variant: str) -> str:
    return str(rank.loc[rank["variant"] == variant, "why"].item())


def level(*pairs: tuple[float, int | None]) -> tuple[tuple[float, int | None], ...]:
    return pairs


def test_constants_are_the_documented_ones():
    assert (ALPHA, MIN_PAIRED_CASES, RELATIVE_TOLERANCE) == (0.05, 10, 0.05)


def test_a_faster_strategy_disturbed_at_priority_1_ranks_below(tmp_path):
    # the paper case: clip's primary is disturbed (its error rises) and converges first; the
    # old rule (equal success, then the lower median) put clip first
    spec = {"clip": [level((0.10, 158), (0.50, 0))],
            "alpha": [level((0.13, 0), (0.82, 0))],
            "hqp": [level((0.11, 0), (0.36, 0))]}  # fmt: skip
    rank = ranking(*tables(spec), [], H, order=["clip", "alpha", "hqp"])
    # hqp vs alpha on one case: 0.13 - 0.11 = 0.02 > max(1 ms, 5 % of 0.13 = 6.5 ms)
    assert ranks(rank) == {"hqp": 1, "alpha": 2, "clip": 3}
    assert rank["variant"].tolist() == ["hqp", "alpha", "clip"]
    assert why(rank, "clip").endswith(
        "behind hqp at priority 1: disturbed in 1/1 runs (hqp: disturbed in 0/1 runs)"
    )
    assert why(rank, "hqp") == (
        "priority 1: undisturbed in 1/1, converged 1/1, median 0.11 s; "
        "priority 2: undisturbed in 1/1, converged 1/1, median 0.36 s"
    )
    assert why(rank, "alpha").endswith(
        "behind hqp at priority 1: slower, median 0.13 s "
        "against 0.11 s, beyond the 0.0065 s tolerance"
    )
    clip = rank[rank["variant"] == "clip"].iloc[0]
    assert clip["undisturbed_p1"] == 0 and clip["success_p1"] == 1 and clip["cases_p1"] == 1
    assert clip["t_median_s_p1"] == 0.10


def test_one_disturbed_run_in_twelve_ranks_below_none_even_much_faster():
    fast = [level((0.1, 3 if i == 0 else 0)) for i in range(12)]
    slow = [level((0.5, 0)) for _ in range(12)]
    rank = ranking(*tables({"fast": fast, "slow": slow}), [], H, order=["fast", "slow"])
    assert ranks(rank) == {"slow": 1, "fast": 2}
    assert why(rank, "fast").endswith(
        "behind slow at priority 1: disturbed in 1/12 runs (slow: disturbed in 0/12 runs)"
    )
    assert rank.loc[rank["variant"] == "fast", "undisturbed_p1"].item() == 11


def test_success_is_an_exact_count_and_keys_go_level_by_level():
    # 11/12 against 12/12: Wilson bands overlap widely, yet 11 ranks below 12, however fast
    almost = [level((NAN if i == 0 else 0.1, 0)) for i in range(12)]
    always = [level((0.5, 0)) for _ in range(12)]
    rank = ranking(*tables({"almost": almost, "always": always}), [], H)
    assert ranks(rank) == {"always": 1, "almost": 2}
    assert why(rank, "almost").endswith(
        "behind always at priority 1: converged 11/12 (always: converged 12/12)"
    )
    # the old rule compared the success of every level before any time: "second" (level 2
    # converged) first; the verdict decides on level 1's time before level 2's success
    first = [level((0.1, 0), (NAN, 0))]
    second = [level((0.5, 0), (0.6, 0))]
    rank = ranking(*tables({"first": first, "second": second}), [], H)
    assert ranks(rank) == {"first": 1, "second": 2}


def _twelve() -> np.ndarray:
    return 0.3 + 0.01 * np.arange(1, 13)


def test_paired_times_tie_on_noise_and_a_clearly_faster_one_wins():
    c = np.arange(1, 13)
    base = _twelve()
    noise = 0.002 * c * np.where(c % 2 == 0, 1, -1)  # A - B: ranks 1, 3, ..., 11 positive
    spec = {"A": [level((t, 0)) for t in base],
            "B": [level((t, 0)) for t in base + noise],
            "C": [level((t, 0)) for t in base - 0.05 - 0.001 * c]}  # fmt: skip
    # A vs B: W+ = 1 + 3 + ... + 11 = 36, W- = 42, far above 13 (the 5 % critical value at
    # n = 12): a tie. C vs A and C vs B: 12 of 12 differences negative, exact p = 2 / 2^12;
    # Holm over 3 pairs: 3 * 2 / 4096 = 0.0015 < 0.05
    rank = ranking(*tables(spec), [], H, order=["A", "B", "C"])
    assert ranks(rank) == {"C": 1, "A": 2, "B": 2}
    assert rank["variant"].tolist() == ["C", "A", "B"]
    assert "behind C at priority 1: slower, median 0.365 s against " in why(rank, "A")
    assert why(rank, "A").endswith("s (Wilcoxon, p = 0.0015 after Holm over 3 pair(s))")


def test_holm_correction_turns_a_win_into_a_tie():
    c = np.arange(1, 11)
    base = 0.3 + 0.01 * c
    slower = np.where(c == 5, -0.05, 0.01 * c)  # A - B < 0 but at c = 5 (rank 5)
    wobble = 0.001 * c * np.where(c % 2 == 0, 1, -1)
    a = [level((t, 0)) for t in base]
    b = [level((t, 0)) for t in base + slower]
    # A vs B alone: T = 5 at n = 10, exact p = 2 * 10 / 1024 = 0.0195 < 0.05: A wins
    assert ranks(ranking(*tables({"A": a, "B": b}), [], H)) == {"A": 1, "B": 2}
    # with C (A +- noise): C vs A, T = 25, p ~ 0.85; C vs B, again T = 5, p = 0.0195; Holm over
    # 3 pairs: 3 * 0.0195 = 0.059 >= 0.05 for the smallest, so no pair differs
    spec = {"A": a, "B": b, "C": [level((t, 0)) for t in base + wobble]}
    assert ranks(ranking(*tables(spec), [], H)) == {"A": 1, "B": 1, "C": 1}


def test_holm_and_the_paired_test_by_hand():
    assert holm([0.01, 0.04, 0.03]).tolist() == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.5]).tolist() == [0.5] and holm([0.4, 0.9]).tolist() == [0.8, 0.9]
    p, name, median = paired_test(np.array([-0.1, -0.2, -0.3, -0.4, -0.5, 0.0]), 0.001)
    assert (p, name, median) == (pytest.approx(2 / 32), "sign test", pytest.approx(-0.3))
    assert paired_test(np.array([0.0, 1e-4, -1e-4]), 0.001)[:2] == (1.0, "no differing case")


def test_few_cases_tie_within_the_tolerance():
    three = {name: [level((t, 0))] * 3 for name, t in
             (("A", 0.50), ("B", 0.52), ("C", 0.60))}  # fmt: skip
    # 0.02 <= 5 % of 0.52 = 0.026: A, B tie; C is 0.10 and 0.08 beyond 0.030 of both
    assert ranks(ranking(*tables(three), [], H)) == {"A": 1, "B": 1, "C": 3}
    # T = 10 ms (100 steps) dominates 5 % of small times: 0.009 ties, 0.02 and 0.011 do not
    small = {name: [level((t, 0))] * 3 for name, t in
             (("A", 0.020), ("B", 0.029), ("D", 0.040))}  # fmt: skip
    rank = ranking(*tables(small, steps=100), [], H)
    assert ranks(rank) == {"A": 1, "B": 1, "D": 3}
    assert why(rank, "D").endswith("beyond the 0.01 s tolerance")


def test_ties_need_not_be_transitive():
    # A-B: 0.02 <= 0.026, B-C: 0.025 <= 0.02725, A-C: 0.045 > 0.02725: only A beats C
    spec = {name: [level((t, 0))] * 2 for name, t in (("A", 0.50), ("B", 0.52), ("C", 0.545))}
    rank = ranking(*tables(spec), [], H)
    assert ranks(rank) == {"A": 1, "B": 1, "C": 2}
    assert why(rank, "C").endswith(
        "behind A at priority 1: slower, median 0.545 s against "
        f"0.5 s, beyond the {0.05 * 0.545:.3g} s tolerance"
    )


def test_without_the_priority_check_the_rank_rests_on_success_and_time():
    spec = {"clip": [level((0.10, 158))] * 2, "hqp": [level((0.20, 0))] * 2}
    tasks, runs = tables(spec)
    for unchecked in (tasks.drop(columns="disturbed_steps"),  # an old folder
                      tasks.assign(disturbed_steps=tasks["disturbed_steps"].where(
                          tasks["strategy"] == "hqp"))):  # one finished run unchecked  # fmt: skip
        rank = ranking(unchecked, runs.drop(columns="frozen"), [], H)
        assert ranks(rank) == {"clip": 1, "hqp": 2}
        assert rank["undisturbed_p1"].isna().all()
        assert why(rank, "clip") == "priority not checked; priority 1: converged 2/2, median 0.1 s"
        assert why(rank, "hqp").startswith("priority not checked; ")


def test_a_failed_run_counts_as_disturbed():
    spec = {"A": [FAILED, level((0.1, 0)), level((0.1, 0))], "B": [level((0.3, 0))] * 3}
    rank = ranking(*tables(spec), [], H)
    assert ranks(rank) == {"B": 1, "A": 2}
    assert why(rank, "A") == (
        "priority 1: undisturbed in 2/3, converged 2/3, median 0.1 s; failed (counted "
        "disturbed, unconverged) in 1/3 runs; behind B at priority 1: disturbed in 1/3 runs "
        "(B: disturbed in 0/3 runs)"
    )


def test_a_frozen_run_is_unconverged_and_named():
    spec = {"alpha": [level((NAN, 0)), level((0.2, 0)), level((0.2, 0))],
            "sns": [level((0.25, 0))] * 3}  # fmt: skip
    rank = ranking(*tables(spec, frozen={"alpha": {0}}), [], H, order=["alpha", "sns"])
    assert ranks(rank) == {"sns": 1, "alpha": 2}
    assert why(rank, "alpha") == (
        "priority 1: undisturbed in 3/3, converged 2/3, median 0.2 s; frozen (no motion) in 1/3"
        " runs; behind sns at priority 1: converged 2/3 (sns: converged 3/3)"
    )
    assert "frozen" not in why(rank, "sns")


def test_a_level_of_several_tasks_and_a_missing_level():
    tasks, runs = tables({"A": [level((0.1, 0), (0.2, 2))], "B": [level((0.1, 0), (0.3, 0))]})
    second = tasks[tasks["priority"] == 2].assign(task="t2b", convergence_time=[0.4, 0.35])
    rank = ranking(pd.concat([tasks, second], ignore_index=True), runs, [], H)
    # level 2 of A: disturbed (2 steps, both tasks), converged at 0.4; of B: kept, at 0.35
    assert ranks(rank) == {"B": 1, "A": 2}
    assert rank["t_median_s_p2"].tolist() == [0.35, 0.4]
    assert why(rank, "A").endswith("behind B at priority 2: disturbed in 1/1 runs "
                                   "(B: disturbed in 0/1 runs)")  # fmt: skip
    # a level one variant lacks ranks it last on that level's keys
    lacking = tasks[~((tasks["strategy"] == "B") & (tasks["priority"] == 2))]
    rank = ranking(lacking, runs, [], H)
    assert ranks(rank) == {"A": 1, "B": 2}
    assert why(rank, "B").endswith("priority 2: no result; behind A at priority 2: no result "
                                   "at priority 2")  # fmt: skip


def test_sweep_points_are_ranked_independently():
    axes = [Axis(SCALE, (0.5, 1.0))]
    tight = tables({"clip": [level((0.1, 40))] * 2, "hqp": [level((0.2, 0))] * 2},
                   extra={SCALE: 0.5})  # fmt: skip
    loose = tables({"clip": [level((0.1, 0))] * 2, "hqp": [level((0.2, 0))] * 2},
                   extra={SCALE: 1.0})  # fmt: skip
    tasks, runs = (pd.concat(pair, ignore_index=True) for pair in zip(tight, loose, strict=True))
    rank = ranking(tasks, runs, axes, H, order=["hqp", "clip"])
    assert rank[[SCALE, "rank", "variant"]].values.tolist() == [
        [0.5, 1, "hqp"], [0.5, 2, "clip"], [1.0, 1, "clip"], [1.0, 2, "hqp"]
    ]  # fmt: skip
    wide = ranking_wide(rank, axes, order=["hqp", "clip"])
    assert list(wide.columns) == [SCALE, "hqp", "clip"]
    assert wide.values.tolist() == [[0.5, 1, 2], [1.0, 2, 1]]
    # a point without the check (an older run of it) does not change the other's verdict
    old = tasks.assign(disturbed_steps=tasks["disturbed_steps"].where(tasks[SCALE] == 0.5))
    rank = ranking(old, runs, axes, H)
    assert rank[[SCALE, "rank", "variant"]].values.tolist() == [
        [0.5, 1, "hqp"], [0.5, 2, "clip"], [1.0, 1, "clip"], [1.0, 2, "hqp"]
    ]  # fmt: skip
    at_one = rank[rank[SCALE] == 1.0]
    assert at_one["why"].str.startswith("priority not checked").all()
    assert not rank.loc[rank[SCALE] == 0.5, "why"].str.contains("not checked").any()


def test_the_suite_report_ranks_with_reasons_in_the_scenario_order(tmp_path):
    from hqp_compare.reporting.suite_report import write_suite_report

    spec = {"zeta": [level((0.2, 0))] * 3, "alpha": [level((0.2, 0))] * 3,
            "clip": [level((0.1, 5))] * 3}  # fmt: skip
    manifest = {
        "scenario": {
            "name": "handmade",
            "cases": 3,
            "settings": {"horizon": H},
            "strategies": [{"label": s} for s in ("zeta", "clip", "alpha")],
        }
    }
    agg = write_suite_report(tmp_path, *tables(spec), manifest, H, figures=False)
    # zeta and alpha tie (listed in the scenario's order, not by name); clip is disturbed
    assert agg["ranking"][["rank", "variant"]].values.tolist() == [
        [1, "zeta"], [1, "alpha"], [3, "clip"]
    ]  # fmt: skip
    written = pd.read_csv(tmp_path / "aggregate_ranking.csv")
    assert written["rank"].tolist() == [1, 1, 3] and written["why"].notna().all()
    lines = (tmp_path / "report.md").read_text().splitlines()
    i = next(i for i, line in enumerate(lines) if line.startswith("## Ranking of the strategies"))
    assert [c.strip() for c in lines[i + 2].strip("|").split("|")][:3] == [
        "rank", "strategy", "undisturbed_p1"
    ]  # fmt: skip
    bullets = [line for line in lines[i:] if line.startswith("- rank ")]
    assert bullets[0].startswith("- rank 1, zeta: priority 1: undisturbed in 3/3")
    assert bullets[2] == ("- rank 3, clip: priority 1: undisturbed in 0/3, converged 3/3, median "
                          "0.1 s; behind zeta at priority 1: disturbed in 3/3 runs (zeta: "
                          "disturbed in 0/3 runs)")  # fmt: skip


def test_a_strategy_leaving_the_box_ranks_below_every_one_keeping_it():
    # unconstrained keeps every priority and is fastest, but its commands leave the box: no
    # robot executes them; among the two that keep the box the usual keys decide
    spec = {"unconstrained": [level((0.05, 0), (0.2, 0))],
            "clip": [level((0.4, 9), (0.9, 0))],
            "alpha": [level((0.13, 0), (0.8, 0))]}  # fmt: skip
    tasks, runs = tables(spec)
    runs["max_bound_violation"] = np.where(runs["strategy"] == "unconstrained", 308.0, 0.0)
    rank = ranking(tasks, runs, [], H, order=["unconstrained", "clip", "alpha"])
    assert ranks(rank) == {"alpha": 1, "clip": 2, "unconstrained": 3}
    assert why(rank, "unconstrained").startswith("left the box in 1/1 runs (by up to 308)")
    assert "behind alpha: left the joint-velocity box in 1/1 runs" in why(rank, "unconstrained")
    # a violation within the solver tolerance is no violation
    runs["max_bound_violation"] = np.where(runs["strategy"] == "unconstrained", 1e-9, 0.0)
    rank = ranking(tasks, runs, [], H, order=["unconstrained", "clip", "alpha"])
    assert ranks(rank)["unconstrained"] == 1
