"""Runs recorded not applicable (metrics/applicability.py): named in the reports, left out of
the ranking with a note, never counted as failed nor charged in the aggregates."""

from __future__ import annotations

import pandas as pd
from test_verdict import SCALE, H, level, ranks, tables

from hqp_compare.metrics.aggregate import aggregate
from hqp_compare.metrics.applicability import not_applicable_lines, unranked_note
from hqp_compare.metrics.sweep import Axis, ranking, sweep_tables

REASON = ("not applicable: strategy 'plugin' takes no inequality rows (handles_inequalities = "
          "False) and the case has inequality tasks ['disc']")  # fmt: skip


def _mark(runs: pd.DataFrame, strategy: str, cases: list[str]) -> pd.DataFrame:
    """``runs`` with ``strategy``'s runs on ``cases`` recorded n/a, as the runner does."""
    where = (runs["strategy"] == strategy) & runs["case"].isin(cases)
    out = runs.copy()
    out.loc[where, "status"], out.loc[where, "error"] = "n/a", REASON
    return out


def _spec() -> dict:
    # plugin would be fastest and undisturbed on its one applicable case
    return {"hqp": [level((0.3, 0))] * 3, "clip": [level((0.1, 4))] * 3,
            "plugin": [level((0.01, 0))] * 3}  # fmt: skip


def test_a_variant_with_n_a_runs_is_left_out_and_the_others_keep_every_case():
    tasks, runs = tables(_spec())
    runs = _mark(runs, "plugin", ["c00", "c01"])
    rank = ranking(tasks, runs, [], H, order=["hqp", "clip", "plugin"])
    alone = ranking(*tables({k: v for k, v in _spec().items() if k != "plugin"}), [], H,
                    order=["hqp", "clip"])  # fmt: skip
    assert ranks(rank) == ranks(alone) == {"hqp": 1, "clip": 2}
    assert rank["cases_p1"].tolist() == [3, 3]  # not cut to the plugin's one case
    assert unranked_note(runs) == ["not ranked: plugin (not applicable on 2/3 of its cases; "
                                   "neither failed nor counted)"]  # fmt: skip
    assert not_applicable_lines(runs) == [
        "not applicable: strategy plugin on 2 case(s) c00, c01 (strategy 'plugin' takes no "
        "inequality rows (handles_inequalities = False) and the case has inequality tasks "
        "['disc'])"
    ]


def test_n_a_runs_are_not_failed_nor_charged_in_the_aggregates():
    tasks, runs = tables(_spec())
    runs = _mark(runs, "plugin", ["c00", "c01"])
    agg = aggregate(tasks, runs, H)
    plugin = agg["strategies"].set_index("strategy").loc["plugin"]
    assert plugin["runs"] == 1 and plugin["failed_runs"] == 0
    level1 = agg["levels"].set_index("strategy").loc["plugin"]
    assert level1["runs"] == 1 and level1["success_rate"] == 1.0  # n/a not charged at H
    swept = sweep_tables(tasks, runs, [], H)["strategies"].set_index("variant")
    assert swept.loc["plugin", "failed_runs"] == 0 and swept.loc["plugin", "runs"] == 1


def test_a_sweep_leaves_the_variant_out_only_where_it_is_n_a():
    parts = [tables(_spec(), extra={SCALE: v}) for v in (0.5, 1.0)]
    tasks = pd.concat([p[0] for p in parts], ignore_index=True)
    runs = pd.concat([p[1] for p in parts], ignore_index=True)
    runs.loc[runs[SCALE] == 0.5] = _mark(runs[runs[SCALE] == 0.5], "plugin", ["c00"])
    rank = ranking(tasks, runs, [Axis(SCALE, (0.5, 1.0))], H, order=["hqp", "clip", "plugin"])
    at = {v: ranks(rank[rank[SCALE] == v]) for v in (0.5, 1.0)}
    assert at[0.5] == {"hqp": 1, "clip": 2}
    assert at[1.0] == {"plugin": 1, "hqp": 2, "clip": 3}
    named = runs.assign(variant=runs["strategy"])
    assert unranked_note(named, [SCALE, "variant"]) == [
        "limits.velocity_scale = 0.5: not ranked: plugin (not applicable on 1/3 of its cases; "
        "neither failed nor counted)"
    ]


def test_the_suite_report_names_them_and_counts_no_failure(tmp_path):
    from hqp_compare.reporting.suite_report import write_suite_report

    tasks, runs = tables(_spec())
    runs = _mark(runs, "plugin", ["c00", "c01", "c02"])
    manifest = {"scenario": {"name": "handmade", "cases": 3, "settings": {"horizon": H},
                             "strategies": [{"label": s} for s in _spec()]}}  # fmt: skip
    agg = write_suite_report(tmp_path, tasks, runs, manifest, H, figures=False)
    assert "plugin" not in set(agg["ranking"]["variant"])
    text = (tmp_path / "report.md").read_text()
    assert "failed runs: 0; not applicable: 3" in text
    assert "- not ranked: plugin (not applicable on 3/3 of its cases" in text
    lines = text.splitlines()
    i = lines.index("## Not applicable (left out of the ranking and the aggregates, not failed)")
    assert lines[i + 2].startswith("- not applicable: strategy plugin on 3 case(s) c00, c01, c02 ")
    j = lines.index("## Failed runs")
    assert lines[j + 2] == "none"


def test_the_single_case_report_names_them(tmp_path):
    from hqp_compare.reporting.markdown import write_run_report

    tasks, runs = tables({k: v[:1] for k, v in _spec().items()})
    runs = _mark(runs, "plugin", ["c00"])
    manifest = {"scenario": {"name": "one", "cases": 1, "settings": {"horizon": H},
                             "strategies": [{"label": s} for s in _spec()]}}  # fmt: skip
    lines = write_run_report(tmp_path, tasks, runs, manifest, []).read_text().splitlines()
    i = lines.index("## Not applicable (left out of the ranking and the aggregates, not failed)")
    assert lines[i + 2].startswith("- not applicable: strategy plugin on 1 case(s) c00 (")
    runs["status"] = "ok"
    text = write_run_report(tmp_path, tasks, runs, manifest, []).read_text()
    assert "Not applicable" not in text
