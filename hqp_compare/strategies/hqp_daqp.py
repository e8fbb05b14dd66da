"""``hqp-daqp``: DAQP's native hierarchical mode -- one daqp call for the whole task stack.

The constraint rows passed to daqp are, in priority order,

    level 0 (hard):        lower <= x <= upper                     (simple bounds)
    level k (soft, k>=1):  J_k x = v_k                             (rows of task k)
    minimize 1/2 eps ||x||^2                                       (H = eps I)

with ``break_points`` at the cumulative row counts, so that daqp minimises the violation of each
level lexicographically, then ``eps ||x||^2`` (daqp 0.11 rejects ``H = None`` in hierarchical mode
with exit flag -8, hence ``H = eps I``).

Not the exact cascade. daqp normalises every constraint row, so level ``k`` minimises the
*row-normalised* residual ``sum_i ((J_k,i x - v_k,i) / ||J_k,i||)^2``, not ``||J_k x - v_k||^2``;
where a level cannot be met exactly, the two optima differ (the direction and size of the
residual are weighted differently), and so do the levels below. It is reported as its own
strategy, to show what the shortcut costs; ``hqp`` is the exact cascade.

Inequality rows ``lo_k <= C_k x <= hi_k`` are native to daqp's hierarchy: a level passes them
as soft rows with ``blower = lo_k``, ``bupper = hi_k`` next to its equality rows (``blower =
bupper = v_k``), and daqp minimises the level's row-normalised violations of both together;
the same normalisation makes it differ from the exact cascade where a level cannot be met.

Details: joints with ``lower == upper`` are fixed and removed; task rows with a norm below
``1e-12`` (they cannot be influenced) are dropped, a task without rows left is skipped; infinite
bounds are passed as they are (daqp's own convention for an absent bound); tasks of huge entries
are rescaled as a whole first (daqp normalises rows anyway). The answer
is clipped to the box (daqp returns points up to ~3e-5 relative outside it on huge velocities).
Every answer is checked: an exit flag that is not optimal (1, or 2 "soft optimal"), a non-finite
answer, or one leaving the box by more than ``BOX_TOL (1 + max|bound|)`` is rejected. With
``warm_start`` (off by default) one ``daqp.Model`` per problem shape is kept and warm-started
from its previous working set; a rejected warm answer is re-solved cold on a fresh model.

Fallback: if the cold solve fails too, the step is solved by the exact ``hqp`` cascade (daqp
backend) instead, and reported ``failed`` with daqp's exit flag in the message.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

from ..kernels.box import clip_checked, stack_bounds
from ..kernels.status import OK, RESCALE
from ..problem import StepProblem, StepResult
from ..qp.daqp_backend import check_daqp_settings
from .base import Strategy
from .fixed_joints import FIXED_JOINT_TOL, eliminate_fixed_joints
from .hqp import HQP
from .parameters import as_strategy_error, check_flag, check_positive, check_settings
from .registry import register_strategy
from .task_scaling import balanced, scan_thresholds

if TYPE_CHECKING:
    import daqp

#: Rows of a Jacobian with a norm below this are dropped (daqp normalises rows).
ZERO_ROW_TOL = 1e-12
#: Relative distance outside the box beyond which an answer is rejected (it is clipped otherwise):
#: daqp's hierarchical answers leave the box by up to ~3e-5 on huge task velocities.
BOX_TOL = 1e-4
#: Soft constraint type of daqp (``sense``), and the hard one.
SOFT, HARD = 8, 0


@register_strategy
class HQPDaqp(Strategy):
    """DAQP's hierarchical QP: one call for the stack; a row-normalised, not the exact, cascade.

    Parameters
    ----------
    regularization
        ``eps`` of ``H = eps I``, the final tie-break ``min eps ||x||^2`` (default 1e-6).
    warm_start
        Keep one ``daqp.Model`` per problem shape and warm-start it from its working set
        (default False: daqp's hierarchical answers depend on the starting working set by up
        to ~1e-5 on huge task velocities, and a strategy must be a function of the problem).
    solver_options
        daqp settings (``primal_tol``, ``iter_limit``, ...; see ``daqp.Model().settings``).
    """

    name = "hqp-daqp"
    description = "DAQP hierarchical mode, one call: row-normalised residuals, not the exact HQP"
    strict_priority = False
    kernel_family = "hqp-daqp"
    compile_seconds = 0.6
    handles_inequalities = True

    def __init__(
        self,
        regularization: float = 1e-6,
        warm_start: bool = False,
        solver_options: Mapping[str, object] | None = None,
    ) -> None:
        self.regularization = check_positive("regularization", regularization)
        self.warm_start = check_flag("warm_start", warm_start)
        self._solver_options = check_settings("solver_options", solver_options)
        with as_strategy_error():
            self._daqp = check_daqp_settings(self._solver_options)
        self._models: dict[tuple, daqp.Model] = {}
        self._fallback: HQP | None = None
        #: Warm answers rejected and re-solved cold since the last reset.
        self.cold_retries = 0

    def params(self) -> dict[str, object]:
        return {
            "regularization": self.regularization,
            "warm_start": self.warm_start,
            "solver_options": self._solver_options,
        }

    def reset(self) -> None:
        """Drop the persistent daqp models (called by the simulator before every run)."""
        self._models.clear()
        self.cold_retries = 0
        if self._fallback is not None:
            self._fallback.reset()

    @staticmethod
    def _stack(
        problem: StepProblem, scan: bool = True
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
               tuple[int, ...]] | None:  # fmt: skip
        """``(free, A, bupper, blower, lo_f, hi_f, breaks)``: the rows passed to daqp (fixed
        joints removed, zero rows dropped, tasks without rows skipped), their bounds after the
        box's, the box of the free joints and the break points; None if (``scan``) a task is
        to be rescaled first (:func:`balanced`)."""
        lo, hi = problem.lower, problem.upper
        n = problem.n
        J = problem.stacked_jacobian
        starts = problem.row_starts
        # the common case: every joint free, the stacked rows as they are if none is zero
        v = problem.stacked_velocity
        bupper, blower = np.empty(n + v.shape[0]), np.empty(n + v.shape[0])
        huge, flush = scan_thresholds(scan)
        status = stack_bounds.compiled(J, v, starts, lo, hi, FIXED_JOINT_TOL, ZERO_ROW_TOL,
                                       huge, flush, bupper, blower)  # fmt: skip
        if status == RESCALE:
            return None
        if status == OK:
            free = np.ones(n, dtype=bool)
            return free, J, bupper, blower, lo, hi, tuple((starts + n).tolist())
        free, x0, jacobians, velocities = eliminate_fixed_joints(problem)
        d = int(free.sum())
        if d == 0:
            return free, np.zeros((0, 0)), np.zeros(0), np.zeros(0), lo[free], hi[free], (0,)
        rows, rhs, ends = [], [], [d]
        for Jk, v in zip(jacobians, velocities, strict=True):
            keep = np.einsum("ij,ij->i", Jk, Jk) > ZERO_ROW_TOL**2
            if keep.any():
                rows.append(Jk[keep])
                rhs.append(v[keep])
                ends.append(ends[-1] + int(keep.sum()))
        if not rows:
            return free, np.zeros((0, d)), np.zeros(0), np.zeros(0), lo[free], hi[free], (d,)
        b = np.concatenate(rhs)
        lo_f, hi_f = lo[free], hi[free]
        return (free, np.vstack(rows), np.concatenate((hi_f, b)), np.concatenate((lo_f, b)),
                lo_f, hi_f, tuple(ends))  # fmt: skip

    @staticmethod
    def _stack_mixed(
        problem: StepProblem,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
               tuple[int, ...]]:  # fmt: skip
        """:meth:`_stack` of a problem with inequality rows: level ``k`` passes its equality
        rows with ``blower = bupper = v_k`` and its inequality rows with ``[lo_k, hi_k]``, all
        soft at one break point (fixed joints removed and their share moved into the bounds;
        rows of norm below :data:`ZERO_ROW_TOL` dropped: they cannot be influenced)."""
        free, x0, jacobians, velocities = eliminate_fixed_joints(problem)
        fixed = ~free
        lo_f, hi_f = problem.lower[free], problem.upper[free]
        d = int(free.sum())
        rows, uppers, lowers, ends = [], [hi_f], [lo_f], [d]
        for Jk, v, (C, c_lo, c_hi) in zip(jacobians, velocities, problem.inequalities,
                                          strict=True):  # fmt: skip
            shift = C[:, fixed] @ x0[fixed]
            A = np.vstack((Jk, C[:, free]))
            keep = np.einsum("ij,ij->i", A, A) > ZERO_ROW_TOL**2
            if d and keep.any():
                rows.append(A[keep])
                uppers.append(np.concatenate((v, c_hi - shift))[keep])
                lowers.append(np.concatenate((v, c_lo - shift))[keep])
                ends.append(ends[-1] + int(keep.sum()))
        A = np.vstack(rows) if rows else np.zeros((0, d))
        return (free, A, np.concatenate(uppers), np.concatenate(lowers), lo_f, hi_f,
                tuple(ends))  # fmt: skip

    def solve(self, problem: StepProblem) -> StepResult:
        original = problem
        if problem.has_inequalities:  # not rescaled: a level's rows would share one factor
            free, A, bupper, blower, lo_f, hi_f, breaks = self._stack_mixed(problem)
        else:
            stacked = self._stack(problem)
            if stacked is None:  # huge tasks rescaled as a whole: daqp normalises rows
                problem, _ = balanced(problem)
                stacked = self._stack(problem, scan=False)  # not None without the scan
            free, A, bupper, blower, lo_f, hi_f, breaks = stacked  # type: ignore[misc]
        d = lo_f.shape[0]
        if d == 0 or A.shape[0] == 0:
            return StepResult(qdot=np.minimum(np.maximum(0.0, problem.lower), problem.upper))
        key = (d, breaks)
        warm = self.warm_start and key in self._models
        status = ""
        for attempt_warm in (True, False) if warm else (False,):
            x, flag = self._run(key, A, bupper, blower, attempt_warm)
            status = self._check(x, flag, lo_f, hi_f)
            if not status and x is not None:
                if d == free.shape[0]:
                    return StepResult(qdot=x)
                qdot = np.minimum(np.maximum(0.0, problem.lower), problem.upper)
                qdot[free] = x
                return StepResult(qdot=qdot)
            if attempt_warm:
                self.cold_retries += 1
        self._models.pop(key, None)
        if self._fallback is None:
            self._fallback = HQP(solver="daqp", warm_start=self.warm_start)
        result = self._fallback.solve(original)
        return StepResult(
            qdot=result.qdot,
            failed=True,
            message=f"hqp-daqp: daqp {status}; solved by the exact hqp cascade instead"
            + (f" ({result.message})" if result.failed else ""),
        )

    def _constants(self, key: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(H, f, sense, break_points)`` of a problem shape ``key = (d, breaks)``, cached
        (daqp reads them; ``sense`` is passed as a copy, being its working-set flags):
        ``H = eps I_d``, ``f = 0``, the box hard and every task row soft."""
        cache = self.__dict__.setdefault("_constant_cache", {})
        found = cache.get(key)
        if found is None:
            d, breaks = key
            sense = np.full(breaks[-1], SOFT, dtype=np.intc)
            sense[:d] = HARD
            found = cache[key] = (self.regularization * np.eye(d), np.zeros(d), sense,
                                  np.array(breaks, dtype=np.intc))  # fmt: skip
        return found

    def _run(
        self, key: tuple, A: np.ndarray, bupper: np.ndarray, blower: np.ndarray, warm: bool
    ) -> tuple[np.ndarray | None, int]:
        """One daqp call: ``daqp.solve`` (no model kept), or a kept model warm-started or set up."""
        H, f, sense, breaks = self._constants(key)
        try:
            if not self.warm_start:
                x, _, flag, _ = self._daqp.solve(H, f, A, bupper, blower, sense.copy(),
                                                 break_points=breaks,
                                                 **self._solver_options)  # fmt: skip
                return x, flag
            if warm:
                model = self._models[key]
                model.update(A=A, bupper=bupper, blower=blower)
            else:
                model = self._daqp.Model()
                model.settings = self._solver_options
                flag, _ = model.setup(H, f, A, bupper, blower, sense.copy(),
                                      break_points=breaks)  # fmt: skip
                if flag < 0:
                    return None, flag
                self._models[key] = model
            x, _, flag, _ = model.solve()
        except Exception:  # numerical trouble inside daqp: a failed attempt
            return None, -100
        return x, flag

    @staticmethod
    def _check(x: np.ndarray | None, flag: int, lo: np.ndarray, hi: np.ndarray) -> str:
        """Why the answer is not usable (empty string when it is); a usable ``x`` is clipped to
        the box in place."""
        if flag not in (1, 2):
            return f"exit flag {flag}" if flag != -100 else "raised an exception"
        if x is None or x.shape != lo.shape:
            return "returned no finite solution"
        if not clip_checked.compiled(x, lo, hi, BOX_TOL, x):
            return ("returned no finite solution" if not np.isfinite(x).all()
                    else "solution leaves the box")  # fmt: skip
        return ""
