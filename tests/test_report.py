"""Suite aggregates against hand-computed values, and the report files (CLI and function)."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from suite_helpers import write_suite

from hqp_compare.cli import main
from hqp_compare.metrics.aggregate import aggregate, performance_profile, shifted_geometric_mean
from hqp_compare.reporting.markdown import FIGURES_NOT_DRAWN
from hqp_compare.schema import RUN_COLUMNS, TASK_COLUMNS

NAN = np.nan
H = 1.0  # horizon of the handmade suite


def _task(case, strategy, priority, t, rise, inv, direction):
    converged = not np.isnan(t)
    return {"case": case, "strategy": strategy, "task": f"task{priority}", "priority": priority,
            "converged": converged, "convergence_time": t, "final_error": 0.0 if converged else 1.0,
            "iae": 0.1, "rise_steps": rise, "inversion_steps": inv, "direction_error": direction,
            "direction_error_max": direction}  # fmt: skip


def _run(case, strategy, status, violation, saturated, median, p99, failed_steps, error=""):
    return {"case": case, "strategy": strategy, "status": status, "steps": 1000,
            "max_bound_violation": violation, "saturated_fraction": saturated,
            "step_time_median_us": median, "step_time_p99_us": p99, "failed_steps": failed_steps,
            "error": error}  # fmt: skip


@pytest.fixture
def handmade() -> tuple[pd.DataFrame, pd.DataFrame]:
    """Strategies A, B on cases c1, c2 (two tasks) and c3 (one task); B's run on c2 failed."""
    tasks = pd.DataFrame([
        _task("c1", "A", 1, 0.1, 0, 0, 0.1), _task("c1", "A", 2, 0.3, 2, 0, NAN),
        _task("c2", "A", 1, 0.2, 3, 1, NAN), _task("c2", "A", 2, NAN, 0, 0, NAN),
        _task("c3", "A", 1, NAN, 5, 0, 0.3),
        _task("c1", "B", 1, 0.2, 0, 0, 0.0), _task("c1", "B", 2, 0.6, 4, 0, 0.5),
        _task("c2", "B", 1, NAN, NAN, NAN, NAN), _task("c2", "B", 2, NAN, NAN, NAN, NAN),
        _task("c3", "B", 1, 0.5, 0, 0, 0.0),
    ], columns=TASK_COLUMNS)  # fmt: skip
    runs = pd.DataFrame([
        _run("c1", "A", "ok", 0.0, 0.5, 10.0, 40.0, 0),
        _run("c2", "A", "ok", 0.5, 0.25, 20.0, 50.0, 2),
        _run("c3", "A", "ok", 0.1, 0.0, 30.0, 100.0, 1),
        _run("c1", "B", "ok", 0.0, 0.1, 5.0, 7.0, 0),
        _run("c2", "B", "error", NAN, NAN, NAN, NAN, 0, "ValueError: boom | bad"),
        _run("c3", "B", "ok", 0.0, 0.3, 6.0, 9.0, 0),
    ], columns=RUN_COLUMNS)  # fmt: skip
    return tasks, runs


def _row(frame, **keys) -> pd.Series:
    mask = np.logical_and.reduce([frame[k] == v for k, v in keys.items()])
    assert mask.sum() == 1
    return frame[mask].iloc[0]


def test_shifted_geometric_mean_and_profile_primitives():
    assert shifted_geometric_mean([0.1, 0.2, 1.0], 0.0) == pytest.approx(0.02 ** (1 / 3))
    assert shifted_geometric_mean([0.1, 0.2, 1.0], 0.01) == pytest.approx(
        (0.11 * 0.21 * 1.01) ** (1 / 3) - 0.01
    )
    assert np.isnan(shifted_geometric_mean([]))
    rho = performance_profile([1.0, 2.0, np.inf], [1.0, 1.5, 2.0, 1e9])
    np.testing.assert_allclose(rho, [1 / 3, 1 / 3, 2 / 3, 2 / 3])


def test_levels_against_hand_computed_values(handmade):
    tasks, runs = handmade
    agg = aggregate(tasks, runs, H, shift=0.0)
    levels = agg["levels"]
    assert levels[["priority", "strategy"]].values.tolist() == [
        [1, "A"],
        [1, "B"],
        [2, "A"],
        [2, "B"],
    ]  # sorted
    a1, b1 = _row(levels, priority=1, strategy="A"), _row(levels, priority=1, strategy="B")
    # A: times charged at H: [0.1, 0.2, 1.0]; B: [0.2, 1.0 (failed run), 0.5]
    assert a1["runs"] == 3 and a1["success_rate"] == pytest.approx(2 / 3)
    assert a1["t_median_s"] == pytest.approx(0.2) and a1["t_p90_s"] == pytest.approx(0.84)
    assert b1["success_rate"] == pytest.approx(2 / 3)
    assert b1["t_median_s"] == pytest.approx(0.5) and b1["t_p90_s"] == pytest.approx(0.9)
    assert a1["sgm_s"] == pytest.approx(0.02 ** (1 / 3))
    assert b1["sgm_s"] == pytest.approx(0.1 ** (1 / 3))
    assert a1["sgm_ratio"] == 1.0 and b1["sgm_ratio"] == pytest.approx(5 ** (1 / 3))
    # rises: A [0, 3, 5], inversions A [0, 1, 0]; B's failed run is left out: [0, 0]
    assert a1["rise_rate"] == pytest.approx(2 / 3) and a1["rise_steps_mean"] == pytest.approx(8 / 3)
    assert a1["inversion_rate"] == pytest.approx(1 / 3)
    assert a1["inversion_steps_mean"] == pytest.approx(1 / 3)
    assert a1["direction_error_mean"] == pytest.approx(0.2)
    assert b1["rise_rate"] == 0 and b1["rise_steps_mean"] == 0 and b1["direction_error_mean"] == 0
    a2, b2 = _row(levels, priority=2, strategy="A"), _row(levels, priority=2, strategy="B")
    # level 2 exists in c1 and c2 only: A [0.3, 1.0], B [0.6, 1.0]
    assert a2["runs"] == b2["runs"] == 2
    assert a2["success_rate"] == b2["success_rate"] == 0.5
    assert a2["t_median_s"] == pytest.approx(0.65) and a2["t_p90_s"] == pytest.approx(0.93)
    assert b2["t_median_s"] == pytest.approx(0.8) and b2["t_p90_s"] == pytest.approx(0.96)
    assert b2["sgm_ratio"] == pytest.approx(np.sqrt(2))
    assert a2["rise_rate"] == 0.5 and a2["rise_steps_mean"] == 1.0
    assert b2["rise_rate"] == 1.0 and b2["rise_steps_mean"] == 4.0
    assert np.isnan(a2["direction_error_mean"]) and b2["direction_error_mean"] == 0.5


def test_default_shift_is_10_ms(handmade):
    tasks, runs = handmade
    a1 = _row(aggregate(tasks, runs, H)["levels"], priority=1, strategy="A")
    assert a1["sgm_s"] == pytest.approx((0.11 * 0.21 * 1.01) ** (1 / 3) - 0.01)


def test_profiles_against_hand_computed_values(handmade):
    tasks, runs = handmade
    agg = aggregate(tasks, runs, H, shift=0.0, taus=(1.0, 1.5, 2.0))
    ratios = agg["ratios"].set_index(["priority", "case", "strategy"])["ratio"]
    # level 1: c1 A 0.1 B 0.2; c2 A 0.2 B failed; c3 A unconverged B 0.5
    assert ratios[(1, "c1", "A")] == 1 and ratios[(1, "c1", "B")] == pytest.approx(2)
    assert ratios[(1, "c2", "B")] == np.inf and ratios[(1, "c3", "A")] == np.inf
    assert ratios[(1, "c3", "B")] == 1
    assert ratios[(2, "c2", "A")] == np.inf  # no strategy converged: within no tau
    profiles = agg["profiles"].set_index(["priority", "strategy"])
    assert profiles.loc[(1, "A"), ["cases", "rho(1)", "rho(1.5)", "rho(2)"]].tolist() == [
        3,
        pytest.approx(2 / 3),
        pytest.approx(2 / 3),
        pytest.approx(2 / 3),
    ]
    assert profiles.loc[(1, "B"), ["rho(1)", "rho(1.5)", "rho(2)"]].tolist() == [
        pytest.approx(1 / 3),
        pytest.approx(1 / 3),
        pytest.approx(2 / 3),
    ]
    assert profiles.loc[(2, "A"), ["cases", "rho(1)", "rho(2)"]].tolist() == [2, 0.5, 0.5]
    assert profiles.loc[(2, "B"), ["rho(1)", "rho(1.5)", "rho(2)"]].tolist() == [0, 0, 0.5]


def test_profiles_use_the_cases_every_strategy_ran(handmade):
    tasks, runs = handmade
    partial = tasks[~((tasks["case"] == "c3") & (tasks["strategy"] == "B"))]
    ratios = aggregate(partial, runs, H, shift=0.0)["ratios"]
    assert set(ratios.loc[ratios["priority"] == 1, "case"]) == {"c1", "c2"}


def test_strategies_against_hand_computed_values(handmade):
    tasks, runs = handmade
    strategies = aggregate(tasks, runs, H)["strategies"].set_index("strategy")
    a, b = strategies.loc["A"], strategies.loc["B"]
    assert a["runs"] == 3 and a["failed_runs"] == 0 and a["failed_steps"] == 3
    assert a["all_converged"] == pytest.approx(1 / 3)  # c1 only
    assert a["max_bound_violation"] == 0.5 and a["saturated_fraction_mean"] == 0.25
    assert a["step_time_median_us"] == 20 and a["step_time_p99_us"] == 50
    assert b["runs"] == 3 and b["failed_runs"] == 1 and b["failed_steps"] == 0
    assert b["all_converged"] == pytest.approx(2 / 3)  # c1 and c3
    assert b["max_bound_violation"] == 0 and b["saturated_fraction_mean"] == pytest.approx(0.2)
    assert b["step_time_median_us"] == 5.5 and b["step_time_p99_us"] == 8


def test_groups_against_hand_computed_values(handmade):
    tasks, runs = handmade
    groups = {"c1": "reachable", "c2": "reachable", "c3": "conflicting"}
    table = aggregate(tasks, runs, H, groups=groups)["groups"]
    assert table["group"].tolist()[:2] == ["conflicting", "conflicting"]  # sorted
    r = _row(table, group="reachable", priority=1, strategy="B")
    assert r["runs"] == 2 and r["success_rate"] == 0.5 and r["t_median_s"] == pytest.approx(0.6)
    c = _row(table, group="conflicting", priority=1, strategy="A")
    assert c["runs"] == 1 and c["success_rate"] == 0 and c["t_median_s"] == 1.0


def test_bad_arguments(handmade):
    tasks, runs = handmade
    with pytest.raises(ValueError, match="horizon"):
        aggregate(tasks, runs, 0.0)
    with pytest.raises(ValueError, match="shift"):
        aggregate(tasks, runs, 1.0, shift=-1.0)


def _handmade_folder(path, tasks, runs):
    path.mkdir()
    tasks.to_csv(path / "tasks.csv", index=False)
    runs.to_csv(path / "runs.csv", index=False)
    manifest = {"created": "2024-01-01T00:00:00+00:00", "versions": {"numpy": "2"},
                "machine": {"cpu": "test cpu", "cores": 2},
                "scenario": {"name": "handmade", "file": "handmade.toml", "sha256": "0" * 64,
                             "seed": 1, "cases": 3, "settings": {"horizon": H, "dt": 0.001},
                             "strategies": [{"label": "A"}, {"label": "B"}]}}  # fmt: skip
    (path / "manifest.json").write_text(json.dumps(manifest))
    return path


def test_report_verb_on_a_handmade_folder(tmp_path, handmade, capsys):
    out = _handmade_folder(tmp_path / "res", *handmade)
    assert main(["report", str(out)]) == 0
    assert "6 run(s), 3 case(s)" in capsys.readouterr().out
    report = (out / "report.md").read_text()
    first = report
    for title in (
        "## Success rate and convergence time per priority level [s] (unconverged = 1 s)",
        "## Rises, inversions and direction error per priority level",
        "## Performance profiles rho_s(tau) of convergence time per priority level",
        "## Per strategy: failures, bound violation [rad/s], step time of the strategy [us]",
        "## Failed runs",
        "## Figures",
    ):
        assert f"\n{title}\n\n" in report  # one-line titles over each table
    assert "| c2     | B          | ValueError: boom \\| bad |" in report
    assert "seed 1, 3 case(s)" in report and "SGM and profile shift 10 ms" in report
    levels = pd.read_csv(out / "aggregate_levels.csv")
    assert levels.loc[1, "t_median_s"] == pytest.approx(0.5)  # priority 1, B
    for name in ("profiles", "convergence_time_box", "step_time_box"):
        assert (out / "figures" / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    # a second report is identical: stable for diffs
    assert main(["report", str(out), "--no-figures", "--shift-ms", "10"]) == 0
    without = (out / "report.md").read_text()
    said = f"\n- figures: {FIGURES_NOT_DRAWN}\n"  # the header says they were not drawn
    assert said in without and said not in first
    assert without.replace(said, "\n") == first.replace(
        "\n## Figures\n\n![profiles](figures/profiles.png)\n![convergence_time_box]"
        "(figures/convergence_time_box.png)\n![step_time_box](figures/step_time_box.png)\n",
        "",
    )


def test_report_verb_errors(tmp_path, capsys):
    assert main(["report", str(tmp_path / "nowhere")]) == 2
    assert "no such results folder" in capsys.readouterr().err
    assert main(["report", str(tmp_path)]) == 2
    assert "has no manifest.json" in capsys.readouterr().err


def test_run_ends_with_the_suite_report_and_report_reproduces_it(tmp_path, capsys):
    path = write_suite(tmp_path / "tiny.toml", count=3)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--jobs", "1", "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "success priority 1" in printed and "report:" in printed
    names = ("report.md", "aggregate_levels.csv", "aggregate_strategies.csv",
             "aggregate_profiles.csv", "aggregate_ratios.csv", "aggregate_groups.csv",
             "tasks.csv", "runs.csv", "cases.jsonl")  # fmt: skip
    before = {n: (out / n).read_text() for n in names}
    assert "## Success rate and convergence time per priority level" in before["report.md"]
    assert not (out / "traces").exists()
    assert len(before["cases.jsonl"].splitlines()) == 3
    assert main(["report", str(out)]) == 0
    assert {n: (out / n).read_text() for n in names} == before
