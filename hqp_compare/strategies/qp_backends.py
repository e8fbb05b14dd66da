"""QP backends shared by the QP strategies (``hqp``, ``weighted``): one interface over qpsolvers
and the persistent native objects of daqp, proxsuite (proxqp) and OSQP.

Every backend solves one small dense problem

    minimize    f(z) = 1/2 z^T P z + q^T z
    subject to  lb <= C z <= ub            (C = None: the plain box lb <= z <= ub)

with ``P`` of shape ``(d, d)`` symmetric positive definite (daqp and quadprog need definiteness;
the callers add a tiny regularisation), ``C`` of shape ``(m, d)`` and finite ``lb <= ub``.

Pipeline of :meth:`QPBackend.solve`, each step tried only if the previous ones gave nothing:

1. the unconstrained minimiser ``-P^{-1} q`` (Cholesky), if it is feasible: exact, no solver call;
2. ``d = 1``: the closed form (interval of feasible ``z``, clamped minimiser): exact;
3. the solver, warm-started where the backend keeps state (see below), then cold on a fresh
   object if the warm answer is not accepted;
4. :func:`polish` from the caller's reference point ``z_ref`` (known feasible), ending with a
   primal active-set method started there;
5. the solver on the constraints widened by ``BOX_MARGIN (1 + max(|lb|, |ub|))``, its answer then
   polished against the true constraints -- a degenerate vertex (``z_ref`` on many constraints at
   once) makes active-set solvers report "infeasible" and interior points stall.

Acceptance of a solver answer ``z`` (steps 3 and 5). :func:`polish` first refines ``z`` on the face
of its active constraints and returns a point only with a KKT certificate of optimality; such a
point is accepted whatever status the solver reported (a certificate is a proof). Otherwise ``z``
itself is accepted only if all of these hold:

a. the backend reported success (daqp exit flag 1, proxqp ``PROXQP_SOLVED``, OSQP ``solved``,
   qpsolvers ``Solution.found`` not False); raised exceptions count as failures;
b. ``z`` is finite with shape ``(d,)``;
c. ``z`` is feasible within ``feasibility_tol (1 + max(|lb|, |ub|))``;
d. when the caller gives a feasible reference point ``z_ref``,
   ``f(z) <= f(z_ref) + objective_tol (1 + |f(z_ref)|)``: a solver stopping early or misled by a
   warm start can never return something worse than a point we already have.

Persistence and warm starts. With ``warm_start=True`` the daqp, proxqp and OSQP backends keep one
solver object per *slot*, a hashable key chosen by the caller (e.g. the level index and the level's
size), update its data in place and start from that slot's previous solution (daqp: its previous
working set; proxqp: ``WARM_START_WITH_PREVIOUS_RESULT``; OSQP: its previous primal and dual
iterates). A warm answer that is not accepted is never returned: the same problem is solved again
cold on a fresh object, and only that answer counts (proxsuite 0.8 misreports "primal infeasible"
after some warm starts; see ``design/pitfalls.md``). The other backends go through
``qpsolvers.solve_problem`` and are stateless. With ``warm_start=False`` every problem is solved on
a fresh object from scratch. :meth:`QPBackend.reset` forgets every slot.
"""

from __future__ import annotations

import contextlib
import warnings
from abc import ABC, abstractmethod
from collections.abc import Hashable, Mapping
from typing import ClassVar, NamedTuple

import numpy as np
import qpsolvers
import qpsolvers.solvers
import scipy.sparse as sp
from scipy.linalg import lapack
from scipy.optimize import nnls

from ..kernels.backend import jit, resolve_backend
from ..problem import StepProblem
from .base import Strategy
from .registry import StrategyError

#: Solver settings. They need not be extreme: :func:`polish` makes every accepted answer exact
#: once the solver has found the right active set, so the settings only have to be tight enough for
#: that (and for answers to be feasible to ~1e-7 when no certificate can be given). Loose defaults
#: such as OSQP's eps 1e-3 without polishing would still leak between levels.
DEFAULT_SOLVER_OPTIONS: dict[str, dict[str, object]] = {
    "daqp": {},
    "proxqp": {"eps_abs": 1e-9, "eps_rel": 0.0, "max_iter": 2_000},
    "osqp": {
        "eps_abs": 1e-7,
        "eps_rel": 1e-7,
        "polishing": True,
        "max_iter": 20_000,
        "time_limit": 1.0,
    },
    "piqp": {"eps_abs": 1e-9, "eps_rel": 1e-9},
    "clarabel": {"tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9, "time_limit": 1.0},
    "highs": {
        "qp_regularization_value": 1e-12,  # HiGHS's 1e-7 shifts the optimum by ~1e-8
        "qp_iteration_limit": 2_000,  # it cycles on some degenerate vertices otherwise
        "time_limit": 1.0,
    },
    "scs": {"eps_abs": 1e-8, "eps_rel": 1e-8, "max_iters": 20_000, "time_limit_secs": 1.0},
    "quadprog": {},
}

#: Default relative constraint violation beyond which an uncertified answer is rejected (c).
FEASIBILITY_TOL = 1e-6
#: Default relative objective excess over the reference point beyond which it is rejected (d).
OBJECTIVE_TOL = 1e-8
#: Relative widening of the constraints for the degenerate-vertex retry (step 5).
BOX_MARGIN = 1e-7
#: Relative distances to a bound tried, in order, by :func:`polish` to guess the active set.
ACTIVE_TOLS = (1e-9, 1e-7, 1e-5, 1e-3)
#: Relative tolerance of the KKT certificate of :func:`polish`.
KKT_TOL = 1e-9

_DAQP_EXIT_FLAGS = {
    2: "soft optimal",
    1: "optimal",
    -1: "infeasible",
    -2: "cycling",
    -3: "unbounded",
    -4: "iteration limit reached",
    -5: "non-convex (H not positive definite)",
    -6: "overdetermined initial working set",
    -7: "time limit reached",
}


def installed_solvers() -> list[str]:
    """Sorted names of the QP solvers qpsolvers can use in this environment."""
    return sorted(qpsolvers.available_solvers)


def known_solvers() -> list[str]:
    """Sorted names of every solver qpsolvers supports, installed or not."""
    names = getattr(qpsolvers.solvers, "__all__", [])
    return sorted(name[: -len("_solve_qp")] for name in names if name.endswith("_solve_qp"))


def check_solver(solver: object) -> str:
    """Return ``solver`` if it is an installed qpsolvers backend, else raise listing those.

    Raises
    ------
    StrategyError
        Unknown or uninstalled solver name; the message lists the installed ones.
    """
    installed = installed_solvers()
    if isinstance(solver, str) and solver in installed:
        return solver
    choices = ", ".join(installed)
    if isinstance(solver, str) and solver in known_solvers():
        raise StrategyError(
            f"QP solver {solver!r} is supported by qpsolvers but not installed here; installed: "
            f"{choices} (install it with pip install 'qpsolvers[{solver}]')"
        )
    raise StrategyError(f"unknown QP solver {solver!r}; installed: {choices}")


def check_positive(name: str, value: object, allow_zero: bool = False) -> float:
    """``value`` as a finite float ``> 0`` (``>= 0`` with ``allow_zero``), else StrategyError."""
    try:
        out = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        out = float("nan")
    ok = np.isfinite(out) and (out >= 0 if allow_zero else out > 0)
    if not ok or isinstance(value, bool):
        bound = ">= 0" if allow_zero else "> 0"
        raise StrategyError(f"{name} must be a finite number {bound}, got {value!r}")
    return out


class QPAnswer(NamedTuple):
    """Outcome of :meth:`QPBackend.solve`.

    Attributes
    ----------
    z
        The accepted solution, shape ``(d,)``, or ``None`` when every step failed.
    message
        Why it failed (empty when accepted).
    exact
        True when ``z`` is a certified optimum (closed form or KKT certificate), False when it is
        a solver answer accepted by checks (a)-(d) only.
    retried_cold
        True when a warm-started answer was rejected and a later step gave ``z``.
    """

    z: np.ndarray | None
    message: str = ""
    exact: bool = False
    retried_cold: bool = False

    @property
    def ok(self) -> bool:
        """True when an answer was accepted."""
        return self.z is not None


def _bound_scale(lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    return 1.0 + np.maximum(np.abs(lb), np.abs(ub))


def rejection_reason(
    z: np.ndarray | None,
    P: np.ndarray,
    q: np.ndarray,
    C: np.ndarray | None,
    lb: np.ndarray,
    ub: np.ndarray,
    z_ref: np.ndarray | None,
    feasibility_tol: float = FEASIBILITY_TOL,
    objective_tol: float = OBJECTIVE_TOL,
) -> str | None:
    """Why ``z`` is not an acceptable answer (checks (b)-(d) of the module doc), or None."""
    d = q.shape[0]
    if z is None:
        return "no solution returned"
    if z.shape != (d,):
        return f"solution has shape {z.shape}, expected ({d},)"
    if not np.all(np.isfinite(z)):
        return "solution is not finite"
    Cz = z if C is None else C @ z
    violation = float(np.max(np.maximum(lb - Cz, Cz - ub) / _bound_scale(lb, ub), initial=0.0))
    if violation > feasibility_tol:
        return f"solution violates the constraints by {violation:.3g} (relative)"
    if z_ref is not None:
        f = 0.5 * z @ P @ z + q @ z
        f_ref = 0.5 * z_ref @ P @ z_ref + q @ z_ref
        if f > f_ref + objective_tol * (1.0 + abs(f_ref)):
            return f"objective {f:.6g} is worse than the reference point's {f_ref:.6g}"
    return None


def certify(
    z: np.ndarray,
    lam: np.ndarray,
    C: np.ndarray | None,
    lb: np.ndarray,
    ub: np.ndarray,
    P: np.ndarray | None = None,
    q: np.ndarray | None = None,
    slack: float | None = None,
) -> bool:
    """True if ``(z, lam)`` satisfy the KKT conditions of the QP (a certificate of optimality).

    ``lam`` are multipliers in daqp's convention, one per row: ``> 0`` at an active upper bound,
    ``< 0`` at an active lower bound, ``0`` for an inactive row. With
    ``s = 1e-12 (1 + max(-min lb, max ub))`` (``lb <= 0 <= ub`` in the cascade) it checks primal
    feasibility, every row within ``[lb - s, ub + s]``, and complementarity with dual feasibility:
    a row with ``lam > 0`` on its *upper* bound to ``s``, one with ``lam < 0`` on its *lower*
    bound. Stationarity, ``||P z + q + C' lam||_inf <= KKT_TOL (1 + ||q||_inf + ||lam||_inf)``,
    is checked when ``P`` and ``q`` are given; callers whose ``z`` is computed from ``lam`` on the
    working set (daqp: ``z = -P^{-1}(q + C_W' lam_W)``; the KKT solve of :func:`polish`) have it by
    construction -- what daqp's ``primal_tol`` relaxes is feasibility. ``slack`` may be given
    (the callers that know the scale of the bounds save its computation). NaNs fail every test.
    """
    Cz = z if C is None else C @ z
    below = lb - Cz
    above = Cz - ub
    if slack is None:
        slack = 1e-12 * (1.0 - lb.min() if -lb.min() > ub.max() else 1.0 + ub.max())
    if not np.maximum(below, above).max() <= slack:
        return False
    on_bound = np.where(lam > 0, above, np.where(lam < 0, below, 0.0))
    if not on_bound.min() >= -slack:
        return False
    if P is None or q is None:
        return True
    g = P @ z + q
    g += lam if C is None else C.T @ lam
    return bool(abs(g).max() <= KKT_TOL * (1.0 + abs(q).max() + abs(lam).max()))


@jit
def certify_loop(z, lam, C, has_C, lb, ub, slack):
    """:func:`certify` without stationarity, as one loop (``has_C=False``: box rows, ``C`` is
    ``_NO_ROWS``); compiled, it saves the numpy temporaries of a per-level check."""
    Cz = C @ z if has_C else z
    for i in range(lb.shape[0]):
        below = lb[i] - Cz[i]
        above = Cz[i] - ub[i]
        if not (below <= slack and above <= slack):  # NaN fails too
            return False
        if lam[i] > 0.0 and above < -slack:
            return False
        if lam[i] < 0.0 and below < -slack:
            return False
    return True


_NO_ROWS = np.zeros((0, 0))


def _kkt_on_working_set(P, q, C, lb, ub, active: np.ndarray) -> np.ndarray | None:
    """Exact optimum on a linearly independent working set, if its multipliers certify it.

    ``active`` holds +1 (upper bound active), -1 (lower) or 0 per constraint row. Solves
    ``[[P, C_A'], [C_A, 0]] [z; lam_A] = [-q; b_A]`` (stationarity by construction) and checks
    feasibility, complementarity and the multipliers' signs with :func:`certify`.
    """
    d = q.shape[0]
    idx = np.flatnonzero(active)
    a = idx.size
    rows = np.eye(d)[idx] if C is None else C[idx]
    b = np.where(active[idx] > 0, ub[idx], lb[idx])
    K = np.zeros((d + a, d + a))
    K[:d, :d] = P
    K[:d, d:] = rows.T
    K[d:, :d] = rows
    _, _, sol, info = lapack.dgesv(K, np.concatenate((-q, b)))
    if info != 0 or not np.isfinite(sol).all():
        return None
    lam = np.zeros(active.shape[0])
    lam[idx] = sol[d:]
    z = sol[:d]
    return z if certify(z, lam, C, lb, ub) else None


def polish(
    z: np.ndarray,
    P: np.ndarray,
    q: np.ndarray,
    C: np.ndarray | None,
    lb: np.ndarray,
    ub: np.ndarray,
    lam: np.ndarray | None = None,
    feasible_start: np.ndarray | None = None,
) -> np.ndarray | None:
    """Exact, KKT-certified refinement of an approximate QP solution ``z`` on its active face.

    With a solver's multipliers ``lam`` (daqp's convention, see :func:`certify`; an active-set
    solver's working set has independent rows), ``z`` is returned as it is if :func:`certify`
    accepts it, else the KKT system of that working set, plus the rows ``z`` violates, is solved
    directly and certified.

    Otherwise, or if that fails, for each tolerance ``t`` of :data:`ACTIVE_TOLS` the rows ``i``
    with ``C_i z`` within ``t (1 + max(|lb_i|, |ub_i|))`` of ``lb_i`` or ``ub_i`` (or beyond:
    solvers overshoot) form the active set ``(C_A, b_A)`` -- and last, the empty set, for answers
    far from every bound (interior points on flat directions) -- and

        minimize f(z)   subject to  C_A z = b_A

    is solved through the SVD ``C_A = U S V'`` of rank ``rho`` (dependent active rows, as at a
    degenerate vertex, are fine): ``z_p = V_rho S_rho^{-1} U_rho' b_A``, ``N = V[:, rho:]``,
    ``z* = z_p - N (N'PN)^{-1} N'(P z_p + q)``. Rows that ``z*`` pushes out of their bounds are
    added to the active set (at the bound they cross), a row whose least-squares multiplier has
    the wrong sign is released, and the face is solved again (at most ``2d + 2`` faces per
    start). The first ``z*`` that is feasible (to 1e-12 relative) and satisfies the KKT
    conditions -- some ``mu >= 0`` with ``P z* + q + sum_i mu_i sigma_i C_i' = 0``
    (``sigma_i = +1`` at an upper bound, ``-1`` at a lower one; ``mu`` by non-negative least
    squares, as dependent rows make it non-unique) to ``KKT_TOL (1 + ||q|| + ||P z* + q||)`` --
    is returned. The KKT conditions are sufficient for a convex QP: a returned point is a
    certified optimum, exact to rounding, which iterative solvers (OSQP, SCS, interior points)
    cannot give and an active-set solver loses when ``P`` is badly conditioned (the cascade's
    levels have condition numbers near ``1 / eps``). If all of that fails and a feasible point
    ``feasible_start`` is given, a textbook primal active-set method runs from it
    (:func:`_primal_active_set`), certified the same way.

    Returns
    -------
    numpy.ndarray or None
        The certified optimum, shape ``(d,)``, or None if no candidate could be certified.
    """
    if lam is not None:
        if certify(z, lam, C, lb, ub):
            return z
        # the working set, plus the rows the solver left violated (daqp's primal_tol)
        Cz = z if C is None else C @ z
        slack = 1e-12 * _bound_scale(lb, ub)
        active = np.sign(lam)
        active[(active == 0) & (Cz > ub + slack)] = 1
        active[(active == 0) & (Cz < lb - slack)] = -1
        if active.any():
            z_new = _kkt_on_working_set(P, q, C, lb, ub, active)
            if z_new is not None:
                return z_new
    d = z.shape[0]
    Cz = z if C is None else C @ z
    scale = _bound_scale(lb, ub)
    slack = 1e-12 * scale
    tried: set[bytes] = set()
    for t in (*ACTIVE_TOLS, -np.inf):  # -inf: start from no active constraint at all
        at_lo = Cz - lb <= t * scale
        at_hi = (ub - Cz <= t * scale) & ~at_lo
        for _ in range(2 * d + 2):
            key = np.concatenate((at_lo, at_hi)).tobytes()
            if key in tried:
                break
            tried.add(key)
            z_new, below, above = _face_optimum(P, q, C, lb, ub, at_lo, at_hi, slack)
            if z_new is not None:
                drop = _nnls_certificate(z_new, P, q, C, at_lo, at_hi)
                if drop is None:
                    return z_new
                if drop < 0:
                    break
                at_lo, at_hi = at_lo.copy(), at_hi.copy()
                at_lo[drop] = at_hi[drop] = False  # release the row with the wrong-sign multiplier
            elif below.any() or above.any():
                at_lo, at_hi = at_lo | below, (at_hi | above) & ~below  # fix the rows pushed out
            else:
                break
    if feasible_start is not None:
        return _primal_active_set(feasible_start, P, q, C, lb, ub, slack)
    return None


def _primal_active_set(z, P, q, C, lb, ub, slack, max_iter: int | None = None):
    """Textbook primal active-set method from a feasible ``z``; the certified optimum or None.

    Working set ``W``: the rows on a bound at ``z``. Each iteration solves the equality problem on
    ``W`` (as in :func:`_face_optimum`, without the feasibility test) and moves toward its
    optimum until a row outside ``W`` blocks (that row joins ``W``); at the face optimum, the row
    with the most negative multiplier leaves ``W``, or the point is returned if the KKT conditions
    hold (:func:`_nnls_certificate`). At most ``max_iter`` (default ``10 (m + d)``) iterations.
    """
    d = q.shape[0]
    Cz = z if C is None else C @ z
    at_lo = Cz - lb <= slack
    at_hi = (ub - Cz <= slack) & ~at_lo
    for _ in range(max_iter or 10 * (lb.shape[0] + d)):
        target = _face_point(P, q, C, lb, ub, at_lo, at_hi, slack)
        if target is None:
            return None
        step = target - z
        if float(step @ step) <= (1e-14 * (1.0 + float(z @ z))):
            drop = _nnls_certificate(z, P, q, C, at_lo, at_hi)
            if drop is None:
                return z
            if drop < 0:
                return None
            at_lo, at_hi = at_lo.copy(), at_hi.copy()
            at_lo[drop] = at_hi[drop] = False
            continue
        Cs = step if C is None else C @ step
        free = ~(at_lo | at_hi)
        with np.errstate(divide="ignore", invalid="ignore"):
            to_hi = np.where(free & (Cs > 0), (ub - Cz) / Cs, np.inf)
            to_lo = np.where(free & (Cs < 0), (lb - Cz) / Cs, np.inf)
        alpha = min(1.0, float(to_hi.min()), float(to_lo.min()))
        z = z + max(alpha, 0.0) * step
        Cz = z if C is None else C @ z
        if alpha < 1.0:
            j_hi, j_lo = int(np.argmin(to_hi)), int(np.argmin(to_lo))
            at_lo, at_hi = at_lo.copy(), at_hi.copy()
            if to_hi[j_hi] <= to_lo[j_lo]:
                at_hi[j_hi] = True
            else:
                at_lo[j_lo] = True
    return None


def _face_point(P, q, C, lb, ub, at_lo, at_hi, slack) -> np.ndarray | None:
    """Minimiser of ``f`` on ``C_A z = b_A`` (None if the rows are inconsistent or singular)."""
    d = q.shape[0]
    act = at_lo | at_hi
    if act.any():
        rows = np.eye(d)[act] if C is None else C[act]
        b = np.where(at_lo, lb, ub)[act]
        U, s, Vt = np.linalg.svd(rows, full_matrices=True)
        rho = int(np.count_nonzero(s > 1e-10 * max(1.0, float(s[0]))))
        z = Vt[:rho].T @ ((U[:, :rho].T @ b) / s[:rho])
        if np.any(np.abs(rows @ z - b) > 1e3 * slack[act]):
            return None
    else:
        rho, z, Vt = 0, np.zeros(d), np.eye(d)
    if rho < d:
        N = Vt[rho:].T
        try:
            z = z + N @ np.linalg.solve(N.T @ P @ N, -(N.T @ (P @ z + q)))
        except np.linalg.LinAlgError:
            return None
    return z


def _face_optimum(P, q, C, lb, ub, at_lo, at_hi, slack):
    """Optimum on the face ``C_A z = b_A``: ``(z, none, none)`` if feasible, else
    ``(None, below, above)`` with the rows it pushes below / above their bounds."""
    d = q.shape[0]
    act = at_lo | at_hi
    none = np.zeros(lb.shape[0], dtype=bool)
    if act.any():
        rows = np.eye(d)[act] if C is None else C[act]
        b = np.where(at_lo, lb, ub)[act]
        U, s, Vt = np.linalg.svd(rows, full_matrices=True)
        rho = int(np.count_nonzero(s > 1e-10 * max(1.0, float(s[0]))))
        z = Vt[:rho].T @ ((U[:, :rho].T @ b) / s[:rho])
        if np.any(np.abs(rows @ z - b) > slack[act]):
            return None, none, none  # inconsistent active set: not a face of the feasible set
    else:
        rho, z, Vt = 0, np.zeros(d), np.eye(d)
    if rho < d:
        N = Vt[rho:].T
        try:
            w = np.linalg.solve(N.T @ P @ N, -(N.T @ (P @ z + q)))
        except np.linalg.LinAlgError:
            return None, none, none
        z = z + N @ w
    Cz = z if C is None else C @ z
    below, above = Cz < lb - slack, Cz > ub + slack
    if below.any() or above.any():
        return None, below, above
    return z, none, none


def _nnls_certificate(z, P, q, C, at_lo, at_hi) -> int | None:
    """None if some ``mu >= 0`` gives ``P z + q + sum_i mu_i sigma_i C_i' = 0`` (to ``KKT_TOL``),
    else the row to release: the one with the most negative least-squares multiplier (-1 when
    there is no active row)."""
    d = q.shape[0]
    idx = np.flatnonzero(at_lo | at_hi)
    g = P @ z + q
    tol = KKT_TOL * (1.0 + float(np.linalg.norm(g)) + float(np.linalg.norm(q)))
    if idx.size == 0:
        return None if float(np.linalg.norm(g)) <= tol else -1
    rows = np.eye(d)[idx] if C is None else C[idx]
    G = (rows * np.where(at_hi[idx], 1.0, -1.0)[:, None]).T
    _, residual = nnls(G, -g)
    if residual <= tol:
        return None
    mu = np.linalg.lstsq(G, -g, rcond=None)[0]
    return int(idx[int(np.argmin(mu))])


@jit
def interval_minimiser(p, q, c, has_c, lb, ub):
    """``argmin 1/2 p z^2 + q z`` over ``{z : lb_i <= c_i z <= ub_i}`` for one variable ``z``.

    Rows with ``|c_i| <= 1e-12`` constrain nothing (they hold when the problem is feasible;
    ``has_c=False`` means ``c = 1``); the answer is ``-q/p`` clamped to the intersection of the
    intervals, NaN if it is empty beyond rounding. A kernel: ``.py_func`` is the numpy path.
    """
    z_lo = -np.inf
    z_hi = np.inf
    for i in range(lb.shape[0]):
        ci = c[i] if has_c else 1.0
        if abs(ci) <= 1e-12:
            continue
        a = lb[i] / ci
        b = ub[i] / ci
        if a > b:
            a, b = b, a
        z_lo = max(z_lo, a)
        z_hi = min(z_hi, b)
    if z_lo > z_hi:
        if z_lo - z_hi > 1e-12 * (1.0 + abs(z_lo)):
            return np.nan
        z_lo = z_hi = 0.5 * (z_lo + z_hi)
    return min(max(-q / p, z_lo), z_hi)


def solve_one_variable(
    p: float, q: float, C: np.ndarray | None, lb: np.ndarray, ub: np.ndarray
) -> np.ndarray | None:
    """Exact solution of ``min 1/2 p z^2 + q z  s.t.  lb <= C z <= ub`` for one variable ``z``,
    shape ``(1,)``, or None if the constraints are empty (see :func:`interval_minimiser`)."""
    c = lb if C is None else np.ascontiguousarray(C[:, 0])
    z = interval_minimiser.py_func(p, q, c, C is not None, lb, ub)
    return None if np.isnan(z) else np.array([z])


class QPBackend(ABC):
    """A QP solver behind the pipeline, acceptance rules and per-slot state of the module doc.

    Parameters
    ----------
    solver
        Name of the solver (one of :func:`installed_solvers`).
    options
        Solver settings, passed to the solver as keyword settings.
    warm_start
        Keep solver objects between calls and warm-start them (persistent backends only).
    feasibility_tol, objective_tol
        Tolerances of acceptance checks (c) and (d).
    """

    #: True for backends that keep solver objects between calls.
    persistent: ClassVar[bool] = False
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
        self._slots: dict[Hashable, object] = {}
        self._slack: float | None = None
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
        bound_scale: float | None = None,
    ) -> QPAnswer:
        """Solve ``min 1/2 z'Pz + q'z  s.t.  lb <= C z <= ub`` (``C=None``: box on ``z``).

        ``slot`` names the sequence of similar problems this one belongs to (same shapes); a
        warm start only ever uses the previous solution of the same slot. ``z_ref`` is a point
        known to be feasible (used by checks (d) and step 4). ``bound_scale``, if given, is
        ``max(|lb|, |ub|)`` or a bound of it (it scales the certificate's ``1e-12`` slack).
        """
        self._slack = None if bound_scale is None else 1e-12 * (1.0 + bound_scale)
        d = q.shape[0]
        # 1. unconstrained minimiser (an active-set solver with multipliers finds it as fast)
        if not self.reports_multipliers:
            _, z, info = lapack.dposv(P, -q)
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
        margin = BOX_MARGIN * _bound_scale(lb, ub)
        widened = ("widened", slot)
        answer = self._answer(widened, P, q, C, lb - margin, ub + margin, None, False, C, lb, ub)
        self._slots.pop(widened, None)
        if answer.z is not None:
            reason = None if answer.exact else self._reject(answer.z, P, q, C, lb, ub, z_ref)
            if reason is None:
                return answer._replace(retried_cold=warm)
            reasons.append(f"widened constraints: {reason}")
        else:
            reasons.append(f"widened constraints: {answer.message}")
        return QPAnswer(None, message=f"{self.solver}: " + "; ".join(reasons))

    def _answer(self, slot, P, q, C, lb, ub, z_ref, warm, C0, lb0, ub0) -> QPAnswer:
        """One solver attempt on ``(C, lb, ub)``, polished against ``(C0, lb0, ub0)``, checked."""
        self.solver_calls += 1
        m = max(float(P.diagonal().max()), float(abs(q).max())) if self.normalize_objective else 1.0
        try:
            if m != 1.0 and m > 0.0:  # an O(1) objective for solvers with absolute tolerances
                z, status, lam = self._run(slot, P / m, q / m, C, lb, ub, warm)
            else:
                z, status, lam = self._run(slot, P, q, C, lb, ub, warm)
        except Exception as exc:  # numerical trouble inside a backend: a failed attempt
            return QPAnswer(None, message=f"raised {type(exc).__name__}: {exc}")
        if lam is not None and status is None and lb is lb0 and self._certify(z, lam, C, lb, ub):
            return QPAnswer(z, "", True)
        if z is not None and z.shape == q.shape and np.isfinite(z).all():
            z_exact = polish(z, P, q, C0, lb0, ub0, lam if lb is lb0 else None, z_ref)
            if z_exact is not None:
                return QPAnswer(z_exact, "", True)
        reason = status or self._reject(z, P, q, C, lb, ub, z_ref)
        if reason is not None:
            return QPAnswer(None, reason)
        return QPAnswer(z)

    def _certify(self, z, lam, C, lb, ub) -> bool:
        if self.use_kernels and self._slack is not None:
            return certify_loop.compiled(z, lam, _NO_ROWS if C is None else C, C is not None, lb,
                                         ub, self._slack)  # fmt: skip
        return certify(z, lam, C, lb, ub, slack=self._slack)

    def _reject(self, z, P, q, C, lb, ub, z_ref) -> str | None:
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
        multipliers of an active-set solver in daqp's convention (see :func:`certify`; their
        non-zeros form a linearly independent working set), else None. ``warm=False`` must
        solve from scratch (and, for persistent backends with warm starts on, store a fresh
        object in the slot); ``warm=True`` reuses the slot's object.
        """

    def probe(self) -> None:
        """Solve a tiny QP once, so that bad settings fail now rather than at every step.

        Raises
        ------
        StrategyError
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
            raise StrategyError(
                f"QP solver {self.solver!r} fails with options {self.options}: {exc}"
            ) from None
        finally:
            self._slots.pop("__probe__", None)


class DaqpBackend(QPBackend):
    """daqp (dual active set): ``daqp.Model`` objects per slot, warm-started from their working set.

    Settings are daqp's (``primal_tol``, ``dual_tol``, ``iter_limit``, ...); unknown names raise.
    """

    persistent = True
    reports_multipliers = True
    normalize_objective = False  # its multipliers are used as they are
    tolerates_zero_rows = True

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        import daqp

        self._daqp = daqp
        valid = set(daqp.Model().settings)
        unknown = sorted(set(self.options) - valid)
        if unknown:
            raise StrategyError(
                f"unknown daqp settings {unknown}; valid: {', '.join(sorted(valid))}"
            )

    def _run(self, slot, P, q, C, lb, ub, warm):
        d = q.shape[0]
        A = np.zeros((0, d)) if C is None else np.ascontiguousarray(C)
        if not self.warm_start:
            sense = np.zeros(lb.shape[0], dtype=np.intc)
            x, _, flag, info = self._daqp.solve(P, q, A, ub, lb, sense, **self.options)
        elif warm:
            model = self._slots[slot]
            if C is None:  # daqp's update rejects an empty A
                model.update(H=P, f=q, bupper=ub, blower=lb)
            else:
                model.update(H=P, f=q, A=A, bupper=ub, blower=lb)
            x, _, flag, info = model.solve()
        else:
            model = self._daqp.Model()
            model.settings = self.options
            sense = np.zeros(lb.shape[0], dtype=np.intc)
            setup_flag, _ = model.setup(P, q, A, ub, lb, sense)
            if setup_flag < 0:
                return None, f"setup exit flag {setup_flag}", None
            self._slots[slot] = model
            x, _, flag, info = model.solve()
        if flag != 1:
            return x, f"exit flag {flag} ({_DAQP_EXIT_FLAGS.get(flag, 'unknown')})", None
        return x, None, info["lam"]


class ProxqpBackend(QPBackend):
    """proxsuite proxqp: ``proxqp.dense.QP`` objects per slot (box constraints native).

    Settings are attributes of ``QP.settings`` (``eps_abs``, ``eps_rel``, ``max_iter``, ...).
    Warm starts use ``WARM_START_WITH_PREVIOUS_RESULT``; any non-solved status is re-solved cold.
    """

    persistent = True

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        from proxsuite import proxqp

        self._proxqp = proxqp
        valid = {
            name for name in dir(proxqp.dense.QP(1, 0, 0).settings) if not name.startswith("_")
        }
        unknown = sorted(set(self.options) - valid)
        if unknown:
            raise StrategyError(
                f"unknown proxqp settings {unknown}; valid: {', '.join(sorted(valid))}"
            )

    def _run(self, slot, P, q, C, lb, ub, warm):
        proxqp = self._proxqp
        box = C is None
        if warm:
            qp = self._slots[slot]
            qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            if box:
                qp.update(H=P, g=q, l_box=lb, u_box=ub)
            else:
                qp.update(H=P, g=q, C=C, lb=lb, ub=ub)
        else:
            d = q.shape[0]
            qp = proxqp.dense.QP(d, 0, 0 if box else C.shape[0], box)
            for key, value in self.options.items():
                setattr(qp.settings, key, value)
            qp.settings.initial_guess = proxqp.InitialGuess.NO_INITIAL_GUESS
            if box:
                qp.init(P, q, None, None, None, None, None, lb, ub)
            else:
                qp.init(P, q, None, None, C, lb, ub)
            if self.warm_start:
                self._slots[slot] = qp
        qp.solve()
        status = qp.results.info.status
        x = np.array(qp.results.x, dtype=float)
        if status != proxqp.QPSolverOutput.PROXQP_SOLVED:
            return x, f"status {status.name}", None
        return x, None, None


class _Discard:
    """A write-only sink for output the solvers print unconditionally."""

    def write(self, text: str) -> int:
        return len(text)

    def flush(self) -> None:
        pass


_DISCARD = _Discard()


def _upper_pattern(d: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows, columns and ``indptr`` of the full upper triangle of a ``(d, d)`` CSC matrix."""
    cols = np.concatenate([np.full(j + 1, j) for j in range(d)]) if d else np.zeros(0, int)
    rows = np.concatenate([np.arange(j + 1) for j in range(d)]) if d else np.zeros(0, int)
    indptr = np.concatenate(([0], np.cumsum(np.arange(1, d + 1))))
    return rows, cols, indptr


class OsqpBackend(QPBackend):
    """OSQP (ADMM): ``osqp.OSQP`` objects per slot with a dense sparsity pattern fixed at setup.

    Settings are OSQP's (``eps_abs``, ``eps_rel``, ``polishing``, ``max_iter``, ...). OSQP's own
    warm start (previous primal and dual iterates) is used in warm mode; ``update`` keeps the
    sparsity pattern of setup, so every entry of ``P``'s upper triangle and of ``C`` is stored
    explicitly, zeros included.
    """

    persistent = True

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        import osqp

        self._osqp = osqp
        self._patterns: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def _pattern(self, d: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if d not in self._patterns:
            self._patterns[d] = _upper_pattern(d)
        return self._patterns[d]

    def _run(self, slot, P, q, C, lb, ub, warm):
        d = q.shape[0]
        rows, cols, indptr = self._pattern(d)
        Px = P[rows, cols]
        Ax = np.ones(d) if C is None else np.asarray(C, dtype=float).ravel(order="F")
        if warm:
            solver = self._slots[slot]
            solver.update(Px=Px, q=q, Ax=Ax, lb=lb, ub=ub)
        else:
            P_csc = sp.csc_matrix((Px, rows, indptr), shape=(d, d))
            if C is None:
                A_csc = sp.identity(d, format="csc")
            else:
                m = C.shape[0]
                A_csc = sp.csc_matrix(
                    (Ax, np.tile(np.arange(m), d), np.arange(0, m * d + 1, m)), shape=(m, d)
                )
            solver = self._osqp.OSQP()
            settings = {"verbose": False, "warm_starting": self.warm_start, **self.options}
            solver.setup(P_csc, q, A_csc, lb, ub, **settings)
            if self.warm_start:
                self._slots[slot] = solver
        with contextlib.redirect_stdout(_DISCARD):  # OSQP prints "Polishing not needed" regardless
            result = solver.solve(raise_error=False)
        x = None if result.x is None else np.array(result.x, dtype=float)
        if result.info.status_val != self._osqp.SolverStatus.OSQP_SOLVED:
            return x, f"status {result.info.status!r}", None
        return x, None, None


class QpsolversBackend(QPBackend):
    """Any other backend through ``qpsolvers.solve_problem`` (stateless; no warm start).

    The two-sided rows become ``G = [C; -C]``, ``h = [ub; -lb]``; a box becomes ``lb``/``ub``.
    Settings are passed to the solver as keyword arguments (see qpsolvers' documentation of each
    solver); ``Solution.found`` is checked, and warnings of the wrapped solvers are silenced since
    their status is checked here.
    """

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        # active-set solvers with absolute tolerances are more accurate on the raw objective
        self.normalize_objective = self.solver not in ("quadprog", "highs")
        self._sparse = (
            self.solver in qpsolvers.sparse_solvers and self.solver not in qpsolvers.dense_solvers
        )

    def _run(self, slot, P, q, C, lb, ub, warm):
        if C is None:
            problem = qpsolvers.Problem(self._matrix(P), q, lb=lb, ub=ub)
        else:
            G = self._matrix(np.vstack((C, -C)))
            problem = qpsolvers.Problem(self._matrix(P), q, G, np.concatenate((ub, -lb)))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            solution = qpsolvers.solve_problem(problem, solver=self.solver, **self.options)
        x = None if solution.x is None else np.array(solution.x, dtype=float)
        if solution.found is False:
            extra = getattr(solution, "extras", {}) or {}
            status = extra.get("status", "")
            return x, f"no solution found{f' (status {status})' if status else ''}", None
        return x, None, None

    def _matrix(self, M: np.ndarray):
        return sp.csc_matrix(M) if self._sparse else M


_NATIVE: dict[str, type[QPBackend]] = {
    "daqp": DaqpBackend,
    "proxqp": ProxqpBackend,
    "osqp": OsqpBackend,
}


def make_backend(
    solver: object,
    options: Mapping[str, object] | None = None,
    warm_start: bool = True,
    feasibility_tol: float = FEASIBILITY_TOL,
    objective_tol: float = OBJECTIVE_TOL,
) -> QPBackend:
    """Validated backend for ``solver``: the native persistent one where there is one.

    ``options`` are merged over :data:`DEFAULT_SOLVER_OPTIONS` of that solver. The backend is
    probed once on a tiny problem, so that settings the solver rejects fail here.

    Raises
    ------
    StrategyError
        Unknown or uninstalled solver, options that are not a mapping, or settings the solver
        rejects.
    """
    name = check_solver(solver)
    if options is not None and not isinstance(options, Mapping):
        raise StrategyError(f"solver_options must be a mapping of settings, got {options!r}")
    merged = {**DEFAULT_SOLVER_OPTIONS.get(name, {}), **dict(options or {})}
    cls = _NATIVE.get(name, QpsolversBackend)
    backend = cls(name, merged, warm_start, feasibility_tol, objective_tol)
    backend.probe()
    return backend


#: Box widths ``upper - lower`` at most this (relative to ``1 + max|bound|``) mark a fixed joint.
FIXED_JOINT_TOL = 1e-12


def free_joints(lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Boolean mask, shape ``(n,)``, of the joints whose box has room (``upper > lower``).

    A joint with ``upper - lower <= FIXED_JOINT_TOL * (1 + max(|lower|, |upper|))`` is fixed at
    ``clip(0, lower, upper)``: the QP strategies give it no variable, since a zero-width box is a
    degenerate constraint for every solver.
    """
    scale = 1.0 + np.maximum(np.abs(lower), np.abs(upper))
    return (upper - lower) > FIXED_JOINT_TOL * scale


class QPStrategy(Strategy):
    """Base of the strategies that solve QPs through a :class:`QPBackend` (``hqp``, ``weighted``).

    Parameters
    ----------
    solver
        QP backend, one of :func:`installed_solvers` (daqp, proxqp, osqp, quadprog, clarabel,
        piqp, highs, scs where installed).
    solver_options
        Solver settings merged over :data:`DEFAULT_SOLVER_OPTIONS` (e.g. ``{"eps_abs": 1e-8}``).
    warm_start
        Reuse persistent solver objects between steps and warm-start them (daqp, proxqp, osqp);
        False solves every QP from scratch on a fresh object. Either way the answers are
        checked, and a rejected warm answer is re-solved cold.
    regularization
        ``eps`` of the tiny ``eps ||x||^2`` term [(task units / (rad/s))^2] that makes every QP
        strictly convex (daqp and quadprog need a positive definite Hessian).
    backend
        ``"numba"`` (compiled helper kernels around the solver calls) or ``"numpy"``; ``None``
        (default): the module default of :mod:`hqp_compare.kernels.backend`. Same results up to
        round-off; the QP solver is the same either way.
    """

    def __init__(
        self,
        solver: str = "daqp",
        solver_options: Mapping[str, object] | None = None,
        warm_start: bool = True,
        regularization: float = 1e-9,
        backend: str | None = None,
    ) -> None:
        if not isinstance(warm_start, bool):
            raise StrategyError(f"warm_start must be True or False, got {warm_start!r}")
        if backend is not None:
            try:
                resolve_backend(backend)
            except ValueError as exc:
                raise StrategyError(str(exc)) from None
        self.backend = backend
        self.regularization = check_positive("regularization", regularization)
        #: The QP backend (:class:`QPBackend`) behind ``solver``.
        self.qp = make_backend(solver, solver_options, warm_start)
        self._solver_options = dict(solver_options or {})

    @property
    def solver(self) -> str:
        """Name of the QP backend."""
        return self.qp.solver

    @property
    def warm_start(self) -> bool:
        """Whether solver objects persist and are warm-started between steps."""
        return self.qp.warm_start

    def reset(self) -> None:
        """Drop the persistent solver objects (called by the simulator before every run)."""
        self.qp.reset()

    def use_kernels(self) -> bool:
        """Whether this step runs the numba kernels (resolved now: the default may change)."""
        self.qp.use_kernels = use = resolve_backend(self.backend) == "numba"
        return use

    def params(self) -> dict[str, object]:
        params = {
            "solver": self.solver,
            "solver_options": self._solver_options,
            "warm_start": self.warm_start,
            "regularization": self.regularization,
        }
        if self.backend is not None:
            params["backend"] = self.backend
        return params


def eliminate_fixed_joints(
    problem: StepProblem,
) -> tuple[np.ndarray, np.ndarray, list[np.ndarray], list[np.ndarray]]:
    """Remove the fixed joints (:func:`free_joints`) from a problem.

    Returns
    -------
    free
        Mask of the free joints, shape ``(n,)``.
    x0
        ``clip(0, lower, upper)``, shape ``(n,)``: the fixed joints' values.
    jacobians, velocities
        ``J_k[:, free]`` and ``v_k - J_k[:, fixed] x0[fixed]`` per task.
    """
    lo, hi = problem.lower, problem.upper
    x0 = np.minimum(np.maximum(0.0, lo), hi)
    free = free_joints(lo, hi)
    if free.all():
        return free, x0, list(problem.jacobians), list(problem.velocities)
    fixed = ~free
    jacobians = [J[:, free] for J in problem.jacobians]
    velocities = [
        v - J[:, fixed] @ x0[fixed]
        for J, v in zip(problem.jacobians, problem.velocities, strict=True)
    ]
    return free, x0, jacobians, velocities
