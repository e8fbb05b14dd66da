"""Compile (or load from the on-disk cache) the kernels of the QP strategies before timing."""

from __future__ import annotations

import numpy as np

from ..kernels.backend import NUMBA_AVAILABLE
from ..kernels.box import task_maxima
from ..kernels.tolerances import RANK_TOL
from .active_set import active_signs, warm_weighted
from .cascade import level_setup, level_update, warm_cascade
from .certify import NO_ROWS, certify_loop
from .one_variable import interval_minimiser


def warm_up_qp() -> None:
    """Call every kernel of ``hqp`` and ``weighted`` once, on tiny synthetic inputs of the
    argument types of their real calls (every array C-ordered and writable, flags as run-time
    ``bool``; nothing without numba):

    - both: :func:`~hqp_compare.kernels.box.task_maxima` (``J`` ``(M, n)``, ``starts`` int64
      ``(p + 1,)``, three floats, ``out`` ``(p,)``);
    - ``hqp``'s warm path: :func:`~.cascade.warm_cascade` (``J``, ``v`` ``(M,)``, ``starts``,
      ``lo``, ``hi`` ``(n,)``, three floats, two bools, ``signs`` int8 ``(levels, n)``, ``x``
      ``(n,)``); its solver path: :func:`~.cascade.level_setup` and
      :func:`~.cascade.level_update` (vectors ``(n,)`` or ``(d,)``, ``Z`` ``(n, d)``, ``V``
      ``(d, d)``, the rank int64), :func:`~.one_variable.interval_minimiser`,
      :func:`~.active_set.active_signs` (``out`` int8 ``(n,)``) and the solver answer's check
      :func:`~.certify.certify_loop` (``C`` ``(m, d)`` or :data:`~.certify.NO_ROWS`);
    - ``weighted``: :func:`~.active_set.warm_weighted` (``J``, ``v``, ``sw`` ``(M,)``, ``lo``,
      ``hi``, two floats, ``signs`` int8 ``(n,)``, ``x``), and the solver path's
      :func:`~.active_set.active_signs` and :func:`~.certify.certify_loop`.
    """
    if not NUMBA_AVAILABLE:
        return
    n, p = 3, 2
    J = np.vstack((np.ones((1, n)), np.eye(n)))  # a 1-row task above a posture task
    M = J.shape[0]
    v, starts = np.ones(M), np.array([0, 1, M], dtype=np.int64)
    lo, hi = -np.ones(n), np.ones(n)
    eps, fixed_tol = 1e-9, 1e-12
    task_maxima(J, starts, np.inf, 0.0, 0.0, np.zeros(p))
    signs = np.zeros((p + 1, n), dtype=np.int8)
    warm_cascade(J, v, starts, lo, hi, fixed_tol, eps, RANK_TOL, True, True, signs, np.empty(n))
    x, Z = np.zeros(n), np.eye(n)
    _, _, q, V, r, lb, ub = level_setup(J, v, x, Z, True, lo, hi, eps, RANK_TOL)
    level_update(x, q, Z, True, V, r, lo, hi, True)
    interval_minimiser(1.0, 0.0, lb, True, lb, ub)
    active_signs(Z, q, lb, ub, signs[0])
    certify_loop(q, q, NO_ROWS, False, lb, ub)
    warm_weighted(J, v, np.ones(M), lo, hi, fixed_tol, eps, signs[0], x)
