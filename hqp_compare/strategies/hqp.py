"""``hqp``: the lexicographic hierarchical QP with box limits (cascade of Kanoun et al. 2011).

The exact cascade (``docs/strategies.md#hqp``) solves, for k = 1..p,

    minimize    ||J_k x - v_k||^2
    subject to  J_j x = y_j*  (j < k),    lower <= x <= upper,        y_k* = J_k x_k*

This module solves it in null-space form: level ``k`` searches only the affine set the levels
above leave free,

    x = x_{k-1} + Z_{k-1} z,        Z_{k-1}: orthonormal basis of null([J_1; ...; J_{k-1}]),
    minimize_z  ||A_k z - b_k||^2 + eps ||z||^2,   A_k = J_k Z_{k-1},  b_k = v_k - J_k x_{k-1},
    subject to  lower - x_{k-1} <= Z_{k-1} z <= upper - x_{k-1},
    x_k = clip(x_{k-1} + Z_{k-1} z*, lower, upper),
    Z_k = Z_{k-1} W_k,              W_k: orthonormal basis of null(A_k)  (from the SVD of A_k),

which keeps ``J_j x = J_j x_{k-1}`` for every ``j < k`` by construction: no equality constraints
accumulate round-off, and ``z = 0`` (the optimum of the level above) is always feasible, so no level
is ever infeasible. As ``||J_k x - v_k||^2`` is strictly convex in ``y = J_k x``, fixing ``y_j*`` is
the same as keeping level ``j`` optimal. The tiny ``eps ||z||^2`` (``regularization``) makes each
level strictly convex and, among equally good moves, prefers not moving. A final level
(``min_norm``) picks the minimum-norm ``x`` among the optima: the same formula with ``J = I``,
``v = 0``. ``x_0 = clip(0, lower, upper)``.

Robustness and speed:

- joints with ``lower == upper`` are fixed at their value and get no variable (``Z_0`` selects the
  free joints); the first level keeps the box as a box;
- ``rank(A_k)`` is decided from its singular values ``s`` with ``s > rank_tol * max(1, s_max)``; a
  level of rank 0 (zero Jacobian, or a task fully determined by the levels above) is skipped, and
  once ``Z`` has no column left every remaining level is skipped (no solver call);
- rows of ``Z`` that are numerically zero (joints the levels above determine) are dropped from
  a level's constraints (except for daqp, which never activates them), and so are the rows of
  joints unbounded on both sides (a floating base): no infinite bound becomes a big number;
- a task without rows is skipped; a task of huge entries is rescaled as a whole by a power of two
  first (:mod:`.task_scaling`: the same minimisers);
- the QP backend (:mod:`hqp_compare.qp`) returns the unconstrained minimiser when it is feasible,
  solves one-variable levels in closed form, and otherwise calls the solver -- warm-started from
  the same level's previous step if ``warm_start`` -- and refines its answer to a KKT-certified
  optimum (:func:`~hqp_compare.qp.polish.polish`), so every backend meets the exact cascade to
  ~1e-9;
- the per-level linear algebra (:func:`~hqp_compare.qp.cascade.level_setup`,
  :func:`~hqp_compare.qp.cascade.level_update`) and daqp's certificate are compiled by numba
  when it is installed (``backend``): the same source runs as numpy code otherwise;
- with ``warm_start`` and numba, a step first runs the whole cascade in one compiled call
  (:func:`~hqp_compare.qp.cascade.warm_cascade`), every level solved on the active set it
  had at the previous step (``_signs``, recorded below from daqp's multipliers or the rows on
  their bounds) and KKT-certified; only if a level is not certified does the step take the
  solver path below (about 3% of the paper case's steps; 11 us instead of 97 us a step).

The regularisation moves a level's optimum by about ``eps |z| / s`` in task space along a
direction of singular value ``s``: below 1e-7 unless a task is within ``1e-2`` of a singularity.

Inequality rows (``lo_k <= C_k x <= hi_k`` on a level) take another path, the same cascade with
a slack per row and the higher levels' optimal slacks held below
(:mod:`.hqp_inequalities`); a problem without any takes the path above, unchanged.

Fallback: if every step of the backend fails at level ``k``, the command keeps the levels solved so
far (``x_{k-1}``, inside the box) and the step is reported ``failed`` with the solver's messages.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..kernels.jacobi_svd import rotation_store
from ..kernels.tolerances import RANK_TOL
from ..problem import StepProblem, StepResult
from ..qp.active_set import ZERO_ROW_TOL, active_signs
from ..qp.cascade import level_setup, level_update, warm_cascade
from ..qp.one_variable import interval_minimiser
from .fixed_joints import FIXED_JOINT_TOL, free_joints
from .hqp_inequalities import mixed_cascade
from .parameters import check_flag, check_positive
from .qp_strategy import QPStrategy
from .registry import register_strategy
from .task_scaling import balanced, scan_thresholds


def level_label(problem: StepProblem, k: int) -> str:
    """Human name of level ``k`` of the cascade (a task, or the final minimum-norm level)."""
    if k >= problem.num_tasks:
        return "the minimum-norm level"
    return f"level {k + 1} ({problem.task_name(k)})"


@register_strategy
class HQP(QPStrategy):
    """Exact lexicographic hierarchical QP with box joint-velocity limits (null-space cascade).

    Parameters
    ----------
    solver
        QP backend: any installed qpsolvers backend (daqp, proxqp, osqp, quadprog, clarabel,
        piqp, highs, scs); default ``"daqp"``, the fastest here (dual active set, exact
        multipliers, so its answers are certified without re-solving).
    solver_options
        Solver settings merged over :data:`~hqp_compare.qp.solvers.DEFAULT_SOLVER_OPTIONS`.
    warm_start
        Keep one solver object per level between steps and warm-start it (daqp, proxqp, osqp).
        False solves every level from scratch; the results agree to the solver tolerance.
    regularization
        ``eps`` of the ``eps ||z||^2`` term of every level (default 1e-9).
    min_norm
        Add the final level that picks the minimum-norm ``x`` among the optima (default True).
    rank_tol
        Relative singular-value threshold deciding the rank of each level (default
        :data:`~hqp_compare.kernels.tolerances.RANK_TOL`, 1e-10).
    backend
        ``"numba"`` or ``"numpy"`` for the per-level linear algebra around the solver calls
        (:func:`level_setup`, :func:`level_update`; same source, compiled or not); ``None``
        (default): the module default of :mod:`hqp_compare.kernels.backend`.
    """

    name = "hqp"
    description = "exact lexicographic HQP cascade with box limits (any qpsolvers backend)"
    strict_priority = True
    kernel_family = "hqp"
    compile_seconds = 12.0
    handles_inequalities = True

    def __init__(
        self,
        solver: str = "daqp",
        solver_options: Mapping[str, object] | None = None,
        warm_start: bool = True,
        regularization: float = 1e-9,
        min_norm: bool = True,
        rank_tol: float = RANK_TOL,
        backend: str | None = None,
    ) -> None:
        super().__init__(solver, solver_options, warm_start, regularization, backend)
        self.min_norm = check_flag("min_norm", min_norm)
        self.rank_tol = check_positive("rank_tol", rank_tol)

    def params(self) -> dict[str, object]:
        return {**super().params(), "min_norm": self.min_norm, "rank_tol": self.rank_tol}

    @staticmethod
    def _failed(problem: StepProblem, k: int, x: np.ndarray, why: str) -> StepResult:
        return StepResult(
            qdot=x,
            failed=True,
            message=f"hqp: {why} at {level_label(problem, k)}; the command keeps the levels above",
        )

    #: Active set of each level at the previous step, a sign per joint (see
    #: :mod:`hqp_compare.qp.cascade`), shape ``(levels, n)``; None before the first step.
    _signs: np.ndarray | None = None
    #: Each level's SVD rotation at the previous step, ``(levels, n, n)``, and the record of
    #: the matrix it decomposed, ``(levels, 3)``
    #: (:func:`~hqp_compare.kernels.jacobi_svd.warm_start`): the warm starts of
    #: :func:`~hqp_compare.qp.cascade.warm_cascade`'s SVDs.
    _rotations: np.ndarray
    _shapes: np.ndarray

    def reset(self) -> None:
        """Drop the solver objects, the active sets and SVD rotations of the previous step."""
        super().reset()
        self._signs = None

    def _state(self, problem: StepProblem) -> np.ndarray:
        """``_signs`` (made, with the SVD rotations, for a new shape of ``problem``)."""
        signs = self._signs
        shape = (problem.row_starts.shape[0] - 1 + self.min_norm, problem.lower.shape[0])
        if signs is None or signs.shape != shape:
            signs = self._signs = np.zeros(shape, dtype=np.int8)
            self._rotations, self._shapes = rotation_store(*shape)
        return signs

    def _warm(self, problem: StepProblem, scan: bool = True) -> np.ndarray | None:
        """The command of the warm cascade (:func:`~hqp_compare.qp.cascade.warm_cascade`), or
        None if a level is not certified or (``scan``) a task is to be rescaled first."""
        signs = self._state(problem)
        x = np.empty(signs.shape[1])
        huge, flush = scan_thresholds(scan)
        if warm_cascade.compiled(problem.stacked_jacobian, problem.stacked_velocity,
                                 problem.row_starts, problem.lower, problem.upper,
                                 FIXED_JOINT_TOL, self.regularization, self.rank_tol,
                                 self.min_norm, self.qp.tolerates_zero_rows, huge, flush, signs,
                                 self._rotations, self._shapes, x):  # fmt: skip
            return x
        return None

    def solve(self, problem: StepProblem) -> StepResult:
        if problem.has_inequalities:  # the cascade with slacks (:mod:`.hqp_inequalities`)
            self.use_kernels()
            return mixed_cascade(problem, self.qp, self.regularization, self.rank_tol,
                                 self.min_norm,
                                 lambda k, x, why: self._failed(problem, k, x, why))  # fmt: skip
        kernels = self.use_kernels()
        warm = kernels and self.warm_start
        if warm and (x := self._warm(problem)) is not None:
            return StepResult(x)
        # huge tasks rescaled as a whole (the same minimisers; ``eps`` is then relative to the
        # rescaled task, ``max |J_k| in [1, 2)``): ``J'J`` would overflow. The warm cascade
        # declined such a problem untouched: it is tried again once rescaled (without the scan,
        # which an entry still infinite would fail again).
        scaled, _ = balanced(problem)
        if scaled is not problem:
            problem = scaled
            if warm and (x := self._warm(problem, scan=False)) is not None:
                return StepResult(x)
        lo, hi = problem.lower, problem.upper
        n = problem.n
        eps, rank_tol = self.regularization, self.rank_tol
        keep_zero_rows = self.qp.tolerates_zero_rows
        signs = self._state(problem)
        if kernels:
            setup, update = level_setup.compiled, level_update.compiled
            one_variable = interval_minimiser.compiled
            record = active_signs.compiled
        else:
            setup, update = level_setup.py_func, level_update.py_func
            one_variable = interval_minimiser.py_func
            record = active_signs.py_func
        signs[:] = 0
        free = free_joints(lo, hi)
        x = np.minimum(np.maximum(0.0, lo), hi)
        # joints unbounded on both sides put no row in the constraints of levels below the first
        bounded = (lo > -np.inf) | (hi < np.inf)
        all_bounded = bool(bounded.all())
        all_free = bool(free.all())
        # Z: basis of what the levels above leave free (the identity while ``identity``)
        Z = np.eye(n) if all_free else np.eye(n)[:, free]
        identity = all_free
        box = True  # Z selects joints: the constraints on z are a box
        levels = list(zip(problem.jacobians, problem.velocities, strict=True))
        if self.min_norm:
            # ||x + Z z||^2: J = I, v = 0 (writable, as the tasks' rows: one kernel specialisation)
            levels.append((np.eye(n), np.zeros(n)))
        last = len(levels) - 1
        for k, (J, v) in enumerate(levels):
            d = Z.shape[1]
            if d == 0:
                break  # no freedom left: the remaining levels are determined
            if J.shape[0] == 0:
                continue  # a task with no rows asks nothing
            A, P, q, V, r, lb, ub = setup(J, v, x, Z, identity, lo, hi, eps, rank_tol)
            if r == 0:
                continue  # the level cannot move: zero Jacobian or determined by the levels above
            if box:
                C = None
                rows = None if all_free else free
            elif keep_zero_rows:
                rows = None if all_bounded else bounded
                C = Z if rows is None else Z[rows]
            else:
                live = np.einsum("ij,ij->i", Z, Z) > ZERO_ROW_TOL**2
                if not all_bounded:
                    live &= bounded
                rows = None if live.all() else live
                C = Z if rows is None else Z[rows]
            lb_full, ub_full = lb, ub
            if rows is not None:
                lb, ub = lb[rows], ub[rows]
            if d == 1:  # closed form, and nothing is left free below
                c = lb if C is None else np.ascontiguousarray(C[:, 0])
                z = one_variable(P[0, 0], q[0], c, C is not None, lb, ub)
                if np.isnan(z):
                    return self._failed(problem, k, x, "the level's constraints are empty")
                x, Z = update(x, np.array([z]), Z, identity, V, r, lo, hi, False)
                break
            z0 = self.zeros(d)
            answer = self.qp.solve((k, d, box, lb.shape[0]), P, q, C, lb, ub, z0)
            if answer.z is None:
                return self._failed(problem, k, x, answer.message)
            if answer.lam is None:
                record(Z, answer.z, lb_full, ub_full, signs[k])
            elif rows is None:
                np.sign(answer.lam, out=signs[k], casting="unsafe")
            else:
                signs[k, rows] = np.sign(answer.lam)
            x, Z = update(x, answer.z, Z, identity, V, r, lo, hi, k < last)
            identity = box = False
        return StepResult(qdot=x)
