"""Runs on a Dask cluster (``--executor dask``): whole runs as tasks, results written here.

Without a scheduler address a :class:`distributed.LocalCluster` of ``jobs`` single-threaded
worker processes is started (no dashboard, every socket on 127.0.0.1: still open to every local
user, see docs/reliability.md) and closed at the end, and the variables its nannies wrote into
this process's environment are undone (:func:`nanny_environment_undone`); with one
(``tcp://HOST:PORT``) the cluster's workers are used as they are. Each (case, strategy) run is
one task calling :func:`.worker.run_one`; about :data:`PER_THREAD` runs per worker thread are in
flight, and this process alone calls ``finish`` (which saves the run) as results arrive, so
memory stays flat and a rerun resumes as with the local executor. Results do not depend on the
executor or the number of workers (timing columns aside).

Lost workers: Dask itself retries a task whose worker died, until that has happened more than
the scheduler's ``allowed-failures`` times (``distributed.KilledWorker``). Such a run is then
tried once more alone (nothing else of this suite in flight), so that a run that only shared
a worker with a crashing one completes; if it kills that worker too it is recorded as failed
naming the crash, and the suite goes on. The cluster started here sets ``allowed-failures`` to
0, so a crashing run is tried exactly twice, as with the local executor; an external scheduler
keeps its own setting (Dask's default 3: up to 4 tries, then 4 alone). Dask counts the death of
every worker a task was assigned to, running it or queued there, so on a cluster whose workers
also die of something else a run may be blamed for such a death and be run fewer times than
that. The cluster started here keeps its nannies (:data:`KEEP_NANNIES`): by default a
``LocalCluster`` closes a worker's nanny for good when, 15 s after one of that worker's deaths,
the worker happens to be down again (restarting after the next crash); the nanny then stops the
worker it was starting, whose runs are blamed for a death they did not cause, and once every
nanny is closed the suite waits for workers forever.

Time limits are enforced on the workers: with ``--run-timeout``/``--step-timeout`` a task runs
its run in a thread and watches the run's heartbeat; a run over a limit is returned as failed
(same message as locally) and this process restarts that worker through its nanny, which stops
the stalled run (runs that were on that worker are computed again elsewhere). Unlike the local
executor's, this watch needs the GIL: a run stalled in compiled code that holds it freezes its
whole worker, which Dask drops only after ``distributed.scheduler.worker-ttl`` (5 min by
default); the run then counts as a crash.

Workers should be single-threaded (``dask worker --nthreads 1``, a warning says otherwise):
runs hold the GIL, and the step times of runs sharing a process are not comparable. Before the
first run every worker must have this process's hqp_compare version (one-line error otherwise).

Ctrl-C: the runs in flight are cancelled and ``KeyboardInterrupt`` is re-raised; every run saved
before stays saved (the workers of a cluster started here ignore SIGINT and close with it).
``dask``/``distributed`` are imported only when this executor runs.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import threading
import time
import uuid
import warnings
from array import array
from collections import deque
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from ..errors import HqpCompareError
from ..provenance import version
from .limits import NO_LIMITS, Limits
from .process_pool import POLL, Finish
from .worker import SLOT, Job, run_one

if TYPE_CHECKING:
    from ..simulation import Trace

#: Runs in flight per worker thread: workers never wait for the next run, memory stays flat.
PER_THREAD = 2

#: How often [s] the number of worker threads of an external cluster is asked again.
REFRESH = 2.0

#: How long [s] to wait for a worker restarted after a stalled run.
RESTART_TIMEOUT = 30.0

#: Run by each worker of the cluster started here: Ctrl-C is left to this process, which
#: cancels the runs and closes the cluster (Dask runs a preload given as code text).
IGNORE_SIGINT = "import signal\nsignal.signal(signal.SIGINT, signal.SIG_IGN)\n"

#: The only interface the sockets of the cluster started here listen on.
LOOPBACK = "127.0.0.1"

#: The install command named when Dask is missing.
INSTALL = 'pip install "hqp_compare[dask]"'

#: Dask settings for the life of the cluster started here: its nannies are never closed for a
#: worker that is not back yet (``distributed.deploy.lost-worker-timeout``, 15 s by default, is
#: read at each worker death; 10 years is never), since a nanny brings its worker back itself.
KEEP_NANNIES = {"distributed.deploy.lost-worker-timeout": "3650d"}


class ExecutorError(HqpCompareError, RuntimeError):
    """The Dask executor cannot run as asked (Dask missing, scheduler unreachable, workers
    without hqp_compare or with another version of it)."""


@dataclass(frozen=True)
class _Outcome:
    """A task's answer: the run's record and trace; ``stalled``: the address of the worker
    where the run, over its time limit, goes on."""

    record: dict
    trace: Trace | None
    stalled: str | None = None


def _task(job: Job, keep_trace: bool, limits: Limits) -> _Outcome:
    """One run on a Dask worker (watched against ``limits`` if there are any); failed at
    once on a worker whose core package versions are not the job's (one that joined the
    cluster after :func:`_check_workers`)."""
    from hqp_compare.provenance.versions import core_digest

    if job.tags.get("versions", core_digest()) != core_digest():
        return _Outcome(job.failed(f"Dask worker {_address()} has other package versions than "
                                   "the process that made this run (it joined after the "
                                   "check): install the same versions on every worker, then "
                                   "resume"), None)  # fmt: skip
    if not limits.any:
        return _Outcome(*run_one(job, keep_trace))
    return _watched(job, keep_trace, limits)


def _address() -> str:
    """This Dask worker's address ("?" outside a worker)."""
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return "?"


def _watched(job: Job, keep_trace: bool, limits: Limits) -> _Outcome:
    """Run in a thread of this worker and watch its heartbeat; a failed record naming the
    limit (and this worker, to be restarted) if the run goes over it."""
    beat = array("d", [0.0] * SLOT)
    box: list[Any] = []

    def target() -> None:
        try:
            box.append(run_one(job, keep_trace, 1.0, beat))
        except BaseException as exc:  # handed to the task's thread
            box.append(exc)

    thread = threading.Thread(target=target, name=f"run {job.name}", daemon=True)
    thread.start()
    while thread.is_alive():
        thread.join(POLL)
        token, run_start, step_start, step = beat
        over = limits.overdue(time.monotonic(), run_start, step_start, int(step))
        if token > 0 and over is not None and thread.is_alive():
            return _Outcome(job.failed(*over), None, stalled=_address())
    if isinstance(box[0], BaseException):
        raise box[0]
    return _Outcome(*box[0])


def _worker_versions() -> dict[str, str | None]:
    """The hqp_compare version, then the core package versions
    (:func:`~hqp_compare.provenance.versions.core_versions`), of the process it runs in (a worker's,
    or this one's to compare with)."""
    from hqp_compare.provenance.versions import core_versions

    return {**core_versions(), "hqp_compare": version.__version__}


def require_dask() -> Any:
    """The ``distributed`` module, or a one-line error naming the fix."""
    try:
        import distributed
    except ImportError as exc:
        raise ExecutorError(f"--executor dask needs Dask ({exc}): {INSTALL}") from None
    return distributed


def check_scheduler_address(distributed: Any, scheduler: str) -> None:
    """A one-line error for a TCP or TLS scheduler address without a host and port (before
    any work: a Client made of one would hang on its way out)."""
    scheme = scheduler.split("://", 1)[0] if "://" in scheduler else "tcp"
    if scheme not in ("tcp", "tls"):
        return  # another transport (ucx, ...): its own address rules, checked on connecting
    try:
        distributed.comm.get_address_host_port(scheduler)
    except (ValueError, TypeError) as exc:
        raise ExecutorError(f"--scheduler {scheduler!r} is no Dask scheduler address ({exc}): "
                            "give one like tcp://host:8786") from None  # fmt: skip


@contextmanager
def _connect(distributed: Any, scheduler: str | None, jobs: int) -> Iterator[Any]:
    """A client of the scheduler at ``scheduler``, or of a local cluster of ``jobs``
    single-threaded worker processes started (and closed) here."""
    if scheduler is not None:
        try:
            client = distributed.Client(scheduler, set_as_default=False)
        except (OSError, ValueError, TypeError) as exc:
            message = " ".join(str(exc).split())
            raise ExecutorError(f"cannot reach the Dask scheduler {scheduler}: {message}") from None
        with client:
            yield client
        return
    import dask

    # the scheduler and the nannies run in this process: their logs stay quiet until the
    # cluster is gone (its own silencing ends within its close, before its loop has closed
    # the comms of workers killed on Ctrl-C: an INFO line and a traceback); the cluster reads
    # lost-worker-timeout whenever a worker dies, so KEEP_NANNIES holds for its whole life
    with (distributed.utils.silence_logging_cmgr(logging.CRITICAL), dask.config.set(KEEP_NANNIES),
          nanny_environment_undone()):  # fmt: skip
        with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
            # every socket on the loopback interface; no dashboard, the scheduler's small
            # HTTP server on a free port, not 8787
            cluster = distributed.LocalCluster(n_workers=jobs, threads_per_worker=1,
                                               processes=True, host=LOOPBACK,
                                               dashboard_address=None,
                                               worker_dashboard_address=None,
                                               scheduler_kwargs={"dashboard_address":
                                                                 f"{LOOPBACK}:0"},
                                               preload=[IGNORE_SIGINT],
                                               silence_logs=logging.CRITICAL)  # fmt: skip
        with cluster, distributed.Client(cluster, set_as_default=False) as client:
            try:
                yield client
            except KeyboardInterrupt:
                # a worker whose thread is inside a run cannot stop it: end the workers now,
                # so that closing the cluster never waits for a run (its result would be
                # discarded)
                for process in multiprocessing.active_children():
                    process.kill()
                raise


@contextmanager
def nanny_environment_undone() -> Iterator[None]:
    """Give this process's environment back, on exit, as it was on entry. The nannies of a
    cluster started in this block run in this process and, before each spawn of a worker,
    write into its ``os.environ``, for good, their workers' pre-spawn variables (Dask's
    ``distributed.nanny.pre-spawn-environ``: ``OMP_NUM_THREADS=1`` and its like),
    ``PYTHONHASHSEED`` and ``__DASK_PARENT_PID``. Left there, they would reach every later
    child of the caller (one BLAS thread in a local run's workers) and make its later local
    pools spawn instead of forking (:mod:`hqp_compare.fork_server`: import-time variables
    changed). Every variable set, changed or removed in the block is restored."""
    before = dict(os.environ)
    try:
        yield
    finally:
        for name in [name for name in os.environ if name not in before]:
            del os.environ[name]
        for name, value in before.items():
            if os.environ.get(name) != value:
                os.environ[name] = value


def _check_workers(client: Any) -> None:
    """Refuse workers with another hqp_compare (or none) or other versions of the core
    packages (their runs would not compare, nor resume); warn of multi-threaded ones."""
    try:
        versions = client.run(_worker_versions)
    except Exception as exc:
        raise ExecutorError(f"a Dask worker cannot run hqp_compare ({type(exc).__name__}: "
                            f"{exc}): install hqp_compare {version.__version__} on the "
                            "workers") from None  # fmt: skip
    if not versions:
        warnings.warn("the Dask cluster has no workers yet: the runs wait for them", stacklevel=3)
    ours = _worker_versions()
    for address, theirs in versions.items():
        name = next((k for k in ours if theirs.get(k) != ours[k]), None)
        if name is not None:
            raise ExecutorError(f"Dask worker {address} has {name} {theirs.get(name)}, this "
                                f"process {ours[name]}: install the same version on the "
                                "workers")  # fmt: skip
    threaded = {a: n for a, n in client.nthreads().items() if n > 1}
    if threaded:
        warnings.warn(f"Dask workers {sorted(threaded)} have several threads: their runs share "
                      "one interpreter and their step times are not comparable; start workers "
                      "with --nthreads 1", stacklevel=3)  # fmt: skip


class _Runner:
    """Runs submitted to one client, a bounded number in flight, settled as they finish."""

    def __init__(self, client: Any, distributed: Any, keep_traces: bool, finish: Finish,
                 limits: Limits) -> None:  # fmt: skip
        self.client, self.distributed = client, distributed
        self.keep_traces, self.finish, self.limits = keep_traces, finish, limits
        self._threads = 1
        self._asked: float | None = None

    def threads(self) -> int:
        """The cluster's worker threads (at least 1), asked again every :data:`REFRESH` s."""
        now = time.monotonic()
        if self._asked is None or now - self._asked >= REFRESH:
            self._threads = max(1, sum(self.client.nthreads().values()))
            self._asked = now
        return self._threads

    def run(self, runs: list[Job], alone: bool = False) -> list[tuple[Job, int]]:
        """Run every run of ``runs`` (one at a time if ``alone``); returns those whose workers
        kept dying, with the scheduler's ``allowed-failures``."""
        queue: deque[Job] = deque(runs)
        pending: dict[Any, Job] = {}
        done = self.distributed.as_completed(loop=self.client.loop)
        lost: list[tuple[Job, int]] = []
        try:
            self._submit(queue, pending, done, alone)
            for fut in done:
                self._settle(fut, pending.pop(fut), lost)
                self._submit(queue, pending, done, alone)
        except BaseException:
            self.client.cancel(list(pending), force=True)
            raise
        return lost

    def _submit(self, queue: deque[Job], pending: dict[Any, Job], done: Any, alone: bool) -> None:
        bound = 1 if alone else PER_THREAD * self.threads()
        while queue and len(pending) < bound:
            job = queue.popleft()
            fut = self.client.submit(_task, job, self.keep_traces, self.limits,
                                     key=f"hqp_run-{uuid.uuid4().hex}", pure=False)  # fmt: skip
            pending[fut] = job
            done.add(fut)

    def _settle(self, fut: Any, job: Job, lost: list[tuple[Job, int]]) -> None:
        """Save a finished run, or note it lost with its workers; the future is released
        first (a worker restarted now must not compute it again)."""
        try:
            out = fut.result()
        except self.distributed.KilledWorker as exc:
            lost.append((job, exc.allowed_failures))
            return
        except (Exception, SystemExit) as exc:  # e.g. a result that cannot be unpickled
            self.finish(job.failed(f"run failed in its worker: {type(exc).__name__}: {exc}"),
                        None)  # fmt: skip
            return
        finally:
            fut.release()
        self.finish(out.record, out.trace)
        if out.stalled is not None:
            self._restart(out.stalled)

    def _restart(self, address: str) -> None:
        """Restart the worker where a stalled run goes on (its nanny starts a fresh one)."""
        try:
            status = self.client.restart_workers([address], timeout=RESTART_TIMEOUT,
                                                 raise_for_error=False)  # fmt: skip
        except Exception as exc:
            status = {address: f"{type(exc).__name__}: {exc}"}
        if status.get(address, "OK") not in ("OK", "removed"):
            warnings.warn(f"could not restart Dask worker {address} ({status[address]}): a "
                          "stalled run may go on there", stacklevel=2)  # fmt: skip


def _crash_message(allowed_failures: int) -> str:
    """The error of a run whose workers died every time, in the pool and alone."""
    if allowed_failures == 0:
        return "worker process died (crash), twice: once in the pool and once alone"
    tries = allowed_failures + 1
    return (f"worker process died (crash), {2 * tries} times: {tries} in the pool and {tries} "
            f"alone (Dask allowed-failures {allowed_failures})")  # fmt: skip


def run_in_dask(
    todo: list[Job],
    jobs: int,
    keep_traces: bool,
    finish: Finish,
    limits: Limits = NO_LIMITS,
    scheduler: str | None = None,
) -> None:
    """Run every job of ``todo`` on a Dask cluster (``scheduler``, or a local one
    of ``jobs`` workers); ``finish(record, frame)`` is called here for each, in completion
    order."""
    distributed = require_dask()
    if not todo:
        return
    with _connect(distributed, scheduler, jobs) as client:
        _check_workers(client)
        runner = _Runner(client, distributed, keep_traces, finish, limits)
        for job, allowed_failures in runner.run(todo):
            for _ in runner.run([job], alone=True):
                finish(job.failed(_crash_message(allowed_failures)), None)
