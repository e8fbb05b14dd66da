"""The OSQP backend (ADMM): persistent ``osqp.OSQP`` objects with a dense sparsity pattern."""

from __future__ import annotations

import contextlib
from collections.abc import Hashable
from typing import Any

import numpy as np

from .backend import QPBackend


class _Discard:
    """A write-only sink for output the solvers print unconditionally."""

    def write(self, text: str) -> int:
        return len(text)

    def flush(self) -> None:
        pass


_DISCARD = _Discard()


def _upper_pattern(d: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows, columns and ``indptr`` of the full upper triangle of a ``(d, d)`` CSC matrix."""
    cols = np.concatenate([np.full(j + 1, j) for j in range(d)]) if d else np.zeros(0, int)
    rows = np.concatenate([np.arange(j + 1) for j in range(d)]) if d else np.zeros(0, int)
    indptr = np.concatenate(([0], np.cumsum(np.arange(1, d + 1))))
    return rows, cols, indptr


class OsqpBackend(QPBackend):
    """OSQP (ADMM): ``osqp.OSQP`` objects per slot with a dense sparsity pattern fixed at setup.

    Settings are OSQP's (``eps_abs``, ``eps_rel``, ``polishing``, ``max_iter``, ...). OSQP's own
    warm start (previous primal and dual iterates) is used in warm mode; ``update`` keeps the
    sparsity pattern of setup, so every entry of ``P``'s upper triangle and of ``C`` is stored
    explicitly, zeros included.
    """

    persistent = True
    module = "osqp"

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        import osqp
        import scipy.sparse  # slow to import: only with an OSQP backend

        self._osqp = osqp
        self._sparse = scipy.sparse
        self._patterns: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def _pattern(self, d: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if d not in self._patterns:
            self._patterns[d] = _upper_pattern(d)
        return self._patterns[d]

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
        d = q.shape[0]
        rows, cols, indptr = self._pattern(d)
        Px = P[rows, cols]
        Ax = np.ones(d) if C is None else np.asarray(C, dtype=float).ravel(order="F")
        if warm:
            solver = self._slots[slot]
            solver.update(Px=Px, q=q, Ax=Ax, lb=lb, ub=ub)
        else:
            sp = self._sparse
            P_csc = sp.csc_matrix((Px, rows, indptr), shape=(d, d))
            if C is None:
                A_csc = sp.identity(d, format="csc")
            else:
                m = C.shape[0]
                A_csc = sp.csc_matrix(
                    (Ax, np.tile(np.arange(m), d), np.arange(0, m * d + 1, m)), shape=(m, d)
                )
            solver = self._osqp.OSQP()
            settings = {"verbose": False, "warm_starting": self.warm_start, **self.options}
            solver.setup(P_csc, q, A_csc, lb, ub, **settings)
            if self.warm_start:
                self._slots[slot] = solver
        with contextlib.redirect_stdout(_DISCARD):  # OSQP prints "Polishing not needed" regardless
            result = solver.solve(raise_error=False)
        x = None if result.x is None else np.array(result.x, dtype=float)
        if result.info.status_val != self._osqp.SolverStatus.OSQP_SOLVED:
            return x, f"status {result.info.status!r}", None
        return x, None, None
