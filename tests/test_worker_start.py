"""How a pool's workers start: all at once, numba's compiler started in each, and (for the
CLI) ahead of the parent's own preparation, never left behind."""

from __future__ import annotations

import contextlib
import multiprocessing
import multiprocessing.forkserver
import os
import subprocess
import sys
import time
from collections.abc import Iterable
from pathlib import Path

import pytest
from conftest import PAPER, ROOT
from suite_helpers import write_suite

from hqp_compare import fork_server
from hqp_compare.cli import main
from hqp_compare.kernels import backend
from hqp_compare.runner import process_pool, run_scenario
from hqp_compare.runner.worker import init_worker
from hqp_compare.scenario import load_scenario
from hqp_compare.strategies import contained

#: These tests read the processes' states in /proc.
pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")


def _state() -> tuple[bool, bool]:
    """In a worker: whether numba is imported and its CPU target's registries are loaded."""
    if "numba" not in sys.modules:
        return False, False
    from numba.core.registry import cpu_target

    return True, bool(getattr(cpu_target.target_context, "_registries", None))


def _processes(pool: process_pool._Pool) -> list[multiprocessing.Process]:
    """The worker processes of ``pool`` (before it is stopped)."""
    return list((pool.executor._processes or {}).values())


def _running(processes: Iterable[multiprocessing.Process]) -> list[int]:
    """The pids of ``processes`` still running, as the OS sees them (not a zombie)."""
    pids = []
    for process in processes:
        stat = Path(f"/proc/{process.pid}/stat")
        with contextlib.suppress(FileNotFoundError):
            if stat.read_text().rsplit(")", 1)[1].split()[0] != "Z":
                pids.append(process.pid)
    return pids


def _slow_first_initializer(slots, counter, initialized, environ) -> None:
    """In a worker: :func:`init_worker`, whose compiler start takes one second more in the
    worker of the first slot (after it claimed its slot, before it counts as initialized)."""
    from hqp_compare.runner import worker

    start = backend.start_compiler

    def slow_for_the_first() -> None:
        if worker._slot == 0:
            time.sleep(1.0)
        start()
        if worker._slot == 0:  # done, and not yet counted as initialized: tell the test (once
            # counted, the pool may start before a later touch on a loaded machine)
            Path(os.environ["SLOW_WORKER_DONE"]).touch()

    monkey = pytest.MonkeyPatch()
    monkey.setattr(backend, "start_compiler", slow_for_the_first)
    init_worker(slots, counter, initialized, environ)


def test_the_pool_waits_for_every_initializer(monkeypatch, tmp_path):
    """A worker slow in its initializer is waited for (a fast one could take every first
    task)."""
    done = tmp_path / "slow worker done"
    monkeypatch.setenv("SLOW_WORKER_DONE", str(done))
    monkeypatch.setattr(process_pool, "init_worker", _slow_first_initializer)
    pool = process_pool._Pool(2)
    try:
        pool.started()
        assert done.exists() and pool.initialized.value == 2
    finally:
        pool.stop()


def test_an_interrupted_pool_start_leaves_no_worker(monkeypatch):
    spawned = []

    class Interrupted(process_pool.ProcessPoolExecutor):
        def submit(self, fn, *args):
            if len(spawned) == 1:
                raise KeyboardInterrupt
            future = super().submit(fn, *args)
            spawned.extend((self._processes or {}).values())
            return future

    monkeypatch.setattr(process_pool, "ProcessPoolExecutor", Interrupted)
    with pytest.raises(KeyboardInterrupt):
        process_pool._Pool(3)
    assert len(spawned) == 1 and _running(spawned) == []


def test_ctrl_c_while_the_workers_start_stops_them(tmp_path, monkeypatch):
    pools = []
    original = process_pool._Pool

    class Interrupted(original):  # type: ignore[misc,valid-type]
        def started(self) -> None:
            pools.append(_processes(self))
            raise KeyboardInterrupt

    monkeypatch.setattr(process_pool, "_Pool", Interrupted)
    path = write_suite(tmp_path / "tiny.toml", count=1)
    with pytest.raises(KeyboardInterrupt), process_pool.workers_ahead(2):
        run_scenario(load_scenario(path), tmp_path / "out", jobs=2, progress=False)
    assert len(pools) == 1 and len(pools[0]) == 2 and _running(pools[0]) == []


def test_a_numba_that_does_not_import_does_not_stop_a_worker(monkeypatch):
    def broken(name: str):
        raise ImportError(f"{name}: compiled against another NumPy")

    monkeypatch.setattr(backend, "NUMBA_AVAILABLE", True)
    monkeypatch.setattr(backend, "_default_backend", "numba")
    monkeypatch.setattr(backend.importlib, "import_module", broken)
    monkeypatch.setattr(backend, "_compiler_started", False)
    backend.start_compiler()  # the first kernel meets the error and reports it
    assert not backend._compiler_started  # a later call tries again


def test_every_worker_is_started_and_compiler_ready_before_the_first_task():
    pool = process_pool._Pool(2)
    workers = _processes(pool)
    try:
        pool.started()
        assert len(_running(workers)) == 2  # not one, with the other started by the first task
        states = [pool.executor.submit(_state).result() for _ in range(4)]
        assert states == [(True, True)] * 4
    finally:
        pool.stop()
    assert _running(workers) == []


def _parent_and_variable(name: str) -> tuple[int, str | None]:
    """In a worker: its parent process's pid, and the environment variable ``name``."""
    return os.getppid(), os.environ.get(name)


def _write_to_stderr(text: str) -> int:
    """In a worker: write ``text`` to file descriptor 2; returns its parent's pid."""
    os.write(2, text.encode())
    return os.getppid()


def _in_first_worker(fn, *args):
    """``fn(*args)`` in the worker of a new one-worker pool, which is stopped after."""
    pool = process_pool._Pool(1)
    try:
        pool.started()
        return pool.executor.submit(fn, *args).result()
    finally:
        pool.stop()


@pytest.fixture
def fresh_fork_server(monkeypatch):
    """No fork server running, and this process past its first pool: the next pool starts
    the server, as from this process's state now; the server's pid, as a function. The
    server is stopped again after the test, whose state of this module is undone."""
    server = multiprocessing.forkserver._forkserver
    server._stop()  # Python's own hook for its tests
    monkeypatch.setattr(fork_server, "_pools", 1)
    monkeypatch.setattr(fork_server, "_configured", False)
    monkeypatch.setattr(fork_server, "_server", None)
    yield lambda: server._forkserver_pid
    server._stop()


def test_later_pools_fork_their_workers_with_the_parents_environment_of_now(
        monkeypatch, fresh_fork_server):  # fmt: skip
    """From a process's second pool on the workers are forked from the fork server, and take
    this process's environment as it is when their pool starts, not as the server has it."""
    name = "WORKER_START_TEST_VARIABLE"
    monkeypatch.setenv(name, "at the server's start")
    server = None
    for value in ["set later", None]:  # set, then unset, after the server started
        if value is None:
            monkeypatch.delenv(name)
        else:
            monkeypatch.setenv(name, value)
        forked = _in_first_worker(_parent_and_variable, name)
        server = server or fresh_fork_server()
        assert forked == (server, value) and server != os.getpid()


def test_a_pool_spawns_once_a_variable_read_at_import_changed(monkeypatch, fresh_fork_server):
    """The modules the server imported read ``NUMBA_*``, ``HQP_COMPARE_BACKEND``, the BLAS
    threads' variables and the like as they were when it started: with one of them changed
    since, the pool's workers are spawned afresh; changed back, they fork again."""
    name = "NUMBA_WORKER_START_TEST"  # numba reads its own names only: nothing else changes
    monkeypatch.delenv(name, raising=False)
    assert _in_first_worker(_parent_and_variable, name) == (fresh_fork_server(), None)
    monkeypatch.setenv(name, "changed")
    assert _in_first_worker(_parent_and_variable, name) == (os.getpid(), "changed")
    monkeypatch.delenv(name)
    assert _in_first_worker(_parent_and_variable, name) == (fresh_fork_server(), None)


def test_a_pool_spawns_once_the_standard_error_is_another_file(tmp_path, fresh_fork_server):
    """A worker forked from the server writes to the server's standard error: once this
    process's is redirected to another file, the pool spawns, and its worker writes there."""
    assert _in_first_worker(_write_to_stderr, "") == fresh_fork_server()
    saved = os.dup(2)
    try:
        with open(tmp_path / "stderr", "wb") as file:
            os.dup2(file.fileno(), 2)
        parent = _in_first_worker(_write_to_stderr, "the worker's line\n")
    finally:
        os.dup2(saved, 2)
        os.close(saved)
    assert parent == os.getpid()
    assert (tmp_path / "stderr").read_text() == "the worker's line\n"


def test_the_plugin_check_forks_from_a_running_server_only(tmp_path, monkeypatch,
                                                          fresh_fork_server):  # fmt: skip
    """The plugin check's process is spawned while no server runs (it starts none), forked
    from the server once it runs, and takes this process's environment of the moment."""
    (tmp_path / "where.py").write_text(
        "import os\nfrom pathlib import Path\n\nfrom hqp_compare import Strategy, get_strategy\n"
        "\n\nclass Where(Strategy):\n    name = 'where'\n\n    def __init__(self):\n"
        "        Path(os.environ['WHERE_FILE']).write_text(str(os.getppid()))\n"
        "        self.inner = get_strategy('clip')\n\n    def solve(self, problem):\n"
        "        return self.inner.solve(problem)\n")  # fmt: skip
    spec = [(f"{tmp_path / 'where.py'}:Where", {})]
    parents = []
    for name in ["before", "after"]:  # the server started between the two checks
        monkeypatch.setenv("WHERE_FILE", str(tmp_path / name))
        assert contained.check_strategies(spec) == [None]
        parents.append(int((tmp_path / name).read_text()))
        if name == "before":
            _in_first_worker(os.getpid)
    assert parents == [os.getpid(), fresh_fork_server()]


def test_a_server_holding_another_copy_of_the_package_is_not_forked_from(tmp_path):
    """A script run from a folder holding another copy of the package, with this checkout put
    first on ``sys.path``: its workers run the checkout's copy, forked or spawned, with no
    error shown. Before Python 3.12.8 and 3.13.1 the server imports the folder's copy (it
    ignores the parent's ``sys.path``): the pools then spawn."""
    (tmp_path / "hqp_compare").mkdir()
    (tmp_path / "hqp_compare" / "__init__.py").write_text("")  # another copy, in the folder
    script = tmp_path / "script.py"
    script.write_text(
        "import sys\n"
        f"sys.path.insert(0, {str(ROOT)!r})\n"
        "from hqp_compare import fork_server\n"
        "from hqp_compare.runner import process_pool\n"
        "if __name__ == '__main__':\n"
        "    for _ in range(3):\n"
        "        pool = process_pool._Pool(1)\n"
        "        pool.started()\n"
        "        print(pool.executor.submit(fork_server.package_file).result())\n"
        "        pool.stop()\n"
        "    print(fork_server._server[2])\n")  # fmt: skip
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    *files, same = proc.stdout.split()
    assert files == [str((ROOT / "hqp_compare" / "__init__.py").resolve())] * 3
    version = sys.version_info[:3]
    if version < (3, 12, 8) or (3, 13) <= version < (3, 13, 1):
        assert same == "False"
    assert proc.stderr == ""


def test_a_pool_started_ahead_is_taken_by_the_run_of_its_size(tmp_path, monkeypatch):
    made = []
    original = process_pool._Pool

    class Counted(original):  # type: ignore[misc,valid-type]
        def __init__(self, jobs: int) -> None:
            made.append(jobs)
            super().__init__(jobs)

    monkeypatch.setattr(process_pool, "_Pool", Counted)
    path = write_suite(tmp_path / "tiny.toml", count=2)
    with process_pool.workers_ahead(2):
        assert made == [2]
        record = run_scenario(load_scenario(path), tmp_path / "out", jobs=2, progress=False)
        assert process_pool._ahead is None
    assert record.done > 0 and record.failed == 0
    assert made == [2]  # no second pool


def test_a_pool_started_ahead_of_another_size_or_unused_is_stopped(tmp_path):
    path = write_suite(tmp_path / "tiny.toml", count=1)
    with process_pool.workers_ahead(2):
        assert process_pool._ahead is not None
        workers = _processes(process_pool._ahead)
        run_scenario(load_scenario(path), tmp_path / "out", jobs=1, progress=False)
        assert len(workers) == 2 and _running(workers) == []  # stopped: the run made its own
    with process_pool.workers_ahead(2):
        assert process_pool._ahead is not None
        workers = _processes(process_pool._ahead)
    assert len(workers) == 2 and _running(workers) == []
    assert process_pool._ahead is None


def test_a_pool_started_ahead_is_stopped_when_nothing_is_left_to_run(tmp_path):
    path = write_suite(tmp_path / "tiny.toml", count=1)
    run_scenario(load_scenario(path), tmp_path / "out", jobs=1, progress=False)
    with process_pool.workers_ahead(2):
        workers = _processes(process_pool._ahead)
        record = run_scenario(load_scenario(path), tmp_path / "out", jobs=2, progress=False)
        assert record.done == 0 and record.skipped > 0  # resumed: every run was done
        assert process_pool._ahead is None  # stopped inside the block, before any report
        assert len(workers) == 2 and _running(workers) == []


def test_a_cli_run_that_fails_early_leaves_no_worker_behind(tmp_path, capsys, monkeypatch):
    bad = tmp_path / "bad.toml"
    bad.write_text(PAPER.read_text().replace("gain = 50.0", "gain = -50.0"))
    started = []
    original = process_pool._Pool

    class Watched(original):  # type: ignore[misc,valid-type]
        def __init__(self, jobs: int) -> None:
            super().__init__(jobs)
            started.extend(_processes(self))

    monkeypatch.setattr(process_pool, "_Pool", Watched)
    code = main(["run", str(bad), "--out", str(tmp_path / "out"), "--no-progress"])
    assert code == 2
    assert capsys.readouterr().err.count("\n") == 1
    assert len(started) == os.cpu_count() and _running(started) == []


def test_a_cli_run_that_cannot_start_starts_no_worker(tmp_path, monkeypatch, capsys):
    made = []
    monkeypatch.setattr(process_pool, "_Pool", lambda jobs: made.append(jobs))
    out = str(tmp_path / "out")
    assert main(["run", str(tmp_path / "missing.toml"), "--out", out]) == 2
    assert main(["run", str(PAPER), "--out", out, "--jobs", "0"]) == 2
    assert main(["run", str(PAPER), "--out", out, "--jobs", "-2"]) == 2
    assert made == []
    assert capsys.readouterr().err.count("\n") == 3


def _script(tmp_path: Path, guarded: bool) -> str:
    """A script running the short paper case with ``clip`` and a class of its own on two
    workers, its ``hc.run`` under the ``__main__`` guard or not."""
    from conftest import short_paper

    call = (f"r = hc.run({str(short_paper(tmp_path))!r}, strategies=['clip', Mine], jobs=2, "
            "progress=False); print('OK', sorted(r.runs['status']))")  # fmt: skip
    head = ("import hqp_compare as hc\n\n"
            "class Mine(type(hc.get_strategy('clip'))):\n    name = 'mine'\n")  # fmt: skip
    return head + (f"if __name__ == '__main__':\n    {call}\n" if guarded else f"{call}\n")


def test_a_script_read_from_stdin_runs_its_workers(tmp_path):
    """``python - <<EOF``: the workers start without the parent's main module (it names no
    file), its own class travelling by cloudpickle."""
    proc = subprocess.run([sys.executable, "-"], input=_script(tmp_path, guarded=True),
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "OK ['ok', 'ok']\n"


def test_a_script_without_the_guard_is_told_in_one_line(tmp_path):
    """Each worker that imports the unguarded script ends silently: the parent's one error is
    all there is (it was 170 lines of the workers' tracebacks before)."""
    script = tmp_path / "unguarded.py"
    script.write_text(_script(tmp_path, guarded=False))
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          timeout=300, cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 1 and proc.stdout == ""
    assert proc.stderr.count("Traceback") == 1  # the script's own, in the parent
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("hqp_compare.errors.UsageError: the worker processes died while "
                           "starting") and 'if __name__ == "__main__":' in last  # fmt: skip
