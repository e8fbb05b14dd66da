"""The proxsuite proxqp backend: persistent ``proxqp.dense.QP`` objects (box constraints native)."""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any

import numpy as np

from ..errors import BackendError
from .backend import QPBackend


class ProxqpBackend(QPBackend):
    """proxsuite proxqp: ``proxqp.dense.QP`` objects per slot (box constraints native).

    Settings are attributes of ``QP.settings`` (``eps_abs``, ``eps_rel``, ``max_iter``, ...).
    Warm starts use ``WARM_START_WITH_PREVIOUS_RESULT``; any non-solved status is re-solved cold.
    """

    persistent = True
    module = "proxsuite"

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        from proxsuite import proxqp

        self._proxqp = proxqp
        valid = {
            name for name in dir(proxqp.dense.QP(1, 0, 0).settings) if not name.startswith("_")
        }
        unknown = sorted(set(self.options) - valid)
        if unknown:
            raise BackendError(
                f"unknown proxqp settings {unknown}; valid: {', '.join(sorted(valid))}"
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
        proxqp = self._proxqp
        box = C is None
        if warm:
            qp = self._slots[slot]
            qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            if box:
                qp.update(H=P, g=q, l_box=lb, u_box=ub)
            else:
                qp.update(H=P, g=q, C=C, lb=lb, ub=ub)
        else:
            d = q.shape[0]
            qp = proxqp.dense.QP(d, 0, 0 if C is None else C.shape[0], box)
            for key, value in self.options.items():
                setattr(qp.settings, key, value)
            qp.settings.initial_guess = proxqp.InitialGuess.NO_INITIAL_GUESS
            if box:
                qp.init(P, q, None, None, None, None, None, lb, ub)
            else:
                qp.init(P, q, None, None, C, lb, ub)
            if self.warm_start:
                self._slots[slot] = qp
        qp.solve()
        status = qp.results.info.status
        x = np.array(qp.results.x, dtype=np.float64)
        if status != proxqp.QPSolverOutput.PROXQP_SOLVED:
            return x, f"status {status.name}", None
        return x, None, None
