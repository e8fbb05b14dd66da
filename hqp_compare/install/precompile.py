"""Compile the kernels a scenario's runs use, as the runner's compile stage does, and exit.

``python -m hqp_compare.install.precompile scenarios/paper.toml`` runs one shortened run of each
kernel family of the scenario's strategies
(:func:`~hqp_compare.runner.compile_ahead.families_ahead`, the runs the runner's compile stage
would do first), in a pool of worker processes, so that numba writes every kernel and argument
type of the scenario's runs to its on-disk cache. The build step of ``pip install``
(:mod:`.build_step`) runs it on the package it is about to install: the cache then ships inside
the package, and a first run loads the kernels instead of compiling them. It needs numba, numpy,
scipy (numba's LAPACK calls) and the QP backend of ``hqp``'s cold steps (daqp) only, not the
rest of the package's dependencies (pandas, pinocchio, the report's tools).
"""

from __future__ import annotations

import concurrent.futures
import importlib
import multiprocessing
import os
import platform
import sys
import time
from pathlib import Path

from ..runner.compile_ahead import families_ahead, kernel_family, shortened_run
from ..runner.worker import Job, run_tags
from ..scenario.loader import Scenario, load_scenario


def kernel_jobs(scenario: Scenario) -> list[Job]:
    """A run of every strategy variant of ``scenario`` on its first case at its first point, on
    the numba backend, with the priority check as the scenario sets it: the runs whose first
    of each family the compile stage does."""
    at = scenario.points[0]
    case = at.cases[0]
    check = bool(at.settings.get("priority_check", True))
    return [Job(case, spec, dict(part), "numba", run_tags(spec, "numba", check))
            for s in scenario.strategies for part, spec in at.variants(s)]  # fmt: skip


def _timed_compile(job: Job) -> float | str:
    """The wall time [s] of ``job``'s shortened run, or why it failed."""
    start = time.perf_counter()
    try:
        shortened_run(job)
    except (Exception, SystemExit) as exc:  # noqa: BLE001  (reported by the caller)
        return f"{type(exc).__name__}: {exc}".splitlines()[0]
    return time.perf_counter() - start


def precompile(scenario: Scenario, workers: int | None = None) -> dict[str, float | str]:
    """Compile (or load) the kernels of ``scenario``'s strategies in ``workers`` processes (default
    the CPUs, at most the families), longest compile first; for each family the wall time [s]
    of its shortened run, or the reason (str) it failed, whose kernels are then not all
    compiled. Spawned workers, so that nothing of this process is inherited."""
    ahead = families_ahead(kernel_jobs(scenario))
    if not ahead:
        return {}
    count = max(1, min(workers or os.cpu_count() or 1, len(ahead)))
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(count, mp_context=context) as pool:
        outcomes = list(pool.map(_timed_compile, ahead))
    return {kernel_family(job): o for job, o in zip(ahead, outcomes, strict=True)}


def main(argv: list[str] | None = None) -> int:
    """``python -m hqp_compare.install.precompile SCENARIO``: compile its kernels, print the time
    of each family on stdout; exit status 1, with one line on stderr for each reason, when a
    family or the whole compile failed."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m hqp_compare.install.precompile SCENARIO.toml", file=sys.stderr)
        return 2
    try:
        scenario = load_scenario(Path(args[0]))
        start = time.perf_counter()
        outcomes = precompile(scenario)
    except Exception as exc:  # noqa: BLE001  (the build goes on without the cache)
        print(f"hqp-compare: kernels not compiled ahead: {exc}", file=sys.stderr)
        return 1
    failed = {family: o for family, o in outcomes.items() if isinstance(o, str)}
    for family, o in outcomes.items():
        if family not in failed:
            print(f"  {family}: {o:.1f} s")
    for family, reason in failed.items():
        print(f"hqp-compare: kernels of {family} not compiled ahead: {reason}", file=sys.stderr)
    if failed:
        return 1
    print(f"hqp-compare: kernels compiled in {time.perf_counter() - start:.1f} s ({_versions()})")
    return 0


def _versions() -> str:
    """The versions the cache is keyed on, beside the sources: Python, numba, numpy, llvmlite."""
    names = ("numba", "numpy", "llvmlite")
    found = [f"{m} {importlib.import_module(m).__version__}" for m in names]
    return ", ".join([f"Python {platform.python_version()}", *found])


if __name__ == "__main__":
    sys.exit(main())
