"""Every other solver through ``qpsolvers.solve_problem`` (stateless)."""

from __future__ import annotations

import warnings
from collections.abc import Hashable
from typing import Any

import numpy as np

from .backend import QPBackend


class QpsolversBackend(QPBackend):
    """Any other backend through ``qpsolvers.solve_problem`` (stateless; no warm start).

    The two-sided rows become ``G = [C; -C]``, ``h = [ub; -lb]`` without the rows of infinite
    ``h``; a box becomes ``lb``/``ub`` (infinite entries passed on: qpsolvers handles them).
    Settings are passed to the solver as keyword arguments (see qpsolvers' documentation of each
    solver); ``Solution.found`` is checked, and warnings of the wrapped solvers are silenced since
    their status is checked here.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        import qpsolvers

        self._qpsolvers = qpsolvers
        # active-set solvers with absolute tolerances are more accurate on the raw objective
        self.normalize_objective = self.solver not in ("quadprog", "highs")
        self._sparse = (
            self.solver in qpsolvers.sparse_solvers and self.solver not in qpsolvers.dense_solvers
        )

    def _run(
        self,
        slot: Hashable,
        P: np.ndarray,
        q: np.ndarray,
        C: np.ndarray | None,
        lb: np.ndarray,
        ub: np.ndarray,
        warm: bool,
    ) -> tuple[np.ndarray | None, str | None, np.ndarray | None]:
        qpsolvers = self._qpsolvers
        if C is None:
            problem = qpsolvers.Problem(self._matrix(P), q, lb=lb, ub=ub)
        else:
            G = np.vstack((C, -C))
            h = np.concatenate((ub, -lb))
            finite = h < np.inf  # an infinite side is no inequality (SCS fails on h = inf)
            if not finite.all():
                G, h = G[finite], h[finite]
            problem = qpsolvers.Problem(self._matrix(P), q, self._matrix(G), h)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            solution = qpsolvers.solve_problem(problem, solver=self.solver, **self.options)
        x = None if solution.x is None else np.array(solution.x, dtype=float)
        if solution.found is False:
            extra = getattr(solution, "extras", {}) or {}
            status = extra.get("status", "")
            return x, f"no solution found{f' (status {status})' if status else ''}", None
        return x, None, None

    def _matrix(self, M: np.ndarray) -> Any:
        if not self._sparse:
            return M
        import scipy.sparse  # qpsolvers has imported it already

        return scipy.sparse.csc_matrix(M)
