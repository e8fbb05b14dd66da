"""Compile the kernels of a run's strategies before the runs, one kernel family per worker.

numba compiles a kernel in the first process that calls it and caches it on disk, where the
other processes find it. Two workers that start runs of the same kernel family at once would
both compile it; a worker that starts with a family compiled by nobody yet waits for nothing
but its own compiler. So before the runs the pool does a few steps of one run of each family
of its strategies (:attr:`~hqp_compare.strategies.base.Strategy.kernel_family`), the families
with the longest compile first (but not the two longest at once: :func:`families_ahead`): each
family compiles once, the families in parallel, and every run of a family starts once it is
compiled and loads its kernels from the cache (while the other workers may still compile
theirs). With a warm cache this only loads them.

The shortened runs are real runs (the case, the strategy and its parameters of the family's
first job, its priority check on or off with the same twins) cut to :data:`STEPS` steps, so
they compile exactly the kernels and argument types of the runs, and the second step onward
takes the strategies' warm-start paths. Their results are discarded; an error is left for the
run itself to report.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable

from ..kernels.backend import use_backend
from ..simulation import simulate
from ..strategies.contained import is_builtin
from ..strategies.registry import strategy_class
from .worker import Job

#: Steps of a family's shortened run: the first step takes the cold paths, the next ones the
#: warm starts (kernels of their own in ``hqp`` and ``weighted``).
STEPS = 3


def kernel_family(job: Job) -> str:
    """The kernel family of ``job``'s strategy; ``""`` for none: a strategy in pure Python, or
    a plugin (whose code never runs in this process)."""
    if not is_builtin(job.spec.name):
        return ""
    return strategy_class(job.spec.name).kernel_family or ""


def families_ahead(todo: Iterable[Job]) -> list[Job]:
    """The first job of each kernel family in ``todo``, cut to :data:`STEPS` steps, longest
    compile first (then in order of appearance), except that with three families or more the
    second longest goes third: the two longest built-ins (``hqp`` and SNS) compile the same
    linear-algebra helpers (Jacobi SVDs, Householder bases), which two workers starting them
    at once would both compile; started later, the second loads most of them from the cache
    (measured on 2 cores: the first paper run 0.5-2.5 s faster in 8 of 8 alternating pairs).
    Strategies of no family (pure Python) and plugins (whose code never runs in this process)
    compile nothing ahead."""
    first: dict[str, tuple[float, int, Job]] = {}
    for job in todo:
        family = kernel_family(job)
        if family and family not in first:
            short = dataclasses.replace(job, case=dataclasses.replace(
                job.case, horizon=STEPS * job.case.dt))  # fmt: skip
            first[family] = (strategy_class(job.spec.name).compile_seconds, len(first), short)
    ranked = [job for _, _, job in sorted(first.values(), key=lambda e: (-e[0], e[1]))]
    if len(ranked) >= 3:
        ranked[1], ranked[2] = ranked[2], ranked[1]
    return ranked


def shortened_run(job: Job) -> None:
    """Simulate ``job`` in this process and discard it: its kernels are compiled (or loaded)
    and cached; an exception propagates."""
    with use_backend(job.backend):
        simulate(job.case, job.spec.build(), job.spec.label, twin=job.spec.build,
                 check_priority=job.tags.get("priority_check") != "off")  # fmt: skip


def compile_run(job: Job) -> None:
    """:func:`shortened_run` in a worker of the stage. An exception is not this run's to
    report: the full run meets it again."""
    try:
        shortened_run(job)
    except (Exception, SystemExit):  # noqa: BLE001  (the run reports it)
        pass
