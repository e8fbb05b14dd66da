"""The QP backend interface: the solve pipeline and acceptance rules of :mod:`hqp_compare.qp`
around one solver call, :meth:`QPBackend._run`, that each backend implements."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Hashable, Mapping
from typing import Any, ClassVar

import numpy as np

from ..errors import BackendError
from ..linalg import lapack
from .answer import QPAnswer
from .certify import NO_ROWS, certify, certify_loop, rejection_reason, side_scales, stationary
from .one_variable import solve_one_variable
from .polish import polish
from .tolerances import BOX_MARGIN, FEASIBILITY_TOL, OBJECTIVE_TOL


class QPBackend(ABC):
    """A QP solver behind the pipeline, acceptance rules and per-slot state described in
    :mod:`hqp_compare.qp`.

    Parameters
    ----------
    solver
        Name of the solver (one of :func:`~.solvers.installed_solvers`).
    options
        Solver settings, passed to the solver as keyword settings.
    warm_start
        Keep solver objects between calls and warm-start them (persistent backends only).
    feasibility_tol, objective_tol
        Tolerances of acceptance checks (c) and (d).
    """

    #: True for backends that keep solver objects between calls.
    persistent: ClassVar[bool] = False
    #: The Python module of a native backend's solver (installed: the solver is); empty for
    #: the qpsolvers backend, which asks qpsolvers.
    module: ClassVar[str] = ""
    #: True for active-set backends returning exact multipliers (daqp): step 1 is skipped.
    reports_multipliers: ClassVar[bool] = False
    #: Divide ``P`` and ``q`` by ``max(max_i P_ii, |q|_inf)`` before calling the solver (solvers
    #: with absolute tolerances stall on huge task velocities otherwise).
    normalize_objective: bool = True
    #: True if rows of ``C`` that are numerically zero need not be dropped: an active-set solver
    #: never adds a row its answer cannot violate; an interior point cannot keep the slack of
    #: ``0 <= 0 z`` positive.
    tolerates_zero_rows: ClassVar[bool] = False

    def __init__(
        self,
        solver: str,
        options: Mapping[str, object],
        warm_start: bool = True,
        feasibility_tol: float = FEASIBILITY_TOL,
        objective_tol: float = OBJECTIVE_TOL,
    ) -> None:
        self.solver = solver
        self.options = dict(options)
        self.warm_start = bool(warm_start)
        self.feasibility_tol = feasibility_tol
        self.objective_tol = objective_tol
        self._slots: dict[Hashable, Any] = {}
        #: Use the numba-compiled certificate (set per step by the strategy).
        self.use_kernels = False
        #: Warm answers rejected (and re-solved) since the last reset.
        self.cold_retries = 0
        #: Solver calls since the last reset (steps 3 and 5 of the pipeline).
        self.solver_calls = 0

    def reset(self) -> None:
        """Forget every persistent solver object and warm-start state."""
        self._slots.clear()
        self.cold_retries = 0
        self.solver_calls = 0

    def solve(
        self,
        slot: Hashable,
        P: np.ndarray,
        q: np.ndarray,
        C: np.ndarray | None,
        lb: np.ndarray,
        ub: np.ndarray,
        z_ref: np.ndarray | None = None,
    ) -> QPAnswer:
        """Solve ``min 1/2 z'Pz + q'z  s.t.  lb <= C z <= ub`` (``C=None``: box on ``z``).

        ``slot`` names the sequence of similar problems this one belongs to (same shapes); a
        warm start only ever uses the previous solution of the same slot. ``z_ref`` is a point
        known to be feasible (used by checks (d) and step 4).

        Infinite bounds mean unbounded sides: rows of ``C`` with both sides infinite constrain
        nothing and are dropped before anything else (the slot then gets the number of rows
        kept); a one-sided row keeps its infinite side, which every backend passes on in its
        solver's own convention and no tolerance or certificate ever refers to.
        """
        kept = None  # the rows kept, if some were dropped
        if C is not None:
            bounded = (lb > -np.inf) | (ub < np.inf)
            if not bounded.all():
                kept = bounded
                C, lb, ub = C[bounded], lb[bounded], ub[bounded]
                slot = (slot, "bounded", lb.shape[0])
        d = q.shape[0]
        if lb.shape[0] == 0 or not ((lb > -np.inf).any() or (ub < np.inf).any()):
            _, z, info = lapack().dposv(P, -q)  # no constraint at all
            if info == 0:
                return QPAnswer(z, "", True)
        # 1. unconstrained minimiser (an active-set solver with multipliers finds it as fast)
        if not self.reports_multipliers:
            _, z, info = lapack().dposv(P, -q)
            if info == 0:
                Cz = z if C is None else C @ z
                if (Cz >= lb).all() and (Cz <= ub).all():
                    return QPAnswer(z, "", True)
        # 2. one variable
        if d == 1:
            z = solve_one_variable(float(P[0, 0]), float(q[0]), C, lb, ub)
            if z is not None:
                return QPAnswer(z, "", True)
        # 3. the solver, warm then cold
        warm = self.persistent and self.warm_start and slot in self._slots
        reasons = []
        for attempt_warm in (True, False) if warm else (False,):
            answer = self._answer(slot, P, q, C, lb, ub, z_ref, attempt_warm, C, lb, ub)
            if answer.z is not None:
                if answer.lam is not None and kept is not None:
                    lam = np.zeros(kept.shape[0])
                    lam[kept] = answer.lam
                    answer = answer._replace(lam=lam)
                return answer if attempt_warm or not warm else answer._replace(retried_cold=True)
            reasons.append(("warm start: " if attempt_warm else "") + answer.message)
            if attempt_warm:
                self.cold_retries += 1
        self._slots.pop(slot, None)
        # 4. the reference point, if it is optimal
        if z_ref is not None:
            z = polish(z_ref, P, q, C, lb, ub, feasible_start=z_ref)
            if z is not None:
                return QPAnswer(z, "", True, warm)
        # 5. degenerate vertex: widen the constraints, polish against the true ones
        s_lo, s_hi = side_scales(lb, ub)
        widened = ("widened", slot)
        answer = self._answer(widened, P, q, C, lb - BOX_MARGIN * s_lo, ub + BOX_MARGIN * s_hi,
                              None, False, C, lb, ub)  # fmt: skip
        self._slots.pop(widened, None)
        if answer.z is not None:
            reason = None if answer.exact else self._reject(answer.z, P, q, C, lb, ub, z_ref)
            if reason is None:
                return answer._replace(retried_cold=warm)
            reasons.append(f"widened constraints: {reason}")
        else:
            reasons.append(f"widened constraints: {answer.message}")
        return QPAnswer(None, message=f"{self.solver}: " + "; ".join(reasons))

    def _answer(
        self,
        slot: Hashable,
        P: np.ndarray,
        q: np.ndarray,
        C: np.ndarray | None,
        lb: np.ndarray,
        ub: np.ndarray,
        z_ref: np.ndarray | None,
        warm: bool,
        C0: np.ndarray | None,
        lb0: np.ndarray,
        ub0: np.ndarray,
    ) -> QPAnswer:
        """One solver attempt on ``(C, lb, ub)``, polished against ``(C0, lb0, ub0)``, checked."""
        self.solver_calls += 1
        m = max(float(P.diagonal().max()), float(abs(q).max())) if self.normalize_objective else 1.0
        scaled = m != 1.0 and m > 0.0  # an O(1) objective for solvers with absolute tolerances
        try:
            if scaled:
                z, status, lam = self._run(slot, P / m, q / m, C, lb, ub, warm)
            else:
                z, status, lam = self._run(slot, P, q, C, lb, ub, warm)
        except Exception as exc:  # numerical trouble inside a backend: a failed attempt
            return QPAnswer(None, message=f"raised {type(exc).__name__}: {exc}")
        if lam is not None and scaled:
            lam = lam * m  # the multipliers of (P, q)
        if (lam is not None and z is not None and status is None and lb is lb0
                and self._certify(z, lam, C, lb, ub, P, q)):  # fmt: skip
            return QPAnswer(z, "", True, lam=lam)
        if z is not None and z.shape == q.shape and np.isfinite(z).all():
            z_exact = polish(z, P, q, C0, lb0, ub0, lam if lb is lb0 else None, z_ref)
            if z_exact is not None:
                return QPAnswer(z_exact, "", True)
        reason = status or self._reject(z, P, q, C, lb, ub, z_ref)
        if reason is not None:
            return QPAnswer(None, reason)
        return QPAnswer(z)

    def _certify(self, z: np.ndarray, lam: np.ndarray, C: np.ndarray | None, lb: np.ndarray,
                 ub: np.ndarray, P: np.ndarray, q: np.ndarray) -> bool:  # fmt: skip
        """The KKT certificate of :func:`~.certify.certify`, stationarity included."""
        if self.use_kernels:
            return (certify_loop.compiled(z, lam, NO_ROWS if C is None else C, C is not None,
                                          lb, ub)
                    and stationary(z, lam, C, P, q))  # fmt: skip
        return certify(z, lam, C, lb, ub, P, q)

    def _reject(
        self,
        z: np.ndarray | None,
        P: np.ndarray,
        q: np.ndarray,
        C: np.ndarray | None,
        lb: np.ndarray,
        ub: np.ndarray,
        z_ref: np.ndarray | None,
    ) -> str | None:
        return rejection_reason(z, P, q, C, lb, ub, z_ref, self.feasibility_tol, self.objective_tol)

    @abstractmethod
    def _run(
        self,
        slot: Hashable,
        P: np.ndarray,
        q: np.ndarray,
        C: np.ndarray | None,
        lb: np.ndarray,
        ub: np.ndarray,
        warm: bool,
    ) -> tuple[np.ndarray | None, str | None, np.ndarray | None]:
        """One solver call: ``(z, status, lam)``.

        ``status`` is None on reported success, else the reported status as text; ``lam`` are the
        multipliers of an active-set solver in daqp's convention (see :func:`~.certify.certify`;
        their non-zeros form a linearly independent working set), else None. ``warm=False`` must
        solve from scratch (and, for persistent backends with warm starts on, store a fresh
        object in the slot); ``warm=True`` reuses the slot's object.
        """

    def probe(self) -> None:
        """Solve a tiny QP once, so that bad settings fail now rather than at every step.

        Raises
        ------
        BackendError
            If the solver raises or fails on ``min 1/2 |z|^2 - 2 z_1`` subject to
            ``-1 <= z <= 1`` and, separately, to ``-1 <= z_1 + z_2 <= 1``.
        """
        P = np.eye(2)
        q = np.array([-2.0, 0.0])
        checks = (
            (None, -np.ones(2), np.ones(2), [1.0, 0.0]),
            (np.array([[1.0, 1.0]]), -np.ones(1), np.ones(1), [1.5, -0.5]),
        )
        try:
            for C, lb, ub, expected in checks:
                z, status, _ = self._run("__probe__", P, q, C, lb, ub, warm=False)
                if status is not None:
                    raise RuntimeError(status)
                if z is None or not np.allclose(z, expected, atol=1e-4):
                    raise RuntimeError(f"wrong answer {z} on a test problem")
        except Exception as exc:
            raise BackendError(
                f"QP solver {self.solver!r} fails with options {self.options}: {exc}"
            ) from None
        finally:
            self._slots.pop("__probe__", None)
