"""The outcome of one QP solve."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class QPAnswer(NamedTuple):
    """Outcome of :meth:`~.backend.QPBackend.solve`.

    Attributes
    ----------
    z
        The accepted solution, shape ``(d,)``, or ``None`` when every step failed.
    message
        Why it failed (empty when accepted).
    exact
        True when ``z`` is a certified optimum (closed form or KKT certificate), False when it is
        a solver answer accepted by checks (a)-(d) only.
    retried_cold
        True when a warm-started answer was rejected and a later step gave ``z``.
    lam
        The multipliers that certified ``z``, one per constraint row passed to the solve (daqp's
        convention, see :func:`~.certify.certify`; their non-zeros form a linearly independent
        working set), when an active-set solver's own multipliers certified it; else None.
    """

    z: np.ndarray | None
    message: str = ""
    exact: bool = False
    retried_cold: bool = False
    lam: np.ndarray | None = None

    @property
    def ok(self) -> bool:
        """True when an answer was accepted."""
        return self.z is not None
