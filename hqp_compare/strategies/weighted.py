"""``weighted``: one QP with weighted tasks (how pink and mink do it).

    minimize    sum_k w_k ||J_k x - v_k||^2 + eps ||x||^2,    eps = rho max_i (J'WJ)_ii,
    subject to  lower <= x <= upper

Soft priorities: every task is traded against the others through the weights, so a lower task can
pull a higher one away from its best achievable velocity (the primary task "leaks"). With
``W = diag(w_k I_{m_k})`` and the stacked ``J``, ``v``, the QP is ``P = J'WJ + eps I``,
``q = -J'Wv``, solved by the same backends as ``hqp`` (:mod:`hqp_compare.qp`): the unconstrained
minimiser when it is feasible, else the solver (warm-started across steps with ``warm_start``),
its answer refined to a KKT-certified optimum; with ``warm_start`` and numba the QP is first
solved in one compiled call on the previous step's active set and kept only if certified
(:func:`~hqp_compare.qp.active_set.warm_weighted`). The damping ``eps`` is relative
(``rho``, the ``regularization`` parameter): the weights already spread the Hessian's
eigenvalues over ``w_1 / w_p`` (1e4 by default), and an absolute ``eps`` of 1e-9 would push its
condition number to ~1e13, where daqp reports box-only problems "infeasible". The QP is scaled
by ``1 / max(diag P)``. Joints with ``lower == upper`` are fixed and get no variable.

Inequality rows (``lo_k <= C_k x <= hi_k``) are hard constraints at the top level and
slack-penalised below, each slack weighted as its level; when the top level's rows and the box
are infeasible together they are softened with a large weight, a step recorded in its message
and in ``softened_steps``, not failed (:mod:`.weighted_inequalities`).

Fallback: if the backend fails, the command is ``clip(0, lower, upper)`` and the step is reported
``failed`` with the solver's messages.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from ..problem import StepProblem, StepResult
from ..qp.active_set import active_signs, warm_weighted
from .fixed_joints import FIXED_JOINT_TOL, eliminate_fixed_joints
from .level_weights import task_weights
from .parameters import check_positive
from .qp_strategy import QPStrategy
from .registry import StrategyError, register_strategy
from .task_scaling import HUGE_TASK, balanced
from .weighted_inequalities import weighted_mixed

#: Default weights of the first three tasks; more tasks continue the geometric sequence.
DEFAULT_WEIGHTS = (1e4, 1e2, 1.0)


@register_strategy
class Weighted(QPStrategy):
    """Single weighted QP over all tasks with box limits (soft priorities; the primary leaks).

    Parameters
    ----------
    weights
        Positive weights ``w_k`` of the tasks, highest priority first (default ``1e4, 1e2, 1``,
        extended geometrically for more tasks, see :func:`task_weights`); tasks without rows
        (they ask nothing) take no weight: the others get the weights as if they were absent.
    solver
        QP backend, one of the installed qpsolvers backends (default ``"daqp"``).
    solver_options
        Solver settings merged over :data:`~hqp_compare.qp.solvers.DEFAULT_SOLVER_OPTIONS`.
    warm_start
        Reuse the persistent solver object between steps and warm-start it.
    regularization
        ``rho``: the damping ``eps ||x||^2`` uses ``eps = rho max_i (J'WJ)_ii`` (default 1e-9).
    backend
        ``"numba"`` or ``"numpy"`` for the answer's certificate; ``None``: the module default.
    """

    name = "weighted"
    description = "one weighted QP (weights 1e4, 1e2, 1, ...) with box limits: soft priorities"
    strict_priority = False
    kernel_family = "weighted"
    compile_seconds = 1.0
    handles_inequalities = True
    #: Steps since the last reset solved by the softened fallback of
    #: :mod:`.weighted_inequalities` (the top level's inequality rows infeasible with the box).
    softened_steps = 0

    def __init__(
        self,
        weights: Sequence[float] = DEFAULT_WEIGHTS,
        solver: str = "daqp",
        solver_options: Mapping[str, object] | None = None,
        warm_start: bool = True,
        regularization: float = 1e-9,
        backend: str | None = None,
    ) -> None:
        super().__init__(solver, solver_options, warm_start, regularization, backend)
        try:
            values = [] if isinstance(weights, str | bytes) else list(weights)
        except TypeError:
            values = []
        if not values:
            raise StrategyError(
                f"weights must be a non-empty sequence of positive numbers, got {weights!r}"
            )
        self.weights = tuple(check_positive(f"weights[{i}]", w) for i, w in enumerate(values))

    def params(self) -> dict[str, object]:
        return {"weights": list(self.weights), **super().params()}

    def _weighted_rows(
        self, problem: StepProblem
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
        """``(free, x0, sqrt(W) J, sqrt(W) v, unit)`` on the free joints.

        Tasks of huge or tiny magnitude are rescaled as a whole by powers of two ``f_k``
        (:mod:`.task_scaling`) and their weights divided by ``f_k^2``, which leaves the objective
        exactly as it was; the weights are then divided by the largest one, in logarithms (a
        constant factor: the same minimiser), so that nothing overflows: a task whose relative
        weight underflows to 0 is below the precision of the others. ``unit`` is the factor the
        objective was divided by (1 without rescaling).
        """
        scaled, factors = balanced(problem, tiny=1.0 / HUGE_TASK, flush=0.0)
        free, x0, jacobians, velocities = eliminate_fixed_joints(scaled)
        rows = np.diff(problem.row_starts)
        w = np.ones(problem.num_tasks)  # a task without rows asks nothing and takes no weight
        w[rows > 0] = task_weights(self.weights, int(np.count_nonzero(rows)))
        unit = 1.0
        if factors is not None:
            log_w = np.log2(w) - 2.0 * np.log2(factors)
            top = float(log_w.max())
            w = np.exp2(log_w - top)
            with np.errstate(over="ignore"):
                unit = float(np.exp2(top))  # inf when the objective's size exceeds float64
        if not jacobians:  # no task: nothing asked (the minimum-norm point of the box)
            return free, x0, np.zeros((0, int(free.sum()))), np.zeros(0), unit
        sw = np.repeat(np.sqrt(w), [J.shape[0] for J in jacobians])
        Jw = np.vstack(jacobians) * sw[:, None]
        return free, x0, Jw, np.concatenate(velocities) * sw, unit

    def damping(self, problem: StepProblem) -> float:
        """The absolute ``eps`` used on ``problem``: ``rho max_i (J'WJ)_ii`` (free joints ``i``)."""
        free, _, Jw, _, unit = self._weighted_rows(problem)
        if not free.any():
            return 0.0
        return self.regularization * float(np.einsum("ij,ij->j", Jw, Jw).max()) * unit

    #: Active set of the QP at the previous step, a sign per joint
    #: (:mod:`hqp_compare.qp.active_set`); None before the first step.
    _signs: np.ndarray | None = None

    def reset(self) -> None:
        """Drop the solver objects and the active set of the previous step."""
        super().reset()
        self._signs = None
        self.softened_steps = 0

    def _row_weights(self, starts: np.ndarray) -> np.ndarray:
        """``sqrt(w_k)`` repeated over the rows of each task (no task rescaled), cached."""
        key = starts.tobytes()
        cache = self.__dict__.setdefault("_row_weight_cache", {})
        sw = cache.get(key)
        if sw is None:
            rows = np.diff(starts)
            w = np.ones(rows.shape[0])
            w[rows > 0] = task_weights(self.weights, int(np.count_nonzero(rows)))
            sw = cache[key] = np.repeat(np.sqrt(w), rows)
        return sw

    def solve(self, problem: StepProblem) -> StepResult:
        if problem.has_inequalities:  # hard at the top level, soft below
            self.use_kernels()
            return weighted_mixed(self, problem)
        lo, hi = problem.lower, problem.upper
        n = problem.n
        signs = self._signs
        if signs is None or signs.shape != (n,):
            signs = self._signs = np.zeros(n, dtype=np.int8)
        warm = self.use_kernels() and self.warm_start
        if warm:
            # warm start on the previous active set, certified (every joint free, no task
            # rescaled, which the kernel checks as _weighted_rows would: the same QP as below)
            x = np.empty(n)
            starts = problem.row_starts
            if warm_weighted.compiled(problem.stacked_jacobian, problem.stacked_velocity, starts,
                                      self._row_weights(starts), lo, hi, FIXED_JOINT_TOL,
                                      self.regularization, HUGE_TASK, 1.0 / HUGE_TASK, signs,
                                      x):  # fmt: skip
                return StepResult(qdot=x)
        free, x0, Jw, vw, _ = self._weighted_rows(problem)
        if not free.any():
            return StepResult(qdot=x0)
        d = Jw.shape[1]
        P = Jw.T @ Jw
        c = 1.0 / max(float(P.diagonal().max()), 1e-300)
        P *= c
        P.flat[:: d + 1] += self.regularization
        q = -(Jw.T @ vw) * c
        answer = self.qp.solve(("weighted", d), P, q, None, lo[free], hi[free], x0[free])
        if answer.z is None:
            return StepResult(qdot=x0, failed=True, message=f"weighted: {answer.message}")
        if warm:  # the active set, for the next step's warm start
            active = np.zeros(d, dtype=np.int8)
            if answer.lam is not None:
                active[:] = np.sign(answer.lam)
            else:
                # a writable identity, as hqp's Z: one specialisation of the kernel
                active_signs.compiled(np.eye(d), answer.z, lo[free], hi[free], active)
            signs[:] = 0
            signs[free] = active
        x = x0.copy()
        x[free] = np.minimum(np.maximum(answer.z, lo[free]), hi[free])
        return StepResult(qdot=x)
