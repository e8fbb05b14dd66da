"""Compiled (numba) kernels: the analytic strategies, SNS / Opt-SNS and the CLIK step.

Backends
--------
Each accelerated computation exists twice: the pure-numpy reference (the strategy modules,
:mod:`hqp_compare.strategies.projection` and :mod:`~hqp_compare.strategies.sns`, and the tasks
of :mod:`hqp_compare.kinematics`) and a numba kernel here, equal to it up to floating-point
round-off (``tests/test_compiled.py`` checks both on random and degenerate problems):

- :func:`projection_solve`: the contributions ``qdot_k`` (augmented or successive projection)
  and the combination of ``unconstrained``, ``clip``, ``uniform`` or ``alpha``, in one call;
- :func:`sns_solve`: ``sns`` and ``sns-optimal``, a line-by-line port of
  :mod:`hqp_compare.strategies.sns` (same states, tolerances and decisions);
- :func:`clik_step`: the simulator's task evaluation (shared forward kinematics of every task)
  and per-step bookkeeping.

Which one runs is chosen by

- the ``backend`` parameter of a strategy (``"numba"`` or ``"numpy"``; ``None``, the default:
  the module default below), and
- the module default: :func:`set_backend`, the context manager :func:`use_backend`, or the
  environment variable ``HQP_COMPARE_BACKEND`` (read at import, so spawned worker processes
  inherit it); ``"numba"`` when numba is importable, else ``"numpy"``.

The kernels call no LAPACK: singular value decompositions are one-sided (Hestenes) Jacobi
rotations, which on the small, short-and-wide matrices of task-priority IK (a few rows, ``n``
columns) take a fraction of a microsecond per task, and converge in one sweep on already
orthogonal inputs (a posture task restricted to a null space, orthogonalised by columns).
Singular values and subspaces agree with LAPACK's to round-off; rank and damping decisions use
the reference's tolerances. Per-step results that are pure round-off in both backends (e.g. the
``alpha`` scale of a contribution with no freedom left) may differ.

Compilation
-----------
Kernels compile lazily on their first call and are cached on disk (``cache=True``), so that
later processes (the runner's spawned workers included) load them instead of compiling: see
:func:`warm_up` for the costs. numba looks for a writable cache directory (``NUMBA_CACHE_DIR``,
``__pycache__`` next to this file, its user-wide cache directory); where there is none the
kernels are compiled in every process instead. Editing this file invalidates the cache.
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Iterator

import numpy as np

from .errors import BackendError

try:  # numba is optional: without it everything runs on the numpy reference path
    import numba

    NUMBA_AVAILABLE = True
except ImportError:  # pragma: no cover - exercised only where numba is not installed
    numba = None
    NUMBA_AVAILABLE = False

BACKENDS = ("numba", "numpy")

_default_backend = "numba" if NUMBA_AVAILABLE else "numpy"


def _check_backend(name: str) -> str:
    if name not in BACKENDS:
        raise BackendError(f"backend must be one of {BACKENDS}, got {name!r}")
    if name == "numba" and not NUMBA_AVAILABLE:
        raise BackendError("backend 'numba' needs numba: pip install numba (or use 'numpy')")
    return name


def _env_backend() -> str:
    name = os.environ.get("HQP_COMPARE_BACKEND", "").strip().lower()
    if not name:
        return _default_backend
    if name == "numba" and not NUMBA_AVAILABLE:
        return "numpy"  # asked for but not installed: the reference path still works
    return _check_backend(name)


_default_backend = _env_backend()


def get_backend() -> str:
    """The module-default backend, ``"numba"`` or ``"numpy"``."""
    return _default_backend


def set_backend(name: str) -> None:
    """Set the module-default backend (``"numba"`` or ``"numpy"``) for this process."""
    global _default_backend
    _default_backend = _check_backend(name)


@contextlib.contextmanager
def use_backend(name: str) -> Iterator[None]:
    """Run a block with another module-default backend, e.g. ``with use_backend("numpy"):``."""
    global _default_backend
    previous = _default_backend
    _default_backend = _check_backend(name)
    try:
        yield
    finally:
        _default_backend = previous


def resolve_backend(name: str | None) -> str:
    """A strategy's ``backend`` parameter, validated; ``None`` means the module default."""
    return _default_backend if name is None else _check_backend(name)


def _jit(fn, internal: bool = False):
    """``numba.njit`` with the on-disk cache and numpy's floating-point semantics; ``internal``
    kernels are called from other kernels only (no Python wrapper: faster to compile)."""
    if not NUMBA_AVAILABLE:
        return fn
    options = {"nogil": True, "error_model": "numpy"}
    if internal:
        options.update(no_cpython_wrapper=True, no_cfunc_wrapper=True)
    try:
        return numba.njit(cache=True, **options)(fn)
    except RuntimeError:  # no writable cache location: compile in every process instead
        return numba.njit(cache=False, **options)(fn)


# ---------------------------------------------------------------------------- constants
#: Must equal :data:`hqp_compare.linalg.RANK_TOL` and
#: :data:`hqp_compare.strategies.projection.BOX_ROUNDOFF` (checked in the tests).
RANK_TOL = 1e-10
BOX_ROUNDOFF = 1e-12
_EPS = 2.220446049250313e-16
#: Jacobi sweeps before giving up (quadratic convergence: ~3-6 are used).
_MAX_SWEEPS = 60

#: Status codes returned by the kernels.
OK, BOX_FAILED, NO_CONVERGENCE = 0, 1, 2
#: Projection and combination codes of :func:`projection_solve`.
AUGMENTED, SUCCESSIVE = 0, 1
UNCONSTRAINED, CLIP, UNIFORM, ALPHA = 0, 1, 2, 3
#: Task kinds of :func:`clik_step`.
POSITION, ORIENTATION, POSTURE = 0, 1, 2


# ---------------------------------------------------------------------------- Jacobi SVD


def row_dot(W, i, j):
    """``W_i . W_j`` with four partial sums (the loop is latency-bound otherwise)."""
    L = W.shape[1]
    c0 = 0.0
    c1 = 0.0
    c2 = 0.0
    c3 = 0.0
    t = 0
    while t + 4 <= L:
        c0 += W[i, t] * W[j, t]
        c1 += W[i, t + 1] * W[j, t + 1]
        c2 += W[i, t + 2] * W[j, t + 2]
        c3 += W[i, t + 3] * W[j, t + 3]
        t += 4
    while t < L:
        c0 += W[i, t] * W[j, t]
        t += 1
    return (c0 + c1) + (c2 + c3)


def jacobi_rows(W, r, G, g):
    """Orthogonalise rows ``0..r-1`` of ``W`` in place by one-sided Jacobi plane rotations.

    Each rotation of rows ``i, j`` is applied to rows ``i, j`` of ``G[:, :g]`` too (``g = 0``: no
    accumulation). With ``G = I`` on entry, ``A = G.T @ W`` on exit for the input ``A``, with the
    rows of ``W`` mutually orthogonal: ``A = sum_i G_i (x) W_i`` is a singular value
    decomposition with ``s_i = |W_i|``, ``u_i = G_i``, ``v_i = W_i / s_i``.

    A row whose squared norm falls under ``(eps |A|_F)^2 / 100`` is round-off (a dependent row of
    a rank-deficient ``A``): it is left alone, not rotated towards orthogonality it cannot reach.

    Returns the number of sweeps, or -1 without convergence (non-finite input).
    """
    L = W.shape[1]
    tol = _EPS * max(1.0, math.sqrt(L))
    norm2 = np.empty(max(r, 1))  # squared row norms, recomputed when a row rotates
    fro2 = 0.0
    for i in range(r):
        norm2[i] = row_dot(W, i, i)
        fro2 += norm2[i]
    if not fro2 < math.inf:
        return -1
    tiny = 1e-2 * _EPS * _EPS * fro2
    for sweep in range(_MAX_SWEEPS):
        rotated = False
        for i in range(r - 1):
            for j in range(i + 1, r):
                a = norm2[i]
                b = norm2[j]
                if a <= tiny or b <= tiny:
                    continue
                c = row_dot(W, i, j)
                if c == 0.0 or abs(c) <= tol * math.sqrt(a) * math.sqrt(b):
                    continue
                rotated = True
                zeta = (b - a) / (2.0 * c)
                if abs(zeta) > 1e150:
                    tn = 0.5 / zeta
                else:
                    tn = math.copysign(1.0, zeta) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                cs = 1.0 / math.sqrt(1.0 + tn * tn)
                sn = cs * tn
                for t in range(L):
                    wi = W[i, t]
                    wj = W[j, t]
                    W[i, t] = cs * wi - sn * wj
                    W[j, t] = sn * wi + cs * wj
                for t in range(g):
                    gi = G[i, t]
                    gj = G[j, t]
                    G[i, t] = cs * gi - sn * gj
                    G[j, t] = sn * gi + cs * gj
                norm2[i] = row_dot(W, i, i)
                norm2[j] = row_dot(W, j, j)
        if not rotated:
            return sweep + 1
    return -1


def row_norms(W, r, s):
    """``s[i] = |W_i|`` for the first ``r`` rows."""
    L = W.shape[1]
    for i in range(r):
        acc = 0.0
        for t in range(L):
            acc += W[i, t] * W[i, t]
        s[i] = math.sqrt(acc)


def order_desc(s, r, order):
    """``order[:r]``: indices of ``s[:r]`` by decreasing value (stable insertion sort)."""
    for i in range(r):
        order[i] = i
    for i in range(1, r):
        key = order[i]
        j = i - 1
        while j >= 0 and s[order[j]] < s[key]:
            order[j + 1] = order[j]
            j -= 1
        order[j + 1] = key


def pinv_factors(A, m, damping, threshold, F, G, s, order):
    """Damped pseudo-inverse of ``A[:m]`` (shape ``(m, n)``) as factors.

    On exit ``A^# x = F[:m].T @ (G[:m, :m] @ x)``: ``G = U^T`` and ``F_i = v_i inv_i`` with
    ``inv_i = s_i / (s_i^2 + lambda^2)`` and the variable damping ``lambda`` of
    :func:`hqp_compare.linalg.damped_pinv` (decided on the ``min(m, n)``-th singular value);
    with ``lambda = 0``, singular values under ``RANK_TOL * max(1, s_max)`` are dropped.
    Returns the status (``OK`` or ``NO_CONVERGENCE``).
    """
    n = A.shape[1]
    for i in range(m):
        for t in range(n):
            F[i, t] = A[i, t]
        for t in range(m):
            G[i, t] = 0.0
        G[i, i] = 1.0
    if m == 0:
        return OK
    if jacobi_rows(F, m, G, m) < 0:
        return NO_CONVERGENCE
    row_norms(F, m, s)
    order_desc(s, m, order)
    k = min(m, n)
    s_max = s[order[0]]
    s_min = s[order[k - 1]]
    lam2 = (1.0 - (s_min / threshold) ** 2) * damping**2 if s_min < threshold else 0.0
    cut = RANK_TOL * max(1.0, s_max)
    for p in range(m):
        i = order[p]
        si = s[i]
        inv = 0.0
        if p < k:
            denom = si * si + lam2
            if denom > 0.0:
                inv = si / denom
            if lam2 == 0.0 and si <= cut:
                inv = 0.0
        coef = inv / si if inv != 0.0 else 0.0
        for t in range(n):
            F[i, t] *= coef
    return OK


def apply_factors(F, G, m, x, out, tmp):
    """``out = F[:m].T @ (G[:m, :m] @ x)`` (``tmp``: work vector of length >= m)."""
    n = F.shape[1]
    for i in range(m):
        acc = 0.0
        for t in range(m):
            acc += G[i, t] * x[t]
        tmp[i] = acc
    for t in range(n):
        out[t] = 0.0
    for i in range(m):
        c = tmp[i]
        if c != 0.0:
            for t in range(n):
                out[t] += F[i, t] * c


def null_basis_update(S, rs, B, s, order):
    """Re-orthogonalise the stack ``S[:rs]`` and write its row-space basis into ``B``.

    Returns the rank (rows of ``B`` used: ``v_i`` with ``s_i > RANK_TOL * max(1, s_max)``), or
    -1 without convergence.
    """
    n = S.shape[1]
    if rs == 0:
        return 0
    if jacobi_rows(S, rs, S, np.int64(0)) < 0:  # g = 0 (not a literal: one specialisation)
        return -1
    row_norms(S, rs, s)
    s_max = 0.0
    for i in range(rs):
        s_max = max(s_max, s[i])
    cut = RANK_TOL * max(1.0, s_max)
    order_desc(s, rs, order)
    rank = np.int64(0)
    for p in range(rs):
        i = order[p]
        if s[i] > cut:
            inv = 1.0 / s[i]
            for t in range(n):
                B[rank, t] = S[i, t] * inv
            rank += 1
    return rank


def project_out(B, rb, x):
    """``x <- (I - B[:rb].T B[:rb]) x`` in place (orthonormal rows ``B``)."""
    n = B.shape[1]
    for i in range(rb):
        c = 0.0
        for t in range(n):
            c += B[i, t] * x[t]
        if c != 0.0:
            for t in range(n):
                x[t] -= B[i, t] * c


# ---------------------------------------------------------------------------- box helpers


def max_scale(u, lo, hi):
    """:func:`hqp_compare.linalg.max_feasible_scale`: largest ``beta`` in ``(0, 1]`` with
    ``lo <= beta u <= hi``, or 0."""
    h_min = math.inf
    l_max = -math.inf
    found = False
    for j in range(u.shape[0]):
        uj = u[j]
        if uj > 0.0:
            h = hi[j] / uj
            lw = lo[j] / uj
        elif uj < 0.0:
            h = lo[j] / uj
            lw = hi[j] / uj
        else:
            if lo[j] > 0.0 or hi[j] < 0.0:
                return 0.0
            continue
        found = True
        h_min = min(h_min, h)
        l_max = max(l_max, lw)
    beta_max = min(1.0, h_min) if found else 1.0
    beta_min = l_max if found else -math.inf
    if beta_max <= 0.0 or beta_max < beta_min:
        return 0.0
    return beta_max


def roundoff_slack(lower, upper):
    """:func:`hqp_compare.strategies.projection.roundoff_slack`."""
    big = 0.0
    for j in range(lower.shape[0]):
        big = max(big, abs(lower[j]), abs(upper[j]))
    return BOX_ROUNDOFF * (1.0 + big)


def clip_into(qdot, lower, upper, slack):
    """Clip ``qdot`` into the box in place; ``BOX_FAILED`` if it moved by more than
    ``2 slack`` (a real violation), else ``OK``."""
    dev = 0.0
    for j in range(qdot.shape[0]):
        x = qdot[j]
        y = min(max(x, lower[j]), upper[j])
        dev = max(dev, abs(y - x))
        qdot[j] = y
    return OK if dev <= 2.0 * slack else BOX_FAILED


# ---------------------------------------------------------------------------- projection


def projection_solve(J, v, starts, lower, upper, ipar, fpar, cache, cG, qdot, scales, C):
    """One step of ``unconstrained``, ``clip``, ``uniform`` or ``alpha``.

    ``J`` (``M x n``) and ``v`` (``M``) stack the tasks, task ``k`` on rows
    ``starts[k]:starts[k+1]``. ``ipar = (projection, combine, valid[p], cached_starts[p+1])``,
    ``fpar = (damping, threshold)``. Per task, ``cache[:M]`` keeps the matrix last
    pseudo-inverted (``J_k``, or ``J_k N`` for the successive projection), ``cache[M:]`` and
    ``cG`` its factors, and ``valid[k] = 1`` marks them usable: they are reused while that
    matrix does not change (the constant Jacobians of orientation and posture tasks), with the
    same result as recomputing. Writes ``qdot``, the contributions ``C`` (``p x n``) and
    (uniform, alpha) ``scales``; returns the status.
    """
    M, n = J.shape
    p = starts.shape[0] - 1
    projection, combine = ipar[0], ipar[1]
    damping, threshold = fpar[0], fpar[1]
    cJ = cache[0:M]
    cF = cache[M : 2 * M]
    S = np.empty((M, n))  # the stacked Jacobians above, rows orthogonalised
    B = np.empty((M, n))  # orthonormal basis of their row space
    A = np.empty((M, n))  # the matrix pseudo-inverted
    rhs = np.empty(M)
    sv = np.empty(M)
    tmp = np.empty(M)
    order = np.empty(M, dtype=np.int64)
    cached_starts = ipar[2 + p : 3 + 2 * p]
    for k in range(p + 1):
        if cached_starts[k] != starts[k]:  # another task layout: forget every factor
            for j in range(p):
                ipar[2 + j] = 0
            for j in range(p + 1):
                cached_starts[j] = starts[j]
            break
    total = qdot
    for t in range(n):
        total[t] = 0.0
    rs = np.int64(0)  # not literals (see sns_solve)
    rb = np.int64(0)
    for k in range(p):
        a = starts[k]
        m = starts[k + 1] - a
        x = C[k]
        if m == 0:
            for t in range(n):
                x[t] = 0.0
            continue
        Ak = A[0:m]
        for i in range(m):
            for t in range(n):
                Ak[i, t] = J[a + i, t]
        if projection == AUGMENTED:
            for i in range(m):
                rhs[i] = v[a + i]
        else:
            for i in range(m):  # J_k N = J_k - (J_k B^T) B;  rhs = v_k - J_k total
                acc = 0.0
                for t in range(n):
                    acc += J[a + i, t] * total[t]
                rhs[i] = v[a + i] - acc
                for r in range(rb):
                    c = 0.0
                    for t in range(n):
                        c += J[a + i, t] * B[r, t]
                    if c != 0.0:
                        for t in range(n):
                            Ak[i, t] -= c * B[r, t]
        Fk = cF[a : a + m]
        Gk = cG[a : a + m]
        same = ipar[2 + k] == 1
        if same:
            for i in range(m):
                for t in range(n):
                    if Ak[i, t] != cJ[a + i, t]:
                        same = False
                        break
                if not same:
                    break
        if not same:
            ipar[2 + k] = 0
            if pinv_factors(Ak, m, damping, threshold, Fk, Gk, sv, order) != OK:
                return NO_CONVERGENCE
            for i in range(m):
                for t in range(n):
                    cJ[a + i, t] = Ak[i, t]
            ipar[2 + k] = 1
        apply_factors(Fk, Gk, m, rhs, x, tmp)
        if projection == AUGMENTED and rb > 0:
            project_out(B, rb, x)
        for t in range(n):
            total[t] += x[t]
        if k + 1 < p:
            for i in range(m):
                for t in range(n):
                    S[rs + i, t] = J[a + i, t]
            rs += m
            rb = null_basis_update(S, rs, B, sv, order)
            if rb < 0:
                return NO_CONVERGENCE
    # qdot (== total) now holds sum_k qdot_k, summed in priority order
    if combine == UNCONSTRAINED:
        return OK
    if combine == CLIP:
        for j in range(n):
            qdot[j] = min(max(qdot[j], lower[j]), upper[j])
        return OK
    slack = roundoff_slack(lower, upper)
    if combine == UNIFORM:
        c = max_scale(qdot, lower, upper)
        for j in range(n):
            qdot[j] = c * qdot[j]
        for k in range(p):
            scales[k] = c
        return clip_into(qdot, lower, upper, slack)
    lo = np.empty(n)  # room left by the tasks above
    hi = np.empty(n)
    lo_t = np.empty(n)  # ... widened by the round-off slack
    hi_t = np.empty(n)
    for j in range(n):
        lo[j] = lower[j]
        hi[j] = upper[j]
        qdot[j] = 0.0
    for k in range(p):
        x = C[k]
        for j in range(n):
            lo_t[j] = lo[j] - slack
            hi_t[j] = hi[j] + slack
        al = max_scale(x, lo_t, hi_t)
        scales[k] = al
        for j in range(n):
            ax = al * x[j]
            qdot[j] += ax
            lo[j] = lo[j] - ax
            hi[j] = hi[j] - ax
    return clip_into(qdot, lower, upper, slack)


# ---------------------------------------------------------------------------- CLIK step


def clik_step(i, H, Jprev, Jnew, u, fpar, ipar):
    """Bookkeeping of step ``i - 1`` and task evaluation of step ``i`` of the CLIK simulator.

    ``H`` is the run's history, one row per sample: columns ``q`` (``n``), ``qdot`` (``n``), the
    stacked errors ``e`` (``M``), the task velocities ``v`` (``M``) and ``J qdot`` (``M``). For
    ``i > 0``, ``u`` is the command of step ``i - 1``: returns 0 (nothing written) if it is not
    finite; else stores it, ``J_{i-1} u`` (``Jprev``) and ``q_i = q_{i-1} + T u``. Then evaluates
    every task at ``q_i``, ``t_i = i T``: ``Jnew``, ``e`` and (``i < N``) ``v = sigma_dot_des +
    gain e``. Returns 1.

    ``ipar = (n, p, M, N, kinds[p], links[p], starts[p + 1])``; ``fpar = (T, lengths[n],
    targets[M], target_velocities[M], gains[p])``.
    """
    n, p, M, N = ipar[0], ipar[1], ipar[2], ipar[3]
    kinds = ipar[4 : 4 + p]
    links = ipar[4 + p : 4 + 2 * p]
    starts = ipar[4 + 2 * p : 5 + 3 * p]
    dt = fpar[0]
    ell = fpar[1 : 1 + n]
    target = fpar[1 + n : 1 + n + M]
    rate = fpar[1 + n + M : 1 + n + 2 * M]
    gains = fpar[1 + n + 2 * M : 1 + n + 2 * M + p]
    cq, cu, ce, cv, cj = 0, n, 2 * n, 2 * n + M, 2 * n + 2 * M
    if i > 0:
        for j in range(n):
            if not (abs(u[j]) < math.inf):
                return 0
        for j in range(n):
            H[i - 1, cu + j] = u[j]
            H[i, cq + j] = H[i - 1, cq + j] + dt * u[j]
        for r in range(M):
            acc = 0.0
            for j in range(n):
                acc += Jprev[r, j] * u[j]
            H[i - 1, cj + r] = acc
    t = i * dt
    lc = np.empty(n)
    ls = np.empty(n)
    phi = 0.0
    for j in range(n):
        phi += H[i, cq + j]
        lc[j] = ell[j] * math.cos(phi)
        ls[j] = ell[j] * math.sin(phi)
    for k in range(p):
        a = starts[k]
        m = starts[k + 1] - a
        L = links[k]
        kind = kinds[k]
        if kind == POSITION:
            x = 0.0
            y = 0.0
            for j in range(L):
                x += lc[j]
                y += ls[j]
            sx = 0.0
            sy = 0.0
            for j in range(n - 1, -1, -1):
                if j < L:
                    sx += ls[j]
                    sy += lc[j]
                    Jnew[a, j] = -sx
                    Jnew[a + 1, j] = sy
                else:
                    Jnew[a, j] = 0.0
                    Jnew[a + 1, j] = 0.0
            H[i, ce + a] = (target[a] + rate[a] * t) - x
            H[i, ce + a + 1] = (target[a + 1] + rate[a + 1] * t) - y
        elif kind == ORIENTATION:
            ang = 0.0
            for j in range(L):
                ang += H[i, cq + j]
                Jnew[a, j] = 1.0
            for j in range(L, n):
                Jnew[a, j] = 0.0
            raw = (target[a] + rate[a] * t) - ang
            H[i, ce + a] = raw - 2 * np.pi * np.rint(raw / (2 * np.pi))
        else:
            for r in range(m):
                for j in range(n):
                    Jnew[a + r, j] = 0.0
                Jnew[a + r, r] = 1.0
                H[i, ce + a + r] = (target[a + r] + rate[a + r] * t) - H[i, cq + r]
        if i < N:
            g = gains[k]
            for r in range(m):
                H[i, cv + a + r] = rate[a + r] + g * H[i, ce + a + r]
    return 1


# ---------------------------------------------------------------------------- SNS
# The numba port of hqp_compare/strategies/sns.py (see its docstring for the method). A state
# is the tuple ``(a, b, qc, qt, r1, B, M, F, G, sat, vals, ns)``: ``qdot(s) = qt + B M^# (s v -
# J qt)`` with ``M^# x = F.T @ (G @ x)``; ``B`` has no columns on the first level (``Z = I``:
# no basis, the saturated joints' columns of ``M = J W`` are zeroed instead); ``sat[:ns]`` are
# the saturated joints, at ``vals[:ns]``.

#: Must equal hqp_compare.strategies.sns.SATURABLE_TOL and COND_TOL (checked in the tests).
SATURABLE_TOL = 1e-8
COND_TOL = 1e-8
REJECTED = 3  # a saturation state that cannot hold (sns.py returns None)


def svd_rows(A):
    """Jacobi SVD of ``A`` (``m x f``): ``(status, W, G, s, order)`` with ``A = G.T @ W`` and
    ``k = min(m, f)`` rows in ``W`` (``k x f``, mutually orthogonal, ``s_i = |W_i|``) and ``G``
    (``k x m``, orthonormal), ``order`` the rows by decreasing ``s``: ``u_i = G_i``,
    ``v_i = W_i / s_i``. A tall ``A`` is orthogonalised by columns (rows of ``A.T``), so that
    an ``A`` with orthonormal columns (a posture task in a null space) needs a single sweep.
    """
    m, f = A.shape
    if m <= f:
        W = A.copy()
        G = np.eye(m)
        s = np.empty(m)
        order = np.empty(m, dtype=np.int64)
        status = OK if jacobi_rows(W, m, G, m) >= 0 else NO_CONVERGENCE
        row_norms(W, m, s)
        order_desc(s, m, order)
        return status, W, G, s, order
    T = np.empty((f, m))  # A.T = H.T @ T, T's rows orthogonal: A = T.T @ H = sum_i t_i h_i^T
    for i in range(m):
        for t in range(f):
            T[t, i] = A[i, t]
    H = np.eye(f)
    s = np.empty(f)
    order = np.empty(f, dtype=np.int64)
    status = OK if jacobi_rows(T, f, H, f) >= 0 else NO_CONVERGENCE
    row_norms(T, f, s)
    order_desc(s, f, order)
    W = np.empty((f, f))
    G = np.zeros((f, m))
    for i in range(f):
        for t in range(f):
            W[i, t] = s[i] * H[i, t]
        if s[i] > 0.0:
            for t in range(m):
                G[i, t] = T[i, t] / s[i]
    return status, W, G, s, order


def factors(W, s, order, k, damped, damping, threshold):
    """``F`` with ``M^# x = F.T @ (G @ x)`` from the Jacobi SVD of ``M``: the exact inverse of
    the ``k = min(m, f)`` leading singular values, or (``damped``) the damped least-squares
    inverse of :func:`hqp_compare.linalg.damped_pinv`."""
    m, f = W.shape
    F = np.zeros((m, f))
    lam2 = 0.0
    cut = 0.0
    if damped:
        s_min = s[order[k - 1]]
        lam2 = (1.0 - (s_min / threshold) ** 2) * damping**2 if s_min < threshold else 0.0
        cut = RANK_TOL * max(1.0, s[order[0]])
    for p in range(k):
        i = order[p]
        si = s[i]
        if damped:
            denom = si * si + lam2
            inv = si / denom if denom > 0.0 else 0.0
            if lam2 == 0.0 and si <= cut:
                inv = 0.0
        else:
            inv = 1.0 / si
        coef = inv / si if inv != 0.0 else 0.0
        for t in range(f):
            F[i, t] = W[i, t] * coef
    return F


def apply_inv(F, G, x):
    """``F.T @ (G @ x)``."""
    m, f = F.shape
    y = np.zeros(f)
    for i in range(m):
        c = 0.0
        for t in range(m):
            c += G[i, t] * x[t]
        if c != 0.0:
            for t in range(f):
                y[t] += F[i, t] * c
    return y


def reflect_complement(Z, V, r):
    """``Z @ C`` (``n x (d - r)``) with ``C`` an orthonormal basis of the orthogonal complement
    of the ``r`` orthonormal rows ``V[:r]`` (``d`` columns): the Householder reflections
    ``H_1..H_r`` of the QR factorisation of ``V[:r].T`` are applied to ``Z``'s columns,
    ``C = (H_1 .. H_r)[:, r:]``, in ``O(n d r)`` instead of a product with ``C``."""
    n, d = Z.shape
    A = np.empty((d, r))
    for i in range(r):
        for t in range(d):
            A[t, i] = V[i, t]
    beta = np.zeros(r)
    for j in range(r):
        nrm = 0.0
        for t in range(j, d):
            nrm += A[t, j] * A[t, j]
        nrm = math.sqrt(nrm)
        if nrm == 0.0:
            continue
        alpha = -math.copysign(nrm, A[j, j])
        A[j, j] -= alpha  # v_j = x - alpha e_1, kept in A[j:, j]
        vv = 0.0
        for t in range(j, d):
            vv += A[t, j] * A[t, j]
        beta[j] = 2.0 / vv
        for c in range(j + 1, r):
            dot = 0.0
            for t in range(j, d):
                dot += A[t, j] * A[t, c]
            dot *= beta[j]
            for t in range(j, d):
                A[t, c] -= dot * A[t, j]
    X = Z.copy()
    for j in range(r):  # X <- X H_j = X - beta_j (X v_j) v_j^T
        if beta[j] == 0.0:
            continue
        for i in range(n):
            dot = 0.0
            for t in range(j, d):
                dot += X[i, t] * A[t, j]
            dot *= beta[j]
            if dot != 0.0:
                for t in range(j, d):
                    X[i, t] -= dot * A[t, j]
    C = np.empty((n, d - r))
    for i in range(n):
        for c in range(d - r):
            C[i, c] = X[i, r + c]
    return C


def matmul(A, B):
    """``A @ B`` (plain loops: the matrices are small)."""
    m, k = A.shape
    f = B.shape[1]
    C = np.zeros((m, f))
    for i in range(m):
        for t in range(k):
            a = A[i, t]
            if a != 0.0:
                for c in range(f):
                    C[i, c] += a * B[t, c]
    return C


def vlin(x, alpha, y):
    """``x + alpha * y`` (a new array; ``alpha = +-1`` gives exactly ``x +- y``)."""
    z = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        z[i] = x[i] + alpha * y[i]
    return z


def matvec(A, x):
    """``A @ x`` (four partial sums per row: the loop is latency-bound otherwise)."""
    m, k = A.shape
    y = np.empty(m)
    for i in range(m):
        c0 = 0.0
        c1 = 0.0
        c2 = 0.0
        c3 = 0.0
        t = 0
        while t + 4 <= k:
            c0 += A[i, t] * x[t]
            c1 += A[i, t + 1] * x[t + 1]
            c2 += A[i, t + 2] * x[t + 2]
            c3 += A[i, t + 3] * x[t + 3]
            t += 4
        while t < k:
            c0 += A[i, t] * x[t]
            t += 1
        y[i] = (c0 + c1) + (c2 + c3)
    return y


def matvec2(A, x, y):
    """``A @ x`` and ``A @ y`` in one pass over ``A``."""
    m, k = A.shape
    ax = np.empty(m)
    ay = np.empty(m)
    for i in range(m):
        c0 = 0.0
        c1 = 0.0
        d0 = 0.0
        d1 = 0.0
        t = 0
        while t + 2 <= k:
            c0 += A[i, t] * x[t]
            c1 += A[i, t + 1] * x[t + 1]
            d0 += A[i, t] * y[t]
            d1 += A[i, t + 1] * y[t + 1]
            t += 2
        if t < k:
            c0 += A[i, t] * x[t]
            d0 += A[i, t] * y[t]
        ax[i] = c0 + c1
        ay[i] = d0 + d1
    return ax, ay


def sns_dummy():
    """A placeholder state (returned with a non-OK status)."""
    e1 = np.empty(0)
    e2 = np.empty((0, 0))
    return (e1, e1, e1, e1, e1, e2, e2, e2, e2, np.empty(0, dtype=np.int64), e1, np.int64(0))


def sns_make(J, v, qt, hasB, B, M, F, G, sat, vals, ns):
    """The state ``(a, b, qc, ...)`` from its factors (``_Level._solve`` after the SVD)."""
    m, n = J.shape
    r1 = np.empty(m)
    for i in range(m):
        acc = 0.0
        for t in range(n):
            acc += J[i, t] * qt[t]
        r1[i] = v[i] - acc
    y0 = apply_inv(F, G, v)
    y1 = apply_inv(F, G, r1)
    if hasB:
        a, z = matvec2(B, y0, y1)
    else:
        a = y0
        z = y1
    qc = vlin(qt, 1.0, z)
    for idx in range(ns):
        a[sat[idx]] = 0.0
        qc[sat[idx]] = vals[idx]
    b = vlin(qc, -1.0, a)
    return (a, b, qc, qt, r1, B, M, F, G, sat, vals, ns)


def sns_solve_state(J, v, qt, hasB, B, M, sat, vals, ns, damped, damping, threshold):
    """``_Level._solve`` without a given SVD: ``(status, state)``, ``REJECTED`` when ``M`` is
    rank-deficient (condition number above ``1 / COND_TOL``)."""
    m = J.shape[0]
    status, W, G, s, order = svd_rows(M)
    if status != OK:
        return status, sns_dummy()
    if s[order[m - 1]] <= COND_TOL * s[order[0]]:
        return REJECTED, sns_dummy()
    F = factors(W, s, order, m, damped, damping, threshold)
    return OK, sns_make(J, v, qt, hasB, B, M, F, G, sat, vals, ns)


def sns_state(J, v, q0, hasZ, Z, sat, vals, ns, damped, damping, threshold):
    """``_Level.state`` for a non-empty saturation set ``sat[:ns]`` at ``vals[:ns]``."""
    m, n = J.shape
    sat0, vals0 = sat, vals
    sat = np.empty(ns, dtype=np.int64)
    vals = np.empty(ns)
    for idx in range(ns):
        sat[idx] = sat0[idx]
        vals[idx] = vals0[idx]
    if not hasZ:
        if n - ns < m:
            return REJECTED, sns_dummy()
        qt = q0.copy()
        M = J.copy()
        for idx in range(ns):
            qt[sat[idx]] = vals[idx]
            for i in range(m):
                M[i, sat[idx]] = 0.0
        return sns_solve_state(J, v, qt, hasZ, np.empty((0, 0)), M, sat, vals, ns, damped,
                               damping, threshold)  # fmt: skip
    d = Z.shape[1]
    if d - ns < m:
        return REJECTED, sns_dummy()
    Zs = np.empty((ns, d))
    r = np.empty(ns)
    for idx in range(ns):
        for t in range(d):
            Zs[idx, t] = Z[sat[idx], t]
        r[idx] = vals[idx] - q0[sat[idx]]
    status, W, G, s, order = svd_rows(Zs)
    if status != OK:
        return status, sns_dummy()
    if s[order[ns - 1]] <= SATURABLE_TOL:
        return REJECTED, sns_dummy()
    # qtil = q0 + Z Zs^+ (vals - q0_S): the smallest move in range(P) that saturates
    Fz = factors(W, s, order, ns, not hasZ, 0.0, 1.0)  # exact: not damped
    qt = vlin(q0, 1.0, matvec(Z, apply_inv(Fz, G, r)))
    V = np.empty((ns, d))
    for p in range(ns):
        for t in range(d):
            V[p, t] = W[order[p], t] / s[order[p]]
    B = reflect_complement(Z, V, ns)  # orthonormal basis of range(Pbar)
    return sns_solve_state(J, v, qt, hasZ, B, matmul(J, B), sat, vals, ns, damped, damping,
                           threshold)  # fmt: skip


def sns_extend(J, v, q0, hasZ, Z, st, j, value, damped, damping, threshold):
    """``_Level.extend``: ``st`` with joint ``j`` saturated at ``value`` too (Householder
    update of the free-space basis below the first task)."""
    m, n = J.shape
    a, b, qc, qt, r1, B, M, F, G, sat0, vals0, ns0 = st
    ns = ns0 + 1
    sat = np.empty(ns, dtype=np.int64)
    vals = np.empty(ns)
    for idx in range(ns0):
        sat[idx] = sat0[idx]
        vals[idx] = vals0[idx]
    sat[ns0] = j
    vals[ns0] = value
    if not hasZ:
        return sns_state(J, v, q0, hasZ, Z, sat, vals, ns, damped, damping, threshold)
    f = B.shape[1]
    if f - 1 < m:
        return REJECTED, sns_dummy()
    g = B[j].copy()
    g2 = 0.0
    for t in range(f):
        g2 += g[t] * g[t]
    if g2 <= SATURABLE_TOL**2:
        return REJECTED, sns_dummy()
    Bg = matvec(B, g)
    qt2 = vlin(qt, (value - qt[j]) / g2, Bg)
    delta = math.copysign(math.sqrt(g2), g[0])
    g[0] += delta
    gg = 0.0
    for t in range(f):
        gg += g[t] * g[t]
    c = 2.0 / gg
    for i in range(n):  # B g for the modified g = g + delta e_1
        Bg[i] += delta * B[i, 0]
    Mg = matvec(M, g)
    B2 = np.empty((n, f - 1))
    M2 = np.empty((m, f - 1))
    for i in range(n):
        for t in range(1, f):
            B2[i, t - 1] = B[i, t] - Bg[i] * (c * g[t])
    for i in range(m):
        for t in range(1, f):
            M2[i, t - 1] = M[i, t] - Mg[i] * (c * g[t])
    return sns_solve_state(J, v, qt2, True, B2, M2, sat, vals, ns, damped, damping, threshold)


def sns_raw(st, scale, v, hasB):
    """``_State.raw``: ``qdot(scale)``, the saturated joints exactly at their bounds."""
    a, b, qc, qt, r1, B, M, F, G, sat, vals, ns = st
    if scale == 1.0:
        return qc.copy()
    m = r1.shape[0]
    x = np.empty(m)
    for i in range(m):
        x[i] = r1[i] - (1.0 - scale) * v[i]
    y = apply_inv(F, G, x)
    if hasB:
        y = matvec(B, y)
    q = vlin(qt, 1.0, y)
    for idx in range(ns):
        q[sat[idx]] = vals[idx]
    return q


def sns_trim(st, scale, v, hasB, lo, hi):
    """``_State.trim``: ``scale`` lowered so that :func:`sns_raw` is in the box up to the
    round-off of ``|qdot|``."""
    q = sns_raw(st, scale, v, hasB)
    a = st[0]
    step = -math.inf
    for i in range(q.shape[0]):
        if a[i] > 0.0:
            e = (q[i] - hi[i]) / a[i]
        elif a[i] < 0.0:
            e = (q[i] - lo[i]) / a[i]
        else:
            e = 0.0
        step = max(step, e)
    if step > 0.0:
        return max(scale - step, 0.0)
    return scale


def sns_at(st, scale, v, hasB, lo, hi):
    """``_State.at``: :func:`sns_raw` clipped into the box."""
    q = sns_raw(st, scale, v, hasB)
    for i in range(q.shape[0]):
        q[i] = min(max(q[i], lo[i]), hi[i])
    return q


def sns_scale(st, lo_t, hi_t, viol):
    """``_Level.scale``: the state's largest ``s`` in ``[0, 1]`` (-1 if none) and the most
    critical violated joint (the first with the smallest upper end of its interval).

    ``a_i = 0`` gives the ends ``+-inf`` (``b_i`` inside the box: no constraint) or an empty
    interval; ``0 / 0`` (``b_i`` on a widened bound) is NaN and, as with ``np.fmax``/``np.fmin``,
    the other end decides.
    """
    a, b = st[0], st[1]
    n = a.shape[0]
    up_min = math.inf
    low_max = -math.inf
    best = math.inf
    j = -1
    for i in range(n):
        r_lo = (lo_t[i] - b[i]) / a[i]
        r_hi = (hi_t[i] - b[i]) / a[i]
        if math.isnan(r_lo):
            up = r_hi
            lw = r_hi
        elif math.isnan(r_hi):
            up = r_lo
            lw = r_lo
        else:
            up = max(r_lo, r_hi)
            lw = min(r_lo, r_hi)
        up_min = min(up_min, up)
        low_max = max(low_max, lw)
        if viol[i] and (j < 0 or up < best):
            best = up
            j = i
    s_max = min(up_min, 1.0)
    scale = s_max if (s_max >= 0.0 and s_max >= low_max) else -1.0
    return scale, j


def sns_violated(qc, lo_t, hi_t):
    """Mask of the joints outside the widened box, and whether there is any."""
    n = qc.shape[0]
    viol = np.zeros(n, dtype=np.bool_)
    found = False
    for i in range(n):
        if qc[i] > hi_t[i] or qc[i] < lo_t[i]:
            viol[i] = True
            found = True
    return viol, found


def sns_saturable(st, hasB, j):
    """``_Level.saturable``: whether the task can still move joint ``j``."""
    if not hasB:
        return True
    B = st[5]
    acc = 0.0
    for t in range(B.shape[1]):
        acc += B[j, t] * B[j, t]
    return acc > SATURABLE_TOL**2


def sns_max_step(x, d, sat, ns, lo, hi):
    """``_max_step`` of Opt-SNS: largest ``t`` keeping the free joints of ``x + t d`` in the
    box, and the blocking joint (``inf, -1`` if none)."""
    n = x.shape[0]
    big = 0.0
    for i in range(n):
        big = max(big, abs(d[i]))
    eps = 1e-14 * (1.0 + big)
    best = math.inf
    j = -1
    for i in range(n):
        if d[i] > eps:
            t = (hi[i] - x[i]) / d[i]
        elif d[i] < -eps:
            t = (lo[i] - x[i]) / d[i]
        else:
            continue
        fixed = False
        for idx in range(ns):
            if sat[idx] == i:
                fixed = True
                break
        if fixed:
            continue
        if t < best:
            best = t
            j = i
    if j < 0 or not (abs(best) < math.inf):
        return math.inf, -1
    return max(best, 0.0), j


def sns_worst_multiplier(J, q0, hasZ, Z, JZ, sat, vals, ns, x, lo, hi):
    """``OptimalSNS._worst_multiplier``: position in ``sat`` of the saturation with the most
    wrong-signed Lagrange multiplier, or -1 (minimum-norm least squares as ``np.linalg.lstsq``
    with its default ``rcond``)."""
    if ns == 0:
        return -1
    m, n = J.shape
    delta = vlin(x, -1.0, q0)
    if not hasZ:
        L = n
        A = np.zeros((m + ns, n))
        for i in range(m):
            for t in range(n):
                A[i, t] = J[i, t]
        for idx in range(ns):
            A[m + idx, sat[idx]] = 1.0
        y = delta
    else:
        L = Z.shape[1]
        A = np.empty((m + ns, L))
        for i in range(m):
            for t in range(L):
                A[i, t] = JZ[i, t]
        for idx in range(ns):
            for t in range(L):
                A[m + idx, t] = Z[sat[idx], t]
        y = np.empty(L)
        for c in range(L):
            acc = 0.0
            for i in range(n):
                acc += Z[i, c] * delta[i]
            y[c] = acc
    r = m + ns
    status, W, G, s, order = svd_rows(A)
    k = min(r, L)
    cutoff = _EPS * max(r, L) * s[order[0]]
    w = np.zeros(r)
    for p in range(k):
        i = order[p]
        if not (s[i] > cutoff):
            break
        c = 0.0
        for t in range(L):
            c += W[i, t] * y[t]
        c /= s[i] * s[i]
        for t in range(r):
            w[t] += G[i, t] * c
    big = 0.0
    for t in range(L):
        big = max(big, abs(y[t]))
    worst = 1e-10 * max(1.0, big)
    where = -1
    for idx in range(ns):
        j = sat[idx]
        if lo[j] == hi[j]:
            continue  # a fixed joint is never released
        mu = w[m + idx]
        wrong = mu if vals[idx] == hi[j] else -mu
        if wrong > worst:
            worst = wrong
            where = idx
    return where


def sns_refine(J, v, q0, hasZ, Z, JZ, st, st0, scale, lo, hi, optimal, damped, damping,
               threshold):  # fmt: skip
    """``_refine``: the task's command from its final state; Opt-SNS releases, one at a time,
    the saturations with wrong-signed multipliers (primal active set at the fixed scale)."""
    x = sns_at(st, scale, v, hasZ, lo, hi)
    if not optimal:
        return OK, x
    n = J.shape[1]
    ns0 = st[11]
    sat = np.empty(n + 1, dtype=np.int64)
    vals = np.empty(n + 1)
    for idx in range(ns0):
        sat[idx] = st[9][idx]
        vals[idx] = st[10][idx]
    ns = ns0
    at_eq = True
    for _ in range(4 * n):
        if not at_eq:
            if ns == 0:
                new = st0
            else:
                status, new = sns_state(J, v, q0, hasZ, Z, sat, vals, ns, damped, damping,
                                        threshold)  # fmt: skip
                if status == NO_CONVERGENCE:
                    return status, x
                if status != OK:
                    break  # ill-conditioned working set: keep the feasible point we have
            x_eq = sns_raw(new, scale, v, hasZ)  # may leave the box: the step stops at it
            d = vlin(x_eq, -1.0, x)
            t, j = sns_max_step(x, d, sat, ns, lo, hi)
            if t >= 1.0:
                x = x_eq
                at_eq = True
            else:
                for i in range(n):
                    x[i] += t * d[i]
                bound = hi[j] if d[j] > 0 else lo[j]
                x[j] = bound
                sat[ns] = j
                vals[ns] = bound
                ns += 1
                continue
        i = sns_worst_multiplier(J, q0, hasZ, Z, JZ, sat, vals, ns, x, lo, hi)
        if i < 0:
            break  # KKT holds: minimum norm at this scale
        for idx in range(i, ns - 1):
            sat[idx] = sat[idx + 1]
            vals[idx] = vals[idx + 1]
        ns -= 1
        at_eq = False
    for i in range(n):
        x[i] = min(max(x[i], lo[i]), hi[i])
    return OK, x


def sns_saturate(J, v, q0, hasZ, Z, JZ, st0, lo, hi, lo_t, hi_t, optimal, damped, damping,
                 threshold):  # fmt: skip
    """``SNSBase._saturate``: the saturation loop of one full-rank task, ``(status, s_k,
    qdot_k)``; ``s_k = 0``: skipped."""
    n = J.shape[1]
    best = st0
    best_scale = -1.0
    found = False
    st = st0
    alive = True
    for _ in range(2 * n):
        if not alive:
            break  # rank-deficient or impossible saturation: restore the best state
        viol, any_viol = sns_violated(st[2], lo_t, hi_t)
        if not any_viol:
            status, x = sns_refine(J, v, q0, hasZ, Z, JZ, st, st0, 1.0, lo, hi, optimal,
                                   damped, damping, threshold)  # fmt: skip
            return status, 1.0, x
        scale, j = sns_scale(st, lo_t, hi_t, viol)
        if scale > best_scale:
            best = st
            best_scale = scale
            found = True
        if not sns_saturable(st, hasZ, j):
            break
        value = hi[j] if st[2][j] > hi[j] else lo[j]
        status, st = sns_extend(J, v, q0, hasZ, Z, st, j, value, damped, damping, threshold)
        if status == NO_CONVERGENCE:
            return status, 0.0, q0
        alive = status == OK
    if not found or best_scale <= 0.0:
        return OK, 0.0, q0
    best_scale = sns_trim(best, best_scale, v, hasZ, lo, hi)
    if best_scale <= 0.0:
        return OK, 0.0, q0
    status, x = sns_refine(J, v, q0, hasZ, Z, JZ, best, st0, best_scale, lo, hi, optimal,
                           damped, damping, threshold)  # fmt: skip
    return status, best_scale, x


def sns_whole(J, v, q0, hasZ, Z, W0, G0, s0, order0, rank, lo, hi, damped, damping,
              threshold):  # fmt: skip
    """``SNSBase._whole``: the least-squares correction of a rank-deficient task, scaled as a
    whole into the box; ``(s_k, qdot_k)``."""
    m, n = J.shape
    f = W0.shape[1]
    r0 = np.empty(m)
    for i in range(m):
        acc = 0.0
        for t in range(n):
            acc += J[i, t] * q0[t]
        r0[i] = v[i] - acc
    lam2 = 0.0
    if damped:
        s_min = s0[order0[rank - 1]]
        lam2 = (1.0 - (s_min / threshold) ** 2) * damping**2 if s_min < threshold else 0.0
    y = np.zeros(f)
    for p in range(rank):
        i = order0[p]
        si = s0[i]
        c = 0.0
        for t in range(m):
            c += G0[i, t] * r0[t]
        if damped:
            denom = si * si + lam2
            coef = (si / denom if denom > 0.0 else 0.0) * c / si
        else:
            coef = (c / si) / si
        for t in range(f):
            y[t] += W0[i, t] * coef
    u = matvec(Z, y) if hasZ else y
    lo_w = np.empty(n)
    hi_w = np.empty(n)
    for i in range(n):
        lo_w[i] = min(lo[i] - q0[i], 0.0)
        hi_w[i] = max(hi[i] - q0[i], 0.0)
    scale = max_scale(u, lo_w, hi_w)
    if scale <= 0.0:
        return 0.0, q0
    x = np.empty(n)
    for i in range(n):
        x[i] = min(max(q0[i] + scale * u[i], lo[i]), hi[i])
    return scale, x


def sns_solve(J, v, starts, lower, upper, fpar, optimal, qdot, scales):
    """One step of ``sns`` (``optimal = False``) or ``sns-optimal``: writes ``qdot`` and
    ``scales``; returns the status. ``fpar = (damping, threshold, tolerance)``."""
    M, n = J.shape
    p = starts.shape[0] - 1
    damping, threshold, tolerance = fpar[0], fpar[1], fpar[2]
    lo, hi = lower, upper
    big = 1.0
    for i in range(n):
        big = max(big, -lo[i], hi[i])
    tol = tolerance * big
    lo_t = np.empty(n)
    hi_t = np.empty(n)
    q = np.empty(n)
    for i in range(n):
        lo_t[i] = lo[i] - tol
        hi_t[i] = hi[i] + tol
        q[i] = min(max(lo[i], 0.0), hi[i])  # the point of the box closest to 0
    for k in range(p):
        scales[k] = 0.0
    # (initial values computed, not literals: numba would compile every callee once more for
    # the literal types of the first loop iteration)
    hasZ = n < 0
    Z = np.empty((n, 0))  # orthonormal basis of range(P_{k-1}) once hasZ
    d = n
    no_sat = np.empty(0, dtype=np.int64)
    no_val = np.empty(0)
    none = np.int64(0)  # not the literal 0: one compiled specialisation of everything below
    for k in range(p):
        a0 = starts[k]
        m = starts[k + 1] - a0
        if m == 0:
            scales[k] = 1.0
            continue
        if d == 0:
            break  # no freedom left: this task and all below are skipped (scale 0)
        Jk = J[a0 : a0 + m].copy()
        vk = v[a0 : a0 + m].copy()
        JZ = matmul(Jk, Z) if hasZ else Jk
        status, W0, G0, s0, order0 = svd_rows(JZ)
        if status != OK:
            return status
        kk = min(m, d)
        cut = RANK_TOL * max(1.0, s0[order0[0]])
        rank = np.int64(0)
        for i in range(kk):
            if s0[order0[i]] > cut:
                rank += 1
        if rank == 0:
            continue
        damped = damping > 0.0 and s0[order0[rank - 1]] < threshold
        if rank < m:
            scale, new = sns_whole(Jk, vk, q, hasZ, Z, W0, G0, s0, order0, rank, lo, hi,
                                   damped, damping, threshold)  # fmt: skip
        else:
            F0 = factors(W0, s0, order0, m, damped, damping, threshold)
            B0 = Z if hasZ else np.empty((0, 0))
            st0 = sns_make(Jk, vk, q, hasZ, B0, JZ, F0, G0, no_sat, no_val, none)
            status, scale, new = sns_saturate(Jk, vk, q, hasZ, Z, JZ, st0, lo, hi, lo_t, hi_t,
                                              optimal, damped, damping, threshold)  # fmt: skip
            if status != OK:
                return status
        if scale <= 0.0:
            continue  # skipped: qdot_k = qdot_{k-1}, P_k = P_{k-1}
        scales[k] = scale
        q = new
        if k + 1 < p:
            V = np.empty((rank, d))
            for i in range(rank):
                for t in range(d):
                    V[i, t] = W0[order0[i], t] / s0[order0[i]]
            Z = reflect_complement(Z if hasZ else np.eye(n), V, rank)
            hasZ = True
            d = Z.shape[1]
    for i in range(n):
        qdot[i] = q[i]
    return OK


# ---------------------------------------------------------------------------- compile

_KERNELS = (
    "row_dot", "jacobi_rows", "row_norms", "order_desc", "pinv_factors", "apply_factors",
    "null_basis_update", "project_out", "max_scale", "roundoff_slack", "clip_into",
    "projection_solve", "clik_step",
    "svd_rows", "factors", "apply_inv", "reflect_complement", "matmul", "vlin", "matvec",
    "matvec2", "sns_dummy", "sns_make", "sns_solve_state", "sns_state", "sns_extend",
    "sns_raw", "sns_trim", "sns_at", "sns_scale", "sns_violated", "sns_saturable",
    "sns_max_step", "sns_worst_multiplier", "sns_refine", "sns_saturate", "sns_whole",
    "sns_solve",
)  # fmt: skip
#: Kernels called from Python (the others are internal: no Python wrapper).
PUBLIC_KERNELS = ("projection_solve", "clik_step", "sns_solve", "svd_rows", "max_scale")
for _name in _KERNELS:
    globals()[_name] = _jit(globals()[_name], internal=_name not in PUBLIC_KERNELS)
del _name


def warm_up() -> dict[str, float]:
    """Compile (or load from the on-disk cache) every kernel now, e.g. once per worker process
    before timing anything; returns the seconds spent per kernel group.

    Measured on the 2-core benchmark machine: about 6 s (projection), 27 s (SNS and Opt-SNS)
    and 1 s (CLIK step) to compile, about 0.4 s in all to load from the cache.
    """
    times: dict[str, float] = {}
    if not NUMBA_AVAILABLE:
        return times
    from .kinematics import PlanarArm, make_task
    from .problem import StepProblem
    from .simulation import Case, simulate
    from .strategies.registry import get_strategy

    problem = StepProblem([np.ones((2, 4)), np.eye(4)], [np.ones(2), np.ones(4)], -1.0, 1.0)
    for group, names in (("projection", ("alpha",)), ("sns", ("sns", "sns-optimal"))):
        start = time.perf_counter()
        for name in names:
            get_strategy(name, backend="numba").solve(problem)
        times[group] = time.perf_counter() - start
    arm = PlanarArm([1.0, 1.0])
    task = make_task(arm, "position", name="p", target=[1.0, 1.0], gain=1.0)
    case = Case(id="warm-up", arm=arm, q0=np.zeros(2), tasks=[task], lower=-np.ones(2),
                upper=np.ones(2), dt=1e-3, horizon=2e-3)  # fmt: skip
    start = time.perf_counter()
    with use_backend("numba"):
        simulate(case, get_strategy("unconstrained", backend="numba"))
    times["clik"] = time.perf_counter() - start
    return times
