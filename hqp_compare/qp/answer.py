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
    """

    z: np.ndarray | None
    message: str = ""
    exact: bool = False
    retried_cold: bool = False

    @property
    def ok(self) -> bool:
        """True when an answer was accepted."""
        return self.z is not None
