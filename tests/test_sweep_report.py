"""Sweep tables, ranking and report on a hand-made sweep with hand-computed answers."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from hqp_compare.errors import ResultsError
from hqp_compare.metrics.sweep import (
    Axis,
    axes_from_manifest,
    partial_points,
    ranking,
    ranking_wide,
    sweep_tables,
    wilson,
)
from hqp_compare.reporting.sweep_report import _positions, write_sweep_report
from hqp_compare.schema import RUN_COLUMNS, RUN_SCHEMA, TASK_COLUMNS, TASK_SCHEMA

NAN = np.nan
H = 1.0
SCALE, SOLVER = "limits.velocity_scale", "strategies.hqp.solver"
AXES = [Axis(SCALE, (0.5, 1.0)), Axis(SOLVER, ("daqp", "osqp"), "hqp")]
MANIFEST = {
    "scenario": {
        "name": "handmade-sweep",
        "cases": 2,
        "seed": 3,
        "strategies": [{"label": "alpha"}, {"label": "hqp"}],
        "settings": {"horizon": H},
        "sweep": {
            "axes": [
                {"key": SCALE, "values": [0.5, 1.0], "strategy": None},
                {"key": SOLVER, "values": ["daqp", "osqp"], "strategy": "hqp"},
            ],
            "points": 2,
        },
    }
}

#: (scale, strategy, solver, case) -> times of (t1, t2a, t2b) (NaN: not converged), their rise
#: steps and the run's median step time [us]; None for a failed run. Priority 1 is task t1,
#: priority 2 the level of t2a and t2b (converged when both are, at the later time).
RUNS = {
    (0.5, "alpha", None, "c1"): ((0.1, 0.2, 0.4), (0, 1, 0), 10.0),
    (0.5, "alpha", None, "c2"): ((0.3, 0.1, NAN), (2, 0, 0), 20.0),
    (0.5, "hqp", "daqp", "c1"): ((0.2, 0.3, 0.3), (0, 0, 0), 40.0),
    (0.5, "hqp", "daqp", "c2"): ((0.2, 0.5, 0.6), (1, 0, 0), 50.0),
    (0.5, "hqp", "osqp", "c1"): None,
    (0.5, "hqp", "osqp", "c2"): ((0.1, 0.2, 0.1), (0, 0, 3), 30.0),
    (1.0, "alpha", None, "c1"): ((0.1, 0.1, 0.2), (0, 0, 0), 12.0),
    (1.0, "alpha", None, "c2"): ((0.1, 0.3, 0.2), (0, 0, 0), 14.0),
    (1.0, "hqp", "daqp", "c1"): ((0.1, 0.2, 0.1), (0, 0, 0), 44.0),
    (1.0, "hqp", "daqp", "c2"): ((0.1, 0.3, 0.3), (0, 0, 0), 46.0),
    (1.0, "hqp", "osqp", "c1"): ((0.05, 0.1, 0.1), (0, 0, 0), 60.0),
    (1.0, "hqp", "osqp", "c2"): ((0.05, 0.1, 0.05), (0, 0, 0), 80.0),
}


@pytest.fixture
def sweep() -> tuple[pd.DataFrame, pd.DataFrame]:
    """The tables of :data:`RUNS` with the swept columns as the runner writes them."""
    tasks, runs = [], []
    for (scale, strategy, solver, case), run in RUNS.items():
        swept = {SCALE: scale, SOLVER: solver if solver is not None else pd.NA}
        names, priorities = ("t1", "t2a", "t2b"), (1, 2, 2)
        for k, (task, priority) in enumerate(zip(names, priorities, strict=True)):
            t = NAN if run is None else run[0][k]
            rise = pd.NA if run is None else run[1][k]
            tasks.append({"case": case, "strategy": strategy, "task": task, "priority": priority,
                          "converged": not math.isnan(t), "convergence_time": t,
                          "rise_steps": rise, "inversion_steps": 0 if run else pd.NA,
                          **swept})  # fmt: skip
        runs.append({"case": case, "strategy": strategy, "status": "error" if run is None else "ok",
                     "steps": 100, "failed_steps": 0,
                     "step_time_median_us": NAN if run is None else run[2],
                     "error": "RuntimeError: boom" if run is None else "", **swept})  # fmt: skip
    dtypes = {SCALE: "float64", SOLVER: "string"}
    tasks_frame = pd.DataFrame(tasks, columns=[*TASK_COLUMNS, SCALE, SOLVER]).astype(
        {**{c.name: c.dtype for c in TASK_SCHEMA}, **dtypes}
    )
    runs_frame = pd.DataFrame(runs, columns=[*RUN_COLUMNS, SCALE, SOLVER]).astype(
        {**{c.name: c.dtype for c in RUN_SCHEMA}, **dtypes}
    )
    return tasks_frame, runs_frame


def _row(frame: pd.DataFrame, **keys) -> pd.Series:
    mask = np.logical_and.reduce([frame[k] == v for k, v in keys.items()])
    assert mask.sum() == 1, keys
    return frame[mask].iloc[0]


def _wilson_closed_form(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson's interval in the form (k + z^2/2 -+ z sqrt(k (n - k) / n + z^2 / 4)) / (n + z^2)."""
    half = z * math.sqrt(k * (n - k) / n + z**2 / 4)
    return (k + z**2 / 2 - half) / (n + z**2), (k + z**2 / 2 + half) / (n + z**2)


def test_wilson_band_against_its_closed_form():
    k, n = np.array([0, 1, 3, 7, 10]), np.array([10, 2, 4, 9, 10])
    lo, hi = wilson(k, n)
    for i in range(len(k)):
        assert (lo[i], hi[i]) == pytest.approx(_wilson_closed_form(int(k[i]), int(n[i])))
    assert lo[0] == pytest.approx(0.0, abs=1e-15) and hi[-1] == pytest.approx(1.0)
    assert (lo[1], hi[1]) == pytest.approx((0.0945, 0.9055), abs=1e-4)  # textbook value of 1/2
    lo, hi = wilson(np.array([0]), np.array([0]))
    assert np.isnan(lo[0]) and np.isnan(hi[0])


def test_axes_from_the_manifest():
    assert axes_from_manifest(MANIFEST) == AXES
    assert axes_from_manifest({"scenario": {}}) == []
    with pytest.raises(ResultsError, match="malformed sweep axis"):
        axes_from_manifest({"scenario": {"sweep": {"axes": [{"values": [1]}]}}})


def test_levels_per_point_variant_and_priority(sweep):
    tasks, runs = sweep
    levels = sweep_tables(tasks, runs, AXES, H)["levels"]
    variants = ["alpha", "hqp[solver=daqp]", "hqp[solver=osqp]"]
    assert levels[[SCALE, "variant", "priority"]].values.tolist() == [
        [s, v, p] for s in (0.5, 1.0) for v in variants for p in (1, 2)
    ]
    assert levels[SCALE].dtype == "float64" and levels[SOLVER].dtype == "string"
    assert levels.loc[levels["strategy"] == "alpha", SOLVER].isna().all()
    assert (levels.loc[levels["variant"] == "hqp[solver=osqp]", SOLVER] == "osqp").all()

    # alpha at 0.5, level 2: c1 both tasks converged (0.2, 0.4) -> 0.4; c2 t2b did not -> H
    a2 = _row(levels, **{SCALE: 0.5, "variant": "alpha", "priority": 2})
    assert a2["runs"] == 2 and a2["success_rate"] == 0.5
    assert (a2["success_lo"], a2["success_hi"]) == pytest.approx(_wilson_closed_form(1, 2))
    assert a2["t_median_s"] == pytest.approx(0.7)  # median of [0.4, 1.0]
    assert a2["t_q25_s"] == pytest.approx(0.55) and a2["t_q75_s"] == pytest.approx(0.85)
    assert a2["rise_rate"] == 0.5  # c1: 1 + 0 rises, c2: 0 + 0
    a1 = _row(levels, **{SCALE: 0.5, "variant": "alpha", "priority": 1})
    assert a1["success_rate"] == 1.0 and a1["t_median_s"] == pytest.approx(0.2)
    assert a1["success_hi"] == pytest.approx(1.0)
    assert a1["success_lo"] == pytest.approx(_wilson_closed_form(2, 2)[0])

    # hqp/osqp at 0.5: the failed run c1 is unconverged (charged at H) and has no rise count
    o1 = _row(levels, **{SCALE: 0.5, "variant": "hqp[solver=osqp]", "priority": 1})
    assert o1["runs"] == 2 and o1["success_rate"] == 0.5
    assert o1["t_median_s"] == pytest.approx(0.55)  # median of [1.0, 0.1]
    assert o1["rise_rate"] == 0.0
    assert (o1["rise_lo"], o1["rise_hi"]) == pytest.approx(_wilson_closed_form(0, 1))
    o2 = _row(levels, **{SCALE: 0.5, "variant": "hqp[solver=osqp]", "priority": 2})
    assert o2["rise_rate"] == 1.0  # 1 of the 1 finished run, not 1 of 2
    assert o2["t_median_s"] == pytest.approx(0.6)  # median of [1.0, 0.2]


def test_strategies_per_point_and_variant(sweep):
    tasks, runs = sweep
    strategies = sweep_tables(tasks, runs, AXES, H)["strategies"]
    assert len(strategies) == 6
    a = _row(strategies, **{SCALE: 0.5, "variant": "alpha"})
    assert a["runs"] == 2 and a["failed_runs"] == 0
    assert a["step_time_median_us"] == 15.0
    assert (a["step_time_q25_us"], a["step_time_q75_us"]) == (12.5, 17.5)
    o = _row(strategies, **{SCALE: 0.5, "variant": "hqp[solver=osqp]"})
    assert o["runs"] == 2 and o["failed_runs"] == 1
    assert o["step_time_median_us"] == 30.0  # the failed run's NaN is skipped
    assert strategies["failed_runs"].sum() == 1


def test_marginal_tables_per_axis(sweep):
    tasks, runs = sweep
    tables = sweep_tables(tasks, runs, AXES, H)
    marginal = tables["axis_levels"]
    # a single scenario axis: its marginal is the per-point table
    scale = marginal[marginal["axis"] == SCALE].reset_index(drop=True)
    per_point = tables["levels"]
    assert scale["value"].tolist() == per_point[SCALE].tolist()
    assert np.allclose(scale["t_median_s"], per_point["t_median_s"])
    # the solver axis: hqp only, one line named after the strategy, pooled over both scales
    solver = marginal[marginal["axis"] == SOLVER]
    assert solver[["value", "variant", "priority"]].values.tolist() == [
        ["daqp", "hqp", 1], ["daqp", "hqp", 2], ["osqp", "hqp", 1], ["osqp", "hqp", 2]
    ]  # fmt: skip
    d1 = _row(solver, value="daqp", priority=1)
    assert d1["runs"] == 4 and d1["success_rate"] == 1.0
    assert d1["t_median_s"] == pytest.approx(0.15)  # [0.2, 0.2, 0.1, 0.1]
    assert d1["t_q25_s"] == pytest.approx(0.1) and d1["t_q75_s"] == pytest.approx(0.2)
    o1 = _row(solver, value="osqp", priority=1)
    assert o1["success_rate"] == 0.75 and o1["t_median_s"] == pytest.approx(0.075)
    steps = tables["axis_strategies"]
    o = _row(steps, axis=SOLVER, value="osqp")
    assert o["runs"] == 4 and o["failed_runs"] == 1
    assert o["step_time_median_us"] == 60.0  # [30, 60, 80]


def test_ranking_flips_between_points_and_ties_share_a_rank(sweep):
    tasks, runs = sweep
    rank = ranking(tasks, runs, AXES, H)
    # no priority check in these tables; 2 cases: times tie within max(T = H / 100 steps,
    # 5 % of the larger median). Keys (s1, t1, s2, t2) per point:
    # 0.5: osqp (1/2) loses to both on s1; alpha and daqp tie on s1 and t1 (0.2, 0.2), then
    #      daqp's s2 = 2/2 beats alpha's 1/2: daqp 1, alpha 2, osqp 3
    # 1.0: osqp's t1 = 0.05 beats 0.1 by more than max(0.01, 0.005); alpha and daqp tie on
    #      every key: osqp 1, alpha 2, daqp 2
    assert rank[[SCALE, "rank", "variant"]].values.tolist() == [
        [0.5, 1, "hqp[solver=daqp]"], [0.5, 2, "alpha"], [0.5, 3, "hqp[solver=osqp]"],
        [1.0, 1, "hqp[solver=osqp]"], [1.0, 2, "alpha"], [1.0, 2, "hqp[solver=daqp]"],
    ]  # fmt: skip
    assert list(rank.columns) == [SCALE, "rank", "variant", "strategy", SOLVER,
                                  "undisturbed_p1", "success_p1", "cases_p1", "t_median_s_p1",
                                  "undisturbed_p2", "success_p2", "cases_p2", "t_median_s_p2",
                                  "why"]  # fmt: skip
    alpha = _row(rank, **{SCALE: 0.5, "variant": "alpha"})
    assert alpha["success_p2"] == 1 and alpha["cases_p2"] == 2
    assert alpha["t_median_s_p2"] == pytest.approx(0.7) and pd.isna(alpha["undisturbed_p1"])
    assert alpha["why"].startswith("priority not checked; priority 1: converged 2/2")
    assert alpha["why"].endswith("behind hqp[solver=daqp] at priority 2: converged 1/2 "
                                 "(hqp[solver=daqp]: converged 2/2)")  # fmt: skip
    osqp = _row(rank, **{SCALE: 0.5, "variant": "hqp[solver=osqp]"})
    assert "failed (unconverged) in 1/2 runs" in osqp["why"]
    wide = ranking_wide(rank, AXES)
    assert list(wide.columns) == [SCALE, "alpha", "hqp[solver=daqp]", "hqp[solver=osqp]"]
    assert wide.values.tolist() == [[0.5, 2, 1, 3], [1.0, 2, 2, 1]]


def test_ranking_without_axes_and_with_a_missing_level(sweep):
    tasks, runs = sweep
    # a plain suite: the points at scale 1.0, solver column gone, hqp runs with daqp only
    keep = (tasks[SCALE] == 1.0) & (tasks[SOLVER].isna() | (tasks[SOLVER] == "daqp"))
    plain_tasks = tasks[keep].drop(columns=[SCALE, SOLVER])
    keep = (runs[SCALE] == 1.0) & (runs[SOLVER].isna() | (runs[SOLVER] == "daqp"))
    plain_runs = runs[keep].drop(columns=[SCALE, SOLVER])
    rank = ranking(plain_tasks, plain_runs, [], H)
    assert rank[["rank", "variant"]].values.tolist() == [[1, "alpha"], [1, "hqp"]]
    assert ranking_wide(rank, []).values.tolist() == [[1, 1]]
    # a variant lacking level 2 ranks after one that has it, at equal keys before
    no_level = plain_tasks[~((plain_tasks["strategy"] == "alpha") & (plain_tasks["priority"] == 2))]
    rank = ranking(no_level, plain_runs, [], H)
    assert rank[["rank", "variant"]].values.tolist() == [[1, "hqp"], [2, "alpha"]]
    assert pd.isna(_row(rank, variant="alpha")["success_p2"])
    assert _row(rank, variant="alpha")["why"].endswith("behind hqp at priority 2: no result at "
                                                       "priority 2")  # fmt: skip


def _without(frame: pd.DataFrame, **keys) -> pd.DataFrame:
    """``frame`` without the rows matching ``keys`` (a run an interrupted sweep did not save)."""
    return frame[~np.logical_and.reduce([frame[k] == v for k, v in keys.items()])]


#: The run of :data:`RUNS` left out of :func:`partial`.
UNSAVED = {SCALE: 1.0, "strategy": "alpha", "case": "c1"}


@pytest.fixture
def partial(sweep) -> tuple[pd.DataFrame, pd.DataFrame]:
    """:func:`sweep` without the run :data:`UNSAVED`: at 1.0, alpha has c2 only."""
    return tuple(_without(frame, **UNSAVED) for frame in sweep)


def test_a_partial_point_is_ranked_on_the_cases_every_variant_ran(sweep, partial):
    tasks, runs = partial
    # the per-point tables keep every run: daqp's level 2 at 1.0 is the median of 0.2 and 0.3
    levels = sweep_tables(tasks, runs, AXES, H)["levels"]
    assert _row(levels, **{SCALE: 1.0, "variant": "alpha", "priority": 2})["runs"] == 1
    d2 = _row(levels, **{SCALE: 1.0, "variant": "hqp[solver=daqp]", "priority": 2})
    assert d2["runs"] == 2 and d2["t_median_s"] == pytest.approx(0.25)
    # the ranking at 1.0 compares c2 only, where daqp and alpha both take 0.3 on level 2: a tie
    # (on unequal cases daqp's 0.25 would rank it before alpha); 0.5 is complete, unchanged
    rank = ranking(tasks, runs, AXES, H)
    assert ranking_wide(rank, AXES).values.tolist() == [[0.5, 2, 1, 3], [1.0, 2, 2, 1]]
    assert _row(rank, **{SCALE: 1.0, "variant": "hqp[solver=daqp]"})["t_median_s_p2"] == 0.3
    left = partial_points(tasks, AXES)
    assert list(left.columns) == [SCALE, "cases", "compared", "missing"]
    assert left.values.tolist() == [[1.0, 2, 1, ""]]
    assert partial_points(sweep[0], AXES).empty
    # a variant with no run at a point: the point is partial, naming it
    gone = sweep[0][~((sweep[0][SCALE] == 0.5) & (sweep[0]["strategy"] == "alpha"))]
    assert partial_points(gone, AXES).values.tolist() == [[0.5, 2, 2, "alpha"]]
    # without a scenario axis: one point, the whole table
    axes = AXES[1:]
    tasks, runs = (frame[frame[SCALE] == 1.0].drop(columns=SCALE) for frame in partial)
    assert partial_points(tasks, axes).values.tolist() == [[2, 1, ""]]
    assert ranking(tasks, runs, axes, H)["rank"].tolist() == [1, 2, 2]


def test_missing_swept_column_and_bad_horizon(sweep):
    tasks, runs = sweep
    with pytest.raises(ResultsError, match="limits.velocity_scale"):
        sweep_tables(tasks.drop(columns=[SCALE]), runs, AXES, H)
    with pytest.raises(ResultsError, match="horizon"):
        sweep_tables(tasks, runs, AXES, 0.0)


def test_swept_horizon_charges_each_point_at_its_own():
    axes = [Axis("simulation.horizon", (1.0, 2.0))]
    rows = [{"case": "c1", "strategy": "s", "task": "t", "priority": 1, "converged": False,
             "convergence_time": NAN, "rise_steps": 0, "simulation.horizon": h}
            for h in (1.0, 2.0)]  # fmt: skip
    tasks = pd.DataFrame(rows, columns=[*TASK_COLUMNS, "simulation.horizon"])
    runs = pd.DataFrame([{"case": "c1", "strategy": "s", "status": "ok", "steps": 1,
                          "step_time_median_us": 1.0, "simulation.horizon": h} for h in (1.0, 2.0)],
                        columns=[*RUN_COLUMNS, "simulation.horizon"])  # fmt: skip
    levels = sweep_tables(tasks, runs, axes, 5.0)["levels"]
    assert levels["t_median_s"].tolist() == [1.0, 2.0]


def test_x_axis_positions():
    assert _positions(AXES[0], pd.Series([1.0, 0.5])) == ({1.0: 1.0, 0.5: 0.5}, False, False)
    assert _positions(Axis("a", (0.01, 1.0)), pd.Series([0.01, 1.0]))[2] is True
    assert _positions(Axis("a", (-1.0, 100.0)), pd.Series([-1.0, 100.0]))[2] is False
    where, categorical, log = _positions(AXES[1], pd.Series(["osqp", "daqp"]))
    assert where == {"daqp": 0.0, "osqp": 1.0} and categorical and not log


def _section(text: str, title: str) -> list[list[str]]:
    """The body rows of the Markdown table under the heading starting with ``title``."""
    lines = text.splitlines()
    i = next(i for i, line in enumerate(lines) if line.startswith(f"## {title}")) + 2
    rows = []
    while i < len(lines) and lines[i].startswith("|"):
        rows.append([cell.strip() for cell in lines[i].strip("|").split("|")])
        i += 1
    return rows[2:]


def test_report_files_and_text(tmp_path, sweep):
    tasks, runs = sweep
    tables = write_sweep_report(tmp_path, tasks, runs, MANIFEST, AXES, H)
    for name in ("levels", "strategies", "ranking", "axis_levels", "axis_strategies"):
        written = pd.read_csv(tmp_path / f"sweep_{name}.csv")
        assert len(written) == len(tables[name]) and list(written.columns) == list(tables[name])
    ranked = pd.read_csv(tmp_path / "sweep_ranking.csv")
    assert ranked["rank"].tolist() == [1, 2, 3, 1, 2, 2]
    figures = sorted(p.name for p in (tmp_path / "figures").iterdir())
    assert figures == sorted(
        f"sweep_{metric}_{key}.png"
        for metric in ("success_rate", "convergence_time", "rise_rate", "step_time")
        for key in (SCALE, SOLVER)
    )
    for name in figures:
        assert (tmp_path / "figures" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = (tmp_path / "report.md").read_text()
    assert text.startswith("# hqp_compare sweep report: handmade-sweep")
    assert "failed runs: 1" in text and "RuntimeError: boom" in text
    assert _section(text, "Ranking") == [["0.5", "2", "1", "3"], ["1", "2", "2", "1"]]
    why = [line for line in text.splitlines() if line.startswith(f"- {SCALE} = ")]
    assert [line.split(":")[1].strip() for line in why] == [
        "rank 1, hqp[solver=daqp]", "rank 2, alpha", "rank 3, hqp[solver=osqp]",
        "rank 1, hqp[solver=osqp]", "rank 2, alpha", "rank 2, hqp[solver=daqp]",
    ]  # fmt: skip
    assert why[1].endswith("behind hqp[solver=daqp] at priority 2: converged 1/2 "
                           "(hqp[solver=daqp]: converged 2/2)")  # fmt: skip
    header = next(line for line in text.splitlines() if "hqp[solver=daqp]" in line)
    assert [c.strip() for c in header.strip("|").split("|")] == [
        SCALE, "alpha", "hqp[solver=daqp]", "hqp[solver=osqp]"
    ]  # fmt: skip
    success = _section(text, "Success rate")
    assert len(success) == 12 and success[1][:5] == ["0.5", "alpha", "2", "2", "0.5"]
    assert f"![sweep_success_rate_{SCALE}](figures/sweep_success_rate_{SCALE}.png)" in text
    assert not any(tmp_path.glob("**/.*.tmp"))
    assert "Partial points" not in text


def test_report_names_the_partial_points(tmp_path, partial):
    tasks, runs = partial
    write_sweep_report(tmp_path, tasks, runs, MANIFEST, AXES, H, figures=False)
    assert pd.read_csv(tmp_path / "sweep_ranking.csv")["rank"].tolist() == [1, 2, 3, 1, 2, 2]
    text = (tmp_path / "report.md").read_text()
    assert _section(text, "Ranking") == [["0.5", "2", "1", "3"], ["1", "2", "2", "1"]]
    lines = text.splitlines()
    i = next(i for i, line in enumerate(lines) if line.startswith("Partial points"))
    # the ranking's end: its last reason
    assert lines[i - 2].startswith(f"- {SCALE} = 1: rank 2, hqp[solver=daqp]: ")
    assert lines[i - 1] == ""
    header, _, row = ([c.strip() for c in line.strip("|").split("|")]
                      for line in lines[i + 2:i + 5])  # fmt: skip
    assert header == [SCALE, "cases", "compared", "left_out", "missing"]
    assert row == ["1", "2", "1", "1", ""]
    assert not lines[i + 5].startswith("|")


def test_report_without_figures(tmp_path, sweep):
    tasks, runs = sweep
    write_sweep_report(tmp_path, tasks, runs, MANIFEST, AXES, H, figures=False)
    assert not (tmp_path / "figures").exists()
    assert "## Figures" not in (tmp_path / "report.md").read_text()
