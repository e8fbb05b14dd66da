"""Tasks of huge magnitude, rescaled as a whole by a power of two.

A Jacobian with entries of 1e160 squares to infinity (1e320 overflows float64), so SVDs fail to
converge and QP matrices ``J'J`` overflow. Rescaling task ``k`` as a whole, ``J_k -> f_k J_k`` and
``v_k -> f_k v_k`` with the same ``f_k > 0``, leaves every level's minimisers unchanged
(``||f J x - f v|| = f ||J x - v||``), whereas rescaling single rows would change what a level
optimises. ``f_k`` is a power of two, so the rescaled entries are the original ones with another
exponent: no rounding at all (only entries ``2^-1074`` times smaller than the largest one, below
any precision the task has, underflow).

A task is rescaled when its largest ``|J_k|`` entry exceeds :data:`HUGE_TASK`; it then gets
``max |f_k J_k| in [1, 2)``. Tiny Jacobians are not rescaled: a task whose singular values are all
below ``RANK_TOL`` (1e-10) is numerically zero by the package's rank rule
(:mod:`hqp_compare.kernels.tolerances`), whatever its scale, so 1e-160 entries are a task that
cannot be served, and no strategy overflows on them. What each strategy does with the factors is
in ``docs/pitfalls.md`` (section huge-jacobians).
"""

from __future__ import annotations

import numpy as np

from ..problem import StepProblem

#: Largest ``|J_k|`` entry [task units / (rad/s)] below which a task is left as it is (2^32,
#: about 4.3e9: far beyond any physical Jacobian, far below where squares overflow).
HUGE_TASK = 2.0**32


def task_exponents(
    problem: StepProblem, huge: float = HUGE_TASK, tiny: float = 0.0
) -> np.ndarray | None:
    """Per-task exponents ``e_k`` (``f_k = 2^e_k``) putting ``max |2^e_k J_k|`` in ``[1, 2)`` for
    the tasks whose largest entry is above ``huge`` or, when ``tiny > 0``, non-zero and below
    ``tiny`` (0 for the others), or None when no task is."""
    J = problem.stacked_jacobian
    if J.size == 0:
        return None
    if not max(float(J.max()), -float(J.min())) > huge:  # (no temporary on the common path)
        if not (tiny > 0.0 and _any_tiny_task(np.abs(J), problem.row_starts, tiny)):
            return None
    starts = problem.row_starts
    exps = np.zeros(starts.shape[0] - 1, dtype=np.int64)
    for k in range(exps.shape[0]):
        block = J[starts[k] : starts[k + 1]]
        if block.size:
            big = float(np.abs(block).max())
            if big > huge or 0.0 < big < tiny:
                exps[k] = 1 - np.frexp(big)[1]  # big = m 2^e, m in [0.5, 1): big 2^(1-e) in [1, 2)
    return exps


def rescaled(problem: StepProblem, exps: np.ndarray) -> StepProblem:
    """``problem`` with task ``k`` multiplied by ``2^exps[k]`` (Jacobian, velocity, error)."""
    starts = problem.row_starts
    rows = np.repeat(exps, np.diff(starts))
    J = np.ascontiguousarray(np.ldexp(problem.stacked_jacobian, rows[:, None]))
    v = np.ldexp(problem.stacked_velocity, rows)
    e = problem._stacked_error
    return StepProblem._from_stacked(
        J, v, starts, problem.lower, problem.upper, problem.q, problem.dt,
        None if e is None else np.ldexp(e, rows), problem.gains, problem.names,
    )  # fmt: skip


def _any_tiny_task(A: np.ndarray, starts: np.ndarray, tiny: float) -> bool:
    for k in range(starts.shape[0] - 1):
        block = A[starts[k] : starts[k + 1]]
        if block.size and 0.0 < float(block.max()) < tiny:
            return True
    return False


def balanced(
    problem: StepProblem, huge: float = HUGE_TASK, tiny: float = 0.0
) -> tuple[StepProblem, np.ndarray | None]:
    """``(problem', factors)``: the problem with its huge (and, with ``tiny``, tiny) tasks rescaled
    (:func:`task_exponents`) and the factors ``f_k`` applied (shape ``(p,)``), or
    ``(problem, None)`` when no task is."""
    exps = task_exponents(problem, huge, tiny)
    if exps is None:
        return problem, None
    return rescaled(problem, exps), np.ldexp(1.0, exps)
