"""The daqp backend (dual active set, exact multipliers): persistent ``daqp.Model`` objects."""

from __future__ import annotations

from collections.abc import Hashable, Mapping
from types import ModuleType
from typing import Any

import numpy as np

from ..errors import BackendError
from .backend import QPBackend

#: Meaning of daqp's exit flags.
DAQP_EXIT_FLAGS = {
    2: "soft optimal",
    1: "optimal",
    -1: "infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "iteration limit reached",
    -5: "non-convex (H not positive definite)",
    -6: "overdetermined initial working set",
    -7: "time limit reached",
}


def check_daqp_settings(settings: Mapping[str, object]) -> ModuleType:
    """The ``daqp`` module (imported here, on first use), after checking that every name in
    ``settings`` is a daqp setting.

    Raises
    ------
    BackendError
        Unknown setting names; the message lists the valid ones.
    """
    import daqp

    valid = set(daqp.Model().settings)
    unknown = sorted(set(settings) - valid)
    if unknown:
        raise BackendError(f"unknown daqp settings {unknown}; valid: {', '.join(sorted(valid))}")
    return daqp


class DaqpBackend(QPBackend):
    """daqp (dual active set): ``daqp.Model`` objects per slot, warm-started from their working set.

    Settings are daqp's (``primal_tol``, ``dual_tol``, ``iter_limit``, ...); unknown names raise.
    """

    persistent = True
    module = "daqp"
    reports_multipliers = True
    normalize_objective = False  # its multipliers are used as they are
    tolerates_zero_rows = True

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._daqp = check_daqp_settings(self.options)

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
        A = np.zeros((0, d)) if C is None else np.ascontiguousarray(C)
        if not self.warm_start:
            sense = np.zeros(lb.shape[0], dtype=np.intc)
            x, _, flag, info = self._daqp.solve(P, q, A, ub, lb, sense, **self.options)
        elif warm:
            model = self._slots[slot]
            if C is None:  # daqp's update rejects an empty A
                model.update(H=P, f=q, bupper=ub, blower=lb)
            else:
                model.update(H=P, f=q, A=A, bupper=ub, blower=lb)
            x, _, flag, info = model.solve()
        else:
            model = self._daqp.Model()
            model.settings = self.options
            sense = np.zeros(lb.shape[0], dtype=np.intc)
            setup_flag, _ = model.setup(P, q, A, ub, lb, sense)
            if setup_flag < 0:
                return None, f"setup exit flag {setup_flag}", None
            self._slots[slot] = model
            x, _, flag, info = model.solve()
        if flag != 1:
            return x, f"exit flag {flag} ({DAQP_EXIT_FLAGS.get(flag, 'unknown')})", None
        return x, None, info["lam"]
