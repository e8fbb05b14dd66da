"""One run, as a worker process executes it: simulate, measure, and never raise for a
strategy's fault; and the heartbeat through which the parent watches a worker's progress.

A worker of a pool owns one slot of a shared array of doubles: ``[token, run_start,
step_start, step]`` (``time.monotonic`` seconds, system-wide on one machine). The parent reads
the slots to find a run that exceeds its time limits, even when the worker is stuck inside
compiled code or a C solver and cannot answer. A Dask task watching its run (see
:mod:`.dask_executor`) passes an array of that layout of its own instead.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.connection
import os
import threading
import time
import traceback
from dataclasses import dataclass, field
from typing import Any

from ..errors import SimulationError
from ..fork_server import take_environment
from ..interrupts import contained, watch
from ..kernels.backend import get_backend, use_backend
from ..metrics import run_metrics, task_metrics
from ..metrics.inequality_metrics import with_inequality_metrics
from ..provenance.versions import core_digest
from ..scenario.loader import StrategySpec
from ..scenario.sweep import Point
from ..schema import failed_run_row, failed_task_row
from ..simulation import Case, Trace, simulate
from ..strategies.base import Strategy

#: Doubles per heartbeat slot: run token, run start, step start, step index.
SLOT = 4

_slots: Any = None  # this worker's shared array (None in the parent or without limits)
_slot: int = 0
_ready: Any = None  # the pool's count of workers done with this initializer (None: parent)
#: How often [s] a worker looks whether its parent process is still there, besides the
#: parent's sentinel.
PARENT_POLL = 1.0
#: How long [s] a worker's first task waits for the others to start before it gives up
#: waiting (the barrier only makes the workers start together).
READY_WAIT = 30.0


def init_worker(slots: Any, counter: Any, initialized: Any, environ: dict[str, str]) -> None:
    """Pool initializer: take the parent's environment ``environ`` (a worker forked from the
    fork server has the server's, :mod:`hqp_compare.fork_server`), claim a heartbeat slot
    (Ctrl-C and the compile notice are left to the parent), start numba's compiler (while the
    parent still prepares the runs; done already in a forked worker), then count this worker
    in ``initialized``."""
    import signal
    import warnings

    from ..errors import format_warning
    from ..kernels.backend import silence_compile_notice, start_compiler

    global _slots, _slot, _ready
    take_environment(environ)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    warnings.formatwarning = format_warning
    threading.Thread(target=_exit_with_parent, daemon=True).start()
    silence_compile_notice()
    with counter.get_lock():
        _slot = counter.value
        counter.value += 1
    _slots, _ready = slots, initialized
    start_compiler()
    with initialized.get_lock():
        initialized.value += 1


def _exit_with_parent() -> None:
    """Exit this worker once its parent process is gone (killed: nothing else would stop the
    worker, which would idle on; the pool of a living parent stops its workers itself). Waits
    on the parent's sentinel, which is ready at once if the parent died before this started,
    and on the parent's pid (a ``fork()``ed child of the parent may hold the sentinel's end):
    its pid file descriptor where the system has them (ready once the parent has exited),
    else a look every :data:`PARENT_POLL` seconds at this process's parent (a spawned worker's
    is the pool's process until it dies) or, forked from the fork server, whether the pool's
    process still exists."""
    parent = multiprocessing.parent_process()
    if parent is None or parent.pid is None:
        return
    pid = parent.pid
    watched: list[Any] = [parent.sentinel]
    try:
        watched.append(os.pidfd_open(pid))
    except ProcessLookupError:  # gone already
        os._exit(1)
    except (AttributeError, OSError):  # no pid file descriptors: poll
        spawned = os.getppid() == pid
        while os.getppid() == pid if spawned else _exists(pid):
            if multiprocessing.connection.wait(watched, timeout=PARENT_POLL):
                break
        os._exit(1)
    multiprocessing.connection.wait(watched)
    os._exit(1)


def _exists(pid: int) -> bool:
    """Whether process ``pid`` exists (a zombie, exited but not yet waited for, counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # it exists, as another user's
        pass
    return True


def ready(workers: int) -> bool:
    """A worker's answer that all ``workers`` of its pool are done with their initializer
    (its pool's first task, one per worker), or :data:`READY_WAIT` has passed: the pool starts
    them all at once and has them all running before its first run."""
    deadline = time.monotonic() + READY_WAIT
    while _ready is not None and _ready.value < workers and time.monotonic() < deadline:
        time.sleep(0.002)
    return True


def _where(own: Any) -> tuple[Any, int] | None:
    """The heartbeat array and offset of a run: its ``own`` array, else this worker's slot,
    else None (no heartbeat)."""
    if own is not None:
        return own, 0
    if _slots is not None:
        return _slots, _slot * SLOT
    return None


def _beat(where: tuple[Any, int] | None, token: float, run_start: float) -> Any:
    """The per-step callback writing this run's heartbeat (None without one)."""
    if where is None:
        return None
    slots, base = where
    clock = time.monotonic
    slots[base + 1] = run_start
    slots[base + 2] = run_start
    slots[base + 3] = 0.0
    slots[base] = token

    def on_step(i: int) -> None:
        slots[base + 2] = clock()
        slots[base + 3] = i

    return on_step


def _clear(where: tuple[Any, int] | None) -> None:
    if where is not None:
        where[0][where[1]] = 0.0


@dataclass(frozen=True)
class Job:
    """One run to do: a case, a strategy (at its sweep values), the point of the sweep the
    run is at (its values on the scenario axes and on the strategy's own axes; empty without
    a sweep), and the kernel backend it runs with (by default the one of the process that
    makes the job, whatever the worker's own default). The point is part of the run's
    identity and of its record; ``tags`` (:func:`run_tags`, made with the job, in the process
    that resumes the folder) go into the record."""

    case: Case
    spec: StrategySpec
    point: Point = field(default_factory=dict)
    backend: str = field(default_factory=get_backend)
    tags: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.tags:  # frozen: set once, here
            object.__setattr__(self, "tags", run_tags(self.spec, self.backend))

    @property
    def name(self) -> str:
        return f"{self.case.id}/{self.spec.label}"

    def failed(self, message: str, steps: int = 0) -> dict:
        """The record of this run when it could not finish: tasks unconverged, the error and
        the number of steps it ran kept."""
        case, label = self.case, self.spec.label
        tasks = [failed_task_row(case.id, label, task.name, level)
                 for task, level in zip(case.tasks, case.priorities, strict=True)]  # fmt: skip
        run = failed_run_row(case.id, label, message, steps)
        return {"case": case.id, "strategy": label, "point": self.point, "run": run,
                "tasks": tasks, **self.tags}  # fmt: skip

    def not_applicable(self, reason: str) -> dict:
        """The record of a run the strategy cannot take (:func:`not_applicable`): status
        ``"n/a"`` with the ``reason`` in ``error``, no step run, every task metric missing."""
        record = self.failed(reason)
        record["run"]["status"] = "n/a"
        return record


def not_applicable(case: Case, strategy: Strategy) -> str:
    """Why ``strategy`` cannot run ``case`` ("" when it can): a case with inequality tasks and
    a strategy that takes no inequality rows (``handles_inequalities = False``, e.g. a
    plugin)."""
    rows = [t.name for t in case.tasks if t.inequality]
    if not rows or strategy.handles_inequalities:
        return ""
    return (f"not applicable: strategy {strategy.name!r} takes no inequality rows "
            f"(handles_inequalities = False) and the case has inequality tasks {rows}")


def run_tags(spec: StrategySpec, backend: str, priority_check: bool = True) -> dict[str, str]:
    """What the record of a run of ``spec`` on ``backend`` carries, so that only a job of the
    same spec and backend, with the same versions of the core packages
    (:func:`~hqp_compare.provenance.versions.core_digest`) and the priority check on or off alike
    (``simulation.priority_check``), resumes it
    (:func:`~hqp_compare.storage.results_folder.reusable`)."""
    return {"spec": spec.identity(), "backend": backend, "versions": core_digest(),
            "priority_check": "on" if priority_check else "off"}  # fmt: skip


def failed_case_record(case_id: str, label: str, message: str, point: Point,
                       tags: dict[str, str]) -> dict:  # fmt: skip
    """The record of a run whose case could not be built (no tasks to report), with the
    run's ``tags`` (:func:`run_tags`)."""
    run = failed_run_row(case_id, label, message)
    return {"case": case_id, "strategy": label, "point": point, "run": run, "tasks": [],
            **tags}  # fmt: skip


def run_one(
    job: Job,
    keep_trace: bool = False,
    token: float = 0.0,
    heartbeat: Any = None,
) -> tuple[dict, Trace | None]:
    """Simulate one run; never raises for a strategy's fault.

    Returns the record (``run`` row and ``tasks`` rows) and, if asked, the trace (the parent
    makes it a table: a worker imports no pandas). An exception, ``SystemExit`` or
    ``KeyboardInterrupt`` from building or running the strategy gives a failed record with the
    steps it ran; only a user's SIGINT or SIGTERM (:mod:`hqp_compare.interrupts`) propagates.
    ``token`` identifies the run in the heartbeat: ``heartbeat`` (an array of :data:`SLOT`
    doubles of this run's own) or else the pool worker's slot.
    """
    case, spec = job.case, job.spec
    where = _where(heartbeat)
    on_step = _beat(where, token, time.monotonic())
    try:
        with watch(), use_backend(job.backend):
            strategy = spec.build()
            unfit = not_applicable(case, strategy)
            if unfit:
                return job.not_applicable(unfit), None
            trace = simulate(case, strategy, spec.label, on_step=on_step, twin=spec.build,
                             check_priority=job.tags.get("priority_check") != "off")
    except BaseException as exc:
        if not contained(exc):
            raise
        detail = "".join(traceback.format_exception_only(type(exc), exc)).strip()
        steps = exc.step if isinstance(exc, SimulationError) and exc.step is not None else 0
        return job.failed(detail, steps), None
    finally:
        _clear(where)
    record = {
        "case": case.id,
        "strategy": spec.label,
        "point": job.point,
        "run": run_metrics(trace, respects_bounds=strategy.respects_bounds),
        "tasks": with_inequality_metrics(task_metrics(trace), case, trace),
        **job.tags,
    }
    return record, trace if keep_trace else None
