"""Runs in a pool of worker processes (spawned, or forked from the fork server of
:mod:`hqp_compare.fork_server`), watched for crashes and time limits.

First the pool compiles the kernels of the runs' strategies, one kernel family per worker at
a time (:mod:`.compile_ahead`); the runs start in order, each once its own family is
compiled, so a worker done compiling goes on with them while another still compiles. At most
:data:`IN_FLIGHT` runs per worker are in flight. The parent watches each worker's heartbeat
(:mod:`.worker`): a run over its ``run_timeout``, or whose current step is over
``step_timeout``, is recorded as failed with the step it reached, the pool is stopped (a stuck
worker may be inside compiled code and never answer) and the other runs in flight go back to
the queue. If a worker dies (segfault, ``os._exit``, out of memory) the pool breaks: the runs
it held are retried once, each alone in a fresh worker, and recorded as failed naming the
crash if that worker dies too. Workers ignore SIGINT: on Ctrl-C the parent stops the workers
and re-raises ``KeyboardInterrupt``; every run saved before stays saved.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import TYPE_CHECKING, Any

from tqdm import tqdm

from ..errors import UsageError
from ..fork_server import environment, worker_context
from ..kernels.backend import COMPILE_NOTICE
from ..main_module import spawnable_main
from .compile_ahead import STEPS, compile_run, families_ahead, kernel_family
from .limits import NO_LIMITS, Limits
from .worker import SLOT, Job, init_worker, ready, run_one

if TYPE_CHECKING:
    from ..simulation import Trace

Finish = Callable[[dict, "Trace | None"], None]

#: Runs in flight per worker: a worker finds its next run queued while this process saves
#: the last one (two; a time limit watches each run from its own start).
IN_FLIGHT = 2
#: How often [s] the parent looks at the heartbeats when a time limit is set.
POLL = 0.05
#: The module the fork server imports before it forks a worker (:mod:`.fork_preload`).
FORK_PRELOAD = "hqp_compare.runner.fork_preload"
#: After how long [s] a compile stage still running means compiling, not loading, kernels.
NOTICE_AFTER = 3.0


#: The memory one worker process takes, as counted by :func:`max_jobs`: a Python process with
#: numpy, scipy, the QP solvers and the compiled kernels holds about 220 MB resident.
WORKER_MEMORY = 256 * 2**20


def physical_memory() -> int | None:
    """This machine's memory in bytes (None where the system does not tell)."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, OSError, ValueError):
        return None


def max_jobs() -> int:
    """The most local worker processes a run may ask for: as many as this machine's memory
    holds at :data:`WORKER_MEMORY` each (at least one per CPU; 1024 where the memory is not
    known). More would swap or be killed by the system before any run finishes."""
    memory = physical_memory()
    by_memory = 1024 if memory is None else memory // WORKER_MEMORY
    return max(1, os.cpu_count() or 1, by_memory)


def worker_count(jobs: int | None) -> int:
    """The workers of a pool asked for ``jobs`` (None: one per CPU)."""
    return max(1, jobs or os.cpu_count() or 1)


class _Pool:
    """A process pool with one heartbeat slot per worker, its workers starting from its
    creation on."""

    def __init__(self, jobs: int) -> None:
        self.jobs = jobs
        ctx = worker_context(FORK_PRELOAD)
        self.slots: Any = ctx.Array("d", SLOT * jobs, lock=False)
        #: Workers done with their initializer.
        self.initialized: Any = ctx.Value("i", 0)
        self.executor = ProcessPoolExecutor(max_workers=jobs, mp_context=ctx,
                                            initializer=init_worker,
                                            initargs=(self.slots, ctx.Value("i", 0),
                                                      self.initialized, environment()))  # fmt: skip
        # the executor starts a worker per task waiting for a free one: all of them, now
        self._ready: list[Future] = []
        try:
            with spawnable_main():  # each submit starts a worker
                for _ in range(jobs):
                    self._ready.append(self.executor.submit(ready, jobs))
        except BaseException:  # e.g. Ctrl-C: no worker left waiting for the others
            self.stop()
            raise

    def started(self) -> None:
        """Wait until every worker has run its initializer (or
        :data:`~.worker.READY_WAIT` passed); a one-line UsageError if the workers die
        while they start (before any run), typically a script calling hqp_compare.run
        unguarded."""
        try:
            for fut in self._ready:
                fut.result()
        except BrokenProcessPool:
            self.stop()
            raise UsageError(
                "the worker processes died while starting: a script that calls hqp_compare.run "
                "must do so under `if __name__ == \"__main__\":` (each worker imports the "
                "script); otherwise see the workers' error above"
            ) from None

    def overdue(self, limits: Limits) -> tuple[int, str, int] | None:
        """``(token, why, step)`` of a run over its limits, or None."""
        now = time.monotonic()
        for base in range(0, len(self.slots), SLOT):
            token, run_start, step_start, step = self.slots[base : base + SLOT]
            if token <= 0:
                continue
            over = limits.overdue(now, run_start, step_start, int(step))
            if over is not None:
                return int(token), *over
        return None

    def stop(self) -> None:
        """Cancel pending work and stop the workers now (they ignore SIGINT), gone when this
        returns: no run goes on behind the caller's back."""
        pool = self.executor
        # taken before shutdown forgets them
        processes = list((getattr(pool, "_processes", None) or {}).values())
        results = getattr(pool, "_result_queue", None)
        thread = getattr(pool, "_executor_manager_thread", None)
        terminate = getattr(pool, "terminate_workers", None)  # Python >= 3.14
        if terminate is not None:
            terminate()
        else:  # before 3.14 there is no public way
            pool.shutdown(wait=False, cancel_futures=True)
            for process in processes:
                process.terminate()
        for process in processes:
            process.join(timeout=5)
        _end_partial_result(results)
        if thread is not None:
            # it closes its pipes as it ends: ended here, not while the interpreter's exit
            # wakes it through one of them (before Python 3.12 the two race: EBADF at exit)
            thread.join(timeout=5)


def _end_partial_result(results: Any) -> None:
    """Close this process's write end of the executor's result pipe, once its workers are
    gone. A worker stopped while it sent a result (a trace of megabytes) leaves part of a
    message in the pipe: the executor's thread then waits in ``recv`` for the rest, and since
    this process holds a write end too, no end of file ever comes; the interpreter's exit joins
    that thread and hangs. With the write end closed the read sees the end of file and the
    thread ends, the pool broken."""
    writer = getattr(results, "_writer", None)
    if writer is not None:
        writer.close()


def _outcome(fut: Future, job: Job):
    """The result of a finished future; None if its worker died (the pool is broken)."""
    try:
        return fut.result()
    except BrokenProcessPool:
        return None
    except (Exception, SystemExit) as exc:  # e.g. a result that cannot be unpickled
        return job.failed(f"run failed in its worker: {type(exc).__name__}: {exc}"), None


#: A pool started ahead by :func:`workers_ahead`, for the next :func:`run_in_workers`.
_ahead: _Pool | None = None


@contextlib.contextmanager
def workers_ahead(jobs: int | None) -> Iterator[None]:
    """Start the workers of a pool of ``jobs`` now, for the block's :func:`run_in_workers`:
    they start (about 1 s) while this process imports and prepares the runs. Stopped when a
    :func:`run_in_workers` finds nothing to run, or at the end of the block if no run took
    them (a wrong scenario, another number of jobs)."""
    global _ahead
    _ahead = _Pool(worker_count(jobs))
    try:
        yield
    finally:
        _stop_ahead()


def _stop_ahead() -> None:
    """Stop the pool started ahead, if there is one."""
    global _ahead
    pool, _ahead = _ahead, None
    if pool is not None:
        pool.stop()


def _new_pool(jobs: int) -> _Pool:
    """The pool started ahead if it has ``jobs`` workers, else a new one."""
    global _ahead
    if _ahead is not None and _ahead.jobs == jobs:
        pool, _ahead = _ahead, None
        return pool
    _stop_ahead()
    return _Pool(jobs)


def run_in_workers(
    todo: list[Job], jobs: int, keep_traces: bool, finish: Finish, limits: Limits = NO_LIMITS,
    notice: bool = True,
) -> None:
    """Run every job of ``todo`` in worker processes; ``finish(record, trace)`` is called in
    this process for each, in completion order; ``notice``: print
    :data:`~hqp_compare.kernels.backend.COMPILE_NOTICE` when the kernels compile. With nothing
    to run (a run resumed to its end), the pool started ahead is stopped at once: its workers
    do not idle through the report."""
    if not todo:
        _stop_ahead()
    queue: deque[Job] = deque(todo)
    ahead = families_ahead(queue)
    while queue:
        for job in _run_pool(queue, jobs, keep_traces, finish, limits, ahead, notice):
            _run_alone(job, keep_traces, finish, limits)
        ahead = []  # once: after a pool that broke or stopped, the runs compile what they use


class _CompileStage:
    """The compile stage of a pool: one shortened run per kernel family of ``ahead``, longest
    first (:mod:`.compile_ahead`). The runs start in their order, each once its own family is
    compiled: a worker done compiling goes on with them while another still compiles (no core
    idles through the end of the stage); strategies of no family wait for no family. The notice
    is printed once if the stage outlasts loading cached kernels (:data:`NOTICE_AFTER`)."""

    def __init__(self, pool: _Pool, ahead: Sequence[Job], limits: Limits, notice: bool) -> None:
        self.futures = {kernel_family(job): pool.executor.submit(compile_run, job)
                        for job in ahead}  # fmt: skip
        self.start = time.monotonic()
        self.budget = _stage_budget(limits)
        self.notice = notice

    def pending(self) -> list[Future]:
        """The families' runs not finished yet."""
        return [fut for fut in self.futures.values() if not fut.done()]

    def waits(self, job: Job) -> bool:
        """Whether ``job``'s kernel family is still compiling."""
        fut = self.futures.get(kernel_family(job))
        return fut is not None and not fut.done()

    def broken(self) -> bool:
        """Whether the stage failed: a worker died, or it took longer than one run may
        (:func:`_stage_budget`); prints the notice when it is due."""
        pending = self.pending()
        elapsed = time.monotonic() - self.start
        if pending and self.notice and elapsed >= NOTICE_AFTER:  # loading takes about 1 s
            _announce_compilation()
            self.notice = False
        if any(fut.done() and fut.exception() is not None for fut in self.futures.values()):
            return True
        return bool(pending) and self.budget is not None and elapsed > self.budget


def _announce_compilation() -> None:
    """:data:`~hqp_compare.kernels.backend.COMPILE_NOTICE` on stderr, above the progress bar,
    also when it is not a terminal (in a log the bar alone would sit at 0 with no word); the
    workers print none."""
    if sys.stderr is not None:
        tqdm.write(COMPILE_NOTICE, file=sys.stderr)


def _stage_budget(limits: Limits) -> float | None:
    """The time [s] the compile stage may take: a run's limit, else that of its steps."""
    if limits.run_timeout is not None:
        return limits.run_timeout
    return None if limits.step_timeout is None else STEPS * limits.step_timeout


def _run_pool(queue: deque[Job], jobs: int, keep_traces: bool, finish: Finish,
              limits: Limits, ahead: Sequence[Job] = (),
              notice: bool = True) -> list[Job]:  # fmt: skip
    """Run from ``queue`` until it is empty, the pool breaks or a run is overdue, after
    compiling the kernel families of ``ahead``; returns the runs lost with a dead worker (runs
    stopped with an overdue one go back to ``queue``)."""
    lost: list[Job] = []
    pool = _new_pool(jobs)
    token = 0
    try:
        pool.started()
        stage = _CompileStage(pool, ahead, limits, notice) if ahead else None
        running: dict[Future, tuple[int, Job]] = {}
        while running or (queue and not lost) or stage is not None:
            if stage is not None and stage.broken():
                # the pool is stopped: the caller starts another without compiling
                pool.stop()
                queue.extendleft(job for _, job in reversed(running.values()))
                return lost
            if stage is not None and not stage.pending():
                stage = None
            while queue and not lost and len(running) < IN_FLIGHT * jobs:
                if stage is not None and stage.waits(queue[0]):
                    break  # the runs start in order: the next one's family is compiling
                job = queue.popleft()
                token += 1
                try:
                    fut = pool.executor.submit(run_one, job, keep_traces, token)
                except BrokenProcessPool:
                    lost.append(job)
                    continue
                running[fut] = (token, job)
            if not running and stage is None:
                break
            watched = [*running, *(stage.pending() if stage is not None else ())]
            polling = limits.any or stage is not None
            finished, _ = wait(watched, timeout=POLL if polling else None,
                               return_when=FIRST_COMPLETED)  # fmt: skip
            for fut in finished:
                if fut not in running:
                    continue  # a family compiled: its runs go in at the next turn
                _, job = running.pop(fut)
                outcome = _outcome(fut, job)
                if outcome is None:
                    lost.append(job)
                else:
                    finish(*outcome)
            overdue = pool.overdue(limits) if limits.any and not lost else None
            if overdue is not None:
                pool.stop()
                stalled, why, step = overdue
                for t, job in running.values():
                    if t == stalled:
                        finish(job.failed(why, step), None)
                    else:
                        queue.appendleft(job)
                return lost
    except BaseException:
        pool.stop()
        raise
    pool.executor.shutdown(wait=False)  # the workers exit while this process goes on
    return lost


def _run_alone(job: Job, keep_traces: bool, finish: Finish, limits: Limits) -> None:
    """Retry a run whose worker died, alone in a fresh worker; failed if it dies again."""
    lost = _run_pool(deque([job]), 1, keep_traces, finish, limits)
    if lost:
        finish(job.failed("worker process died (crash), twice: once in the pool and once "
                          "alone"), None)  # fmt: skip
