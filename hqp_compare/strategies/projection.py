"""Task-priority contributions ``qdot_k`` shared by the analytic strategies (paper eqs. 6-8).

augmented (the paper's eq. 6):   qdot_k = N_{1..k-1} J_k^# v_k
successive (Siciliano-Slotine):  qdot_k = (J_k N_{1..k-1})^# (v_k - J_k sum_{j<k} qdot_j)

with ``N_{1..k-1}`` the exact projector onto the null space of the stacked ``J_1..J_{k-1}`` and
``^#`` the damped pseudo-inverse of :func:`hqp_compare.linalg.damped_pinv`. With ``inverse =
"transpose"`` the transpose of the projected Jacobian replaces the inverse (the projectors stay
exact; ``N J_k^T = (J_k N)^T`` as ``N`` is symmetric)::

    augmented:   qdot_k = (J_k N_{1..k-1})^T v_k
    successive:  qdot_k = (J_k N_{1..k-1})^T (v_k - J_k sum_{j<k} qdot_j)

Its closed loop ``e_k <- (I - T lambda_k (J_k N)(J_k N)^T) e_k + (terms of the levels above)`` is
stable only if ``lambda_k T sigma_max(J_k N)^2 < 2``: checked at every step that gives ``gains``
and ``dt``, with a :class:`StabilityWarning` at the first violation of a run.

Two backends compute the same thing (see :mod:`hqp_compare.kernels`): the numpy reference
below, and one compiled kernel per step (:func:`hqp_compare.kernels.projection.projection_solve`)
that also does the strategy's combination. Both reuse the pseudo-inverse of a matrix that did not
change since the previous step (the constant Jacobians of orientation and posture tasks), which
gives exactly the result of recomputing it.
"""

from __future__ import annotations

import warnings
from abc import abstractmethod
from typing import ClassVar

import numpy as np

from ..errors import StrategyError
from ..kernels.backend import resolve_backend
from ..kernels.projection import (
    AUGMENTED,
    SUCCESSIVE,
    TRANSPOSE,
    UNCONSTRAINED,
    UNIFORM,
    projection_solve,
)
from ..kernels.status import BOX_FAILED, NO_CONVERGENCE, RESCALE
from ..kernels.tolerances import BOX_ROUNDOFF
from ..linalg import DEFAULT_DAMPING, DEFAULT_THRESHOLD, damped_pinv, row_space_basis
from ..problem import StepProblem, StepResult, bound_scale
from .activation import (
    ACTIVATION_BUFFER,
    activation_params,
    check_activation,
    check_buffer,
    solve_inequalities,
)
from .base import Strategy
from .task_scaling import balanced, scan_thresholds

PROJECTIONS = ("augmented", "successive")
#: The task mappings: the damped pseudo-inverse (default) or the transpose.
INVERSES = ("pseudoinverse", "transpose")
#: ``lambda T sigma_max^2`` from which the transpose's discrete closed loop is unstable.
STABILITY_BOUND = 2.0
#: Message of a step whose box excludes zero (no scaling fits).
BOX_MESSAGE = "the joint-velocity box excludes zero: no scaling fits, command clipped"


class StabilityWarning(UserWarning):
    """A transpose mapping whose gain breaks the discrete stability bound."""


class PinvCache:
    """Damped pseudo-inverses of the matrices seen at the previous step, one slot per task.

    A slot is reused when its matrix is equal, element by element, to the one it was computed
    from (the result is then exactly the recomputed one).
    """

    __slots__ = ("slots",)

    def __init__(self) -> None:
        self.slots: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def pinv(self, k: int, A: np.ndarray, damping: float, threshold: float) -> np.ndarray:
        hit = self.slots.get(k)
        if hit is not None:
            A0, P = hit
            if A0.shape == A.shape and (A.size == 0 or A.flat[0] == A0.flat[0]):
                if np.array_equal(A0, A):
                    return P
        P = damped_pinv(A, damping, threshold)
        self.slots[k] = (A.copy(), P)
        return P


def task_contributions(
    problem: StepProblem,
    projection: str = "augmented",
    damping: float = DEFAULT_DAMPING,
    threshold: float = DEFAULT_THRESHOLD,
    cache: PinvCache | None = None,
    backend: str | None = None,
    inverse: str = "pseudoinverse",
) -> list[np.ndarray]:
    """Unscaled per-task joint velocities ``qdot_k``, each shape ``(n,)``, highest priority first.

    ``cache`` (optional, numpy backend) keeps the pseudo-inverses between calls (see
    :class:`PinvCache`). ``backend``: ``"numba"`` or ``"numpy"`` (``None``: the module default
    of :mod:`hqp_compare.kernels.backend`), the same choice as the strategies', so that a strategy's
    contributions are exactly those returned here. ``inverse``: one of :data:`INVERSES`.

    Tasks of huge magnitude are rescaled as a whole by a power of two ``f_k``
    (:mod:`.task_scaling`) with their damping and threshold: ``(f J)^#`` damped by ``f damping``
    below ``f threshold`` is exactly ``J^# / f``, so the contributions are those of the original
    tasks, without the overflow of squaring 1e160; the transpose's ``(f J)^T (f v)`` is divided
    by ``f^2``.
    """
    return _contributions(problem, projection, damping, threshold, cache, backend, inverse)[0]


def _contributions(
    problem: StepProblem,
    projection: str,
    damping: float,
    threshold: float,
    cache: PinvCache | None,
    backend: str | None,
    inverse: str,
) -> tuple[list[np.ndarray], np.ndarray]:
    """:func:`task_contributions` and, per task, ``sigma_max(J_k N_{1..k-1})^2`` under the
    transpose (zeros under the pseudo-inverse)."""
    problem, factors = balanced(problem)
    if resolve_backend(backend) == "numba":
        J = problem.stacked_jacobian
        state = _KernelState(projection, inverse, damping, threshold, None, J.shape,
                             problem.num_tasks)  # fmt: skip
        state.run(problem, factors, scan=False)
        return list(state.C), state.sig2
    n = problem.n
    jacobians, velocities = problem.jacobians, problem.velocities
    p = len(jacobians)
    contributions: list[np.ndarray] = []
    sig2 = np.zeros(p)
    N: np.ndarray | None = None  # None: the identity (no task above)
    total = np.zeros(n)
    base_damping, base_threshold = damping, threshold
    for k in range(p):
        J, v = jacobians[k], velocities[k]
        if factors is not None:
            damping, threshold = base_damping * factors[k], base_threshold * factors[k]
        if inverse == "transpose":
            JN = J if N is None else J @ N
            qk = JN.T @ (v if projection == "augmented" else v - J @ total)
            sig2[k] = np.linalg.norm(JN, 2) ** 2 if JN.size else 0.0
            if factors is not None:
                qk, sig2[k] = qk / factors[k] / factors[k], sig2[k] / factors[k] / factors[k]
        elif projection == "augmented":
            P = damped_pinv(J, damping, threshold) if cache is None else (
                cache.pinv(k, J, damping, threshold))  # fmt: skip
            qk = P @ v
            if N is not None:
                qk = N @ qk
        else:
            JN = J if N is None else J @ N
            P = damped_pinv(JN, damping, threshold) if cache is None else (
                cache.pinv(k, JN, damping, threshold))  # fmt: skip
            qk = P @ (v - J @ total)
        contributions.append(qk)
        total = total + qk
        if k + 1 < p:
            R = row_space_basis(np.vstack(jacobians[: k + 1]))
            # no null space left: exactly zero (I - R^T R would leave round-off for the levels
            # below, which a damped inverse magnifies)
            N = np.zeros((n, n)) if R.shape[0] == n else np.eye(n) - R.T @ R
    return contributions, sig2


class ProjectionStrategy(Strategy):
    """Base of the strategies that combine the contributions ``qdot_k`` of eq. (8).

    Parameters
    ----------
    projection
        ``"augmented"`` (the paper, default) or ``"successive"``.
    damping
        Maximal damping factor of the damped least-squares inverse.
    threshold
        Smallest singular value below which damping starts.
    inverse
        ``"pseudoinverse"`` (default) or ``"transpose"``: the task mapping (the transpose uses no
        damping or threshold). :meth:`params` records it when it is not the default.
    backend
        ``"numba"`` (compiled kernel) or ``"numpy"`` (reference); ``None`` (default): the
        module default of :mod:`hqp_compare.kernels.backend`. Both give the same command up to
        round-off.
    activation_buffer
        Inequality rows within this many task units/s of their velocity-damper side are
        activated as equalities when the command breaks them
        (:mod:`~hqp_compare.strategies.activation`; default ``inf``: every row).
    activation
        ``"switch"`` (default: the trial above) or ``"continuous"`` (Mansard et al.'s continuous
        inverse over a ramp of width ``activation_buffer``, which must then be finite and > 0).
    """

    #: Code of :meth:`combine` in :func:`~hqp_compare.kernels.projection.projection_solve`;
    #: subclasses without one get the compiled contributions and their own Python :meth:`combine`.
    combine_code: ClassVar[int | None] = None
    kernel_family = "projection"
    handles_inequalities = True
    compile_seconds = 5.0

    def __init__(
        self,
        projection: str = "augmented",
        damping: float = DEFAULT_DAMPING,
        threshold: float = DEFAULT_THRESHOLD,
        backend: str | None = None,
        inverse: str = "pseudoinverse",
        activation_buffer: float = ACTIVATION_BUFFER,
        activation: str = "switch",
    ) -> None:
        self.activation_buffer = check_buffer(activation_buffer)
        self.activation = check_activation(activation, self.activation_buffer)
        if projection not in PROJECTIONS:
            raise StrategyError(f"projection must be one of {PROJECTIONS}, got {projection!r}")
        if inverse not in INVERSES:
            raise StrategyError(f"inverse must be one of {INVERSES}, got {inverse!r}")
        if not (damping >= 0 and np.isfinite(damping)):
            raise StrategyError(f"damping must be a finite number >= 0, got {damping!r}")
        if not (threshold > 0 and np.isfinite(threshold)):
            raise StrategyError(f"threshold must be a finite number > 0, got {threshold!r}")
        if backend is not None:
            resolve_backend(backend)
        self.projection = projection
        self.damping = float(damping)
        self.threshold = float(threshold)
        self.backend = backend
        self.inverse = inverse
        self.reset()

    def params(self) -> dict[str, object]:
        params: dict[str, object] = {
            "projection": self.projection, "damping": self.damping, "threshold": self.threshold,
        }  # fmt: skip
        if self.backend is not None:
            params["backend"] = self.backend
        if self.inverse != "pseudoinverse":  # the default's records stay as they were
            params["inverse"] = self.inverse
        params.update(activation_params(self.activation, self.activation_buffer))
        return params

    def reset(self) -> None:
        self._cache = PinvCache()
        self._kernel_state: _KernelState | None = None
        self._stability_warned = False

    def solve(self, problem: StepProblem) -> StepResult:
        """The command; inequality rows activated as equalities
        (:func:`~hqp_compare.strategies.activation.solve_inequalities`)."""
        if problem.has_inequalities:
            return solve_inequalities(self._solve_equalities, problem, self.activation_buffer,
                                      self.activation)  # fmt: skip
        return self._solve_equalities(problem)

    def _solve_equalities(self, problem: StepProblem) -> StepResult:
        if resolve_backend(self.backend) == "numba":
            result, sig2 = self._solve_compiled(problem)
        else:
            # (huge tasks rescaled there: the contributions are the original problem's)
            contributions, sig2 = _contributions(
                problem, self.projection, self.damping, self.threshold, self._cache, "numpy",
                self.inverse,
            )  # fmt: skip
            result = self.combine(contributions, problem)
        if self.inverse == "transpose" and not self._stability_warned:
            self._check_stability(problem, sig2)
        return result

    def _check_stability(self, problem: StepProblem, sig2: np.ndarray) -> None:
        """Warn (once per run) if a level's ``lambda_k T sigma_max(J_k N)^2 >= 2``; nothing to
        check without ``gains`` and ``dt``."""
        gains, dt = problem.gains, problem.dt
        if gains is None or dt is None:
            return
        for k, (gain, s2) in enumerate(zip(gains, sig2, strict=True)):
            if gain * dt * s2 >= STABILITY_BOUND:
                level = repr(problem.names[k]) if problem.names else f"{k + 1}"
                warnings.warn(
                    f"hqp_compare: {self.name} (inverse='transpose'): level {level} breaks the "
                    f"discrete stability bound lambda T sigma_max(J N)^2 < 2 with gain {gain:g}, "
                    f"T = {dt:g} s, sigma_max = {np.sqrt(s2):.3g} (product {gain * dt * s2:.3f}):"
                    f" the largest stable gain is {STABILITY_BOUND / (dt * s2):.3g}",
                    StabilityWarning,
                    stacklevel=1,  # issued here: once per message and process, twins included
                )
                self._stability_warned = True
                return

    @abstractmethod
    def combine(self, contributions: list[np.ndarray], problem: StepProblem) -> StepResult:
        """Turn the contributions ``qdot_k`` into the command (the numpy reference)."""

    def _solve_compiled(self, problem: StepProblem) -> tuple[StepResult, np.ndarray]:
        """The command and the kernel's ``sigma_max(J_k N)^2`` (transpose only)."""
        J = problem.stacked_jacobian
        starts = problem.row_starts
        state = self._kernel_state
        if state is None or state.shape != J.shape or state.p != starts.shape[0] - 1:
            state = self._kernel_state = _KernelState(
                self.projection, self.inverse, self.damping, self.threshold, self.combine_code,
                J.shape, starts.shape[0] - 1,
            )  # fmt: skip
        status, qdot, scales = state.run(problem)
        if status == RESCALE:  # huge tasks rescaled (see task_contributions), then solved
            status, qdot, scales = state.run(*balanced(problem), scan=False)
        code = self.combine_code
        if code is None:
            return self.combine(list(state.C.copy()), problem), state.sig2
        if status == BOX_FAILED:
            failed = StepResult(qdot=qdot, scales=scales, failed=True, message=BOX_MESSAGE)
            return failed, state.sig2
        return StepResult(qdot=qdot, scales=scales if code >= UNIFORM else None), state.sig2


class _KernelState:
    """Parameters, cached factors and scratch of :func:`~.kernels.projection.projection_solve`
    for one strategy instance and one problem shape."""

    __slots__ = ("shape", "p", "ipar", "fpar", "unscanned", "cache", "cG", "cR", "C", "sig2")

    def __init__(
        self,
        projection: str,
        inverse: str,
        damping: float,
        threshold: float,
        code: int | None,
        shape: tuple[int, int],
        p: int,
    ) -> None:
        M, n = shape
        self.shape = shape
        self.p = p
        proj = AUGMENTED if projection == "augmented" else SUCCESSIVE
        if inverse == "transpose":
            proj += TRANSPOSE
        combine = UNCONSTRAINED if code is None else code
        # (projection, combine, valid[p], starts[p + 1] of the cached factors)
        self.ipar = np.zeros(2 + 2 * p + 1, dtype=np.int64)
        self.ipar[:2] = proj, combine
        self.fpar = np.array([damping, threshold, *scan_thresholds()])
        self.unscanned = np.array([damping, threshold, *scan_thresholds(False)])
        self.cache = np.zeros((2 * M, n))
        self.cG = np.zeros((M, max(M, 1)))
        self.cR = np.zeros((M, max(M, 1)))
        self.C = np.zeros((p, n))
        self.sig2 = np.zeros(p)  # sigma_max(J_k N)^2 of the transpose, per task

    def run(
        self, problem: StepProblem, factors: np.ndarray | None = None, scan: bool = True
    ) -> tuple[int, np.ndarray, np.ndarray]:
        """Call the kernel on ``problem`` (whose task ``k`` was rescaled by ``factors[k]``, if
        given: its damping and threshold follow): its status (``RESCALE`` if ``scan`` finds a
        task to rescale first), the command and the scales (the contributions are left in
        ``self.C``). A problem already rescaled is run with ``scan`` off."""
        qdot, scales = np.empty(self.shape[1]), np.empty(self.p)
        fpar = self.fpar if scan else self.unscanned
        if factors is not None:
            fpar = np.concatenate((fpar, factors))
        status = projection_solve.compiled(
            problem.stacked_jacobian, problem.stacked_velocity, problem.row_starts,
            problem.lower, problem.upper, self.ipar, fpar, self.cache, self.cG, self.cR, qdot,
            scales, self.C, self.sig2,
        )  # fmt: skip
        if status == NO_CONVERGENCE:  # unreachable for a valid StepProblem (finite entries)
            raise np.linalg.LinAlgError("SVD did not converge (non-finite Jacobian?)")
        return status, qdot, scales


def roundoff_slack(problem: StepProblem) -> float:
    """Absolute slack [rad/s] by which a scaled command may leave the box through round-off
    (relative to the finite bounds: an unbounded joint has no size)."""
    return BOX_ROUNDOFF * (1.0 + bound_scale(problem.lower, problem.upper))


def summed(contributions: list[np.ndarray], n: int) -> np.ndarray:
    """``u = sum_k qdot_k`` of the contributions (each ``(n,)``), zeros ``(n,)`` without tasks."""
    return np.sum(contributions, axis=0) if contributions else np.zeros(n)


def clip_fallback(
    qdot: np.ndarray, problem: StepProblem, scales: np.ndarray | None = None
) -> StepResult:
    """Clip round-off out of a scaled command; a real violation (the box excludes zero, so no
    scaling fits) is clipped too and reported as a failed step."""
    inside = np.minimum(np.maximum(qdot, problem.lower), problem.upper)
    if float(np.abs(inside - qdot).max()) <= 2.0 * roundoff_slack(problem):
        return StepResult(qdot=inside, scales=scales)
    return StepResult(qdot=inside, scales=scales, failed=True, message=BOX_MESSAGE)
