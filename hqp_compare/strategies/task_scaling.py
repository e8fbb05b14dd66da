"""Tasks of huge magnitude, rescaled as a whole by a power of two.

A Jacobian with entries of 1e160 squares to infinity (1e320 overflows float64), so SVDs fail to
converge and QP matrices ``J'J`` overflow. Rescaling task ``k`` as a whole, ``J_k -> f_k J_k`` and
``v_k -> f_k v_k`` with the same ``f_k > 0``, leaves every level's minimisers unchanged
(``||f J x - f v|| = f ||J x - v||``), whereas rescaling single rows would change what a level
optimises. ``f_k`` is a power of two, so the rescaled entries are the original ones with another
exponent: no rounding at all (only entries ``2^-1074`` times smaller than the largest one, below
any precision the task has, underflow).

A task is rescaled when its largest ``|J_k|`` entry exceeds :data:`HUGE_TASK`; it then gets
``max |f_k J_k| in [1, 2)``. Tiny Jacobians are not rescaled up: a task whose singular values are
all below ``RANK_TOL`` (1e-10) is numerically zero by the package's rank rule
(:mod:`hqp_compare.kernels.tolerances`), whatever its scale, so 1e-160 entries are a task that
cannot be served; below :data:`TINY_TASK` its Jacobian is flushed to exact zeros (whose squares
do not underflow). ``weighted``, whose objective has no rank rule, rescales tiny tasks up instead
(``tiny``) and compensates in the weights. What each strategy does with the factors is
in ``docs/pitfalls.md`` (section huge-jacobians).
"""

from __future__ import annotations

import numpy as np

from ..kernels.box import task_maxima as kernel_task_maxima
from ..problem import StepProblem

#: Largest ``|J_k|`` entry [task units / (rad/s)] below which a task is left as it is (2^32,
#: about 4.3e9: far beyond any physical Jacobian, far below where squares overflow).
HUGE_TASK = 2.0**32
#: Largest ``|J_k|`` entry below which a task is numerically zero and flushed to 0 (2^-256, about
#: 8.6e-78: 67 orders of magnitude below the rank rule's floor, ``RANK_TOL = 1e-10``, and above
#: where squares underflow, which stalls the kernels' Jacobi SVD on 1e-160 entries).
TINY_TASK = 2.0**-256


def scan_thresholds(scan: bool = True) -> tuple[float, float]:
    """``(huge, flush)`` of the compiled steps' own check for a task to rescale
    (:func:`~hqp_compare.kernels.box.task_maxima`), the decision :func:`balanced` makes;
    ``scan`` off, ``(inf, 0)``, which a problem passes as it is (one already rescaled: an
    entry still infinite then fails the step's SVD, as it did before the check)."""
    return (HUGE_TASK, TINY_TASK) if scan else (np.inf, 0.0)


def task_maxima(problem: StepProblem) -> np.ndarray:
    """``max |J_k|`` per task, shape ``(p,)`` (0 for a task without rows)."""
    starts = problem.row_starts
    out = np.zeros(starts.shape[0] - 1)
    kernel_task_maxima(problem.stacked_jacobian, starts, np.inf, 0.0, 0.0, out)
    return out


def balanced(
    problem: StepProblem, huge: float = HUGE_TASK, tiny: float = 0.0, flush: float = TINY_TASK
) -> tuple[StepProblem, np.ndarray | None]:
    """``(problem', factors)``: ``problem`` with every task whose largest entry is above ``huge``
    or (``tiny > 0``) non-zero and below ``tiny`` multiplied as a whole (Jacobian, velocity and
    error) by the power of two ``f_k`` putting that entry in ``[1, 2)``, and every other task
    whose largest entry is non-zero and below ``flush`` given a zero Jacobian; ``factors`` holds
    the ``f_k`` (1 for the other tasks, shape ``(p,)``), or is None when no task was rescaled.
    ``(problem, None)`` when nothing changes."""
    starts = problem.row_starts
    big = np.empty(starts.shape[0] - 1)
    if not kernel_task_maxima.compiled(problem.stacked_jacobian, starts, huge, tiny, flush, big):
        return problem, None  # the common case, decided in one compiled pass (every step)
    scale = (big > huge) | ((big < tiny) & (big > 0.0))
    zero = (big < flush) & (big > 0.0) & ~scale
    if not (scale.any() or zero.any()):
        return problem, None
    exps = np.where(scale, 1 - np.frexp(big)[1], 0)  # big = m 2^e, m in [0.5, 1)
    starts = problem.row_starts
    sizes = np.diff(starts)
    rows = np.repeat(exps, sizes)
    J = np.ldexp(problem.stacked_jacobian, rows[:, None])
    if zero.any():
        J[np.repeat(zero, sizes)] = 0.0
    v = np.ldexp(problem.stacked_velocity, rows)
    e = problem._stacked_error
    scaled = StepProblem._from_stacked(
        np.ascontiguousarray(J), v, starts, problem.lower, problem.upper, problem.q, problem.dt,
        None if e is None else np.ldexp(e, rows), problem.gains, problem.names,
    )  # fmt: skip
    return scaled, (np.ldexp(1.0, exps) if scale.any() else None)
