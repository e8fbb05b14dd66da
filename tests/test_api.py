"""The Python API: ``hqp_compare.run``, ``load`` and ``Results``, against the CLI and itself."""

from __future__ import annotations

import subprocess
import sys
import threading
import traceback

import numpy as np
import pandas as pd
import pytest
from conftest import PAPER, ROOT, short_paper
from matplotlib.figure import Figure
from suite_helpers import PROBE, fingerprint, write_suite

import hqp_compare
from hqp_compare import HqpCompareError, StepResult, Strategy, get_strategy, load, run
from hqp_compare.api.scenario_builder import as_scenario
from hqp_compare.cli import main
from hqp_compare.errors import ResultsError, ScenarioError, StrategyError, UsageError
from hqp_compare.scenario import load_scenario
from hqp_compare.schema import TIMING_COLUMNS

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def assert_same_tables(a, b) -> None:
    """The tables of two results are equal, wall-clock columns aside."""
    pd.testing.assert_frame_equal(a.tasks, b.tasks)
    pd.testing.assert_frame_equal(a.runs.drop(columns=TIMING_COLUMNS),
                                  b.runs.drop(columns=TIMING_COLUMNS))  # fmt: skip


def paper_data(path) -> dict:
    """The scenario of the file ``path`` as Python data, with NumPy arrays and tuples."""
    data = tomllib.loads(path.read_text())
    data["robot"]["q0"] = np.array(data["robot"]["q0"])
    data["tasks"][0]["target"] = tuple(data["tasks"][0]["target"])
    return data


def test_api_and_cli_give_the_same_tables_and_load_round_trips(tmp_path):
    scenario = short_paper(tmp_path)
    assert main(["run", str(scenario), "--out", str(tmp_path / "cli"), "--strategies",
                 "alpha,clip", "--jobs", "2", "--no-progress", "--no-figures"]) == 0  # fmt: skip
    folder = run(scenario, strategies=["alpha", "clip"], out=tmp_path / "api", jobs=2,
                 progress=False, figures=False)  # fmt: skip
    memory = run(paper_data(scenario), strategies=["clip", "alpha"], jobs=2, progress=False)
    cli = load(tmp_path / "cli")
    assert_same_tables(cli, folder)
    assert_same_tables(cli, memory)
    assert folder.folder == tmp_path / "api" and memory.folder is None
    assert memory.run_record is not None and memory.run_record.done == 2
    assert memory.scenario["sha256"] == cli.scenario["sha256"]
    again = load(tmp_path / "api")
    assert_same_tables(again, folder)
    pd.testing.assert_frame_equal(again.traces(), folder.traces())
    untimed = again.traces().drop(columns="step_time_us")
    pd.testing.assert_frame_equal(untimed, memory.traces().drop(columns="step_time_us"))
    assert list(memory.cases["id"]) == ["paper"]
    # the report of results in memory is the CLI's, and the folder it writes loads back
    report = memory.report(tmp_path / "mem")
    assert "## Per-task metrics" in report.read_text()
    assert (tmp_path / "mem" / "figures" / "errors.png").is_file()
    assert_same_tables(load(tmp_path / "mem"), memory)
    assert memory.report(tmp_path / "mem") == report  # its own folder: rewritten in place
    with pytest.raises(ResultsError, match="holds other results"):
        memory.report(tmp_path / "cli")
    mine = tmp_path / "mine"  # a user's folder, not a results folder: left as it is
    mine.mkdir()
    (mine / "report.md").write_text("my own notes")
    with pytest.raises(ResultsError, match="no manifest.json: not a results folder"):
        memory.report(mine)
    assert [p.name for p in mine.iterdir()] == ["report.md"]
    assert (mine / "report.md").read_text() == "my own notes"


def test_results_tables_traces_and_figures_of_a_case(tmp_path):
    res = run(short_paper(tmp_path), strategies=["alpha", "clip"], jobs=2, progress=False)
    assert list(res.by_priority()["priority"].unique()) == [1, 2, 3]
    assert set(res.violations().columns) >= {"max_bound_violation", "position_limit_violation"}
    per = res.violations(per="strategy")
    assert list(per["strategy"]) == ["alpha", "clip"] and (per["runs"] == 1).all()
    assert set(res.ranking()["variant"]) == {"alpha", "clip"}
    assert set(res.profiles()["strategy"]) == {"alpha", "clip"}
    wide = res.traces(strategy="alpha")
    assert len(wide) == 51 and "qdot[joint6]" in wide and set(wide["strategy"]) == {"alpha"}
    long = res.traces(case="paper", strategy="alpha", wide=False)
    q3 = long[(long["quantity"] == "q") & (long["name"] == "joint3")]
    np.testing.assert_array_equal(q3["value"].to_numpy(), wide["q[joint3]"].to_numpy())
    for figure in (res.plot_errors(), res.plot_errors(by_task=True),
                   res.plot_joint_velocities(zoom=0.02), res.plot_scales(),
                   res.plot_profiles()):  # fmt: skip
        assert isinstance(figure, Figure)
    with pytest.raises(ResultsError, match="no traces of case 'nope'"):
        res.traces(case="nope")
    with pytest.raises(UsageError, match="in memory"):
        res.report()


def test_a_suite_through_the_api_and_the_cli(tmp_path):
    suite = write_suite(tmp_path / "tiny.toml", count=4)
    assert main(["run", str(suite), "--out", str(tmp_path / "cli"), "--jobs", "2",
                 "--no-progress"]) == 0  # fmt: skip
    res = run(suite, jobs=2, progress=False)
    cli = load(tmp_path / "cli")
    assert_same_tables(cli, res)
    pd.testing.assert_frame_equal(res.by_priority(), cli.by_priority())
    assert list(res.cases["id"]) == list(cli.cases["id"]) and len(res.cases) == 4
    levels = pd.read_csv(tmp_path / "cli" / "aggregate_levels.csv")
    assert list(levels["success_rate"]) == list(res.by_priority()["success_rate"])
    assert isinstance(res.plot_profiles(), Figure)
    with pytest.raises(ResultsError, match="no traces were kept"):
        res.traces()


def test_a_sweep_round_trips(tmp_path):
    data = paper_data(short_paper(tmp_path))
    data["strategies"] = [{"name": "alpha"}, {"name": "clip"}]
    data["sweep"] = {"grid": {"simulation": {"tolerance": [1e-3, 1e-1]}}}
    res = run(data, out=tmp_path / "sweep", jobs=2, progress=False)
    back = load(tmp_path / "sweep")
    assert_same_tables(back, res)
    assert [a.key for a in back.axes] == ["simulation.tolerance"]
    assert set(back.runs["simulation.tolerance"]) == {1e-3, 1e-1}
    ranking = back.ranking()
    assert len(ranking) == 4 and "simulation.tolerance" in ranking
    assert set(back.profiles()["simulation.tolerance"]) == {1e-3, 1e-1}
    frame = back.traces(strategy="clip", point={"simulation.tolerance": 0.1})
    assert len(frame) == 51 and set(frame["simulation.tolerance"]) == {0.1}
    assert isinstance(back.plot_errors(point={"simulation.tolerance": 0.1}), Figure)
    with pytest.raises(UsageError, match="several sweep points"):
        back.plot_errors()


def test_trace_plots_at_a_sweep_point_show_every_variant(tmp_path):
    data = paper_data(short_paper(tmp_path))
    data["strategies"] = [{"name": "alpha"}, {"name": "hqp"}]
    data["sweep"] = {"grid": {"simulation": {"tolerance": [1e-3, 1e-1]},
                              "strategies": {"hqp": {"solver": ["daqp", "proxqp"]}}}}  # fmt: skip
    back = load(run(data, out=tmp_path / "sweep", jobs=2, progress=False).folder)
    point = {"simulation.tolerance": 0.1}
    assert len(back.traces(point=point)) == 3 * 51
    tasks = back.tasks[back.tasks["simulation.tolerance"] == 0.1]
    names = tasks[tasks["strategy"] == "alpha"].sort_values("priority")["task"].tolist()
    variants = ["alpha", "hqp[solver=daqp]", "hqp[solver=proxqp]"]
    figure = back.plot_errors(point=point)
    panels = [ax for ax in figure.axes if ax.get_visible()]
    assert [ax.get_title() for ax in panels] == variants
    entries = [t.get_text() for t in figure.legends[0].get_texts()]
    assert entries == [f"{n} (priority {k + 1})" for k, n in enumerate(names)] + [
        "tolerance"]  # each task once, the tolerance (0.1 for all) dashed  # fmt: skip
    assert len([line for line in panels[0].lines if line.get_linestyle() == "-"]) == len(names)
    by_task = back.plot_errors(point=point, by_task=True)
    assert [t.get_text() for t in by_task.legends[0].get_texts()] == [*variants, "tolerance"]
    assert [ax.get_title() for ax in back.plot_joint_velocities(point=point, zoom=0.02).axes
            if ax.get_visible()] == variants  # fmt: skip
    one = back.plot_errors(point={**point, "strategies.hqp.solver": "daqp"})
    assert [ax.get_title() for ax in one.axes if ax.get_visible()] == ["hqp[solver=daqp]"]
    with pytest.raises(UsageError, match="several sweep points .* for simulation.tolerance"):
        back.plot_errors()


def test_a_folder_whose_run_failed_says_no_run_with_a_trace_finished(tmp_path):
    data = paper_data(short_paper(tmp_path))
    q0_sum = fingerprint(data["robot"]["q0"])
    data["strategies"] = [{"name": PROBE, "params": {"fail_q0_sum": q0_sum, "mode": "raise"}}]
    res = load(run(data, out=tmp_path / "failed", jobs=1, progress=False).folder)
    assert res.manifest["settings"]["traces"] and (res.runs["status"] == "error").all()
    message = r"no run with a trace finished \(1 of 1 run\(s\) failed: .*probe failure on purpose"
    for call in (res.traces, res.plot_errors):
        with pytest.raises(ResultsError, match=message):
            call()
    untraced = run(data, jobs=1, progress=False, traces=False)
    with pytest.raises(ResultsError, match="run with traces=True"):
        untraced.traces()


def test_a_python_scenario_hashes_like_its_file():
    assert as_scenario(paper_data(PAPER)).sha256 == load_scenario(PAPER).sha256
    loaded = load_scenario(PAPER)
    assert as_scenario(loaded) is loaded


def test_an_inline_strategy_travels_to_the_workers(tmp_path):
    class Damped(Strategy):
        """clip, scaled down."""

        name = "damped"

        def __init__(self, factor: float = 0.5) -> None:
            self.factor = factor
            self.inner = get_strategy("clip")

        def params(self) -> dict[str, object]:
            return {"factor": self.factor}

        def solve(self, problem):
            return StepResult(qdot=self.factor * self.inner.solve(problem).qdot)

    res = run(short_paper(tmp_path), strategies=["alpha", Damped, Damped(0.25)], jobs=2,
              progress=False, out=tmp_path / "out")  # fmt: skip
    runs = res.runs.set_index("strategy")
    assert list(runs.index) == ["alpha", "damped", "damped[factor=0.25]"]
    assert (runs["status"] == "ok").all(), runs["error"].tolist()
    final = res.tasks.set_index(["strategy", "priority"])["final_error"]
    assert final["damped", 1] != final["damped[factor=0.25]", 1]
    inline = [s for s in res.scenario["strategies"] if s.get("inline")]
    assert [s["params"] for s in inline] == [{}, {"factor": 0.25}]


def test_a_strategy_that_cannot_be_pickled_is_a_clear_error(tmp_path):
    class Locked(Strategy):
        name = "locked"

        def __init__(self) -> None:
            self.lock = threading.Lock()

        def solve(self, problem):
            return StepResult(qdot=np.zeros_like(problem.lower))

    with pytest.raises(StrategyError) as info:
        run(short_paper(tmp_path), strategies=[Locked()], progress=False)
    message = str(info.value)
    assert "cannot be sent to the worker processes" in message and "module" in message
    assert "\n" not in message


@pytest.mark.parametrize(
    "call, kind, message",
    [
        (lambda tmp: run(tmp / "nope.toml"), ScenarioError, "no such scenario file"),
        (lambda tmp: run(PAPER, jobs=0), UsageError, "jobs must be >= 1, got 0"),
        (lambda tmp: run(PAPER, scheduler="tcp://x:1"), UsageError,
         "scheduler needs executor='dask'"),
        (lambda tmp: run(PAPER, strategies=["nosuch"]), StrategyError, "unknown strategy"),
        (lambda tmp: run(PAPER, cases=3), ScenarioError, "apply to random suites only"),
        (lambda tmp: run(PAPER, strategies=[42]), StrategyError, "got 42"),
        (lambda tmp: run(PAPER, strategies=3), UsageError,
         "strategies must be a strategy or a list of them, got 3"),
        (lambda tmp: run(PAPER, jobs="2"), UsageError, "jobs must be int, got '2'"),
        (lambda tmp: run(PAPER, jobs=True), UsageError, "jobs must be int, got True"),
        (lambda tmp: run(PAPER, rerun="yes"), UsageError, "rerun must be bool, got 'yes'"),
        (lambda tmp: run(PAPER, traces="no"), UsageError, "traces must be bool, got 'no'"),
        (lambda tmp: run(PAPER, figures=0), UsageError, "figures must be bool, got 0"),
        (lambda tmp: run(PAPER, figures=None), UsageError, "figures must be bool, got None"),
        (lambda tmp: run(PAPER, progress=None), UsageError, "progress must be bool, got None"),
        (lambda tmp: run(PAPER, executor=None), UsageError, "executor must be str, got None"),
        (lambda tmp: run(PAPER, run_timeout="5"), UsageError,
         "run_timeout must be int or float, got '5'"),
        (lambda tmp: run(PAPER, case_ids="nope"), ScenarioError, "cases ['nope'] are not in"),
        (lambda tmp: load(tmp), ResultsError, "has no manifest.json"),
        (lambda tmp: load(tmp / "nope"), ResultsError, "no such results folder"),
        (lambda tmp: run(PAPER, out=5), UsageError, "out must be str or PathLike, got 5"),
        (lambda tmp: load(3), UsageError, "folder must be a path (str or os.PathLike), got 3"),
    ],
)  # fmt: skip
def test_errors_are_the_package_s_with_one_line_messages(tmp_path, call, kind, message):
    with pytest.raises(kind) as info:
        call(tmp_path)
    error = info.value
    assert isinstance(error, HqpCompareError) and message in str(error)
    assert "\n" not in str(error) and error.__cause__ is None and error.__suppress_context__
    frames = traceback.extract_tb(error.__traceback__)
    assert frames[-1].filename.endswith("api/errors.py"), frames  # raised from the public call


def test_import_stays_light():
    code = ("import sys, hqp_compare; heavy = ('pandas', 'matplotlib', 'numba'); "
            "print(sorted(m for m in heavy if m in sys.modules)); hqp_compare.run; "
            "import hqp_compare.api.results, hqp_compare.reporting.figures; "
            "print('pandas' in sys.modules, 'matplotlib.pyplot' in sys.modules)")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=ROOT, check=True).stdout.split("\n")  # fmt: skip
    assert out[:2] == ["[]", "True False"]
    assert {"run", "load", "Results"} <= set(dir(hqp_compare))


def test_a_script_calling_run_unguarded_gets_one_line_naming_the_fix(tmp_path):
    script = tmp_path / "unguarded.py"
    out = str(tmp_path / "out")
    script.write_text("import hqp_compare\n"
                      f"hqp_compare.run({str(PAPER)!r}, strategies=['alpha'], jobs=1,\n"
                      f"                out={out!r}, progress=False)\n")  # fmt: skip
    done = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                          text=True, timeout=120)  # fmt: skip
    assert done.returncode == 1
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("hqp_compare.errors.UsageError: the worker processes died while "
                           "starting") and 'if __name__ == "__main__":' in last  # fmt: skip
    assert not list((tmp_path / "out").rglob("runs/*/*.json"))  # nothing recorded as failed
