"""Sweeps: expansion of [sweep] grids and zips, validation before anything runs, paired cases,
strategy axes multiplying their own strategy's runs only, swept columns, layout and resume."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from suite_helpers import strategies_toml, write_sweep

from hqp_compare.cli import main
from hqp_compare.errors import ResultsError, ScenarioError
from hqp_compare.metrics.sweep import axes_from_manifest, ranking
from hqp_compare.runner import run_scenario
from hqp_compare.scenario import load_scenario
from hqp_compare.schema import TIMING_COLUMNS
from hqp_compare.storage import FORMAT_VERSION, ResultStore, point_name

#: A short version of the paper case, with a task named with spaces.
CASE_TOML = """\
[scenario]
name = "short"

[simulation]
dt = 0.001
horizon = 0.05

[robot]
link_lengths = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
q0 = [1.5707963267948966, -0.4, -0.4, -0.4, -0.4, -0.4]

[limits]
lower = -10.0
upper = 10.0

[[tasks]]
name = "a: EE position"
kind = "position"
target = [3.0, 2.0]
gain = 50.0

[[tasks]]
kind = "orientation"
target = 0.5235987755982988
gain = 200.0

[[strategies]]
name = "alpha"

[[strategies]]
name = "hqp"
"""


def _case_file(tmp_path, sweep: str, name: str = "short.toml"):
    path = tmp_path / name
    path.write_text(CASE_TOML + "\n" + sweep)
    return path


def _tables(out) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The tables of the run records, swept columns in order of appearance."""
    tasks, runs = ResultStore(out).tables()
    return tasks, runs.drop(columns=TIMING_COLUMNS)


def test_grid_times_zip_and_a_strategy_axis_multiplying_its_strategy_only(tmp_path):
    path = _case_file(tmp_path, """
[sweep.grid]
limits.velocity_scale = [0.25, 0.5, 1]
strategies.hqp.solver = ["daqp", "proxqp"]

[sweep.zip]
simulation.dt = [0.001, 0.002]
tasks."a: EE position".gain = [50.0, 20.0]
""")
    scenario = load_scenario(path)
    assert scenario.sweep is not None and len(scenario.sweep.points) == 3 * 2 * 2
    assert [a.key for a in scenario.sweep.axes] == [
        "limits.velocity_scale", "strategies.hqp.solver", "simulation.dt",
        'tasks."a: EE position".gain']  # fmt: skip
    assert len(scenario.points) == 6  # scenario axes only: 3 scales x 2 zip positions
    # the values reach the case and the strategy
    for point in scenario.points:
        case = point.cases[0]
        scale, dt = point.values["limits.velocity_scale"], point.values["simulation.dt"]
        np.testing.assert_array_equal(case.upper, np.full(6, 10.0 * scale))
        assert case.dt == dt and case.tasks[0].gain == {0.001: 50.0, 0.002: 20.0}[dt]
        assert case.tasks[1].gain == 200.0
        hqp = [s for s in scenario.strategies if s.label == "hqp"][0]
        solvers = [(own, spec.params) for own, spec in point.variants(hqp)]
        assert solvers == [({"strategies.hqp.solver": s}, {"solver": s})
                           for s in ("daqp", "proxqp")]  # fmt: skip
    out = tmp_path / "out"
    record = run_scenario(scenario, out, jobs=2, progress=False)
    assert record.done == 6 * (1 + 2) and record.failed == 0  # alpha once per point, hqp twice
    tasks, runs = ResultStore(out).tables()
    assert runs.groupby("strategy").size().to_dict() == {"alpha": 6, "hqp": 12}
    assert runs.loc[runs["strategy"] == "alpha", "strategies.hqp.solver"].isna().all()
    assert set(runs.loc[runs["strategy"] == "hqp", "strategies.hqp.solver"]) == {"daqp", "proxqp"}
    assert runs["limits.velocity_scale"].dtype == "float64"
    assert runs["strategies.hqp.solver"].dtype == "string"
    assert set(runs["steps"]) == {50, 25}  # horizon 0.05 s at dt 1 ms and 2 ms
    assert len(tasks) == 2 * len(runs) and not tasks.duplicated(
        ["case", "strategy", "priority", *[a.key for a in scenario.sweep.axes]]).any()  # fmt: skip
    # layout: runs/<point>/<case>/<strategy>.json, the point in the record
    one = runs.iloc[0]
    point = {"limits.velocity_scale": one["limits.velocity_scale"],
             "simulation.dt": one["simulation.dt"],
             'tasks."a: EE position".gain': one['tasks."a: EE position".gain']}  # fmt: skip
    record_path = out / "runs" / point_name(point) / "short" / f"{one['strategy']}.json"
    assert json.loads(record_path.read_text())["point"] == point


def test_paired_cases_the_swept_limit_scales_and_nothing_else_changes(tmp_path):
    path = write_sweep(tmp_path / "tiny.toml", "[sweep.grid]\nrandom.limits.velocity_scale = "
                       "[0.5, 1.0, 2.0]\n", count=4)  # fmt: skip
    scenario = load_scenario(path)
    base = scenario.points[1]  # scale 1
    assert base.values == {"random.limits.velocity_scale": 1.0}
    for point in scenario.points:
        scale = point.values["random.limits.velocity_scale"]
        for i in range(4):
            a, b = point.cases[i], base.cases[i]
            assert a.id == b.id
            np.testing.assert_allclose(a.upper, scale * b.upper, rtol=1e-15)
            np.testing.assert_allclose(a.lower, scale * b.lower, rtol=1e-15)
            np.testing.assert_array_equal(a.q0, b.q0)
            assert [t.name for t in a.tasks] == [t.name for t in b.tasks]
            for ta, tb in zip(a.tasks, b.tasks, strict=True):
                np.testing.assert_array_equal(ta.target, tb.target)
                assert ta.gain == tb.gain


@pytest.mark.parametrize(
    ("sweep", "message"),
    [
        ("[sweep.grid]\nrobot.q0 = [[0.0], [1.0]]\n",
         "[sweep.grid].robot.q0: is not a sweepable key; sweepable: simulation.dt"),
        ("[sweep.grid]\nsimulation.dt = 0.001\n",
         "[sweep.grid].simulation.dt: must be a non-empty list of values, got 0.001"),
        ("[sweep.grid]\nsimulation.dt = []\n", "simulation.dt: must be a non-empty list"),
        ('[sweep.grid]\nsimulation.dt = [0.001, "fast"]\n', "must all be of one type"),
        ("[sweep.grid]\nsimulation.dt = [0.001, 0.001]\n", "must be distinct"),
        ("[sweep.grid]\nsimulation.dt = [{ a = 1 }]\n", "must be numbers, strings or booleans"),
        ('[sweep.grid]\nstrategies.sns.solver = ["daqp"]\n',
         "strategies.sns.solver: no strategy labelled 'sns'; labels: alpha, hqp"),
        ("[sweep.grid]\ntasks.3.gain = [1.0]\n", "tasks.3.gain: task index 3 out of 1..2"),
        ("[sweep.grid]\ntasks.b.gain = [1.0]\n",
         "tasks.b.gain: no task named 'b'; tasks: a: EE position, orientation2"),
        ("[sweep.grid]\nrandom.limits.velocity_scale = [1.0]\n", "applies to a random suite"),
        ("[sweep.zip]\nsimulation.dt = [0.001, 0.002]\nsimulation.horizon = [0.05]\n",
         "zipped axes must have equal lengths, got simulation.dt: 2, simulation.horizon: 1"),
        ("[sweep.grid]\nsimulation.dt = [0.001]\n[sweep.zip]\nsimulation.dt = [0.002]\n",
         "['simulation.dt'] swept twice"),
        ("[sweep]\nlimits.velocity_scale = [1.0]\n", "[sweep]: unknown key(s) ['limits']"),
        ("[sweep]\n", "needs a [sweep.grid] or a [sweep.zip]"),
        # values checked as whole scenarios, naming the point, before anything runs
        ("[sweep.grid]\nsimulation.dt = [0.001, -1.0]\n",
         "[simulation].dt: must be > 0, got -1.0 (at sweep point simulation.dt=-1.0)"),
        ("[sweep.grid]\nlimits.velocity_scale = [1.0, true]\n", "must all be of one type"),
        ('[sweep.grid]\nlimits.velocity_scale = ["x"]\n',
         "[limits].velocity_scale: must be a number, got 'x' (at sweep point"),
        ('[sweep.grid]\nstrategies.hqp.solver = ["daqp", "nope"]\n',
         "(at sweep point strategies.hqp.solver=nope)"),
        ('[sweep.grid]\ntasks.1.gain = [1.0, "high"]\n', "must all be of one type"),
    ],
)
def test_bad_sweeps_are_named_before_anything_runs(tmp_path, sweep, message, capsys):
    path = _case_file(tmp_path, sweep)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert message in str(info.value) and str(info.value).startswith("short.toml: ")
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err
    assert not (tmp_path / "out").exists()


def test_limits_keys_apply_to_case_files_only(tmp_path):
    path = write_sweep(tmp_path / "tiny.toml", "[sweep.grid]\nlimits.velocity_scale = [1.0]\n")
    with pytest.raises(ScenarioError, match=r"limits.velocity_scale: applies to a case file"):
        load_scenario(path)


def test_case_and_strategy_selection_span_every_point_and_resume(tmp_path, capsys):
    path = write_sweep(tmp_path / "tiny.toml", "[sweep.grid]\nrandom.limits.velocity_scale = "
                       "[0.5, 1.0]\nstrategies.alpha.damping = [0.01, 0.05]\n", count=3,
                       strategies=strategies_toml(("clip", "clip", {}),
                                                  ("alpha", "alpha", {})))  # fmt: skip
    out = tmp_path / "out"
    drawn = ["run", str(path), "--out", str(out), "--jobs", "2", "--no-progress"]
    args = [*drawn, "--no-figures"]  # the figures of a one-case, one-strategy sweep are drawn
    assert main([*drawn, "--case", "r0001", "--strategies", "alpha"]) == 0
    assert "4 run(s) done" in capsys.readouterr().out  # 2 scales x 2 dampings, one case
    tasks, runs = ResultStore(out).tables()
    assert set(runs["case"]) == {"r0001"} and set(runs["strategy"]) == {"alpha"}
    saved = {p: p.stat().st_mtime_ns for p in (out / "runs").rglob("*.json")}
    assert main(args) == 0
    assert "14 run(s) done, 4 already saved" in capsys.readouterr().out  # 3 x (2 + 4) = 18
    assert {p: p.stat().st_mtime_ns for p in saved} == saved
    full_tasks, full_runs = _tables(out)
    assert len(full_runs) == 18
    ref = tmp_path / "ref"  # the same sweep in one go, one worker: the same tables
    assert main(["run", str(path), "--out", str(ref), "--jobs", "1", "--no-progress",
                 "--no-figures"]) == 0
    capsys.readouterr()
    for a, b in zip(_tables(out), _tables(ref), strict=True):
        pd.testing.assert_frame_equal(a, b)
    assert main([*args, "--rerun", "--case", "r0000"]) == 0
    assert "6 run(s) done, 0 already saved" in capsys.readouterr().out  # r0000's 6, again
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["format_version"] == FORMAT_VERSION == 4
    assert manifest["scenario"]["sweep"]["points"] == 4
    assert manifest["settings"]["executor"] == "local"
    # the written tables carry the swept columns, also as Parquet
    csv = pd.read_csv(out / "runs.csv")
    parquet = pd.read_parquet(out / "runs.parquet")
    assert list(csv.columns)[-2:] == ["random.limits.velocity_scale", "strategies.alpha.damping"]
    assert list(parquet.columns) == list(csv.columns) and len(parquet) == 18
    assert (out / "sweep_ranking.csv").is_file() and "Ranking" in (out / "report.md").read_text()


def test_a_folder_of_a_newer_format_is_refused(tmp_path, capsys):
    path = _case_file(tmp_path, "[sweep.grid]\nsimulation.dt = [0.001]\n")
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--no-progress"]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    (out / "manifest.json").write_text(json.dumps({**manifest, "format_version": 99}))
    capsys.readouterr()
    assert main(["run", str(path), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "results format 99, newer than this hqp_compare's 4: upgrade" in err
    store = ResultStore(out)
    with pytest.raises(ResultsError, match="newer"):
        store.check_resume(manifest["scenario"])


def test_comments_do_not_change_the_scenario_hash_and_content_does(tmp_path):
    plain = _case_file(tmp_path, "", "a.toml")
    commented = tmp_path / "b.toml"
    commented.write_text("# a comment\n" + CASE_TOML.replace("gain = 50.0", "gain = 50.0  # 1/s"))
    other = tmp_path / "c.toml"
    other.write_text(CASE_TOML.replace("gain = 50.0", "gain = 51.0"))
    a, b, c = (load_scenario(p).sha256 for p in (plain, commented, other))
    assert a == b != c


def test_a_file_with_a_case_and_a_random_suite(tmp_path):
    suite = write_sweep(tmp_path / "tiny.toml", "", count=2).read_text()
    case = CASE_TOML.split("[[strategies]]")[0]
    robot = case[case.index("[robot]") :]
    path = tmp_path / "both.toml"
    path.write_text(suite.replace('name = "tiny"', 'name = "both"\ncase = "paper"') + "\n" + robot)
    scenario = load_scenario(path)
    assert list(scenario.cases.ids) == ["paper", "r0000", "r0001"]
    assert scenario.cases[0].robot.n == 6 and scenario.cases[2].id == "r0001"
    assert scenario.cases.index_of("r0001") == 2 and scenario.seed == 7
    assert len(load_scenario(path, cases=5).cases) == 6  # --cases counts the suite's cases
    path.write_text(path.read_text().replace('case = "paper"', 'case = "r0001"'))
    with pytest.raises(ScenarioError, match="case id 'r0001' is also a case of the random suite"):
        load_scenario(path)


def test_report_rebuilds_a_sweep_from_records_or_from_parquet(tmp_path, capsys):
    path = _case_file(tmp_path, '[sweep.grid]\nlimits.velocity_scale = [0.1, 1.0]\n'
                      'strategies.hqp.solver = ["daqp", "proxqp"]\n')  # fmt: skip
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--no-progress", "--no-figures"]) == 0
    capsys.readouterr()
    ranking = pd.read_csv(out / "sweep_ranking.csv")
    assert len(ranking) == 2 * 3  # per scale: alpha, hqp[solver=daqp], hqp[solver=proxqp]
    assert set(ranking["variant"]) == {"alpha", "hqp[solver=daqp]", "hqp[solver=proxqp]"}
    (out / "sweep_ranking.csv").unlink()
    assert main(["report", str(out)]) == 0
    pd.testing.assert_frame_equal(pd.read_csv(out / "sweep_ranking.csv"), ranking)
    runs = pd.read_parquet(out / "runs.parquet")
    for folder in ("runs", "traces"):
        for file in sorted((out / folder).rglob("*"), reverse=True):
            file.unlink() if file.is_file() else file.rmdir()
        (out / folder).rmdir()
    (out / "sweep_ranking.csv").unlink()
    assert main(["report", str(out)]) == 0  # from the Parquet tables
    pd.testing.assert_frame_equal(pd.read_csv(out / "sweep_ranking.csv"), ranking)
    pd.testing.assert_frame_equal(pd.read_parquet(out / "runs.parquet"), runs)


def test_a_partial_sweep_is_ranked_on_the_cases_all_variants_ran(tmp_path, capsys):
    key = "random.limits.velocity_scale"
    path = write_sweep(tmp_path / "tiny.toml", f"[sweep.grid]\n{key} = [0.5, 1.0]\n", count=3,
                       horizon=0.6)  # fmt: skip
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--jobs", "2", "--no-progress",
                 "--no-figures"]) == 0
    ResultStore(out).run_path("r0001", "alpha", {key: 1.0}).unlink()  # as if never saved
    assert main(["report", str(out)]) == 0
    capsys.readouterr()
    levels = pd.read_csv(out / "sweep_levels.csv").set_index([key, "variant", "priority"])
    assert levels.loc[(1.0, "alpha", 1), "runs"] == 2  # the tables keep every run
    assert levels.loc[(1.0, "clip", 1), "runs"] == 3
    assert levels.loc[(1.0, "clip", 1), "success_rate"] == pytest.approx(2 / 3)
    # the ranking is that of the folder without clip's r0001 at 1.0 either (r0001: clip's success)
    tasks, runs = ResultStore(out).tables()
    axes = axes_from_manifest(json.loads((out / "manifest.json").read_text()))
    common = [(t[key] == 0.5) | (t["case"] != "r0001") for t in (tasks, runs)]
    expected = ranking(tasks[common[0]], runs[common[1]], axes, 0.6)
    ranked = pd.read_csv(out / "sweep_ranking.csv")
    pd.testing.assert_frame_equal(ranked, expected, check_dtype=False)
    clip = ranked[(ranked[key] == 1.0) & (ranked["variant"] == "clip")]
    assert clip[["success_p1", "cases_p1"]].values.tolist() == [[1, 2]]
    text = (out / "report.md").read_text()
    table = text.split("\nPartial points")[1].split("\n\n")[1].splitlines()
    assert [c.strip() for c in table[2].strip("|").split("|")] == ["1", "3", "2", "1", ""]
    assert len(table) == 3  # one partial point


def test_a_task_swept_by_name_and_by_index_is_one_key(tmp_path):
    path = _case_file(tmp_path, '[sweep.grid]\ntasks.1.gain = [10.0, 20.0]\n[sweep.zip]\n'
                      'tasks."a: EE position".gain = [30.0, 40.0]\n')  # fmt: skip
    with pytest.raises(ScenarioError, match='tasks.1.gain and tasks."a: EE position".gain set '
                       "the same key: sweep it once"):  # fmt: skip
        load_scenario(path)


@pytest.mark.parametrize(
    "points",
    [
        [{"s.m.tag": "p,s.m.tag2=q", "s.m.tag2": "r"},
         {"s.m.tag": "p", "s.m.tag2": "q,s.m.tag2=r"}],
        [{"k": "A"}, {"k": "a"}],  # distinct on a case-insensitive file system too
        [{"k": "a/b"}, {"k": "a%2fb"}, {"k": "a_2fb"}],
        [{"k": 0.1}, {"k": 0.1 + 1e-16}, {"k": 1e-05}],  # an axis has values of one type
    ],
)
def test_point_names_are_injective_and_safe(points):
    names = [point_name(p) for p in points]
    assert len({n.lower() for n in names}) == len(points)
    assert all("/" not in n and len(n) <= 255 for n in names)


def test_a_single_case_sweep_records_its_case_at_every_point(tmp_path, capsys):
    path = _case_file(tmp_path, "[sweep.grid]\nlimits.velocity_scale = [0.5, 1.0]\n")
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--no-progress", "--strategies",
                 "alpha"]) == 0  # fmt: skip
    specs = [json.loads(line) for line in (out / "cases.jsonl").read_text().splitlines()]
    assert [s["point"] for s in specs] == [{"limits.velocity_scale": 0.5},
                                           {"limits.velocity_scale": 1.0}]  # fmt: skip
    assert [s["limits"]["velocity_scale"] for s in specs] == [0.5, 1.0]


def test_a_case_is_run_once_per_value_of_the_axes_that_apply_to_it(tmp_path, capsys):
    suite = write_sweep(tmp_path / "tiny.toml", "", count=2).read_text()
    case = CASE_TOML.split("[[strategies]]")[0]
    path = tmp_path / "both.toml"
    path.write_text(suite.replace('name = "tiny"', 'name = "both"\ncase = "paper"') + "\n"
                    + case[case.index("[robot]") :] + "[sweep.grid]\n"
                    "random.limits.velocity_scale = [0.5, 1.0]\n"
                    "limits.velocity_scale = [0.25, 1.0]\n")  # fmt: skip
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--no-progress", "--strategies",
                 "alpha"]) == 0  # fmt: skip
    assert "6 run(s) done" in capsys.readouterr().out  # paper at 2 scales, 2 cases at 2
    runs = pd.read_csv(out / "runs.csv")
    paper, suite_runs = runs[runs["case"] == "paper"], runs[runs["case"] != "paper"]
    assert sorted(paper["limits.velocity_scale"]) == [0.25, 1.0]
    assert paper["random.limits.velocity_scale"].isna().all()
    assert suite_runs["limits.velocity_scale"].isna().all()
    assert sorted(suite_runs["random.limits.velocity_scale"]) == [0.5, 0.5, 1.0, 1.0]


def test_an_added_strategy_cannot_duplicate_a_swept_variant(tmp_path, capsys):
    path = _case_file(tmp_path, '[sweep.grid]\nstrategies.hqp.solver = ["daqp", "proxqp"]\n')
    code = main(["run", str(path), "--out", str(tmp_path / "out"), "--no-progress",
                 "--strategy", "hqp solver=proxqp"])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "'hqp[solver=proxqp]' is a variant the sweep of short.toml already " \
        "runs: leave it out" in err  # fmt: skip


def test_results_files_get_the_usual_mode(tmp_path, capsys):
    import os

    from hqp_compare.storage.atomic import FILE_MODE

    path = _case_file(tmp_path, "[sweep.grid]\nsimulation.dt = [0.001]\n")
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out), "--no-progress", "--strategies",
                 "alpha"]) == 0  # fmt: skip
    umask = os.umask(0)
    os.umask(umask)
    assert FILE_MODE == 0o666 & ~umask
    for file in (out / "manifest.json", out / "runs.csv", next((out / "runs").rglob("*.json"))):
        assert file.stat().st_mode & 0o777 == FILE_MODE
