"""``sns`` and ``sns-optimal``: Saturation in the Null Space (Flacco, De Luca, Khatib, T-RO 2015).

Task ``k`` (highest priority first) is solved in the null space ``P_{k-1}`` of the tasks above,
starting from their command ``qdot_{k-1}`` (``qdot_0`` is the point of the box closest to zero,
0 for the usual box). With ``W`` the 0/1 diagonal of free joints and ``qN`` the saturated values
(relative to ``qdot_{k-1}``)::

    X    = ((I - W) P_{k-1})^+                      (X = I - W for k = 1)
    Pbar = (I - X) P_{k-1}                          (null space with the saturated joints removed)
    qtil = qdot_{k-1} + X qN                        (saturated joints exactly at their bounds)
    qdot(s) = qtil + (J_k Pbar)^# (s v_k - J_k qtil) = s a + b,   a = (J_k Pbar)^# v_k

``qdot(1)`` inside the box ends the task with ``s_k = 1``. Otherwise every free joint ``i`` bounds
``s`` to an interval (``a_i = 0`` bounds nothing if ``b_i`` is inside the box and makes the state
infeasible if it is not); the largest feasible ``s`` is the state's scale, the most critical
violated joint is saturated at the bound it crosses, and the task is re-solved. When a saturation
would leave ``J_k Pbar`` rank-deficient (or the loop reaches ``2 n`` iterations) the best state seen
is restored and its scaled solution ``s* a* + b*`` (not ``s*`` times the unscaled one) is the
task's answer: ``J_k qdot = s_k v_k`` and the saturated joints sit exactly on their bounds. A task
with no positive scale is skipped (``qdot_k = qdot_{k-1}``, ``P_k = P_{k-1}``, ``s_k = 0``); a
served one gives ``P_k = P_{k-1} - (J_k P_{k-1})^+ J_k P_{k-1}``.

A task that is rank-deficient in ``P_{k-1}`` (a posture task with ``m_k = n`` at the bottom, or
more rows than freedoms left) cannot keep its direction, so it is scaled as a whole: its
least-squares correction ``u = (J_k P_{k-1})^# (v_k - J_k qdot_{k-1})`` (``J_k P_{k-1}`` compressed
to its rank) is applied as ``qdot_k = qdot_{k-1} + s_k u`` with the largest ``s_k`` in ``[0, 1]``
inside the box, no saturation loop (``s_k = 0``: skipped).

Implementation notes. Everything is computed in an orthonormal basis ``Z_{k-1}`` of the range of
``P_{k-1}`` (``P_{k-1} = Z Z^T``), so the projectors are exact (never damped) and
``(J_k Pbar)^#`` is the pseudo-inverse of the small matrix ``J_k Z_{k-1} V`` (``V`` a basis of
what the saturations leave free). Damping follows the task, not the saturation states: a task
whose ``J_k P_{k-1}`` has its smallest singular value below ``threshold`` (a singularity) uses
:func:`hqp_compare.linalg.damped_pinv` in every state; any other task uses exact
pseudo-inverses (what ``damped_pinv`` gives away from singularities), also in the saturated
states, where a nearly singular ``J_k Pbar`` only lowers the scale and damping would bend the
direction SNS must keep. A saturation leaving ``J_k Pbar`` with a condition number above
``1 / COND_TOL`` counts as rank-deficient.

``sns-optimal`` (Opt-SNS) then takes the scale found for task ``k`` as fixed and releases, one at a
time, the saturated joints whose Lagrange multiplier has the wrong sign (a primal active-set
method on ``min ||qdot_k - qdot_{k-1}||`` subject to ``J_k qdot_k = s_k v_k``, the box, and
``qdot_k - qdot_{k-1}`` in the range of ``P_{k-1}``), so each task's answer is the minimum-norm
one at its scale (for task 1: the minimum-norm ``qdot``).
"""

from __future__ import annotations

import numpy as np

from ..errors import StrategyError
from ..kernels.backend import resolve_backend
from ..kernels.jacobi_svd import rotation_store
from ..kernels.sns import sns_solve, sns_work
from ..kernels.status import NO_CONVERGENCE, OK, RESCALE
from ..kernels.tolerances import MULTIPLIER_TOL, RANK_TOL, STEP_TOL
from ..linalg import DEFAULT_DAMPING, DEFAULT_THRESHOLD, damped_pinv, max_feasible_scale, svd
from ..problem import StepProblem, StepResult, bound_scale
from .activation import (
    ACTIVATION_BUFFER,
    activation_params,
    check_activation,
    check_buffer,
    solve_inequalities,
)
from .base import Strategy
from .registry import register_strategy
from .sns_levels import SaturationState, SNSLevel
from .task_scaling import balanced, scan_thresholds


class SNSBase(Strategy):
    """Shared machinery of ``sns`` and ``sns-optimal``; see the module docstring for the math.

    Parameters
    ----------
    damping
        Maximal damping factor of the damped least-squares inverse (0 disables damping).
    threshold
        Smallest singular value of ``J_k P_{k-1}`` below which the task counts as near a
        singularity: its inverses are then :func:`~hqp_compare.linalg.damped_pinv` (direction
        kept only approximately); above it they are exact.
    tolerance
        Relative feasibility tolerance (> 0): a joint within ``tolerance * max(1, |bounds|)`` of
        the box counts as inside (round-off); the command is then clipped by at most that much.
    backend
        ``"numba"`` (:func:`hqp_compare.kernels.sns.sns_solve`, the same algorithm compiled) or
        ``"numpy"`` (this module, the reference); ``None`` (default): the module default of
        :mod:`hqp_compare.kernels.backend`.
    activation_buffer
        Inequality rows within this many task units/s of their velocity-damper side are
        activated as equalities when the command breaks them
        (:mod:`~hqp_compare.strategies.activation`; default ``inf``: every row).
    activation
        ``"switch"`` (default: the trial above) or ``"continuous"`` (Mansard et al.'s continuous
        inverse over a ramp of width ``activation_buffer``, which must then be finite and > 0).
    """

    strict_priority = True
    kernel_family = "sns"
    handles_inequalities = True
    compile_seconds = 9.0
    #: Opt-SNS refinement of each task's command (:class:`OptimalSNS`).
    optimal = False

    def __init__(
        self,
        damping: float = DEFAULT_DAMPING,
        threshold: float = DEFAULT_THRESHOLD,
        tolerance: float = 1e-12,
        backend: str | None = None,
        activation_buffer: float = ACTIVATION_BUFFER,
        activation: str = "switch",
    ) -> None:
        self.activation_buffer = check_buffer(activation_buffer)
        self.activation = check_activation(activation, self.activation_buffer)
        if not (damping >= 0 and np.isfinite(damping)):
            raise StrategyError(f"damping must be a finite number >= 0, got {damping!r}")
        if not (threshold > 0 and np.isfinite(threshold)):
            raise StrategyError(f"threshold must be a finite number > 0, got {threshold!r}")
        if not (0 < tolerance < 1e-3):
            raise StrategyError(f"tolerance must be a number in (0, 1e-3), got {tolerance!r}")
        if backend is not None:
            resolve_backend(backend)
        self.damping = float(damping)
        self.threshold = float(threshold)
        self.tolerance = float(tolerance)
        self.backend = backend
        #: The kernel's parameters (:func:`~hqp_compare.kernels.sns.sns_solve`).
        self._fpar = np.array([self.damping, self.threshold, self.tolerance, *scan_thresholds()])

    #: Each task's SVD rotation at the previous step, ``(p, n, n)``, and the record of the
    #: matrix it decomposed, ``(p, 3)`` (:func:`~hqp_compare.kernels.jacobi_svd.warm_start`): the
    #: warm starts of the kernel's SVDs (:func:`~hqp_compare.kernels.sns.sns_solve`); None
    #: before the first step.
    _rotations: np.ndarray | None = None
    _shapes: np.ndarray
    #: The kernel's work space (:func:`~hqp_compare.kernels.sns.sns_work`), made with them.
    _work: np.ndarray

    def reset(self) -> None:
        """Drop the SVD rotations of the previous step."""
        self._rotations = None

    def params(self) -> dict[str, object]:
        params: dict[str, object] = {
            "damping": self.damping, "threshold": self.threshold, "tolerance": self.tolerance,
        }  # fmt: skip
        if self.backend is not None:
            params["backend"] = self.backend
        params.update(activation_params(self.activation, self.activation_buffer))
        return params

    def solve(self, problem: StepProblem) -> StepResult:
        """The command; inequality rows activated as equalities
        (:func:`~hqp_compare.strategies.activation.solve_inequalities`)."""
        if problem.has_inequalities:
            return solve_inequalities(self._solve_equalities, problem, self.activation_buffer,
                                      self.activation)  # fmt: skip
        return self._solve_equalities(problem)

    def _solve_equalities(self, problem: StepProblem) -> StepResult:
        if resolve_backend(self.backend) == "numba":
            return self._solve_compiled(problem)
        # huge tasks rescaled as a whole, with their damping and threshold: the same inverses
        problem, factors = balanced(problem)
        lo, hi = problem.lower, problem.upper
        n, p = problem.n, problem.num_tasks
        tol = self.tolerance * max(1.0, bound_scale(lo, hi))  # finite bounds only
        box = (lo, hi, lo - tol, hi + tol)
        qdot = np.minimum(np.maximum(lo, 0.0), hi)  # the point of the box closest to 0
        scales = np.zeros(p)
        Z: np.ndarray | None = None  # orthonormal basis of range(P_{k-1}); None means I
        d = n
        for k in range(p):
            J, v = problem.jacobians[k], problem.velocities[k]
            m = J.shape[0]
            if m == 0:
                scales[k] = 1.0
                continue
            if d == 0:
                break  # no freedom left: this task and all below are skipped (scale 0)
            JZ = J if Z is None else J @ Z
            need_null = k + 1 < p
            U, s, Vt = svd(JZ, full_matrices=need_null)
            sv = s.tolist()
            cut = RANK_TOL * max(1.0, sv[0]) if sv else 0.0
            rank = sum(1 for x in sv if x > cut)
            if rank == 0:
                continue
            f = 1.0 if factors is None else float(factors[k])
            damping, threshold = f * self.damping, f * self.threshold
            damped = damping > 0.0 and sv[rank - 1] < threshold
            lev = SNSLevel(J, v, qdot, Z, JZ, (U, s, Vt), box, damped, damping, threshold)
            if rank < m:
                scale, new = self._whole(lev, rank)
            else:
                scale, new = self._saturate(lev)
            if scale <= 0.0:
                continue  # skipped: qdot_k = qdot_{k-1}, P_k = P_{k-1}
            scales[k], qdot = scale, new
            if need_null:
                null = Vt[rank:].T
                Z = null if Z is None else Z @ null
                d = Z.shape[1]
        return StepResult(qdot=qdot, scales=scales)

    def _solve_compiled(self, problem: StepProblem) -> StepResult:
        """:func:`~hqp_compare.kernels.sns.sns_solve`; a stack with a huge or tiny task (the
        kernel's ``RESCALE``) is rescaled by :func:`balanced` and solved again."""
        J, starts = problem.stacked_jacobian, problem.row_starts
        qdot = np.empty(J.shape[1])
        scales = np.empty(starts.shape[0] - 1)
        n, p = J.shape[1], starts.shape[0] - 1
        rotations = self._rotations
        if rotations is None or rotations.shape != (p, n, n):
            rotations, self._shapes = rotation_store(p, n)
            self._rotations = rotations
            self._work = sns_work(n)  # scratch, kept: 292 kB a step on TALOS otherwise
        work = self._work
        kernel = sns_solve.compiled
        status = kernel(J, problem.stacked_velocity, starts, problem.lower, problem.upper,
                        self._fpar, self.optimal, qdot, scales, work, rotations,
                        self._shapes)  # fmt: skip
        if status == RESCALE:
            problem, factors = balanced(problem)
            fpar = self._fpar if factors is None else np.concatenate((self._fpar, factors))
            J, v = problem.stacked_jacobian, problem.stacked_velocity
            status = kernel(J, v, starts, problem.lower, problem.upper, fpar, self.optimal, qdot,
                            scales, work, rotations, self._shapes)  # fmt: skip
        if status != OK:  # unreachable for a valid StepProblem (finite entries)
            raise np.linalg.LinAlgError("SVD did not converge (non-finite Jacobian?)"
                                        if status == NO_CONVERGENCE else
                                        f"the SNS kernel failed with status {status}")  # fmt: skip
        return StepResult(qdot, scales)

    def _whole(self, lev: SNSLevel, rank: int) -> tuple[float, np.ndarray]:
        """Scale the least-squares correction of a rank-deficient task as a whole."""
        J, q0 = lev.J, lev.q0
        U, s, Vt = lev.svd0
        # Row-compress J_k Z to its rank so damping depends on the non-zero singular values only.
        c = U[:, :rank].T @ (lev.v - J @ q0)
        s_r = s[:rank]
        if not lev.damped:
            y = Vt[:rank].T @ (c / s_r)
        else:
            y = damped_pinv(s_r[:, None] * Vt[:rank], lev.damping, lev.threshold) @ c
        u = y if lev.Z is None else lev.Z @ y
        scale = max_feasible_scale(u, np.minimum(lev.lo - q0, 0.0), np.maximum(lev.hi - q0, 0.0))
        if scale <= 0.0:
            return 0.0, q0
        return scale, np.clip(q0 + scale * u, lev.lo, lev.hi)

    def _saturate(self, lev: SNSLevel) -> tuple[float, np.ndarray]:
        """SNS saturation loop of one full-rank task: ``(s_k, qdot_k)``; ``s_k = 0``: skipped."""
        lo, hi = lev.lo, lev.hi
        best: SaturationState | None = None
        best_scale = -1.0
        st = lev.state([], [])
        for _ in range(2 * lev.n):
            if st is None:
                break  # rank-deficient or impossible saturation: restore the best state
            viol = lev.violated(st)
            if not viol.any():
                return 1.0, self._refine(lev, st, 1.0)
            scale, j = lev.scale(st, viol)
            if scale > best_scale:
                best, best_scale = st, scale
            if not lev.saturable(st, j):
                break
            value = hi[j] if st.qc[j] > hi[j] else lo[j]
            st = lev.extend(st, j, float(value))
        if best is None or best_scale <= 0.0:
            return 0.0, lev.q0
        best_scale = best.trim(best_scale, lo, hi)
        if best_scale <= 0.0:
            return 0.0, lev.q0
        return best_scale, self._refine(lev, best, best_scale)

    def _refine(self, lev: SNSLevel, st: SaturationState, scale: float) -> np.ndarray:
        """Command of task ``k`` from its final state (Opt-SNS improves it here)."""
        return st.at(scale, lev.lo, lev.hi)


@register_strategy
class SNS(SNSBase):
    """Saturation in the Null Space: per-task maximal scale ``s_k``, saturating joints greedily.

    ``qdot`` (shape ``(n,)``, rad/s) is always inside the box; ``scales`` (shape ``(p,)``,
    dimensionless, in ``[0, 1]``) holds ``s_k``, 0 for a skipped task. Every served task of full
    rank in the null space of the tasks above, and not near a singularity, gets
    ``J_k qdot = s_k v_k`` (direction kept), and no lower task changes it.
    """

    name = "sns"
    description = "Saturation in the Null Space (Flacco et al. 2015): task scaling + saturation"


@register_strategy
class OptimalSNS(SNSBase):
    """Opt-SNS: ``sns`` followed, per task, by the minimum-norm solution at the scale found.

    At the fixed scale ``s_k`` the task's answer solves
    ``min ||qdot - qdot_{k-1}||^2`` s.t. ``J_k qdot = s_k v_k``, the box, and
    ``qdot - qdot_{k-1}`` in the range of ``P_{k-1}`` (KKT: ``Z^T (qdot - qdot_{k-1}) =
    (J_k Z)^T lambda + Z_S^T mu``; a joint at its upper bound needs ``mu_j <= 0``, at its lower
    bound ``mu_j >= 0``). Starting from the SNS point, joints with a wrong-sign ``mu_j`` are
    released one at a time (the worst first) and the step towards the new equality-constrained
    minimum stops at the first free joint that reaches a bound, which is saturated (primal
    active set). The scales equal those ``sns`` would give for the same ``qdot_{k-1}``.
    """

    name = "sns-optimal"
    description = "Opt-SNS: SNS scales with the minimum-norm command at each scale"
    optimal = True

    def _refine(self, lev: SNSLevel, st: SaturationState, scale: float) -> np.ndarray:
        x = st.at(scale, lev.lo, lev.hi)
        lo, hi = lev.lo, lev.hi
        sat, vals = list(st.sat), list(st.vals)
        at_eq = True  # x is the equality-constrained minimum for the working set `sat`
        for _ in range(4 * lev.n):
            if not at_eq:
                new = lev.state(sat, vals)
                if new is None:
                    break  # ill-conditioned working set: keep the feasible point we have
                x_eq = new.raw(scale)  # may leave the box: the step below stops at it
                d = x_eq - x
                t, j = _max_step(x, d, sat, lo, hi)
                if t >= 1.0:
                    x, at_eq = x_eq, True
                else:
                    x += t * d
                    bound = float(hi[j] if d[j] > 0 else lo[j])
                    x[j] = bound
                    sat.append(j)
                    vals.append(bound)
                    continue
            i = self._worst_multiplier(lev, sat, vals, x)
            if i < 0:
                break  # KKT holds: minimum norm at this scale
            del sat[i], vals[i]
            at_eq = False
        return np.clip(x, lo, hi, out=x)

    @staticmethod
    def _worst_multiplier(lev: SNSLevel, sat: list[int], vals: list[float], x: np.ndarray) -> int:
        """Position in ``sat`` of the saturation with the most wrong-signed multiplier, or -1."""
        if not sat:
            return -1
        delta = x - lev.q0
        if lev.Z is None:
            A = np.vstack((lev.J, np.eye(lev.n)[sat]))
            y = delta
        else:
            A = np.vstack((lev.J @ lev.Z, lev.Z[sat]))
            y = lev.Z.T @ delta
        w = np.linalg.lstsq(A.T, y, rcond=None)[0]
        mu = w[lev.m :]
        tol_mu = MULTIPLIER_TOL * max(1.0, float(np.abs(y).max()))
        worst, where = tol_mu, -1
        for i, (j, val) in enumerate(zip(sat, vals, strict=True)):
            if lev.lo[j] == lev.hi[j]:
                continue  # a fixed joint is never released
            wrong = mu[i] if val == lev.hi[j] else -mu[i]
            if wrong > worst:
                worst, where = wrong, i
        return where


def _max_step(
    x: np.ndarray, d: np.ndarray, sat: list[int], lo: np.ndarray, hi: np.ndarray
) -> tuple[float, int]:
    """Largest ``t`` (capped at ``inf``) keeping the free joints of ``x + t d`` in the box, and
    the blocking joint (-1 if none)."""
    eps = STEP_TOL * (1.0 + float(np.abs(d).max()))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(d > eps, (hi - x) / d, np.where(d < -eps, (lo - x) / d, np.inf))
    t[sat] = np.inf
    j = int(np.argmin(t))
    tj = float(t[j])
    if not np.isfinite(tj):
        return np.inf, -1
    return max(tj, 0.0), j
