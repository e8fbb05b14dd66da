"""The solvers there are, their default settings, and :func:`make_backend`, the backend for a
solver name."""

from __future__ import annotations

import importlib.util
from collections.abc import Mapping

from ..errors import BackendError
from .backend import QPBackend
from .daqp_backend import DaqpBackend
from .osqp_backend import OsqpBackend
from .proxqp_backend import ProxqpBackend
from .qpsolvers_backend import QpsolversBackend
from .tolerances import FEASIBILITY_TOL, OBJECTIVE_TOL

#: Solver settings. They need not be extreme: :func:`~.polish.polish` makes every accepted answer
#: exact once the solver has found the right active set, so the settings only have to be tight
#: enough for that (and for answers to be feasible to ~1e-7 when no certificate can be given).
#: Loose defaults such as OSQP's eps 1e-3 without polishing would still leak between levels.
DEFAULT_SOLVER_OPTIONS: dict[str, dict[str, object]] = {
    "daqp": {},
    "proxqp": {"eps_abs": 1e-9, "eps_rel": 0.0, "max_iter": 2_000},
    "osqp": {
        "eps_abs": 1e-7,
        "eps_rel": 1e-7,
        "polishing": True,
        "max_iter": 20_000,
        "time_limit": 1.0,
    },
    "piqp": {"eps_abs": 1e-9, "eps_rel": 1e-9},
    "clarabel": {"tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9, "time_limit": 1.0},
    "highs": {
        "qp_regularization_value": 1e-12,  # HiGHS's 1e-7 shifts the optimum by ~1e-8
        "qp_iteration_limit": 2_000,  # it cycles on some degenerate vertices otherwise
        "time_limit": 1.0,
    },
    "scs": {"eps_abs": 1e-8, "eps_rel": 1e-8, "max_iters": 20_000, "time_limit_secs": 1.0},
    "quadprog": {},
}


def installed_solvers() -> list[str]:
    """Sorted names of the QP solvers qpsolvers can use in this environment."""
    import qpsolvers  # slow to import (it imports every installed solver): on first use

    return sorted(qpsolvers.available_solvers)


def known_solvers() -> list[str]:
    """Sorted names of every solver qpsolvers supports, installed or not."""
    import qpsolvers.solvers

    names = getattr(qpsolvers.solvers, "__all__", [])
    return sorted(name[: -len("_solve_qp")] for name in names if name.endswith("_solve_qp"))


def check_solver(solver: object) -> str:
    """Return ``solver`` if it is an installed qpsolvers backend, else raise listing those.

    Raises
    ------
    BackendError
        Unknown or uninstalled solver name; the message lists the installed ones.
    """
    native = NATIVE_BACKENDS.get(solver) if isinstance(solver, str) else None
    if native is not None and importlib.util.find_spec(native.module) is not None:
        return str(solver)  # without importing qpsolvers (and every solver it wraps)
    installed = installed_solvers()
    if isinstance(solver, str) and solver in installed:
        return solver
    choices = ", ".join(installed)
    if isinstance(solver, str) and solver in known_solvers():
        raise BackendError(
            f"QP solver {solver!r} is supported by qpsolvers but not installed here; installed: "
            f"{choices} (install it with pip install 'qpsolvers[{solver}]')"
        )
    raise BackendError(f"unknown QP solver {solver!r}; installed: {choices}")


#: The solvers with a native, persistent backend; the others go through qpsolvers.
NATIVE_BACKENDS: dict[str, type[QPBackend]] = {
    "daqp": DaqpBackend,
    "proxqp": ProxqpBackend,
    "osqp": OsqpBackend,
}


def make_backend(
    solver: object,
    options: Mapping[str, object] | None = None,
    warm_start: bool = True,
    feasibility_tol: float = FEASIBILITY_TOL,
    objective_tol: float = OBJECTIVE_TOL,
) -> QPBackend:
    """Validated backend for ``solver``: the native persistent one where there is one.

    ``options`` are merged over :data:`DEFAULT_SOLVER_OPTIONS` of that solver. The backend is
    probed once on a tiny problem, so that settings the solver rejects fail here.

    Raises
    ------
    BackendError
        Unknown or uninstalled solver, options that are not a mapping, or settings the solver
        rejects.
    """
    name = check_solver(solver)
    if options is not None and not isinstance(options, Mapping):
        raise BackendError(f"solver_options must be a mapping of settings, got {options!r}")
    merged = {**DEFAULT_SOLVER_OPTIONS.get(name, {}), **dict(options or {})}
    cls = NATIVE_BACKENDS.get(name, QpsolversBackend)
    backend = cls(name, merged, warm_start, feasibility_tol, objective_tol)
    backend.probe()
    return backend
