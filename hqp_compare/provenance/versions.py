"""The installed versions of the packages behind a run's numbers, and of the others that a
results folder records. Readable without numpy or the package's modules (Dask workers report
theirs to the executor)."""

from __future__ import annotations

import functools
import platform
from importlib.metadata import PackageNotFoundError, version

from ..fingerprint import digest

#: Distributions whose versions shape the numbers of every run (with Python's): a saved run
#: computed with other versions of these is run again on a resume.
CORE_PACKAGES = ("hqp_compare", "numpy", "scipy", "numba", "llvmlite", "qpsolvers", "daqp",
                 "pin", "example-robot-data")  # fmt: skip
#: The QP solvers a strategy may be given besides daqp (part of a run's tag too).
OPTIONAL_SOLVERS = ("proxsuite", "osqp", "quadprog", "clarabel", "piqp", "highspy", "scs",
                    "cvxpy")  # fmt: skip
#: Distributions whose versions a manifest records.
PACKAGES = (*CORE_PACKAGES, *OPTIONAL_SOLVERS, "pandas", "matplotlib", "pyarrow", "dask",
            "distributed", "cloudpickle")  # fmt: skip


def _versions(names: tuple[str, ...]) -> dict[str, str | None]:
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in names:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


def package_versions() -> dict[str, str | None]:
    """Python's version and the installed version of each of :data:`PACKAGES` (None where
    absent); hqp_compare's as the package says (an editable install's metadata keeps the
    version it was installed at)."""
    from .version import __version__

    return {**_versions(PACKAGES), "hqp_compare": __version__}


@functools.cache
def core_versions() -> dict[str, str | None]:
    """Python's version and those of :data:`CORE_PACKAGES` and :data:`OPTIONAL_SOLVERS` in
    this process (hqp_compare's as the package says, installed or not)."""
    from .version import __version__

    return {**_versions((*CORE_PACKAGES, *OPTIONAL_SOLVERS)), "hqp_compare": __version__}


@functools.cache
def core_digest() -> str:
    """The :func:`~hqp_compare.fingerprint.digest` of :func:`core_versions`: the tag of a
    run's versions (a
    solver installed or upgraded since makes every saved run stale: which runs used it is
    not known)."""
    return digest(core_versions())
