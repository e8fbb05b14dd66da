"""Exact, KKT-certified refinement of approximate QP answers (:func:`polish`), the primal
active-set method behind it, and the non-negative least-squares certificate."""

from __future__ import annotations

import numpy as np

from ..kernels.tolerances import RANK_TOL
from ..linalg import lapack
from .certify import certify, side_scales
from .tolerances import ACTIVE_TOLS, CERTIFICATE_SLACK, KKT_TOL


def _kkt_on_working_set(
    P: np.ndarray,
    q: np.ndarray,
    C: np.ndarray | None,
    lb: np.ndarray,
    ub: np.ndarray,
    active: np.ndarray,
) -> np.ndarray | None:
    """Exact optimum on a linearly independent working set, if its multipliers certify it.

    ``active`` holds +1 (upper bound active), -1 (lower) or 0 per constraint row. Solves
    ``[[P, C_A'], [C_A, 0]] [z; lam_A] = [-q; b_A]`` and checks feasibility, stationarity (the
    solve's rounding), complementarity and the multipliers' signs with
    :func:`~.certify.certify`.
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
    _, _, sol, info = lapack().dgesv(K, np.concatenate((-q, b)))
    if info != 0 or not np.isfinite(sol).all():
        return None
    lam = np.zeros(active.shape[0])
    lam[idx] = sol[d:]
    z = sol[:d]
    return z if certify(z, lam, C, lb, ub, P, q) else None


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

    With a solver's multipliers ``lam`` (daqp's convention, see :func:`~.certify.certify`; an
    active-set solver's working set has independent rows), ``z`` is returned as it is if
    :func:`~.certify.certify` accepts it, else the KKT system of that working set, plus the rows
    ``z`` violates, is solved directly and certified.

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
    start). The first ``z*`` that is feasible (to ``CERTIFICATE_SLACK``, relative) and satisfies
    the KKT conditions -- some ``mu >= 0`` with ``P z* + q + sum_i mu_i sigma_i C_i' = 0``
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
        if certify(z, lam, C, lb, ub, P, q):
            return z
        # the working set, plus the rows the solver left violated (daqp's primal_tol)
        Cz = z if C is None else C @ z
        s_lo, s_hi = side_scales(lb, ub)
        active = np.sign(lam)
        active[(active == 0) & (Cz > ub + CERTIFICATE_SLACK * s_hi)] = 1
        active[(active == 0) & (Cz < lb - CERTIFICATE_SLACK * s_lo)] = -1
        if active.any():
            z_new = _kkt_on_working_set(P, q, C, lb, ub, active)
            if z_new is not None:
                return z_new
    d = z.shape[0]
    Cz = z if C is None else C @ z
    s_lo, s_hi = side_scales(lb, ub)
    slack = (CERTIFICATE_SLACK * s_lo, CERTIFICATE_SLACK * s_hi)
    tried: set[bytes] = set()
    for t in (*ACTIVE_TOLS, -np.inf):  # -inf: start from no active constraint at all
        at_lo = Cz - lb <= t * s_lo
        at_hi = (ub - Cz <= t * s_hi) & ~at_lo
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


def _primal_active_set(
    z: np.ndarray,
    P: np.ndarray,
    q: np.ndarray,
    C: np.ndarray | None,
    lb: np.ndarray,
    ub: np.ndarray,
    slack: tuple[np.ndarray, np.ndarray],
    max_iter: int | None = None,
) -> np.ndarray | None:
    """Textbook primal active-set method from a feasible ``z``; the certified optimum or None.

    Working set ``W``: the rows on a bound at ``z``. Each iteration solves the equality problem on
    ``W`` (as in :func:`_face_optimum`, without the feasibility test) and moves toward its
    optimum until a row outside ``W`` blocks (that row joins ``W``); at the face optimum, the row
    with the most negative multiplier leaves ``W``, or the point is returned if the KKT conditions
    hold (:func:`_nnls_certificate`). At most ``max_iter`` (default ``10 (m + d)``) iterations.
    """
    d = q.shape[0]
    Cz = z if C is None else C @ z
    at_lo = Cz - lb <= slack[0]
    at_hi = (ub - Cz <= slack[1]) & ~at_lo
    wide = (1e3 * slack[0], 1e3 * slack[1])
    for _ in range(max_iter or 10 * (lb.shape[0] + d)):
        target = _face_point(P, q, C, lb, ub, at_lo, at_hi, wide)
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


def _face_point(
    P: np.ndarray,
    q: np.ndarray,
    C: np.ndarray | None,
    lb: np.ndarray,
    ub: np.ndarray,
    at_lo: np.ndarray,
    at_hi: np.ndarray,
    consistency: tuple[np.ndarray, np.ndarray],
) -> np.ndarray | None:
    """Minimiser of ``f`` on the face ``C_A z = b_A`` (``A``: the rows ``at_lo | at_hi``, at
    those bounds), or None if the rows miss ``b_A`` by more than ``consistency`` (per row, for
    the lower and the upper sides) or the Hessian restricted to the face is singular.

    Through the SVD ``C_A = U S V'`` of rank ``rho`` (rank by ``RANK_TOL``):
    ``z_p = V_rho S_rho^{-1} U_rho' b_A``, ``N = V[:, rho:]``,
    ``z = z_p - N (N'PN)^{-1} N'(P z_p + q)``.
    """
    d = q.shape[0]
    act = at_lo | at_hi
    if act.any():
        rows = np.eye(d)[act] if C is None else C[act]
        b = np.where(at_lo, lb, ub)[act]
        U, s, Vt = np.linalg.svd(rows, full_matrices=True)
        rho = int(np.count_nonzero(s > RANK_TOL * max(1.0, float(s[0]))))
        z = Vt[:rho].T @ ((U[:, :rho].T @ b) / s[:rho])
        tol = np.where(at_lo, consistency[0], consistency[1])[act]
        if np.any(np.abs(rows @ z - b) > tol):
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


def _face_optimum(
    P: np.ndarray,
    q: np.ndarray,
    C: np.ndarray | None,
    lb: np.ndarray,
    ub: np.ndarray,
    at_lo: np.ndarray,
    at_hi: np.ndarray,
    slack: tuple[np.ndarray, np.ndarray],
) -> tuple[np.ndarray | None, np.ndarray, np.ndarray]:
    """Optimum on the face ``C_A z = b_A``: ``(z, none, none)`` if feasible, else
    ``(None, below, above)`` with the rows it pushes below / above their bounds (``none``, too,
    for an inconsistent active set, which is not a face of the feasible set)."""
    none = np.zeros(lb.shape[0], dtype=bool)
    z = _face_point(P, q, C, lb, ub, at_lo, at_hi, slack)
    if z is None:
        return None, none, none
    Cz = z if C is None else C @ z
    below, above = Cz < lb - slack[0], Cz > ub + slack[1]
    if below.any() or above.any():
        return None, below, above
    return z, none, none


def _nnls_certificate(
    z: np.ndarray,
    P: np.ndarray,
    q: np.ndarray,
    C: np.ndarray | None,
    at_lo: np.ndarray,
    at_hi: np.ndarray,
) -> int | None:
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
    from scipy.optimize import nnls  # scipy.optimize is slow to import: on first use

    _, residual = nnls(G, -g)
    if residual <= tol:
        return None
    mu = np.linalg.lstsq(G, -g, rcond=None)[0]
    return int(idx[int(np.argmin(mu))])
