"""``hqp-compare diff``: hand-made results folders with known changes, and two real short runs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import short_paper

from hqp_compare.cli import main
from hqp_compare.comparison import compare, load_folder, parse_rule
from hqp_compare.errors import UsageError
from hqp_compare.schema import RUN_SCHEMA, RUN_SORT, TASK_SCHEMA, TASK_SORT, table

SHA = "a" * 64
CASES = ("c0", "c1", "c2")
STRATEGIES = ("alpha", "clip")
TASKS = (("pos", 1, 0.10), ("ori", 2, 0.20))  # name, priority, convergence time in A [s]


def task_row(case: str, strategy: str, task: str, priority: int, time: float) -> dict:
    """A converged task's row; ``time`` NaN makes it unconverged."""
    converged = time == time
    return {"case": case, "strategy": strategy, "task": task, "priority": priority,
            "converged": converged, "convergence_time": time, "final_error": 1e-4,
            "iae": 0.01, "rise_steps": 0, "inversion_steps": 0}  # fmt: skip


def run_row(case: str, strategy: str, step_us: float = 10.0, status: str = "ok") -> dict:
    return {"case": case, "strategy": strategy, "status": status, "steps": 100,
            "max_bound_violation": 0.0, "contract_violation": False, "saturated_fraction": 0.5,
            "position_limit_violation": 0.0, "step_time_median_us": step_us,
            "step_time_p99_us": 2 * step_us, "step_time_max_us": 3 * step_us,
            "failed_steps": 0, "error": ""}  # fmt: skip


def rows(slower: dict[str, float] | None = None) -> tuple[list[dict], list[dict]]:
    """Task and run rows of every case and strategy; ``slower`` scales a strategy's times."""
    slower = slower or {}
    tasks = [task_row(c, s, name, p, t * slower.get(s, 1.0))
             for c in CASES for s in STRATEGIES for name, p, t in TASKS]  # fmt: skip
    return tasks, [run_row(c, s) for c in CASES for s in STRATEGIES]


def write_folder(root: Path, tasks: list[dict], runs: list[dict], sha: str = SHA,
                 extra: tuple[str, ...] = ()) -> Path:  # fmt: skip
    """A results folder with ``tasks.csv``, ``runs.csv`` and a manifest of scenario ``sha``."""
    root.mkdir(parents=True)
    table(tasks, TASK_SCHEMA, TASK_SORT, extra).to_csv(root / "tasks.csv", index=False)
    table(runs, RUN_SCHEMA, RUN_SORT, extra).to_csv(root / "runs.csv", index=False)
    scenario = {"name": "toy", "file": "toy.toml", "sha256": sha, "seed": None,
                "cases": len(CASES), "settings": {"dt": 0.001, "horizon": 1.0}}  # fmt: skip
    (root / "manifest.json").write_text(json.dumps({"created": "today", "scenario": scenario}))
    return root


def diff(capsys, a: Path, b: Path, *flags: str) -> tuple[int, str, str]:
    code = main(["diff", str(a), str(b), *flags])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.fixture
def base(tmp_path: Path) -> Path:
    return write_folder(tmp_path / "A", *rows())


def test_identical_folders_no_change(tmp_path, base, capsys):
    b = write_folder(tmp_path / "B", *rows())
    code, out, err = diff(capsys, base, b, "--fail-on", "convergence_time>+0%")
    assert code == 0 and err == ""
    assert "**no regression**" in out and "## Regressions\n\nNone." in out
    assert "+0.0%" in out and "+inf" not in out


def test_slower_convergence_fails_a_tight_rule_only(tmp_path, base, capsys):
    b = write_folder(tmp_path / "B", *rows(slower={"alpha": 1.1}))
    code, out, err = diff(capsys, base, b, "--fail-on", "convergence_time>+5%")
    assert code == 1 and "regression" in err and len(err.splitlines()) == 1
    section = out.split("## Regressions")[1].split("##")[0]
    assert "`convergence_time>+5%`: alpha, priority 1 `pos`" in section
    assert "`convergence_time>+5%`: alpha, priority 2 `ori`" in section
    assert "clip" not in section and "+10.0%" in section
    assert diff(capsys, base, b, "--fail-on", "convergence_time>+20%")[0] == 0


def test_faster_convergence_is_no_regression(tmp_path, base, capsys):
    b = write_folder(tmp_path / "B", *rows(slower={"clip": 0.5}))
    code, out, _ = diff(capsys, base, b, "--fail-on", "convergence_time>+5%")
    assert code == 0 and "-50.0%" in out


def test_a_task_that_stops_converging_is_always_a_regression(tmp_path, base, capsys):
    tasks, runs = rows()
    lost = next(r for r in tasks if (r["case"], r["strategy"], r["task"]) == ("c1", "clip", "ori"))
    lost.update(converged=False, convergence_time=float("nan"))
    b = write_folder(tmp_path / "B", tasks, runs)
    code, out, _ = diff(capsys, base, b, "--per-run")
    assert code == 1
    assert "- lost convergence: clip, priority 2 `ori`: converged in A, not in B, in 1 of 3" in out
    listed = out.split("## Offending runs")[1]
    assert "| lost convergence | c1     | clip       | ori    | success  | yes | no  |" in listed


def test_a_run_that_fails_in_b_is_a_regression(tmp_path, base, capsys):
    tasks, runs = rows()
    runs[0].update(status="error", step_time_median_us=float("nan"), error="boom")
    code, out, _ = diff(capsys, base, write_folder(tmp_path / "B", tasks, runs), "--per-run")
    assert code == 1 and "- run failed: alpha: finished in A, failed in B, in 1 of 3 run(s)" in out
    assert "| run failed | c0     | alpha      |        | status   | ok  | error |" in out


def test_missing_run_is_named_and_fails_unless_allowed(tmp_path, base, capsys):
    tasks, runs = rows()
    tasks = [r for r in tasks if (r["case"], r["strategy"]) != ("c2", "clip")]
    runs = [r for r in runs if (r["case"], r["strategy"]) != ("c2", "clip")]
    b = write_folder(tmp_path / "B", tasks, runs)
    code, out, err = diff(capsys, base, b)
    assert code == 1 and "1 run(s) or task(s) in one folder only" in err
    section = out.split("## Runs and tasks in one folder only")[1]
    assert "| run     | A         | c2     | clip       |" in section
    code, out, _ = diff(capsys, base, b, "--allow-missing")
    assert code == 0 and "allowed" in out


def test_missing_task_of_a_matched_run_is_named(tmp_path, base, capsys):
    tasks, runs = rows()
    tasks.append(task_row("c0", "alpha", "extra", 3, 0.3))
    code, out, _ = diff(capsys, base, write_folder(tmp_path / "B", tasks, runs))
    assert code == 1
    assert "| task    | B         | c0     | alpha      | extra  |" in out


def test_another_scenario_is_refused_unless_allowed(tmp_path, base, capsys):
    b = write_folder(tmp_path / "B", *rows(), sha="b" * 64)
    code, out, err = diff(capsys, base, b)
    assert code == 2 and out == "" and len(err.splitlines()) == 1
    assert "other scenarios" in err and "--allow-other-scenario" in err
    code, out, _ = diff(capsys, base, b, "--allow-other-scenario")
    assert code == 0 and "other scenarios, compared as allowed: sha256 aaaaaaaaaaaa in A" in out


@pytest.mark.parametrize("rule, message", [
    ("convergence_time>5", None),
    ("convergence_time", "malformed"),
    ("convergence_time>+5%%", "malformed"),
    ("convergence_time=+5%", "malformed"),
    ("speed>+5%", "unknown metric 'speed'"),
])  # fmt: skip
def test_bad_rules_are_one_line_errors(tmp_path, base, capsys, rule, message):
    code, out, err = diff(capsys, base, base, "--fail-on", rule)
    if message is None:
        assert code == 0
        return
    assert code == 2 and out == "" and len(err.splitlines()) == 1
    assert message in err and rule in err and err.startswith("hqp-compare diff: error:")


def test_rule_grammar():
    rule = parse_rule(" success < -0.05 ")
    assert (rule.metric, rule.op, rule.threshold, rule.relative) == ("success", "<", -0.05, False)
    rule = parse_rule("step_time>+20%")
    assert rule.relative and rule.threshold == pytest.approx(0.2)
    assert parse_rule("max_bound_violation>1e-6").threshold == 1e-6
    with pytest.raises(UsageError, match="malformed"):
        parse_rule("success<<-1")


def test_per_run_lists_the_offending_runs(tmp_path, base, capsys):
    b = write_folder(tmp_path / "B", *rows(slower={"alpha": 1.1}))
    code, out, _ = diff(capsys, base, b, "--fail-on", "convergence_time>+5%", "--per-run")
    assert code == 1
    listed = out.split("## Offending runs (values in A and B)")[1]
    lines = [line for line in listed.splitlines() if line.startswith("| convergence_time")]
    assert len(lines) == len(CASES) * len(TASKS)
    assert all("alpha" in line and "clip" not in line for line in lines)
    assert "| c0     | alpha      | pos    | convergence_time | 0.1 | 0.11 |" in lines[0]
    assert "| c0     | alpha      | ori    | convergence_time | 0.2 | 0.22 |" in lines[1]
    assert "priority 1 `pos`" in out and "priority 1.0" not in out
    assert "listed with --per-run" in diff(capsys, base, b, "--fail-on",
                                           "convergence_time>+5%")[1]  # fmt: skip


def test_success_and_step_time_rules(tmp_path, base, capsys):
    tasks, runs = rows()
    for r in tasks:
        if r["strategy"] == "clip" and r["case"] == "c0" and r["task"] == "pos":
            r.update(converged=False, convergence_time=float("nan"))
    for r in runs:
        r["step_time_median_us"] *= 1.5 if r["strategy"] == "alpha" else 1.0
    c = compare(load_folder(base), load_folder(write_folder(tmp_path / "B", tasks, runs)),
                [parse_rule("success<-0.05"), parse_rule("step_time>+20%")])  # fmt: skip
    checks = [(r.check, r.strategy, r.task if isinstance(r.task, str) else None)
              for r in c.regressions.itertuples()]  # fmt: skip
    assert checks == [("lost convergence", "clip", "pos"), ("success<-0.05", "clip", "pos"),
                      ("step_time>+20%", "alpha", None)]  # fmt: skip
    step = c.runs[c.runs["metric"] == "step_time"].set_index("strategy")
    assert c.regressions["priority"].dtype == "Int64"
    assert step.loc["alpha", "relative"] == pytest.approx(0.5)
    assert step.loc["clip", "relative"] == pytest.approx(0.0)
    success = c.tasks[(c.tasks["metric"] == "success") & (c.tasks["strategy"] == "clip")]
    assert success.set_index("task").loc["pos", "change"] == pytest.approx(-1 / 3)


def test_study_columns_are_part_of_the_identity(tmp_path, capsys):
    def grid(gains):
        tasks, runs = [], []
        for gain in gains:
            t, r = rows()
            tasks += [{**row, "gain": gain} for row in t]
            runs += [{**row, "gain": gain} for row in r]
        return tasks, runs

    a = write_folder(tmp_path / "A", *grid([1.0, 2.0]), extra=("gain",))
    b = write_folder(tmp_path / "B", *grid([1.0]), extra=("gain",))
    code, out, _ = diff(capsys, a, b)
    assert code == 1 and "matched on: case, strategy, task, gain;" in out
    assert "| run     | A         | c0     | alpha      |        | 2.0    |" in out
    assert diff(capsys, a, a)[0] == 0
    plain = write_folder(tmp_path / "P", *rows())
    code, _, err = diff(capsys, a, plain)
    assert code == 2 and "other study columns (A: gain; B: none)" in err


def test_out_writes_the_report(tmp_path, base, capsys):
    out_file = tmp_path / "reports" / "diff.md"
    code, out, _ = diff(capsys, base, base, "--out", str(out_file))
    assert code == 0 and out_file.read_text() == out


@pytest.mark.parametrize("make, message", [
    (lambda p: p, "no such results folder"),
    (lambda p: (p.mkdir(), p)[1], "has no manifest.json"),
    (lambda p: (p.write_text("x"), p)[1], "is not a folder"),
])  # fmt: skip
def test_bad_folders_are_one_line_errors(tmp_path, base, capsys, make, message):
    code, out, err = diff(capsys, base, make(tmp_path / "nope"))
    assert code == 2 and message in err and len(err.splitlines()) == 1


def test_broken_tables_are_one_line_errors(tmp_path, base, capsys):
    b = write_folder(tmp_path / "B", *rows())
    (b / "runs.csv").unlink()
    code, _, err = diff(capsys, base, b)
    assert code == 2 and "has no runs.csv" in err and "hqp-compare report" in err
    (b / "runs.csv").write_text("case,strategy\nc0,alpha\n")
    code, _, err = diff(capsys, base, b)
    assert code == 2 and "lacks the column(s) status" in err
    tasks, runs = rows()
    c = write_folder(tmp_path / "C", tasks + tasks[:1], runs)
    code, _, err = diff(capsys, base, c)
    assert code == 2 and "share an identity" in err and "c0/alpha/pos" in err


def test_two_real_runs_identical_up_to_timing(tmp_path, capsys):
    scenario = str(short_paper(tmp_path))
    folders = [tmp_path / "A", tmp_path / "B"]
    for folder in folders:
        assert main(["run", scenario, "--out", str(folder), "--strategies", "alpha,clip",
                     "--jobs", "1", "--no-progress", "--no-traces"]) == 0  # fmt: skip
    capsys.readouterr()
    code, out, err = diff(capsys, *folders, "--fail-on", "rise_steps>+0", "--per-run")
    assert code == 0 and err == "", out
    assert "step_time ratio B/A" in out and "matched on: case, strategy, task; 2 run(s)" in out
    assert "## Offending runs (values in A and B)\n\nNone." in out
