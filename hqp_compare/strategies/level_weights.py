"""The weights of the levels of a weighted QP (``weighted``, and its inequality rows)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def task_weights(weights: Sequence[float], p: int) -> np.ndarray:
    """The ``p`` weights used for ``p`` tasks, shape ``(p,)``.

    The given weights are used in order; if there are fewer than ``p``, the sequence continues
    geometrically with the ratio of the last two (``1e-2`` if only one is given): the defaults
    ``(1e4, 1e2, 1)`` become ``1e-2, 1e-4, ...`` for a fourth, fifth task.
    """
    w = list(weights[:p])
    ratio = weights[-1] / weights[-2] if len(weights) >= 2 else 1e-2
    while len(w) < p:
        w.append(w[-1] * ratio)
    return np.asarray(w, dtype=float)
