"""The base of the strategies that solve QPs through the solver layer, :mod:`hqp_compare.qp`."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..kernels.backend import resolve_backend
from ..qp.solvers import make_backend
from .base import Strategy
from .parameters import as_strategy_error, check_flag, check_positive


class QPStrategy(Strategy):
    """Base of the strategies that solve QPs through a :class:`~hqp_compare.qp.backend.QPBackend`
    (``hqp``, ``weighted``).

    Parameters
    ----------
    solver
        QP backend, one of :func:`~hqp_compare.qp.solvers.installed_solvers` (daqp, proxqp, osqp,
        quadprog, clarabel, piqp, highs, scs where installed).
    solver_options
        Solver settings merged over :data:`~hqp_compare.qp.solvers.DEFAULT_SOLVER_OPTIONS` (e.g.
        ``{"eps_abs": 1e-8}``).
    warm_start
        Reuse persistent solver objects between steps and warm-start them (daqp, proxqp, osqp);
        False solves every QP from scratch on a fresh object. Either way the answers are
        checked, and a rejected warm answer is re-solved cold.
    regularization
        ``eps`` of the tiny ``eps ||x||^2`` term [(task units / (rad/s))^2] that makes every QP
        strictly convex (daqp and quadprog need a positive definite Hessian).
    backend
        ``"numba"`` (compiled helper kernels around the solver calls) or ``"numpy"``; ``None``
        (default): the module default of :mod:`hqp_compare.kernels.backend`. Same results up to
        round-off; the QP solver is the same either way.
    """

    def __init__(
        self,
        solver: str = "daqp",
        solver_options: Mapping[str, object] | None = None,
        warm_start: bool = True,
        regularization: float = 1e-9,
        backend: str | None = None,
    ) -> None:
        check_flag("warm_start", warm_start)
        if backend is not None:
            with as_strategy_error():
                resolve_backend(backend)
        self.backend = backend
        self.regularization = check_positive("regularization", regularization)
        with as_strategy_error():
            #: The QP backend (:class:`~hqp_compare.qp.backend.QPBackend`) behind ``solver``.
            self.qp = make_backend(solver, solver_options, warm_start)
        self._solver_options = dict(solver_options or {})

    @property
    def solver(self) -> str:
        """Name of the QP backend."""
        return self.qp.solver

    @property
    def warm_start(self) -> bool:
        """Whether solver objects persist and are warm-started between steps."""
        return self.qp.warm_start

    def reset(self) -> None:
        """Drop the persistent solver objects (called by the simulator before every run)."""
        self.qp.reset()

    def zeros(self, n: int) -> np.ndarray:
        """A read-only zero vector of length ``n``, made once per strategy (a solver's start)."""
        cache = self.__dict__.setdefault("_zeros", {})
        value = cache.get(n)
        if value is None:
            value = cache[n] = np.zeros(n)
            value.flags.writeable = False
        return value

    def use_kernels(self) -> bool:
        """Whether this step runs the numba kernels (resolved now: the default may change)."""
        self.qp.use_kernels = use = resolve_backend(self.backend) == "numba"
        return use

    def params(self) -> dict[str, object]:
        params = {
            "solver": self.solver,
            "solver_options": self._solver_options,
            "warm_start": self.warm_start,
            "regularization": self.regularization,
        }
        if self.backend is not None:
            params["backend"] = self.backend
        return params
