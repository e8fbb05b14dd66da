"""``hqp-cvxpy``: the exact lexicographic cascade modelled in cvxpy -- the slow, independent oracle.

It solves the same cascade as ``hqp`` (``docs/strategies.md#hqp``) in a different way:
in the full joint space, with the higher levels held by explicit constraints instead of a null-space
parametrisation, no regularisation, the residual norm (not its square) as objective, and a conic
interior-point solver (CLARABEL by default) instead of a QP solver. For k = 1..p:

    r_k* = minimize_x  ||J_k x - v_k||_2
           subject to  lower <= x <= upper
                       held_j(x)            for j < k

with, by ``formulation``,

- ``"band"`` (default): the equality-fixing cascade ``J_j x = y_j*`` relaxed to the tiny band
  ``|J_j x - y_j*| <= tol (1 + ||y_j*||_inf)`` componentwise, ``y_j* = J_j x_j*``;
- ``"residual"``: the achieved-residual constraints ``||J_j x - v_j||_2 <= r_j* + tol (1 + r_j*)``.

Both keep every level above optimal up to ``tol``; as ``||J_k x - v_k||`` is strictly convex in
``y = J_k x`` their optimal sets coincide as ``tol -> 0``. A final level (``min_norm``) minimises
``||x||_2`` subject to every level's constraint. Joints with ``lower == upper`` become equalities.
Each level's data are divided by ``1 + ||v_k||_inf`` (huge task velocities would otherwise make
the interior point's feasibility tolerance, relative to the data, far too loose on the box).

Exactness. An interior point stops near, not at, the optimum, and in a lexicographic cascade a
tiny slack left at one level can buy a lot at the levels below. So every answer is refined by
:func:`polish_level`: its active bounds are fixed, the level is solved exactly on that face
(least squares, with the levels above as exact equalities ``E x = e``), and the result is kept
only with a KKT certificate (a small LP for the multipliers). ``last_certified`` lists, per level
of the last step, whether that worked; a certified level is exact to rounding, an uncertified one
to the solver's tolerance (the verification ignores levels below an uncertified one). A thin
band can make the interior point report "infeasible": the held constraints are then widened 100
and 10^4 times (the polish still uses the exact equalities).

The cvxpy problems are built once per shape (number of joints, task rows, fixed joints) as
DPP-parametrised problems and reused, so a level costs one conic solve (about 1-2 ms).

Inequality rows (``lo_k <= C_k x <= hi_k`` on a level) take another path, the same cascade
with a slack variable per row and the levels above held at their optimal slacks
(:mod:`.hqp_cvxpy_inequalities`, solved to tighter tolerances and not refined).

Fallback: a task level whose solver status is neither ``optimal`` nor a certified
``optimal_inaccurate`` after the widenings ends the cascade; the command keeps the levels solved
so far and ``failed=True``. If only the final minimum-norm level fails, the command is the last
task level's optimum (the task residuals are those of the exact cascade) and the step is not
reported failed.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import TYPE_CHECKING

import numpy as np

from ..problem import StepProblem, StepResult
from ..qp.certify import side_scales
from ..qp.tolerances import ACTIVE_TOLS
from .base import Strategy
from .fixed_joints import free_joints
from .hqp import level_label
from .hqp_cvxpy_inequalities import MIXED_CVXPY_OPTIONS, cvxpy_mixed_cascade
from .parameters import check_flag, check_positive, check_settings
from .registry import StrategyError, register_strategy
from .task_scaling import balanced

if TYPE_CHECKING:
    import cvxpy as cp

FORMULATIONS = ("band", "residual")

#: Settings of the conic solvers, tight enough for the oracle to be exact to ~1e-8.
DEFAULT_CVXPY_OPTIONS: dict[str, dict[str, object]] = {
    "CLARABEL": {"tol_gap_abs": 1e-8, "tol_gap_rel": 1e-8, "tol_feas": 1e-8, "tol_ktratio": 1e-6},
    "SCS": {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 100_000},
}


def conic_solvers() -> list[str]:
    """Installed cvxpy solvers that handle second-order cones (usable by ``hqp-cvxpy``)."""
    import cvxpy as cp  # slow to import (~1 s): on first use
    from cvxpy.reductions.solvers import defines

    installed = set(cp.installed_solvers())
    return sorted(
        name
        for name, solver in defines.SOLVER_MAP_CONIC.items()
        if name in installed and any(c.__name__ == "SOC" for c in solver.SUPPORTED_CONSTRAINTS)
    )


class _Cascade:
    """The parametrised cvxpy problems of one shape: one per level, plus the min-norm level."""

    def __init__(
        self,
        n: int,
        rows: tuple[int, ...],
        fixed: np.ndarray,
        formulation: str,
        has_lo: np.ndarray,
        has_hi: np.ndarray,
    ) -> None:
        import cvxpy as cp

        self.x = x = cp.Variable(n)
        self.lo = cp.Parameter(n)
        self.hi = cp.Parameter(n)
        self.J = [cp.Parameter((m, n)) for m in rows]
        self.v = [cp.Parameter(m) for m in rows]
        # an infinite bound is no constraint (the solver never sees an infinite number)
        lower = np.flatnonzero(~fixed & has_lo)
        upper = np.flatnonzero(~fixed & has_hi)
        fixed_idx = np.flatnonzero(fixed)
        box = []
        if lower.size:
            box.append(x[lower] >= self.lo[lower])
        if upper.size:
            box.append(x[upper] <= self.hi[upper])
        if fixed_idx.size:
            box += [x[fixed_idx] == self.lo[fixed_idx]]
        held: list[list[cp.Constraint]] = []
        if formulation == "band":
            self.y_lo = [cp.Parameter(m) for m in rows]
            self.y_hi = [cp.Parameter(m) for m in rows]
            for j in range(len(rows)):
                Jx = self.J[j] @ x
                held.append([Jx >= self.y_lo[j], Jx <= self.y_hi[j]])
        else:
            self.r = [cp.Parameter(nonneg=True) for _ in rows]
            for j in range(len(rows)):
                held.append([cp.norm2(self.J[j] @ x - self.v[j]) <= self.r[j]])
        self.levels = []
        for k in range(len(rows)):
            above = [c for j in range(k) for c in held[j]]
            objective = cp.Minimize(cp.norm2(self.J[k] @ x - self.v[k]))
            self.levels.append(cp.Problem(objective, box + above))
        every = [c for group in held for c in group]
        self.min_norm = cp.Problem(cp.Minimize(cp.norm2(x)), box + every)


#: Factors on ``tolerance`` tried in turn for the constraints holding the levels above.
WIDEN = (1.0, 1e2, 1e4)


def polish_level(
    x: np.ndarray,
    J: np.ndarray,
    v: np.ndarray,
    E: np.ndarray,
    e: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    fixed: np.ndarray | None = None,
) -> np.ndarray | None:
    """Exact, KKT-certified refinement of an interior-point answer ``x`` of one level.

    The level is ``min 1/2 ||J x - v||^2  s.t.  E x = e,  lo <= x <= hi`` (``E, e``: the stacked
    Jacobians and achieved velocities of the levels above). For each tolerance ``t`` of
    :data:`ACTIVE_TOLS`, the joints within ``t (1 + |b|)`` of a bound ``b`` are fixed there (set
    ``B``); the free joints ``F`` then solve the equality-constrained least squares on that face
    (null space of ``E_F`` by SVD), at the optimum nearest to ``x``; joints that this face optimum
    pushes out of the box are fixed at the bound they cross and the face is solved again (at most
    ``n`` times). The first candidate that lies in the box and satisfies the KKT conditions is
    returned (joints in ``fixed``, with ``lo == hi``, are equalities: any multiplier sign): some
    ``lambda`` must give

        g_F + E_F' lambda = 0,    mu_B = -(g_B + E_B' lambda) >= 0 at upper bounds, <= 0 at lower,

    with ``g = J'(J x - v)``, to ``1e-8 (1 + ||g||)``; ``lambda`` is found by a small LP (HiGHS),
    as it is not unique when the active rows are dependent. The KKT conditions are sufficient for
    this convex problem, so a returned point is a certified optimum of the exact level.

    Returns
    -------
    numpy.ndarray or None
        The certified optimum, shape ``(n,)``, or None if no candidate could be certified.
    """
    s_lo, s_hi = side_scales(lo, hi)  # per side, finite sides only (never active otherwise)
    e_tol = 1e-9 * (1.0 + float(np.max(np.abs(e), initial=0.0)))
    tried: set[bytes] = set()
    for t in ACTIVE_TOLS:
        at_lo = x - lo <= t * s_lo
        at_hi = (hi - x <= t * s_hi) & ~at_lo
        for _ in range(x.shape[0] + 1):
            key = np.concatenate((at_lo, at_hi)).tobytes()
            if key in tried:
                break
            tried.add(key)
            candidate, below, above = _face_optimum(x, J, v, E, e, lo, hi, at_lo, at_hi, e_tol)
            if candidate is not None:
                if _kkt_holds(candidate, J, v, E, at_lo, at_hi, fixed):
                    return candidate
                break
            if not (below.any() or above.any()):
                break
            at_lo, at_hi = at_lo | below, at_hi | above  # fix the joints the face pushed out
    return None


def _face_optimum(x, J, v, E, e, lo, hi, at_lo, at_hi, e_tol):
    """Optimum of the level on the face ``x_B = bounds`` nearest to ``x``, if it is in the box.

    Returns ``(x_face or None, below, above)``: ``below``/``above`` mark the joints the face
    optimum pushes below/above their bounds (then ``x_face`` is None).

    From ``x`` (with ``x_B`` set to the bounds), the free joints are moved by the minimum-norm
    correction onto ``E_F x_F = e_F``, then by the minimum-norm least-squares step within the null
    space of ``E_F``: among the (possibly many) optima of the face, the one nearest to the
    interior-point answer, which is in the box when the face is right.
    """
    B = at_lo | at_hi
    F = ~B
    x = np.where(at_lo, lo, np.where(at_hi, hi, x))
    e_F = e - E[:, B] @ x[B]
    r = v - J[:, B] @ x[B]
    E_F, J_F = E[:, F], J[:, F]
    xF = x[F]
    n_free = xF.shape[0]
    if E_F.shape[0] and n_free:
        U, s, Vt = np.linalg.svd(E_F, full_matrices=True)
        rho = int(np.count_nonzero(s > 1e-10 * max(1.0, float(s[0]))))
        xF = xF + Vt[:rho].T @ ((U[:, :rho].T @ (e_F - E_F @ xF)) / s[:rho])
        N = Vt[rho:].T
    else:
        N = np.eye(n_free)
    none = np.zeros(x.shape[0], dtype=bool)
    if np.max(np.abs(E_F @ xF - e_F), initial=0.0) > e_tol:
        return None, none, none  # this face cannot meet the levels above
    if N.shape[1]:
        # minimum-norm least squares, rank decided relative to ||J|| (not to J_F N itself: a
        # level the levels above determine has J_F N ~ 1e-16, which must count as zero)
        U, s, Vt = np.linalg.svd(J_F @ N, full_matrices=False)
        keep = s > 1e-10 * max(1.0, float(np.abs(J).max(initial=0.0)))
        w = Vt[keep].T @ ((U[:, keep].T @ (r - J_F @ xF)) / s[keep])
        xF = xF + N @ w
    x[F] = xF
    s_lo, s_hi = side_scales(lo, hi)
    below, above = x < lo - 1e-12 * s_lo, x > hi + 1e-12 * s_hi
    if below.any() or above.any():
        return None, below, above
    return np.clip(x, lo, hi), none, none


def _kkt_holds(x, J, v, E, at_lo, at_hi, fixed=None) -> bool:
    """True if some ``lambda`` satisfies the KKT conditions of :func:`polish_level` at ``x``.

    Joints in ``fixed`` (``lower == upper``) are equalities: their multipliers have any sign.
    """
    from scipy.optimize import linprog

    g = J.T @ (J @ x - v)
    tol = 1e-8 * (1.0 + float(np.linalg.norm(g)))
    B = at_lo | at_hi
    F = ~B
    if fixed is not None:
        at_lo, at_hi = at_lo & ~fixed, at_hi & ~fixed
    if E.shape[0] == 0:
        mu = -g
        return bool(
            np.all(np.abs(g[F]) <= tol) and np.all(mu[at_hi] >= -tol) and np.all(mu[at_lo] <= tol)
        )
    # |g_F + E_F' lam| <= tol ; -(g_j + E_j' lam) >= -tol at upper ; <= tol at lower
    rows = [E[:, F].T, -E[:, F].T, E[:, at_hi].T, -E[:, at_lo].T]
    rhs = [tol - g[F], tol + g[F], tol - g[at_hi], tol + g[at_lo]]
    A_ub = np.vstack(rows)
    b_ub = np.concatenate(rhs)
    if A_ub.shape[0] == 0:
        return True
    result = linprog(
        np.zeros(E.shape[0]), A_ub=A_ub, b_ub=b_ub, bounds=(None, None), method="highs"
    )
    return bool(result.status == 0)


@register_strategy
class HQPCvxpy(Strategy):
    """The exact HQP cascade in cvxpy with a conic solver: the independent oracle of the tests.

    Parameters
    ----------
    solver
        cvxpy solver handling second-order cones: one of :func:`conic_solvers` (default
        ``"CLARABEL"``).
    formulation
        How the levels above are held: ``"band"`` (``|J_j x - y_j*| <= tol``, default) or
        ``"residual"`` (``||J_j x - v_j|| <= r_j* + tol``).
    tolerance
        ``tol`` of the held constraints, relative to ``1 + ||y_j*||_inf`` (band) or ``1 + r_j*``
        (residual); default 1e-8.
    min_norm
        Add the final minimum-norm level (default True).
    solver_options
        Solver settings merged over :data:`DEFAULT_CVXPY_OPTIONS`.
    """

    name = "hqp-cvxpy"
    description = "exact HQP cascade modelled in cvxpy (conic solver): slow oracle for checks"
    strict_priority = True
    handles_inequalities = True

    def __init__(
        self,
        solver: str = "CLARABEL",
        formulation: str = "band",
        tolerance: float = 1e-8,
        min_norm: bool = True,
        solver_options: Mapping[str, object] | None = None,
    ) -> None:
        choices = conic_solvers()
        if solver not in choices:
            raise StrategyError(
                f"hqp-cvxpy needs a conic cvxpy solver; got {solver!r}, installed: "
                f"{', '.join(choices) or 'none'}"
            )
        if formulation not in FORMULATIONS:
            raise StrategyError(
                f"formulation must be one of {', '.join(FORMULATIONS)}, got {formulation!r}"
            )
        check_flag("min_norm", min_norm)
        self._solver_options = check_settings("solver_options", solver_options)
        self.solver = solver
        self.formulation = formulation
        self.tolerance = check_positive("tolerance", tolerance)
        self.min_norm = min_norm
        self.options = {**DEFAULT_CVXPY_OPTIONS.get(solver, {}), **self._solver_options}
        self._cache: dict[tuple, _Cascade] = {}

    def params(self) -> dict[str, object]:
        return {
            "solver": self.solver,
            "formulation": self.formulation,
            "tolerance": self.tolerance,
            "min_norm": self.min_norm,
            "solver_options": self._solver_options,
        }

    def _cascade(self, problem: StepProblem, fixed: np.ndarray) -> _Cascade:
        rows = tuple(J.shape[0] for J in problem.jacobians)
        has_lo, has_hi = problem.lower > -np.inf, problem.upper < np.inf
        key = (problem.n, rows, fixed.tobytes(), has_lo.tobytes(), has_hi.tobytes())
        cascade = self._cache.get(key)
        if cascade is None:
            cascade = self._cache[key] = _Cascade(
                problem.n, rows, fixed, self.formulation, has_lo, has_hi
            )
        return cascade

    def solve(self, problem: StepProblem) -> StepResult:
        if problem.has_inequalities:  # slacks per row (:mod:`.hqp_cvxpy_inequalities`)
            return self._solve_mixed(problem)
        problem, _ = balanced(problem)  # huge tasks rescaled as a whole: the same minimisers
        lo, hi = problem.lower, problem.upper
        n = problem.n
        fixed = ~free_joints(lo, hi)
        c = self._cascade(problem, fixed)
        x = np.clip(np.zeros(n), lo, hi)
        lo_eff, hi_eff = np.where(fixed, x, lo), np.where(fixed, x, hi)
        # parameters must be finite: an infinite entry is in no constraint (see _Cascade)
        c.lo.value = np.where(lo_eff > -np.inf, lo_eff, 0.0)
        c.hi.value = np.where(hi_eff < np.inf, hi_eff, 0.0)
        self._box = (lo_eff, hi_eff)
        for k, (J, v) in enumerate(zip(problem.jacobians, problem.velocities, strict=True)):
            scale = 1.0 + float(np.abs(v).max(initial=0.0))
            c.J[k].value = J / scale  # level k in units of its velocity: O(1) solver data
            c.v[k].value = v / scale
        levels = list(zip(problem.jacobians, problem.velocities, c.levels, strict=True))
        if self.min_norm:
            levels.append((np.eye(n), np.zeros(n), c.min_norm))
        ys: list[np.ndarray] = []
        self.last_certified: list[bool] = []
        for k, (J, v, prob) in enumerate(levels):
            E = np.vstack(problem.jacobians[:k]) if k else np.zeros((0, n))
            e = np.concatenate(ys) if k else np.zeros(0)
            x_k, failure = self._solve_level(k, prob, c, J, v, E, e, ys, problem, fixed)
            if x_k is None and k == problem.num_tasks:
                break  # only the tie-break failed: the task levels are solved
            if x_k is None:
                return StepResult(
                    qdot=x,
                    failed=True,
                    message=f"hqp-cvxpy: {self.solver} {failure} at {level_label(problem, k)}; "
                    "the command keeps the levels above",
                )
            x = x_k
            if k < problem.num_tasks:
                ys.append(J @ x)
        return StepResult(qdot=x)

    def _solve_mixed(self, problem: StepProblem) -> StepResult:
        """The cascade with inequality rows (:func:`cvxpy_mixed_cascade`)."""
        options = {**MIXED_CVXPY_OPTIONS.get(self.solver, {}), **self._solver_options}
        result, self.last_certified, failure = cvxpy_mixed_cascade(
            problem, self.solver, options, self.tolerance, self.min_norm
        )
        k = len(self.last_certified)
        if not failure or k >= problem.num_tasks:
            return result
        return StepResult(qdot=result.qdot, failed=True,
                          message=f"hqp-cvxpy: {failure} at {level_label(problem, k)}; "
                          "the command keeps the levels above")  # fmt: skip

    def _hold(self, c: _Cascade, k: int, y: np.ndarray, v: np.ndarray, widen: float) -> None:
        """Set the parameters that keep level ``k`` at its achieved velocity ``y``.

        The parameters are in the level's scaled units (``J / s``, ``v / s``,
        ``s = 1 + ||v||_inf``), as set in :meth:`solve`.
        """
        tol = self.tolerance * widen
        scale = 1.0 + float(np.abs(v).max(initial=0.0))
        if self.formulation == "band":
            band = tol * (1.0 + float(np.max(np.abs(y), initial=0.0)))
            c.y_lo[k].value = (y - band) / scale
            c.y_hi[k].value = (y + band) / scale
        else:
            r = float(np.linalg.norm(y - v))
            c.r[k].value = (r + tol * (1.0 + r)) / scale

    def _solve_level(
        self,
        k: int,
        prob: cp.Problem,
        c: _Cascade,
        J: np.ndarray,
        v: np.ndarray,
        E: np.ndarray,
        e: np.ndarray,
        ys: list[np.ndarray],
        problem: StepProblem,
        fixed: np.ndarray,
    ) -> tuple[np.ndarray | None, str]:
        """One level: the interior-point answer, polished and certified where possible.

        The held constraints of the levels above are tried with ``tol`` times 1, 1e2 and 1e4 (a
        thin band can make the interior point report "infeasible"); the polish always uses the
        exact ``E x = e``. Accepted: the first certified polish of an ``optimal`` or
        ``optimal_inaccurate`` answer, else an ``optimal`` answer of the first try as it is
        (clipped to the box; recorded as uncertified in ``last_certified``). Anything else is a
        failure, described by the returned string.
        """
        import cvxpy as cp

        fallback, failure = None, ""
        for widen in WIDEN:
            for j in range(k):
                self._hold(c, j, ys[j], problem.velocities[j], widen)
            try:
                with warnings.catch_warnings():  # "solution may be inaccurate": checked below
                    warnings.simplefilter("ignore")
                    prob.solve(solver=self.solver, **self.options)
            except Exception as exc:  # cvxpy.SolverError and numerical trouble
                failure = failure or f"raised {type(exc).__name__}: {exc}"
                continue
            status = prob.status
            x = c.x.value
            if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
                failure = failure or f"status {status!r}"
                continue
            if x is None or not np.all(np.isfinite(x)):
                failure = failure or f"status {status!r} without a finite solution"
                continue
            x = np.asarray(x, dtype=float)
            exact = polish_level(x, J, v, E, e, *self._box, fixed)
            if exact is not None:
                self.last_certified.append(True)
                return exact, ""
            if status == cp.OPTIMAL and widen == 1.0:
                fallback = np.clip(x, *self._box)
            failure = failure or f"status {status!r} and no KKT certificate for a polished answer"
            if fallback is None and k == 0:
                break  # nothing is held at level 1: widening changes nothing
        self.last_certified.append(False)
        if fallback is not None:
            return fallback, ""
        return None, failure
