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

from ..problem import StepProblem, StepResult, bound_scale
from ..qp.daqp_backend import check_daqp_settings
from .base import Strategy
from .fixed_joints import eliminate_fixed_joints
from .hqp import HQP
from .parameters import as_strategy_error, check_flag, check_positive, check_settings
from .registry import register_strategy
from .task_scaling import balanced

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

    def solve(self, problem: StepProblem) -> StepResult:
        original = problem
        problem, _ = balanced(problem)  # huge tasks rescaled as a whole: daqp normalises rows
        lo, hi = problem.lower, problem.upper
        free, x0, jacobians, velocities = eliminate_fixed_joints(problem)
        d = int(free.sum())
        if d == 0:
            return StepResult(qdot=x0)
        rows, rhs, breaks = [], [], [d]
        for J, v in zip(jacobians, velocities, strict=True):
            keep = np.einsum("ij,ij->i", J, J) > ZERO_ROW_TOL**2
            if keep.any():
                rows.append(J[keep])
                rhs.append(v[keep])
                breaks.append(breaks[-1] + int(keep.sum()))
        if not rows:
            return StepResult(qdot=x0)
        A = np.vstack(rows)
        b = np.concatenate(rhs)
        lo_f, hi_f = lo[free], hi[free]
        bupper = np.concatenate((hi_f, b))
        blower = np.concatenate((lo_f, b))
        key = (d, tuple(breaks))
        warm = self.warm_start and key in self._models
        status = ""
        for attempt_warm in (True, False) if warm else (False,):
            x, flag = self._run(
                key, A, bupper, blower, np.array(breaks, dtype=np.intc), attempt_warm
            )
            status = self._check(x, flag, lo_f, hi_f)
            if not status and x is not None:
                qdot = x0.copy()
                qdot[free] = np.minimum(np.maximum(x, lo_f), hi_f)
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

    def _run(
        self,
        key: tuple,
        A: np.ndarray,
        bupper: np.ndarray,
        blower: np.ndarray,
        breaks: np.ndarray,
        warm: bool,
    ) -> tuple[np.ndarray | None, int]:
        d = A.shape[1]
        try:
            if warm:
                model = self._models[key]
                model.update(A=A, bupper=bupper, blower=blower)
            else:
                H = self.regularization * np.eye(d)
                sense = np.full(bupper.shape[0], SOFT, dtype=np.intc)
                sense[:d] = HARD
                model = self._daqp.Model()
                model.settings = self._solver_options
                flag, _ = model.setup(H, np.zeros(d), A, bupper, blower, sense, break_points=breaks)
                if flag < 0:
                    return None, flag
                if self.warm_start:
                    self._models[key] = model
            x, _, flag, _ = model.solve()
        except Exception:  # numerical trouble inside daqp: a failed attempt
            return None, -100
        return x, flag

    @staticmethod
    def _check(x: np.ndarray | None, flag: int, lo: np.ndarray, hi: np.ndarray) -> str:
        """Why the answer is not usable (empty string when it is)."""
        if flag not in (1, 2):
            return f"exit flag {flag}" if flag != -100 else "raised an exception"
        if x is None or x.shape != lo.shape or not np.isfinite(x).all():
            return "returned no finite solution"
        tol = BOX_TOL * (1.0 + bound_scale(lo, hi))
        if (x < lo - tol).any() or (x > hi + tol).any():
            return "solution leaves the box"
        return ""
