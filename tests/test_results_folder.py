"""A results folder that cannot be silently corrupted: broken records are named and recomputed,
one writer at a time, temporaries cleaned, unwritable outputs refused before any work."""

from __future__ import annotations

import errno
import json
import multiprocessing
import os
import tempfile

import pandas as pd
import pytest
from conftest import short_paper

from hqp_compare import load
from hqp_compare.cli import main
from hqp_compare.errors import ResultsError
from hqp_compare.runner.worker import failed_case_record
from hqp_compare.schema import failed_run_row, failed_task_row
from hqp_compare.storage import FolderLock, ResultStore, writable_folder
from hqp_compare.storage.results_folder import record_problem


def run(tmp_path, out, *extra):
    return main(["run", str(short_paper(tmp_path)), "--out", str(out), "--jobs", "1",
                 "--no-progress", "--strategies", "alpha,clip", *extra])  # fmt: skip


@pytest.fixture
def finished(tmp_path):
    out = tmp_path / "out"
    assert run(tmp_path, out) == 0
    return out


def named_left_out_and_recomputed(tmp_path, finished, capsys, path, good):
    """The broken record at ``path`` (of good record ``good``, of run alpha) is named by
    ``report`` and ``load``, left out of their tables, and recomputed by a resume."""
    store = ResultStore(finished, scenario=good["scenario"])
    assert not store.is_done("paper", "alpha") and store.is_done("paper", "clip")
    capsys.readouterr()
    assert main(["report", str(finished), "--no-figures"]) == 0  # names it, does not crash
    err = capsys.readouterr().err
    assert str(path) in err and ("broken run record" in err or "not of this file's run" in err)
    assert "**left out**: 1 run record(s)" in (finished / "report.md").read_text()
    assert set(pd.read_csv(finished / "runs.csv")["strategy"]) == {"clip"}
    results = load(finished)
    assert len(results.broken) == 1 and str(path) in results.broken[0]
    assert set(results.runs["strategy"]) == set(results.tasks["strategy"]) == {"clip"}
    assert run(tmp_path, finished) == 0  # resume recomputes exactly the broken run
    assert "**left out**" not in (finished / "report.md").read_text()
    again = json.loads(path.read_text())

    def untimed(run):
        return {k: v for k, v in run.items() if not k.startswith("step_time")}

    assert untimed(again["run"]) == untimed(good["run"]) and again["tasks"] == good["tasks"]
    assert set(pd.read_csv(finished / "runs.csv")["strategy"]) == {"alpha", "clip"}


@pytest.mark.parametrize(
    "content",
    [b"", b"{}", b'{"case": "paper", "strategy": "alpha", "run": {}, "ta', b"\xff\xfe\x00",
     b"[1, 2]", b'{"case": "paper", "strategy": "clip", "run": {}, "tasks": []}'],
    ids=["empty", "empty-object", "truncated", "not-utf8", "a-list", "another-run"],
)  # fmt: skip
def test_broken_record_is_named_and_recomputed(tmp_path, finished, capsys, content):
    path = finished / "runs" / "paper" / "alpha.json"
    good = json.loads(path.read_text())
    path.write_bytes(content)
    named_left_out_and_recomputed(tmp_path, finished, capsys, path, good)


def task_field(key, value):
    def edit(record):
        record["tasks"][0][key] = value

    return edit


def run_field(key, value):
    def edit(record):
        record["run"][key] = value

    return edit


def tasks(value):
    def edit(record):
        record["tasks"] = value

    return edit


def no_priority(record):
    del record["tasks"][0]["priority"]


@pytest.mark.parametrize(
    "edit",
    [task_field("convergence_time", "abc"), run_field("saturated_fraction", True),
     task_field("priority", "first"), task_field("rise_steps", "x"), run_field("steps", None),
     task_field("converged", "yes"), run_field("contract_violation", 1),
     task_field("task", 7), run_field("status", None), no_priority,
     tasks([1, 2]), tasks([])],
    ids=["float", "float-bool", "int", "nullable-int", "int-null", "bool", "nullable-bool",
         "str", "str-null", "key-missing", "tasks-not-rows", "tasks-empty"],
)  # fmt: skip
def test_wrong_typed_record_is_named_and_recomputed(tmp_path, finished, capsys, edit):
    path = finished / "runs" / "paper" / "alpha.json"
    good = json.loads(path.read_text())
    record = json.loads(path.read_text())
    edit(record)
    path.write_text(json.dumps(record, allow_nan=True))
    named_left_out_and_recomputed(tmp_path, finished, capsys, path, good)


def test_records_of_failed_runs_are_not_broken():
    tasks = [failed_task_row("c", "s", "t", 1)]  # every metric NaN, as the runner saves them
    failed = {"case": "c", "strategy": "s", "run": failed_run_row("c", "s", "boom", 3),
              "tasks": tasks}  # fmt: skip
    unbuilt = failed_case_record("c", "s", "case not generated: boom", {}, {})  # no tasks
    for record in (failed, unbuilt):
        assert record_problem(json.loads(json.dumps(record))) is None


def test_record_of_another_scenario_is_not_done(finished):
    store = ResultStore(finished, scenario="0" * 64)
    assert not store.is_done("paper", "alpha")
    assert len(store.records()[1]) == 2


def test_broken_manifest_is_one_line(tmp_path, finished, capsys):
    (finished / "manifest.json").write_text("{not json")
    assert run(tmp_path, finished) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "manifest.json is broken" in err[0]


def test_another_seed_or_scenario_is_refused(tmp_path, finished, capsys):
    other = tmp_path / "other.toml"
    other.write_text(short_paper(tmp_path).read_text().replace("gain = 50", "gain = 51"))
    assert main(["run", str(other), "--out", str(finished), "--no-progress"]) == 2
    assert "holds results of another scenario" in capsys.readouterr().err


def _hold(folder, ready, release):
    with FolderLock(folder):
        ready.set()
        release.wait(30)


def test_one_writer_per_folder_and_stale_lock_recovered(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    ctx = multiprocessing.get_context("spawn")
    ready, release = ctx.Event(), ctx.Event()
    holder = ctx.Process(target=_hold, args=(out, ready, release))
    holder.start()
    try:
        assert ready.wait(60)
        assert run(tmp_path, out) == 2
        err = capsys.readouterr().err
        assert "being written by another hqp-compare run" in err and f"pid {holder.pid}" in err
    finally:
        holder.kill()  # a killed holder: its lock is released by the system
        holder.join()
    assert run(tmp_path, out) == 0


def test_temporaries_of_an_interrupted_write_are_removed(tmp_path, finished):
    litter = [finished / "figures" / ".errors.png.abc.tmp", finished / "runs" / ".x.json.1.tmp"]
    for path in litter:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("half")
    assert run(tmp_path, finished) == 0
    assert not any(p.exists() for p in litter)


def test_output_that_is_a_file_or_under_one_is_refused(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    for out, message in (
        (blocker, "is a file, not a folder"),
        (blocker / "sub", "which is a file"),
    ):
        assert run(tmp_path, out) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and message in err[0], err
    assert main(["bench", "--out", str(blocker), "--strategies", "alpha", "--sizes", "6"]) == 2
    assert "is a file" in capsys.readouterr().err
    assert main(["verify", "--csv", str(tmp_path), "--problems", "1"]) == 2
    assert "is a folder" in capsys.readouterr().err


@pytest.fixture
def read_only(monkeypatch):
    """A read-only file system, simulated (the tests run as root, where chmod does not bite)."""

    def refuse(*args, **kwargs):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS))

    monkeypatch.setattr(tempfile, "mkstemp", refuse)


def test_read_only_outputs_are_refused_before_any_work(tmp_path, finished, read_only, capsys):
    with pytest.raises(ResultsError, match="Read-only file system"):
        writable_folder(tmp_path / "new")
    cases = [
        ["run", str(short_paper(tmp_path)), "--out", str(tmp_path / "ro"), "--no-progress"],
        ["report", str(finished)],
        ["bench", "--out", str(tmp_path / "b"), "--strategies", "alpha", "--sizes", "6"],
        ["verify", "--csv", str(tmp_path / "v" / "gaps.csv"), "--problems", "1"],
    ]
    for argv in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "Read-only file system" in err[0], (argv, err)
