"""The catalogue of a user's mistakes: each is one line on stderr naming the problem, exit code
2 (a failed run is 1, an interrupt 130), and never a traceback."""

from __future__ import annotations

import json
import shutil
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from conftest import PAPER, ROOT

from hqp_compare.cli import main

RANDOM = ROOT / "scenarios" / "random.toml"
PANDA = ROOT / "scenarios" / "panda.toml"


def edited(source: Path, old: str, new: str) -> Callable[[Path], list[str]]:
    """A scenario copied with ``old`` replaced by ``new``, run into a fresh folder."""

    def make(tmp: Path) -> list[str]:
        text = source.read_text()
        assert old in text, old
        path = tmp / source.name
        path.write_text(text.replace(old, new, 1))
        return ["run", str(path), "--out", str(tmp / "out"), "--no-progress"]

    return make


def run_args(*extra: str, scenario: Path = PAPER) -> Callable[[Path], list[str]]:
    return lambda tmp: ["run", str(scenario), "--out", str(tmp / "out"), "--no-progress", *extra]


def written(content: bytes) -> Callable[[Path], list[str]]:
    def make(tmp: Path) -> list[str]:
        path = tmp / "s.toml"
        path.write_bytes(content)
        return ["run", str(path), "--out", str(tmp / "out")]

    return make


def with_folder(setup: Callable[[Path], Path], *verb: str) -> Callable[[Path], list[str]]:
    def make(tmp: Path) -> list[str]:
        return [verb[0], str(setup(tmp)), *verb[1:]]

    return make


def out_file(tmp: Path) -> list[str]:
    (tmp / "f").write_text("x")
    return ["run", str(PAPER), "--out", str(tmp / "f")]


def out_under_file(tmp: Path) -> list[str]:
    (tmp / "f").write_text("x")
    return ["run", str(PAPER), "--out", str(tmp / "f" / "sub")]


def broken_manifest(tmp: Path) -> list[str]:
    (tmp / "out").mkdir()
    (tmp / "out" / "manifest.json").write_text("{broken")
    return ["run", str(PAPER), "--out", str(tmp / "out"), "--no-progress"]


def foreign_manifest(tmp: Path) -> list[str]:
    (tmp / "out").mkdir()
    (tmp / "out" / "manifest.json").write_text('{"scenario": {"sha256": "x", "cases": 1}}')
    return ["run", str(PAPER), "--out", str(tmp / "out"), "--no-progress"]


def out_with_other_files(tmp: Path) -> list[str]:
    (tmp / "out").mkdir()
    (tmp / "out" / "notes.txt").write_text("mine")
    return ["run", str(PAPER), "--out", str(tmp / "out"), "--no-progress"]


def bench_into_results(tmp: Path) -> list[str]:
    foreign_manifest(tmp)
    return ["bench", "--strategies", "alpha", "--sizes", "6", "--robots", "", "--steps", "10",
            "--out", str(tmp / "out")]  # fmt: skip


def run_into_bench(tmp: Path) -> list[str]:
    (tmp / "out").mkdir()
    (tmp / "out" / "manifest.json").write_text('{"scenario": null}')
    (tmp / "out" / "bench.csv").write_text("x")
    return ["run", str(PAPER), "--out", str(tmp / "out"), "--no-progress"]


def broken_srdf(tmp: Path) -> list[str]:
    from hqp_compare.robots.catalog import model_files

    (tmp / "broken.srdf").write_text('<robot name="panda"><broken')
    urdf = model_files("panda")[0]
    return edited(PANDA, 'model = "panda"', f'urdf = "{urdf}"\nsrdf = "broken.srdf"')(tmp)


def plugin_raising_in_init(tmp: Path) -> list[str]:
    (tmp / "boom.py").write_text("from hqp_compare import Strategy\n\n\nclass Boom(Strategy):\n"
                                 "    name = 'boom'\n\n    def __init__(self, table='a'):\n"
                                 "        {'a': 1}[table]\n\n    def solve(self, problem):\n"
                                 "        raise AssertionError\n")  # fmt: skip
    return run_args("--strategy", f"{tmp / 'boom.py'}:Boom table=b")(tmp)


def empty_folder(tmp: Path) -> Path:
    (tmp / "empty").mkdir()
    return tmp / "empty"


def a_file(tmp: Path) -> Path:
    (tmp / "file").write_text("x")
    return tmp / "file"


def non_utf8_urdf(tmp: Path) -> list[str]:
    (tmp / "bad.urdf").write_bytes(b'<robot name="x">\xff\xfe<link name="a"/></robot>')
    return edited(PANDA, 'model = "panda"', 'urdf = "bad.urdf"')(tmp)


def results_folder(tmp: Path) -> Path:
    """A results folder (its manifest is what makes it one)."""
    (tmp / "A" / "runs").mkdir(parents=True, exist_ok=True)
    (tmp / "A" / "manifest.json").write_text('{"scenario": {"sha256": "x", "cases": 1}}')
    return tmp / "A"


def into_results(*argv: str) -> Callable[[Path], list[str]]:
    """``argv`` with ``{A}`` replaced by a results folder."""
    return lambda tmp: [a.replace("{A}", str(results_folder(tmp))) for a in argv]


def with_lock(kind: str) -> Callable[[Path], list[str]]:
    def make(tmp: Path) -> list[str]:
        out = tmp / "out"
        out.mkdir()
        outside = tmp / "outside.txt"
        outside.write_text("precious")
        (out / ".lock").mkdir() if kind == "folder" else (out / ".lock").symlink_to(outside)
        return ["run", str(PAPER), "--out", str(out), "--no-progress"]

    return make


def with_manifest(text: str) -> Callable[[Path], list[str]]:
    def make(tmp: Path) -> list[str]:
        (tmp / "out").mkdir()
        (tmp / "out" / "manifest.json").write_text(text)
        return ["report", str(tmp / "out")]

    return make


BIG = "1" + "0" * 400  # a 401-digit integer


CATALOGUE = {
    # scenario files
    "missing file": (run_args(scenario=Path("no/such.toml")), "no such scenario file"),
    "directory as scenario": (lambda tmp: ["run", str(tmp), "--out", str(tmp / "o")],
                              "is not a file"),
    "device as scenario": (lambda tmp: ["run", "/dev/null", "--out", str(tmp / "o")],
                           "is not a file"),
    "empty file": (written(b""), "is empty"),
    "not utf-8": (written(b"name = \"\xff\xfe\"\n"), "is not UTF-8"),
    "not toml": (written(b"[simulation\n"), "not valid TOML"),
    "unknown section": (edited(PAPER, "[robot]", "[robots]"), "unknown key(s) ['robots']"),
    "missing simulation": (edited(PAPER, "[simulation]", "[simulations]"), "unknown key"),
    "negative dt": (edited(PAPER, "dt = 0.001", "dt = -0.001"), "[simulation].dt: must be > 0"),
    "horizon below dt": (edited(PAPER, "horizon = 1.5", "horizon = 0.0001"), "at least one step"),
    "too many steps": (edited(PAPER, "horizon = 1.5", "horizon = 1e6"), "above the cap"),
    "string where a number goes": (edited(PAPER, "gain = 50.0", 'gain = "fast"'),
                                   "must be a number"),
    "nan target": (edited(PAPER, "target = [3.0, 2.0]", "target = [nan, 2.0]"), "must be finite"),
    "wrong target size": (edited(PAPER, "target = [3.0, 2.0]", "target = [3.0]"), "2 values"),
    "unknown task kind": (edited(PAPER, 'kind = "orientation"', 'kind = "wrist"'),
                          "must be one of"),
    "link out of range": (edited(PAPER, "link = 2", "link = 9"), "must be in 1..6"),
    "duplicate task name": (edited(PAPER, 'name = "b: EE orientation"',
                                   'name = "a: EE position"'), "duplicate task name"),
    "positive lower limit": (edited(PAPER, "lower = -10.0", "lower = 1.0"), "must be negative"),
    "limits of the wrong size": (edited(PAPER, "upper = 10.0", "upper = [1.0, 2.0]"),
                                 "must have 6 values"),
    "unknown strategy": (edited(PAPER, 'name = "clip"', 'name = "clipp"'), "clipp"),
    "unknown solver": (edited(PAPER, 'name = "weighted"',
                              'name = "weighted"\nparams = { solver = "nosolver" }'), "nosolver"),
    "bad strategy parameter": (edited(PAPER, 'name = "alpha"',
                                      'name = "alpha"\nparams = { damping = -1 }'), "damping"),
    "unknown strategy parameter": (edited(PAPER, 'name = "alpha"',
                                          'name = "alpha"\nparams = { dampling = 1 }'),
                                   "dampling"),
    "duplicate strategy label": (edited(PAPER, 'name = "clip"', 'name = "alpha"'),
                                 "duplicate strategy labels"),
    "missing plugin file": (edited(PAPER, 'name = "clip"', 'name = "nope.py:Nope"'), "nope.py"),
    "cases on a case file": (run_args("--cases", "3"), "apply to random suites only"),
    # random suites
    "unknown random key": (edited(RANDOM, "shuffle = false", "shufle = false"), "shufle"),
    "unknown pool kind": (edited(RANDOM, '"point_position"]', '"elbow"]'), "'elbow'"),
    "more levels than the pool": (edited(RANDOM, "levels = [1, 3]", "levels = [1, 5]"),
                                  "exceeds the 3 kind(s)"),
    "share above one": (edited(RANDOM, "conflicting = 0.3", "conflicting = 3"),
                        "must be a share in [0, 1]"),
    "zero cases": (run_args("--cases", "0", scenario=RANDOM), "--cases must be an integer >= 1"),
    "negative seed": (run_args("--seed", "-1", scenario=RANDOM), "--seed must be an integer"),
    "unknown case": (run_args("--case", "r9999", "--cases", "3", scenario=RANDOM),
                     "are not in this scenario"),
    # robots
    "unknown robot model": (edited(PANDA, 'model = "panda"', 'model = "pandaa"'), "pandaa"),
    "unknown frame": (edited(PANDA, 'frame = "panda_link4"', 'frame = "panda_link44"'),
                      "no frame 'panda_link44'"),
    "unknown joint in q0": (edited(PANDA, "panda_joint7 = 0.8", "panda_joint8 = 0.8"),
                            "no joint 'panda_joint8'"),
    "unknown locked joint": (edited(PANDA, '"panda_finger_joint2"]', '"panda_fingr"]'),
                             "panda_fingr"),
    "velocity of an unknown joint": (edited(PANDA, "velocity_scale = 0.3",
                                            "velocity = { panda_joint9 = 1.0 }"), "panda_joint9"),
    "position not a flag": (edited(PANDA, "position = true", "position = 1"),
                            "must be true or false"),
    "pose target not a table": (edited(PANDA, "offset = { position = [0.15, -0.2, -0.15], "
                                              "rpy = [0.3, -0.2, 0.4] }",
                                       "target = [1.0, 2.0]"), "must be a table"),
    # command line
    "jobs zero": (run_args("--jobs", "0"), "--jobs must be >= 1"),
    "negative timeout": (run_args("--run-timeout", "-1"), "--run-timeout must be a positive"),
    "unbalanced quote in --strategy": (run_args("--strategy", 'hqp solver="osqp'),
                                       "unbalanced quote"),
    "parameter without value": (run_args("--strategy", "hqp solver"), "must look like key=value"),
    "unknown --strategy": (run_args("--strategy", "nosuch"), "nosuch"),
    "--strategy already in the file": (run_args("--strategy", "alpha"), "already in paper.toml"),
    "unknown --strategies label": (run_args("--strategies", "alpha,nosuch"), "['nosuch']"),
    "--out is a file": (out_file, "is a file, not a folder"),
    "--out under a file": (out_under_file, "which is a file"),
    "broken manifest": (broken_manifest, "manifest.json is broken"),
    "folder of another scenario": (foreign_manifest, "holds results of another scenario"),
    "--out holds other files": (out_with_other_files, "(notes.txt) but no manifest.json"),
    "bench into a run's folder": (bench_into_results, "holds the results of a run"),
    "run into a bench folder": (run_into_bench, "holds a benchmark"),
    "tolerance of a pose as text": (edited(PANDA, "position = 1e-3, orientation",
                                           'position = "1mm", orientation'),
                                    "[[tasks]][1]: a value of the wrong type"),
    "rpy as text": (edited(PANDA, "rpy = [0.3, -0.2, 0.4] }", 'rpy = "up" }'),
                    "a value of the wrong type (could not convert string to float: 'up')"),
    "joints not a list": (edited(PANDA, 'kind = "posture"', 'kind = "joints"\njoints = [1]'),
                          "[[tasks]][3]: a value of the wrong type"),
    "trajectory normal as text": (edited(PANDA, "offset = [0.0, 0.08, 0.05]", "offset = [0.0, "
                                         '0.08, 0.05]\ntrajectory = { type = "circle", radius '
                                         '= 0.1, rate = 1.0, normal = "z" }'),
                                  "[[tasks]][2]: a value of the wrong type"),
    "srdf beside a model": (edited(PANDA, 'model = "panda"', 'model = "panda"\nsrdf = "x.srdf"'),
                            "[robot].srdf: applies to a robot given by `urdf`"),
    "an SRDF pinocchio cannot parse": (broken_srdf, "[robot].srdf: pinocchio cannot parse the "
                                       "SRDF"),
    "a Dask scheduler address without a port": (run_args("--executor", "dask", "--scheduler",
                                                         "notaurl"),
                                                "is no Dask scheduler address"),
    "a URDF task kind in a planar pool": (edited(RANDOM, 'pool = [', 'pool = ["com", '),
                                          "[random.tasks].pool: unknown task kind(s) ['com']"),
    "a zero base quaternion": (edited(
        PANDA, "q0 = { panda_joint1 = 0.0, panda_joint2 = -0.3, panda_joint3 = 0.0, panda_joint4 "
        "= -2.2, panda_joint5 = 0.0, panda_joint6 = 2.0, panda_joint7 = 0.8 }",
        "free_flyer = true\nq0 = [0, 0, 0, 0, 0, 0, 0, 0, -0.3, 0, -2.2, 0, 2.0, 0.8]"),
        "[robot].q0: joint 'root_joint': q[3:7] = [0.0, 0.0, 0.0, 0.0] has norm 0, not 1"),
    "a horizon of no whole number of steps": (
        edited(PAPER, "horizon = 1.5 ", "horizon = 0.1355 "),
        "[simulation].horizon: horizon 0.1355 s is not a whole number of steps of dt = 0.001 s "
        "(135.5): give e.g. 0.135 or 0.136"),
    "a plugin whose constructor raises": (plugin_raising_in_init, "boom.py:Boom' could not be "
                                          "built with {'table': 'b'}: KeyError: 'b'"),
    "a negative task gain": (edited(PAPER, "gain = 50.0", "gain = -50.0"),
                             "paper.toml: [[tasks]][1].gain: must be > 0, got -50.0"),
    "a long horizon a fraction of a step off": (
        edited(PAPER, "horizon = 1.5 ", "horizon = 600.0004 "),
        "horizon 600.0004 s is not a whole number of steps of dt = 0.001 s (600000.4)"),
    "empty --strategies": (run_args("--strategies", ""), "--strategies is empty"),
    "verify too many problems": (lambda tmp: ["verify", "--problems", "99999999999999999999"],
                                 "--problems must be between 1 and"),
    "verify empty --kinds": (lambda tmp: ["verify", "--kinds", ""], "--kinds is empty"),
    "description not a string": (edited(PAPER, 'description = "', 'description = 5\n# "'),
                                 "[scenario].description: must be a string"),
    "report of a missing folder": (lambda tmp: ["report", str(tmp / "nope")],
                                   "no such results folder"),
    "report of a file": (with_folder(a_file, "report"), "is not a folder"),
    "report of a folder never run": (with_folder(empty_folder, "report"), "has no manifest.json"),
    "verify negative seed": (lambda tmp: ["verify", "--seed", "-1"], "--seed must be"),
    "verify zero problems": (lambda tmp: ["verify", "--problems", "0"], "--problems must be"),
    "verify unknown kind": (lambda tmp: ["verify", "--kinds", "bogus"], "unknown kinds"),
    "bench sizes not numbers": (lambda tmp: ["bench", "--sizes", "six"], "comma-separated"),
    "bench unknown strategy": (lambda tmp: ["bench", "--strategies", "nosuch", "--sizes", "6"],
                               "nosuch"),
    # issue 26: values no float holds, sizes no machine holds, names no file system holds
    "deeply nested TOML": (written(b"x = " + b"[" * 5000 + b"]" * 5000), "nested too deeply"),
    "a 400-digit dt": (edited(PAPER, "dt = 0.001", f"dt = {BIG}"),
                       "[simulation].dt: must be finite (below 1.8e308 in magnitude), got an "
                       "integer of 401 digits"),
    "a 400-digit gain": (edited(PAPER, "gain = 50.0", f"gain = {BIG}"),
                         "[[tasks]][1].gain: must be finite"),
    "a 400-digit link length": (edited(PAPER, "link_lengths = [1.0,", f"link_lengths = [{BIG},"),
                                "[robot].link_lengths: must be finite"),
    "an integer of 5000 digits": (edited(PAPER, "dt = 0.001", "dt = 1" + "0" * 5000),
                                  "not valid TOML: Exceeds the limit"),
    "a 30-digit count": (edited(RANDOM, "count = 200", "count = " + "9" * 30),
                         "[random].count: must be at most 10^12 cases, got an integer of 30 "
                         "digits"),
    "a billion cases": (edited(RANDOM, "count = 200", "count = 1000000000"),
                        "1,000,000,000 cases are more than the 10,000 one run takes at once"),
    "a count of 1e23": (edited(RANDOM, "count = 200", "count = 1e23"),
                        "[random].count: must be at most 10^12 cases"),
    "--cases above the cap": (run_args("--cases", "100000000", scenario=RANDOM),
                              "100,000,000 cases are more than the 10,000 one run takes"),
    "--cases of 30 digits": (run_args("--cases", "9" * 30, scenario=RANDOM),
                             "--cases must be at most 10^12"),
    "arms of 100000 links": (edited(RANDOM, "links = [5, 12]", "links = [100000, 100000]"),
                             "[random.robot].links: max 100,000 exceeds the cap of 1,000"),
    "--jobs above what memory holds": (run_args("--jobs", "100000"),
                                       "--jobs 100,000 is more worker processes than this "
                                       "machine can hold"),
    "a URDF that is not UTF-8": (non_utf8_urdf, "bad.urdf' is not UTF-8 text (byte 16)"),
    "bench arms of 100000 joints": (lambda tmp: ["bench", "--sizes", "100000", "--strategies",
                                                 "alpha", "--robots", ""],
                                    "--sizes: at most 1,000 joints"),
    "bench 10**20 steps": (lambda tmp: ["bench", "--steps", "1" + "0" * 20, "--robots", ""],
                           "--steps and --warmup must be at most 1,000,000"),
    "a label longer than a table shows": (edited(PAPER, 'name = "clip"',
                                                 'name = "clip"\nlabel = "' + "x" * 1001 + '"'),
                                          "label: a label of 1,001 characters"),
    "a case id longer than a table shows": (edited(PAPER, 'name = "paper"', 'name = "paper"\n'
                                                   'case = "' + "x" * 1001 + '"'),
                                            "[scenario].case: a case id of 1,001 characters"),
    "a repeated strategy parameter": (run_args("--strategy", "hqp solver=osqp solver=daqp"),
                                      "parameter 'solver' is given twice: give it once"),
    "a strategy parameter nested too deeply": (
        run_args("--strategy", "hqp solver_options=" + "[" * 100_000 + "]" * 100_000),
        "the value of 'solver_options' is nested too deeply"),
    "--shift-ms 1e400": (with_folder(empty_folder, "report", "--shift-ms", "1e400"),
                         "--shift-ms must be a finite number >= 0, got inf"),
    "verify --tolerance inf": (lambda tmp: ["verify", "--tolerance", "inf"],
                               "--tolerance must be a finite number > 0, got inf"),
    "verify --tolerance nan": (lambda tmp: ["verify", "--tolerance", "nan"],
                               "--tolerance must be a finite number > 0, got nan"),
    "diff --out onto a folder's manifest": (into_results("diff", "{A}", "{A}", "--out",
                                                         "{A}/manifest.json"),
                                            "is inside the results folder"),
    "diff --out into a folder's runs": (into_results("diff", "{A}", "{A}", "--out",
                                                     "{A}/runs/paper/x.md"),
                                        "(its runs/)"),
    "verify --csv onto a folder's table": (into_results("verify", "--csv", "{A}/tasks.csv"),
                                           "(its tasks.csv)"),
    "bench --out into a folder's figures": (into_results("bench", "--strategies", "alpha",
                                                         "--sizes", "6", "--robots", "",
                                                         "--scenario", str(PAPER), "--out",
                                                         "{A}/figures"),
                                            "(its figures)"),
    "run --out into a folder's runs": (into_results("run", str(PAPER), "--out", "{A}/runs/x"),
                                       "(its runs/)"),
    "a lock that is a link": (with_lock("link"), ".lock is a symbolic link"),
    "a lock that is a folder": (with_lock("folder"), ".lock is a folder"),
    "a manifest's format_version as text": (with_manifest('{"format_version": "2"}'),
                                            "'format_version' is '2', not an integer"),
    "a manifest's scenario as text": (with_manifest('{"scenario": "oops"}'),
                                      "'scenario' is 'oops', not a dict"),
    "a manifest nested too deeply": (with_manifest("[" * 100_000 + "]" * 100_000),
                                     "manifest.json is broken (nested deeper than"),
}  # fmt: skip


@pytest.mark.parametrize("kind", sorted(CATALOGUE))
def test_a_users_mistake_is_one_line_and_exit_2(kind, tmp_path, capsys):
    make, message = CATALOGUE[kind]
    code = main(make(tmp_path))
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2, (kind, err)
    assert len(err) == 1, (kind, err)
    assert message in err[0], (kind, err[0])
    assert "Traceback" not in err[0] and err[0].startswith("hqp-compare ")


def test_the_catalogue_is_large():
    assert len(CATALOGUE) >= 40


def test_an_unexpected_error_is_one_line_with_the_way_to_the_traceback(monkeypatch, capsys):
    def boom(args):
        raise RuntimeError("a bug\nacross lines")

    monkeypatch.setattr("hqp_compare.cli.strategies.run", boom)
    assert main(["strategies"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["hqp-compare strategies: internal error: RuntimeError: a bug across lines "
                   "(run with --debug for the traceback)"]  # fmt: skip
    with pytest.raises(RuntimeError, match="a bug"):
        main(["--debug", "strategies"])


@pytest.mark.parametrize("argv", [["run", str(PAPER), "--out", "o", "--jobs", "abc"], ["rn"],
                                  ["run"], ["report", "x", "--shift-ms", "ten"],
                                  ["run", str(PAPER), "--out", "o", "--cases", "1e23"],
                                  ["bench", "--steps", "1e20"]])  # fmt: skip
def test_a_mistyped_command_line_is_one_line(argv, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert exit_info.value.code == 2 and len(err) == 1, err
    assert err[0].startswith("hqp-compare") and err[0].endswith("--help)"), err


def test_a_package_the_command_needs_and_lacks_is_one_line_naming_it(monkeypatch, capsys):
    def needs(args):
        raise ModuleNotFoundError("No module named 'pinocchio'", name="pinocchio")

    monkeypatch.setattr("hqp_compare.cli.strategies.run", needs)
    assert main(["strategies"]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "hqp-compare strategies: error: this needs the Python package 'pinocchio', which is not "
        "installed: pip install pin"]  # fmt: skip

    def bug(args):
        raise ModuleNotFoundError("No module named 'hqp_compare.nosuch'", name="hqp_compare.nosuch")

    monkeypatch.setattr("hqp_compare.cli.strategies.run", bug)
    assert main(["strategies"]) == 1  # a module of this package missing is a bug
    assert "internal error: ModuleNotFoundError" in capsys.readouterr().err


def test_warnings_are_one_line_in_the_cli_and_its_workers(tmp_path, capfd):
    """A plugin's warning (in this process and in the worker that runs it) keeps its origin
    but not its source line; the tool's own read ``hqp-compare: warning: ...``."""
    from hqp_compare.errors import format_warning

    (tmp_path / "loud.py").write_text(
        "import warnings\n\nfrom hqp_compare import Strategy, get_strategy\n\n\n"
        "class Loud(Strategy):\n    name = 'loud'\n\n    def __init__(self):\n"
        "        warnings.warn('experimental,\\nbeware')\n"
        "        self.inner = get_strategy('clip')\n\n    def solve(self, problem):\n"
        "        return self.inner.solve(problem)\n")  # fmt: skip
    short = run_args("--strategies", "alpha", "--strategy", f"{tmp_path / 'loud.py'}:Loud",
                     "--jobs", "1", "--no-figures")(tmp_path)  # fmt: skip
    assert main(short) == 0
    err = capfd.readouterr().err.splitlines()
    # the worker's (this process's own is recorded by pytest), its source line left out
    assert err and set(err) == {f"{tmp_path / 'loud.py'}:10: UserWarning: experimental, beware"}
    ours = format_warning("a\nb", UserWarning, str(ROOT / "hqp_compare" / "cli" / "run.py"), 1)
    assert ours == "hqp-compare: warning: a b\n"


@pytest.mark.parametrize("module", ["tabulate", "pyarrow"])
def test_a_missing_optional_dependency_of_pandas_is_named(tmp_path, monkeypatch, capsys, module):
    """pandas names them in an ImportError's message only (markdown tables, parquet)."""
    folder = tmp_path / "paper"
    shutil.copytree(ROOT / "results" / "paper", folder)
    monkeypatch.setitem(sys.modules, module, None)  # its import fails
    assert main(["report", str(folder)]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        f"hqp-compare report: error: this needs the Python package {module!r}, which is not "
        f"installed: pip install {module}"]  # fmt: skip


def test_an_unlimited_joint_velocity_is_accepted(tmp_path, capsys):
    text = PANDA.read_text().replace("velocity_scale = 0.3", "velocity = inf")
    text = text.replace("horizon = ", "horizon = 0.02 # ", 1)
    (tmp_path / "panda.toml").write_text(text)
    code = main(["run", str(tmp_path / "panda.toml"), "--out", str(tmp_path / "out"),
                 "--strategies", "unconstrained", "--jobs", "1", "--no-progress"])  # fmt: skip
    assert code == 0, capsys.readouterr().err


def test_a_suite_none_of_whose_runs_finish_says_so(tmp_path, capsys):
    text = RANDOM.read_text().replace("singular_margin = ", "singular_margin = 0.9 # ", 1)
    (tmp_path / "random.toml").write_text(text)
    code = main(["run", str(tmp_path / "random.toml"), "--cases", "2", "--strategies", "alpha",
                 "--out", str(tmp_path / "out"), "--jobs", "1", "--no-progress"])  # fmt: skip
    out = capsys.readouterr().out
    assert code == 1 and "no run finished" in out and "Empty DataFrame" not in out


def test_a_urdf_the_parser_rejects_is_one_line_on_the_real_stderr(tmp_path):
    """urdfdom (C++) prints its own error lines on file descriptor 2, which capsys does not
    see: the command runs in a process of its own here."""
    import subprocess
    import sys

    (tmp_path / "bad.urdf").write_text('<robot name="x"><link name="a"/><joint')
    text = PANDA.read_text().replace('model = "panda"', 'urdf = "bad.urdf"')
    (tmp_path / "s.toml").write_text(text)
    done = subprocess.run([sys.executable, "-m", "hqp_compare", "run", str(tmp_path / "s.toml"),
                           "--out", str(tmp_path / "out")], capture_output=True, text=True,
                          cwd=ROOT)  # fmt: skip
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, done.stderr
    assert "[robot].urdf: robot from URDF: pinocchio cannot parse the URDF" in lines[0]


def test_hidden_files_and_a_run_scenario_folder_are_no_obstacle_to_run(tmp_path, capsys):
    from conftest import short_paper

    from hqp_compare.runner import run_scenario
    from hqp_compare.scenario import load_scenario

    scenario = short_paper(tmp_path)
    hidden = tmp_path / "hidden"
    (hidden / ".ipynb_checkpoints").mkdir(parents=True)
    (hidden / ".DS_Store").write_text("x")
    args = ["run", str(scenario), "--strategies", "alpha", "--jobs", "1", "--no-progress",
            "--no-figures"]  # fmt: skip
    assert main([*args, "--out", str(hidden)]) == 0, capsys.readouterr().err
    bare = tmp_path / "bare"
    run_scenario(load_scenario(scenario), bare, jobs=1, progress=False, strategies=["alpha"],
                 keep_traces=True)  # as the CLI keeps them for a single case
    assert main([*args, "--out", str(bare)]) == 0, capsys.readouterr().err
    assert "0 run(s) done, 1 already saved" in capsys.readouterr().out


@pytest.mark.parametrize("argv, message", [
    (["run", str(PAPER), "--out", "o", "--strategy", "hqp solver=osqp solver=daqp"],
     "parameter 'solver' is given twice: give it once"),
    (["report", "nowhere", "--shift-ms", "1e400"], "--shift-ms must be a finite number >= 0"),
    (["verify", "--tolerance", "inf"], "--tolerance must be a finite number > 0"),
])  # fmt: skip
def test_values_accepted_silently_before_are_one_line_errors(argv, message, tmp_path, capsys,
                                                           monkeypatch):  # fmt: skip
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not (tmp_path / "o").exists()  # refused before anything ran


def test_an_out_file_inside_a_results_folder_is_refused(tmp_path, capsys):
    """diff A A --out A/manifest.json overwrote the manifest with Markdown (issue 26, item 4)."""
    folder = tmp_path / "res"
    shutil.copytree(ROOT / "tests" / "data" / "format2-paper", folder)
    before = (folder / "manifest.json").read_bytes()
    for target in (folder / "manifest.json", folder / "runs" / "paper" / "x.md"):
        assert main(["diff", str(folder), str(folder), "--out", str(target)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "inside the results folder" in err[0], err
    assert (folder / "manifest.json").read_bytes() == before
    assert main(["diff", str(folder), str(folder), "--out", str(tmp_path / "d.md")]) == 0
    assert (tmp_path / "d.md").read_text().startswith("#")


@pytest.mark.parametrize("args, file_edit", [
    (["--cases", "100000000"], None),
    ([], ("count = 200 ", "count = 1000000000 ")),
])  # fmt: skip
def test_a_suite_too_large_to_run_whole_is_refused_before_any_case(args, file_edit, tmp_path,
                                                                  capsys):  # fmt: skip
    """A suite of 10^8 cases grew to 8 GB before its first run (issue 26, item 12); one case
    of it, picked with --case, still runs alone."""
    text = RANDOM.read_text()
    if file_edit is not None:
        assert file_edit[0] in text
        text = text.replace(*file_edit)
    (tmp_path / "big.toml").write_text(text)
    argv = ["run", str(tmp_path / "big.toml"), "--out", str(tmp_path / "o"), "--no-progress", *args]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "more than the 10,000 one run takes at once" in err[0], err
    assert not (tmp_path / "o" / "runs").exists()


def test_a_case_named_dot_dot_stays_inside_its_folder(tmp_path, capsys):
    """A case id of ".." wrote its records beside the manifest and a label "manifest" could
    overwrite it (issue 26, item 2): names are escaped, the folder keeps its own files."""
    text = PAPER.read_text().replace('name = "paper"', 'name = ".."', 1)
    text = text.replace("horizon = 1.5", "horizon = 0.01")
    text += '\n[[strategies]]\nname = "clip"\nlabel = "manifest"\n'
    (tmp_path / "dots.toml").write_text(text)
    out = tmp_path / "out"
    args = ["run", str(tmp_path / "dots.toml"), "--out", str(out), "--strategies",
            "alpha,manifest", "--jobs", "1", "--no-progress", "--no-figures"]  # fmt: skip
    assert main(args) == 0
    records = sorted(p.relative_to(out).as_posix() for p in (out / "runs").rglob("*.json"))
    assert records == ["runs/%2e%2e/alpha.json", "runs/%2e%2e/manifest.json"]
    manifest = json.loads((out / "manifest.json").read_text())
    assert "format_version" in manifest and not (tmp_path / "alpha.json").exists()
    capsys.readouterr()
    assert main(args) == 0 and "0 run(s) done, 2 already saved" in capsys.readouterr().out
