"""Compile (or load from the on-disk cache) the kernels before timing anything."""

from __future__ import annotations

import time

import numpy as np

from .backend import NUMBA_AVAILABLE
from .jacobi_svd import rotation_store
from .planar_clik import POSITION, clik_step
from .projection import ALPHA, AUGMENTED, projection_solve
from .sns import sns_solve, sns_work


def warm_up() -> dict[str, float]:
    """Compile the projection, SNS and CLIK-step kernels on tiny synthetic inputs of the
    argument types the strategies and the simulator pass; returns the seconds spent per kernel
    group (``{}`` without numba). (The runner compiles what its strategies call with short real
    runs instead: :mod:`hqp_compare.runner.compile_ahead`.)

    Measured on the 2-core benchmark machine: about 5 s (projection), 10-11 s (SNS and
    Opt-SNS) and 1 s (CLIK step) to compile, about 0.4 s in all to load from the cache.
    """
    if not NUMBA_AVAILABLE:
        return {}
    n, p = 4, 2
    J = np.vstack((np.ones((2, n)), np.eye(n)))  # a 2-row task above a posture task
    M = J.shape[0]
    v, starts = np.ones(M), np.array([0, 2, M], dtype=np.int64)
    lower, upper = -np.ones(n), np.ones(n)
    times: dict[str, float] = {}
    start = time.perf_counter()
    ipar = np.zeros(2 + 2 * p + 1, dtype=np.int64)
    ipar[:2] = AUGMENTED, ALPHA
    projection_solve(J, v, starts, lower, upper, ipar, np.array([1e-2, 1e-2, np.inf, 0.0]),
                     np.zeros((2 * M, n)), np.zeros((M, M)), np.zeros((M, M)), np.empty(n),
                     np.empty(p),
                     np.zeros((p, n)), np.zeros(p))  # fmt: skip
    times["projection"] = time.perf_counter() - start
    start = time.perf_counter()
    for optimal in (False, True):
        sns_solve(J, v, starts, lower, upper, np.array([1e-2, 1e-2, 1e-12, np.inf, 0.0]),
                  optimal, np.empty(n), np.empty(p), sns_work(n),
                  *rotation_store(p, n))  # fmt: skip
    times["sns"] = time.perf_counter() - start
    start = time.perf_counter()
    steps, dt = 2, 1e-3  # one position task of a 2-link arm, two steps
    ipar = np.array([2, 1, 2, steps, POSITION, 2, 0, 2], dtype=np.int64)
    fpar = np.array([dt, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 1.0])  # T, lengths, target, rate, gain
    H = np.zeros((steps + 1, 2 * 2 + 3 * 2))
    clik_step(0, H, np.zeros((2, 2)), np.empty((2, 2)), np.zeros(2), fpar, ipar)
    times["clik"] = time.perf_counter() - start
    return times
