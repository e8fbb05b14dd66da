"""A results folder that cannot be silently corrupted: broken records are named and recomputed,
one writer at a time, temporaries cleaned, unwritable outputs refused before any work."""

from __future__ import annotations

import errno
import json
import multiprocessing
import os
import shutil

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


def run(tmp_path, out, *extra, figures=False):
    """``hqp-compare run`` of the short paper case (alpha and clip) into ``out``; without the
    figures unless ``figures`` (the records and tables are what this module checks)."""
    return main(["run", str(short_paper(tmp_path)), "--out", str(out), "--jobs", "1",
                 "--no-progress", "--strategies", "alpha,clip",
                 *([] if figures else ["--no-figures"]), *extra])  # fmt: skip


@pytest.fixture(scope="module")
def finished_once(tmp_path_factory):
    """One finished folder for the module (a run takes seconds): tests get copies of it."""
    tmp = tmp_path_factory.mktemp("finished")
    out = tmp / "out"
    assert run(tmp, out, figures=True) == 0
    return out


@pytest.fixture
def finished(tmp_path, finished_once):
    """A finished folder of this test's own: a copy of the module's, files and times alike."""
    out = tmp_path / "out"
    shutil.copytree(finished_once, out, symlinks=True)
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


@pytest.mark.parametrize("after", ["open", "chmod", "write", "fsync"])
def test_an_interrupt_at_any_step_of_a_write_leaves_no_temporary(tmp_path, monkeypatch, after):
    """A Ctrl-C right after any step of a write, the first being the temporary file's creation
    (``tempfile.mkstemp`` named the file only after creating it, so an interrupt between the
    two left it behind): the old file stays, and no temporary."""
    from hqp_compare.storage import atomic

    target = tmp_path / "record.json"
    target.write_text("old")

    def write(tmp):
        tmp.write_text("new")
        if after == "write":
            raise KeyboardInterrupt

    if after != "write":
        step = getattr(os, after)

        def interrupted(*args, **kwargs):
            step(*args, **kwargs)
            raise KeyboardInterrupt

        monkeypatch.setattr(atomic.os, after, interrupted)
    with pytest.raises(KeyboardInterrupt):
        atomic.atomic_write(target, write)
    monkeypatch.undo()
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["record.json"]


def test_an_interrupt_after_the_write_probe_is_created_leaves_no_probe(tmp_path, monkeypatch):
    """The check that a folder is writable creates a probe file and removes it, also after a
    Ctrl-C right after its creation (``tempfile.mkstemp`` named it only after creating it)."""
    from hqp_compare.storage import atomic
    from hqp_compare.storage.writable import writable_folder

    create = os.open

    def interrupted(*args, **kwargs):
        create(*args, **kwargs)
        raise KeyboardInterrupt

    monkeypatch.setattr(atomic.os, "open", interrupted)
    with pytest.raises(KeyboardInterrupt):
        writable_folder(tmp_path / "out")
    monkeypatch.undo()
    assert list((tmp_path / "out").iterdir()) == []
    assert writable_folder(tmp_path / "out") == tmp_path / "out"
    assert list((tmp_path / "out").iterdir()) == []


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

    from hqp_compare.storage import atomic

    # where every file or probe of an output is created
    monkeypatch.setattr(atomic, "create_private", refuse)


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


# -- issue 26: a folder that cannot write outside itself, lose runs or stay stuck -------------


def alpha_record(out):
    return out / "runs" / "paper" / "alpha.json"


def one_line(capsys, *needles):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and all(n in err[0] for n in needles), err
    return err[0]


@pytest.mark.parametrize("verb", ["report", "run"])
def test_a_lock_linked_to_a_file_outside_is_refused_and_the_file_kept(tmp_path, finished,
                                                                       capsys, verb):  # fmt: skip
    outside = tmp_path / "outside.txt"
    outside.write_text("precious")
    (finished / ".lock").unlink()
    (finished / ".lock").symlink_to(outside)
    capsys.readouterr()
    code = (main(["report", str(finished), "--no-figures"]) if verb == "report"
            else run(tmp_path, finished))  # fmt: skip
    assert code == 2
    one_line(capsys, ".lock is a symbolic link", "remove it")
    assert outside.read_text() == "precious"


@pytest.mark.parametrize("kind", ["folder", "fifo", "device"])
def test_a_lock_that_is_no_file_is_one_line(tmp_path, finished, capsys, kind):
    lock = finished / ".lock"
    lock.unlink()
    if kind == "folder":
        lock.mkdir()
    elif kind == "fifo":
        os.mkfifo(lock)
    else:
        os.symlink("/dev/zero", lock)  # a link: refused as one
    capsys.readouterr()
    assert run(tmp_path, finished) == 2
    one_line(capsys, str(lock), "remove it and run again")


@pytest.mark.parametrize("folder", ["figures", "runs", "runs/paper", "traces"])
def test_a_linked_folder_inside_is_never_written_through(tmp_path, finished, capsys, folder):
    elsewhere = tmp_path / "elsewhere"
    inside = finished / folder
    os.rename(inside, elsewhere)
    inside.symlink_to(elsewhere)
    before = sorted(p.name for p in elsewhere.rglob("*"))
    capsys.readouterr()
    assert main(["report", str(finished)]) == 2
    one_line(capsys, f"{folder} is a symbolic link inside the results folder")
    assert run(tmp_path, finished, "--rerun") == 2
    one_line(capsys, f"{folder} is a symbolic link inside the results folder")
    assert sorted(p.name for p in elsewhere.rglob("*")) == before


def test_a_write_through_a_link_made_during_the_run_is_refused(tmp_path):
    from hqp_compare.storage import atomic_write_text

    out = tmp_path / "out"
    (out / "figures").mkdir(parents=True)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    with FolderLock(out):
        atomic_write_text(out / "figures" / "a.txt", "fine")
        os.rename(out / "figures", tmp_path / "moved")
        (out / "figures").symlink_to(elsewhere)
        with pytest.raises(ResultsError, match="figures is a symbolic link"):
            atomic_write_text(out / "figures" / "b.txt", "refused")
        (out / "link.txt").symlink_to(elsewhere / "target.txt")
        atomic_write_text(out / "link.txt", "replaces the link")  # the link, not its target
    assert not (elsewhere / "target.txt").exists() and not (out / "link.txt").is_symlink()
    assert list(elsewhere.iterdir()) == []
    atomic_write_text(out / "figures" / "c.txt", "no lock held: not a results folder write")


@pytest.mark.parametrize("case, labels", [("..", ("manifest", "tasks")), ("paper", (".", ".."))])
def test_ids_and_labels_naming_the_folders_own_files_stay_in_runs(tmp_path, capsys, case,
                                                                  labels):  # fmt: skip
    text = short_paper(tmp_path).read_text().replace('name = "paper"',
                                                     f'name = "paper"\ncase = "{case}"', 1)
    text = text.replace('name = "alpha"', f'name = "alpha"\nlabel = "{labels[0]}"', 1)
    text = text.replace('name = "clip"', f'name = "clip"\nlabel = "{labels[1]}"', 1)
    scenario = tmp_path / "odd.toml"
    scenario.write_text(text)
    out = tmp_path / "out"
    args = ["run", str(scenario), "--out", str(out), "--jobs", "1", "--no-progress",
            "--no-figures", "--strategies", ",".join(labels)]  # fmt: skip
    assert main(args) == 0, capsys.readouterr().err
    assert "2 run(s) done" in capsys.readouterr().out
    assert json.loads((out / "manifest.json").read_text())["format_version"] >= 4
    records = sorted(p.relative_to(out).parts for p in out.rglob("*.json") if "runs" in p.parts)
    assert len(records) == 2 and all(parts[0] == "runs" and len(parts) == 3 for parts in records)
    assert set(pd.read_csv(out / "runs.csv")["strategy"]) == set(labels)
    assert main(args) == 0
    assert "0 run(s) done, 2 already saved" in capsys.readouterr().out


def test_labels_that_collided_under_the_old_escapes_are_two_runs(tmp_path, capsys):
    from hqp_compare.storage.file_names import legacy_safe_name, safe_name

    pairs = [("€", " ac"), ("Ā", "\x100"), ("A", "a"), ("é", "e\u0301")]
    for a, b in pairs[:2]:
        assert legacy_safe_name(a) == legacy_safe_name(b)  # the collisions of format 3
    for a, b in pairs:
        assert safe_name(a) != safe_name(b)
        assert safe_name(a).casefold() != safe_name(b).casefold()
    text = short_paper(tmp_path).read_text()
    text = text.replace('name = "alpha"', 'name = "alpha"\nlabel = "€"', 1)
    text = text.replace('name = "clip"', 'name = "clip"\nlabel = "Ā"', 1)
    text = text.replace('name = "uniform"', 'name = "uniform"\nlabel = "\\u00100"', 1)
    scenario = tmp_path / "euro.toml"
    scenario.write_text(text)
    out = tmp_path / "out"
    # with the figures: these labels are drawn as legend text too
    args = ["run", str(scenario), "--out", str(out), "--jobs", "1", "--no-progress",
            "--strategies", "€,Ā,\x100"]  # fmt: skip
    assert main(args) == 0, capsys.readouterr().err
    assert "3 run(s) done" in capsys.readouterr().out
    assert len(list((out / "runs").rglob("*.json"))) == 3
    assert main(args) == 0
    assert "0 run(s) done, 3 already saved" in capsys.readouterr().out


def test_a_label_too_long_for_a_file_name_is_hashed(tmp_path, capsys):
    long = "x" * 300
    text = short_paper(tmp_path).read_text().replace('name = "alpha"',
                                                     f'name = "alpha"\nlabel = "{long}"', 1)
    scenario = tmp_path / "long.toml"
    scenario.write_text(text)
    out = tmp_path / "out"
    args = ["run", str(scenario), "--out", str(out), "--jobs", "1", "--no-progress",
            "--no-figures", "--strategies", long]  # fmt: skip
    assert main(args) == 0, capsys.readouterr().err
    (record,) = (out / "runs").rglob("*.json")
    assert len(record.name) < 140 and "~" in record.name
    assert main(args) == 0 and "1 already saved" in capsys.readouterr().out


def as_format_3(out):
    """The folder ``out`` as format 3 wrote it: legacy names, format_version 3."""
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["format_version"] = 3
    (out / "manifest.json").write_text(json.dumps(manifest))


def test_a_format_3_folder_is_read_and_extended_when_its_names_agree(tmp_path, finished,
                                                                      capsys):  # fmt: skip
    as_format_3(finished)
    assert set(load(finished).runs["strategy"]) == {"alpha", "clip"}
    assert run(tmp_path, finished, "--strategies", "alpha,clip,uniform") == 0
    assert "1 run(s) done, 2 already saved" in capsys.readouterr().out
    assert json.loads((finished / "manifest.json").read_text())["format_version"] >= 4


def test_a_format_3_folder_whose_names_differ_is_read_but_not_extended(tmp_path, capsys):
    text = short_paper(tmp_path).read_text().replace('name = "alpha"',
                                                     'name = "alpha"\nlabel = "Alpha.2"', 1)
    scenario = tmp_path / "upper.toml"
    scenario.write_text(text)
    out = tmp_path / "out"
    args = ["run", str(scenario), "--out", str(out), "--jobs", "1", "--no-progress",
            "--no-figures", "--strategies", "Alpha.2"]  # fmt: skip
    assert main(args) == 0
    record = next((out / "runs").rglob("*.json"))
    os.rename(record, record.with_name("Alpha.2.json"))  # as format 3 named it
    as_format_3(out)
    assert list(load(out).runs["strategy"]) == ["Alpha.2"] and not load(out).broken
    capsys.readouterr()
    assert main(["report", str(out), "--no-figures"]) == 0
    assert main(args) == 2
    one_line(capsys, "results format 3", "use another --out")


def put_nested(path):
    path.write_text("[" * 200_000 + "]" * 200_000)


def put_fifo(path):
    path.unlink()
    os.mkfifo(path)


def put_dev_zero(path):
    path.unlink()
    path.symlink_to("/dev/zero")


def put_huge(path):
    from hqp_compare.storage.results_folder import MAX_RECORD_BYTES

    path.write_bytes(b" " * (MAX_RECORD_BYTES + 1) + b"{}")


@pytest.mark.parametrize("put", [put_nested, put_fifo, put_dev_zero, put_huge],
                         ids=["nested", "fifo", "dev-zero", "huge"])  # fmt: skip
def test_a_record_that_would_hang_or_exhaust_is_named_and_recomputed(tmp_path, finished,
                                                                     capsys, put):  # fmt: skip
    path = alpha_record(finished)
    good = json.loads(path.read_text())
    put(path)
    named_left_out_and_recomputed(tmp_path, finished, capsys, path, good)


def test_a_folder_where_a_record_goes_is_named_then_one_line(tmp_path, finished, capsys):
    path = alpha_record(finished)
    path.unlink()
    path.mkdir()
    capsys.readouterr()
    assert main(["report", str(finished), "--no-figures"]) == 0
    assert "alpha.json: broken run record (a folder, not a file)" in capsys.readouterr().err
    assert run(tmp_path, finished) == 2
    one_line(capsys, str(path), "is a folder where a file is to be written", "remove it")
    path.rmdir()
    assert run(tmp_path, finished) == 0


def test_a_folder_named_as_a_temporary_is_no_obstacle(tmp_path, finished, capsys):
    odd = finished / "runs" / "paper" / ".alpha.json.x.tmp"
    odd.mkdir()
    assert run(tmp_path, finished) == 0, capsys.readouterr().err
    assert odd.is_dir()  # not ours to remove


def edit_manifest(**fields):
    def edit(out):
        manifest = json.loads((out / "manifest.json").read_text())
        manifest.update(fields)
        (out / "manifest.json").write_text(json.dumps(manifest))

    return edit


def nested_manifest(out):
    put_nested(out / "manifest.json")


@pytest.mark.parametrize("edit, message", [
    (edit_manifest(scenario="oops"), "'scenario' is 'oops', not a dict"),
    (edit_manifest(settings=[1]), "'settings' is [1], not a dict"),
    (edit_manifest(pending={"strategies": 5}, complete=False), "'pending'.'strategies' is 5"),
    (edit_manifest(format_version="2"), "'format_version' is '2', not an integer"),
    (edit_manifest(format_version=True), "'format_version' is True, not an integer"),
    (edit_manifest(complete="yes"), "'complete' is 'yes', not a bool"),
    (edit_manifest(scenario={"cases": "1"}), "'scenario'.'cases' is '1'"),
    (edit_manifest(scenario={"strategies": [1]}), "'scenario'.'strategies' is not a list"),
    (edit_manifest(scenario={"sweep": {"axes": "x"}}), "'sweep'.'axes' is not a list"),
    (nested_manifest, "nested deeper than"),
], ids=["scenario", "settings", "pending", "format-string", "format-bool", "complete",
        "cases", "strategies", "axes", "nested"])  # fmt: skip
def test_a_manifest_of_the_wrong_shape_is_one_line_everywhere(tmp_path, finished, capsys, edit,
                                                              message):  # fmt: skip
    edit(finished)
    capsys.readouterr()
    for argv in (["report", str(finished), "--no-figures"], ["diff", str(finished), str(finished)]):
        assert main(argv) == 2, argv
        one_line(capsys, "manifest.json is broken", message)
    assert run(tmp_path, finished) == 2
    one_line(capsys, "manifest.json is broken", message)
    with pytest.raises(ResultsError, match="manifest.json is broken"):
        load(finished)


@pytest.mark.parametrize("lines", ['[1, 2]\n', '"x"\n', '{"params": {}}\n', '{"id": 5}\n',
                                   '{"id": "r", "point": 3}\n'])  # fmt: skip
def test_case_lines_that_are_json_but_no_cases_are_one_line(tmp_path, finished, capsys, lines):
    (finished / "cases.jsonl").write_text(lines)
    capsys.readouterr()
    assert main(["report", str(finished), "--no-figures"]) == 2
    one_line(capsys, "cases.jsonl is broken (line 1", "delete it")
    with pytest.raises(ResultsError, match="cases.jsonl is broken"):
        load(finished)


def test_a_garbage_trace_is_named_and_recomputed(tmp_path, finished, capsys):
    trace = finished / "traces" / "paper" / "alpha.parquet"
    trace.write_bytes(b"PAR1 not parquet PAR1")
    assert not ResultStore(finished).is_done("paper", "alpha", trace=True)
    capsys.readouterr()
    assert main(["report", str(finished), "--no-figures"]) == 0
    assert "alpha.parquet: broken trace (not a Parquet table" in capsys.readouterr().err
    with pytest.raises(ResultsError, match="alpha.parquet: broken trace"):
        load(finished).traces(strategy="alpha")
    assert run(tmp_path, finished) == 0
    assert "1 run(s) done, 1 already saved" in capsys.readouterr().out
    assert len(pd.read_parquet(trace)) > 0


def swap_tables(out):
    os.rename(out / "tasks.parquet", out / "x")
    os.rename(out / "runs.parquet", out / "tasks.parquet")
    os.rename(out / "x", out / "runs.parquet")


def foreign_table(out):
    pd.DataFrame({"a": [1]}).to_parquet(out / "tasks.parquet")


def garbage_table(out):
    (out / "runs.parquet").write_bytes(b"garbage")


def retyped_table(out):
    frame = pd.read_parquet(out / "runs.parquet")
    frame["steps"] = "many"
    frame.to_parquet(out / "runs.parquet")


@pytest.mark.parametrize("edit, message", [
    (swap_tables, "is not a table of this kind"), (foreign_table, "is not a table of this kind"),
    (garbage_table, "cannot be read as a result table"), (retyped_table, "steps is not int64"),
], ids=["swapped", "foreign", "garbage", "retyped"])  # fmt: skip
def test_tables_without_runs_are_checked_against_the_schema(tmp_path, finished, capsys, edit,
                                                            message):  # fmt: skip
    import shutil

    shutil.rmtree(finished / "runs")
    edit(finished)
    with pytest.raises(ResultsError, match=message):
        load(finished)
    capsys.readouterr()
    assert main(["report", str(finished), "--no-figures"]) == 2
    one_line(capsys, ".parquet", message)


@pytest.mark.parametrize("verb", ["run", "report"])
def test_a_full_disk_is_one_line_naming_the_file_and_the_remedy(tmp_path, finished, capsys,
                                                                monkeypatch, verb):  # fmt: skip
    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", full)
    capsys.readouterr()
    code = (run(tmp_path, finished, "--rerun") if verb == "run"
            else main(["report", str(finished), "--no-figures"]))  # fmt: skip
    assert code == 2
    line = one_line(capsys, str(finished), "No space left on device", "free space")
    assert "internal error" not in line
    monkeypatch.undo()
    assert not list(finished.rglob(".*.tmp"))  # no temporary left behind
    assert set(load(finished).runs["strategy"]) == {"alpha", "clip"}  # the data is safe


def test_a_record_deleted_after_the_run_makes_the_folder_incomplete(tmp_path, finished, capsys):
    assert load(finished).complete
    alpha_record(finished).unlink()
    results = load(finished)
    assert not results.complete and set(results.runs["strategy"]) == {"clip"}
    capsys.readouterr()
    assert main(["report", str(finished), "--no-figures"]) == 0
    assert "1 run record(s) saved by the last run are gone" in capsys.readouterr().err
    assert "1 run record(s) saved by the last run are gone" in (finished / "report.md").read_text()
    assert run(tmp_path, finished) == 0
    assert load(finished).complete
