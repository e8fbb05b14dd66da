"""``hqp-compare`` end to end, and the errors promised for bad scenario files."""

import json
import os
import re
import subprocess
import sys

import pandas as pd
import pytest
from conftest import PAPER, ROOT, short_paper

from hqp_compare.cli import main
from hqp_compare.scenario import load_scenario


def test_run_writes_every_output(tmp_path, capsys):
    out = tmp_path / "out"
    code = main(["run", str(short_paper(tmp_path)), "--out", str(out), "--jobs", "2",
                 "--no-progress"])  # fmt: skip
    assert code == 0
    tasks = pd.read_csv(out / "tasks.csv")
    runs = pd.read_csv(out / "runs.csv")
    labels = [spec.label for spec in load_scenario(PAPER).strategies]
    assert {"unconstrained", "clip", "uniform", "alpha", "hqp"} <= set(labels)
    assert sorted(runs["strategy"]) == sorted(labels) and (runs["status"] == "ok").all()
    assert len(tasks) == 3 * len(labels) and {"convergence_time", "rise_steps", "inversion_steps",
                                 "direction_error"} <= set(tasks.columns)  # fmt: skip
    assert {"max_bound_violation", "saturated_fraction", "step_time_median_us",
            "step_time_p99_us", "failed_steps"} <= set(runs.columns)  # fmt: skip
    traces = pd.read_parquet(out / "traces.parquet")
    assert len(traces) == len(labels) * 51 and "qdot[joint6]" in traces
    assert "scale[level 3]" in traces and "error[c: link-2 position]" in traces
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["versions"]["qpsolvers"] and manifest["scenario"]["sha256"]
    assert manifest["machine"]["cores"] >= 1
    report = (out / "report.md").read_text()
    assert "## Per-task metrics" in report and "| alpha" in report and "numpy" in report
    for name in ("errors", "errors_by_task", "joint_velocities", "scales"):
        assert (out / "figures" / f"{name}.png").stat().st_size > 1000
    printed = capsys.readouterr().out
    assert "t_conv a: EE position [s]" in printed
    first_words = [line.split()[0] for line in printed.splitlines() if line.strip()]
    assert [w for w in first_words if w in labels] == labels  # in the scenario's order


@pytest.mark.parametrize("kind", ["single-case", "suite", "sweep"])
def test_no_figures_writes_tables_and_report_and_report_draws_them_later(tmp_path, kind):
    """``run --no-figures`` (the API's ``figures=False``) writes the tables and report.md but
    no figure; ``report`` on the folder then draws them and links them in report.md."""
    from suite_helpers import write_sweep

    from hqp_compare import run
    from hqp_compare.reporting.markdown import FIGURES_NOT_DRAWN

    out = tmp_path / "out"
    if kind == "suite":  # the suite report, through the API
        run(ROOT / "scenarios" / "random.toml", strategies=["clip", "alpha"], cases=2,
            out=out, jobs=1, progress=False, figures=False)  # fmt: skip
    else:  # the single-case and the sweep reports, through the CLI
        path = (short_paper(tmp_path) if kind == "single-case" else write_sweep(
            tmp_path / "tiny.toml", "[sweep.grid]\nrandom.limits.velocity_scale = [0.5, 1.0]\n",
            count=2))  # fmt: skip
        assert main(["run", str(path), "--out", str(out), "--jobs", "1", "--no-progress",
                     "--strategies", "alpha,clip", "--no-figures"]) == 0  # fmt: skip
    assert (out / "tasks.csv").is_file() and (out / "runs.csv").is_file()
    report = (out / "report.md").read_text()
    assert "](figures/" not in report and not list(out.rglob("*.png"))
    assert f"\n- figures: {FIGURES_NOT_DRAWN}\n" in report  # said in its header
    assert main(["report", str(out)]) == 0
    assert FIGURES_NOT_DRAWN not in (out / "report.md").read_text()
    drawn = sorted(p.name for p in (out / "figures").glob("*.png"))
    expected = {"suite": ["convergence_time_box.png", "profiles.png"],
                "single-case": ["errors.png", "errors_by_task.png", "joint_velocities.png",
                                "scales.png"],
                "sweep": ["sweep_success_rate_random.limits.velocity_scale.png"]}[kind]
    assert set(expected) <= set(drawn)
    assert all(f"figures/{name}" in (out / "report.md").read_text() for name in drawn)


def test_rerun_resumes_and_select(tmp_path):
    out = tmp_path / "out"
    scenario = str(short_paper(tmp_path))
    main(["run", scenario, "--out", str(out), "--strategies", "alpha", "--jobs", "1",
          "--no-progress", "--no-figures"])  # fmt: skip
    first = (out / "runs" / "paper" / "alpha.json").stat().st_mtime_ns
    assert not (out / "runs" / "paper" / "clip.json").exists()
    main(["run", scenario, "--out", str(out), "--strategies", "alpha,clip", "--jobs", "1",
          "--no-progress", "--no-figures"])  # fmt: skip
    assert (out / "runs" / "paper" / "alpha.json").stat().st_mtime_ns == first  # not recomputed
    assert set(pd.read_csv(out / "runs.csv")["strategy"]) == {"alpha", "clip"}


def test_strategies_verb_lists_builtins(capsys):
    assert main(["strategies"]) == 0
    out = capsys.readouterr().out
    for name in ("alpha", "clip", "uniform", "unconstrained", "hqp"):
        assert name in out


def test_help_on_every_verb(capsys):
    from hqp_compare.cli import COMMANDS

    for verb in COMMANDS:
        with pytest.raises(SystemExit) as exit_info:
            main([verb, "--help"])
        assert exit_info.value.code == 0 and "usage: hqp-compare" in capsys.readouterr().out, verb


def test_python_dash_m_entry_point():
    res = subprocess.run([sys.executable, "-m", "hqp_compare", "--help"], capture_output=True,
                         text=True)  # fmt: skip
    assert res.returncode == 0 and "usage: hqp-compare" in res.stdout


BAD = [
    ("horizon = 1.5", "horizon = 1.5\nspeed = 3", r"\[simulation\]: unknown key\(s\) \['speed'\]"),
    ("target = [3.0, 2.0]", "target = [3.0, 2.0, 1.0]", r"\[\[tasks\]\]\[1\]\.target: must have 2"),
    ("upper = 10.0", "upper = -10.0", r"\[limits\]\.upper: must be positive"),
    ("gain = 50.0", "gain = nan", r"\[\[tasks\]\]\[1\]\.gain: must be finite"),
    ("q0 = [1.5707963267948966, -0.4, -0.4, -0.4, -0.4, -0.4]", "q0 = [0.0, 0.0]",
     r"\[robot\]\.q0: must have 6 values"),
    ('name = "hqp"', 'name = "hqp"\nparams = { solver = "nosuch" }', r"QP solver 'nosuch'"),
    ('name = "alpha"', 'name = "alfa"', r"unknown strategy 'alfa'.*available: .*alpha"),
    ('kind = "position"\ntarget = [3.0', 'kind = "pose"\ntarget = [3.0',
     r"\[\[tasks\]\]\[1\]\.kind: must be one of"),
    ("dt = 0.001", "dt = 0.001 0.1", "not valid TOML"),
]  # fmt: skip


@pytest.mark.parametrize("old, new, message", BAD)
def test_bad_scenario_files_give_clear_errors(tmp_path, capsys, old, new, message):
    text = PAPER.read_text()
    assert old in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(old, new, 1))
    assert main(["run", str(bad), "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err
    assert re.search(message, err), err
    assert "Traceback" not in err


def test_missing_file_and_bad_args(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.toml"), "--out", str(tmp_path)]) == 2
    assert "no such scenario file" in capsys.readouterr().err
    assert main(["run", str(PAPER), "--out", str(tmp_path), "--jobs", "0"]) == 2
    assert main(["run", str(PAPER), "--out", str(tmp_path), "--strategies", "nope"]) == 2
    assert "nope" in capsys.readouterr().err


def test_a_verb_parses_with_its_own_module_only():
    """``hqp-compare run ...`` builds the parser of ``run`` alone (the other verbs' modules,
    ``diff``'s pandas among them, stay unimported); ``--help`` and a mistyped verb get all."""
    from hqp_compare.cli import COMMANDS, _verb

    assert _verb(["--debug", "run", "paper.toml"]) == ("run",)
    assert _verb(["--help"]) == COMMANDS and _verb(["rn", "x"]) == COMMANDS
    code = (
        "import sys\n"
        "from hqp_compare.cli import main\n"
        "try:\n"
        "    main(['run', '--help'])\n"
        "except SystemExit:\n"
        "    pass\n"
        "loaded = sorted(m for m in ('hqp_compare.cli.diff', 'hqp_compare.cli.bench', 'pandas')\n"
        "                if m in sys.modules)\n"
        "assert loaded == [], loaded\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "usage: hqp-compare run" in done.stdout


def test_a_reader_that_went_away_ends_the_command_quietly():
    """``hqp-compare ... | head``: stdout's pipe closed by its reader is exit 141, no error."""
    read, write = os.pipe()
    os.close(read)
    try:
        done = subprocess.run([sys.executable, "-m", "hqp_compare", "strategies"], stdout=write,
                              stderr=subprocess.PIPE, cwd=ROOT)  # fmt: skip
    finally:
        os.close(write)
    assert done.returncode == 141 and done.stderr == b"", done.stderr


@pytest.mark.parametrize("after", ["an error", "a normal end"])
def test_a_sigterm_whose_interrupt_was_swallowed_still_ends_as_terminated(monkeypatch, capsys,
                                                                          after):  # fmt: skip
    """Raised inside a ``__del__`` or a lock's release, the Terminated of a SIGTERM is lost;
    what follows (a broken pool's error, or the command's end) is reported as terminated."""
    import signal
    import time

    from hqp_compare.cli import Terminated

    def command(args):
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(1.0)  # the handler raises here
        except Terminated:
            pass  # swallowed, as in a __del__
        if after == "an error":
            raise RuntimeError("release unlocked lock")

    monkeypatch.setattr("hqp_compare.cli.strategies.run", command)
    assert main(["strategies"]) == 143
    assert capsys.readouterr().err.strip().splitlines() == [
        "hqp-compare strategies: terminated; finished results are kept"]
    monkeypatch.setattr("hqp_compare.cli.strategies.run", lambda args: 0)
    assert main(["strategies"]) == 0  # the next command starts afresh
