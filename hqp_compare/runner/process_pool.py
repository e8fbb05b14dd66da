"""Runs in a pool of spawned worker processes, watched for crashes and time limits.

At most ``jobs`` runs are in flight, one per worker. The parent watches each worker's heartbeat
(:mod:`.worker`): a run over its ``run_timeout``, or whose current step is over
``step_timeout``, is recorded as failed with the step it reached, the pool is stopped (a stuck
worker may be inside compiled code and never answer) and the other runs in flight go back to
the queue. If a worker dies (segfault, ``os._exit``, out of memory) the pool breaks: the runs it
held are retried once, each alone in a fresh worker, and recorded as failed naming the crash if
that worker dies too. Workers ignore SIGINT: on Ctrl-C the parent stops the workers and
re-raises ``KeyboardInterrupt``; every run saved before stays saved.
"""

from __future__ import annotations

import multiprocessing
import time
from collections import deque
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

import pandas as pd

from ..scenario.loader import StrategySpec
from ..simulation import Case
from .limits import NO_LIMITS, Limits
from .worker import SLOT, failed_record, init_worker, run_one

Finish = Callable[[dict, "pd.DataFrame | None"], None]
Run = tuple[Case, StrategySpec]

#: How often [s] the parent looks at the heartbeats when a time limit is set.
POLL = 0.05


class _Pool:
    """A process pool with one heartbeat slot per worker."""

    def __init__(self, jobs: int) -> None:
        ctx = multiprocessing.get_context("spawn")
        self.slots: Any = ctx.Array("d", SLOT * jobs, lock=False)
        counter = ctx.Value("i", 0)
        self.executor = ProcessPoolExecutor(max_workers=jobs, mp_context=ctx,
                                            initializer=init_worker,
                                            initargs=(self.slots, counter))  # fmt: skip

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
        """Cancel pending work and stop the workers now (they ignore SIGINT)."""
        pool = self.executor
        terminate = getattr(pool, "terminate_workers", None)  # Python >= 3.14
        if terminate is not None:
            terminate()
            return
        # before 3.14 there is no public way: take the processes before shutdown forgets them
        processes = list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.terminate()
        for process in processes:  # gone before we return: no run goes on behind our back
            process.join(timeout=5)


def _outcome(fut: Future, case: Case, spec: StrategySpec):
    """The result of a finished future; None if its worker died (the pool is broken)."""
    try:
        return fut.result()
    except BrokenProcessPool:
        return None
    except (Exception, SystemExit) as exc:  # e.g. a result that cannot be unpickled
        return failed_record(case, spec.label, f"run failed in its worker: "
                             f"{type(exc).__name__}: {exc}"), None  # fmt: skip


def run_in_workers(
    todo: list[Run], jobs: int, keep_traces: bool, finish: Finish, limits: Limits = NO_LIMITS
) -> None:
    """Run every (case, strategy) of ``todo`` in worker processes; ``finish(record, frame)``
    is called in this process for each, in completion order."""
    queue: deque[Run] = deque(todo)
    while queue:
        for case, spec in _run_pool(queue, jobs, keep_traces, finish, limits):
            _run_alone(case, spec, keep_traces, finish, limits)


def _run_pool(queue: deque[Run], jobs: int, keep_traces: bool, finish: Finish,
              limits: Limits) -> list[Run]:  # fmt: skip
    """Run from ``queue`` until it is empty, the pool breaks or a run is overdue; returns the
    runs lost with a dead worker (runs stopped with an overdue one go back to ``queue``)."""
    lost: list[Run] = []
    pool = _Pool(jobs)
    token = 0
    try:
        running: dict[Future, tuple[int, Run]] = {}
        while running or (queue and not lost):
            while queue and not lost and len(running) < jobs:
                run = queue.popleft()
                token += 1
                try:
                    fut = pool.executor.submit(run_one, run[0], run[1], keep_traces, token)
                except BrokenProcessPool:
                    lost.append(run)
                    continue
                running[fut] = (token, run)
            if not running:
                break
            finished, _ = wait(running, timeout=POLL if limits.any else None,
                               return_when=FIRST_COMPLETED)  # fmt: skip
            for fut in finished:
                _, (case, spec) = running.pop(fut)
                outcome = _outcome(fut, case, spec)
                if outcome is None:
                    lost.append((case, spec))
                else:
                    finish(*outcome)
            overdue = pool.overdue(limits) if limits.any and not lost else None
            if overdue is not None:
                pool.stop()
                stalled, why, step = overdue
                for t, (case, spec) in running.values():
                    if t == stalled:
                        finish(failed_record(case, spec.label, why, step), None)
                    else:
                        queue.appendleft((case, spec))
                return lost
    except BaseException:
        pool.stop()
        raise
    pool.executor.shutdown(wait=True)
    return lost


def _run_alone(case: Case, spec: StrategySpec, keep_traces: bool, finish: Finish,
               limits: Limits) -> None:  # fmt: skip
    """Retry a run whose worker died, alone in a fresh worker; failed if it dies again."""
    queue: deque[Run] = deque([(case, spec)])
    lost = _run_pool(queue, 1, keep_traces, finish, limits)
    if lost:
        finish(failed_record(case, spec.label, "worker process died (crash), twice: once in "
                             "the pool and once alone"), None)  # fmt: skip
