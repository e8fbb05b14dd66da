"""The numpy reference of one task of ``sns`` and ``sns-optimal``
(:mod:`hqp_compare.strategies.sns`): the task in the free space left by the tasks above
(:class:`SNSLevel`) and its saturation states (:class:`SaturationState`), each
``qdot(s) = s a + b`` with some joints at their bounds, with the pseudo-inverse factors that
make them (:func:`apply_inverse`)."""

from __future__ import annotations

import numpy as np

from ..kernels.tolerances import COND_TOL, SATURABLE_TOL
from ..linalg import damped_pinv, svd


class SaturationState:
    """One saturation state of a task: ``qdot(s) = s a + b`` with the joints ``sat`` at ``vals``.

    ``qdot(s) = qt + G (s v - J qt)`` with ``qt = qtil`` and ``G = B (J B)^#`` (``B`` an
    orthonormal basis, shape ``(n, f)``, of the joint velocities the task may still use, or
    ``None`` for the first task: the free joints' axes). ``qc = a + b = qdot(1)``; ``a`` and ``b``
    are exactly 0 and ``vals`` on the saturated joints. ``inv`` holds the factors of
    ``(J B)^#``: ``(U, s, Vt)`` of its SVD (exact inverse) or the damped inverse matrix.
    """

    __slots__ = ("a", "b", "qc", "sat", "vals", "B", "M", "qt", "r1", "v", "inv")

    def __init__(self, a, b, qc, sat, vals, B, M, qt, r1, v, inv) -> None:
        self.a = a
        self.b = b
        self.qc = qc
        self.sat = sat
        self.vals = vals
        self.B = B
        self.M = M  # J B (J W for the first task)
        self.qt = qt
        self.r1 = r1  # v - J qt
        self.v = v
        self.inv = inv

    def raw(self, scale: float) -> np.ndarray:
        """``qdot(scale)``, shape ``(n,)``, saturated joints exactly at their bounds.

        Evaluated as ``qt + G (scale v - J qt)``, not ``scale a + b``: the residual is formed
        before the (possibly large) inverse is applied, so no round-off of size ``eps |a|``
        leaks out of the null space of the tasks above.
        """
        if scale == 1.0:
            return self.qc.copy()
        y = apply_inverse(self.inv, self.r1 - (1.0 - scale) * self.v)
        if self.B is not None:
            y = self.B @ y
        q = self.qt + y
        if self.sat:
            q[self.sat] = self.vals
        return q

    def trim(self, scale: float, lo: np.ndarray, hi: np.ndarray) -> float:
        """``scale`` lowered so that :meth:`raw` is in the box up to round-off of ``|qdot|``.

        The interval ends ``(hi_i - b_i) / a_i`` carry a round-off of order ``eps |a|`` (large
        when ``J_k Pbar`` is ill-conditioned); one correction along the slope ``a`` of the
        accurately evaluated ``qdot(scale)`` removes it instead of leaving it to the clip.
        """
        q, a = self.raw(scale), self.a
        with np.errstate(divide="ignore", invalid="ignore"):
            excess = np.where(a > 0.0, (q - hi) / a, np.where(a < 0.0, (q - lo) / a, 0.0))
        step = float(excess.max())
        return max(scale - step, 0.0) if step > 0.0 else scale

    def at(self, scale: float, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """:meth:`raw` for a feasible ``scale``, clipped against round-off (by at most tol)."""
        q = self.raw(scale)
        np.maximum(q, lo, out=q)
        return np.minimum(q, hi, out=q)


def apply_inverse(inv: tuple[np.ndarray, ...], R: np.ndarray) -> np.ndarray:
    """``R @ M^#.T`` (rows of ``R`` mapped through ``M^#``) from the factors in ``inv``."""
    if len(inv) == 3:
        U, s, Vt = inv
        return ((R @ U) / s) @ Vt[: s.size]
    return R @ inv[0].T


class SNSLevel:
    """Task ``k``, solved from ``q0 = qdot_{k-1}`` in the free space ``Z`` (``None``: all R^n).

    ``JZ = J_k Z`` and ``svd0`` its SVD; ``lo_t``, ``hi_t`` the box widened by the tolerance.
    """

    __slots__ = (
        "J", "v", "m", "n", "q0", "Z", "JZ", "svd0", "lo", "hi", "lo_t", "hi_t",
        "damped", "damping", "threshold",
    )  # fmt: skip

    def __init__(self, J, v, q0, Z, JZ, svd0, box, damped, damping, threshold) -> None:
        self.J = J
        self.v = v
        self.m, self.n = J.shape
        self.q0 = q0
        self.Z = Z
        self.JZ = JZ
        self.svd0 = svd0
        self.lo, self.hi, self.lo_t, self.hi_t = box
        self.damped = damped  # the task itself is near a singularity: damp every inverse
        self.damping = damping
        self.threshold = threshold

    def state(self, sat: list[int], vals: list[float]) -> SaturationState | None:
        """Solve the task with joints ``sat`` fixed at ``vals``; ``None`` if that is impossible.

        Impossible means: a saturation the task cannot impose (the joint is fixed by the tasks
        above) or ``J_k Pbar`` rank-deficient (condition number above ``1 / COND_TOL``).
        """
        J, m, q0, Z = self.J, self.m, self.q0, self.Z
        if not sat:
            return self._solve(sat, vals, q0, Z, self.JZ, self.svd0)
        ns = len(sat)
        if Z is None:
            if self.n - ns < m:
                return None
            qt = q0.copy()
            qt[sat] = vals
            M = J.copy()
            M[:, sat] = 0.0  # J W: the saturated joints' columns removed
            return self._solve(sat, vals, qt, None, M)
        if Z.shape[1] - ns < m:
            return None
        Us, ss, Vts = svd(Z[sat], full_matrices=True)
        if ss[-1] <= SATURABLE_TOL:
            return None
        # qtil = q0 + ((I - W) P)^+ qN: the smallest move in range(P) that saturates
        qt = q0 + Z @ (Vts[:ns].T @ ((Us.T @ (vals - q0[sat])) / ss))
        B = Z @ Vts[ns:].T  # orthonormal basis of range(Pbar)
        return self._solve(sat, vals, qt, B, J @ B)

    def extend(self, st: SaturationState, j: int, value: float) -> SaturationState | None:
        """:meth:`state` for ``st`` with joint ``j`` saturated at ``value`` too, by updating.

        Below the first task the basis ``B`` of the free space loses the direction of its row
        ``g = B_j`` through a Householder reflection (``B' = (B H)[:, 1:]`` with ``H g`` along
        the first axis), and ``qtil`` moves by the smallest step in ``range(B)`` that puts joint
        ``j`` on ``value``, ``B g (value - qtil_j) / |g|^2``: the same ``Pbar`` and ``qtil`` as
        from scratch, without the SVD of ``Z_S``.
        """
        sat, vals = [*st.sat, j], [*st.vals, value]
        B = st.B
        if B is None:
            return self.state(sat, vals)
        f = B.shape[1]
        if f - 1 < self.m:
            return None
        g = B[j].copy()
        g2 = float(g @ g)
        if g2 <= SATURABLE_TOL**2:
            return None
        qt = st.qt + (B @ g) * ((value - st.qt[j]) / g2)
        g[0] += np.copysign(np.sqrt(g2), g[0])  # u = g - alpha e_1, alpha = -sign(g_1) |g|
        c = 2.0 / float(g @ g)
        B = (B - np.outer(B @ g, c * g))[:, 1:]
        M = (st.M - np.outer(st.M @ g, c * g))[:, 1:]
        return self._solve(sat, vals, qt, B, M)

    def _solve(
        self,
        sat: list[int],
        vals: list[float],
        qt: np.ndarray,
        B: np.ndarray | None,
        M: np.ndarray,
        usv: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    ) -> SaturationState | None:
        """The state's ``qdot(s) = qt + B M^# (s v - J qt)`` with ``M = J B`` (``J W`` for the
        first task, ``B = None``); the exact pseudo-inverse from the SVD ``usv`` of ``M``
        (computed when not given), unless the task is near a singularity (``damped``): then
        :func:`~hqp_compare.linalg.damped_pinv`."""
        m = self.m
        if usv is None:
            usv = svd(M)
            if usv[1][m - 1] <= COND_TOL * usv[1][0]:
                return None
        U, s, Vt = usv
        R = np.empty((2, m))  # rows: v and v - J qtil
        R[0] = self.v
        np.subtract(self.v, self.J @ qt, out=R[1])
        if self.damped:
            inv: tuple = (damped_pinv(M, self.damping, self.threshold),)
        else:
            inv = (U, s[:m], Vt)
        Y = apply_inverse(inv, R)
        if B is not None:
            Y = Y @ B.T
        a = Y[0]
        qc = qt + Y[1]
        if sat:
            a[sat] = 0.0
            qc[sat] = vals
        return SaturationState(a, qc - a, qc, sat, vals, B, M, qt, R[1], self.v, inv)

    def violated(self, st: SaturationState) -> np.ndarray:
        """Mask of the joints outside the box at ``s = 1`` (beyond the tolerance)."""
        qc = st.qc
        return (qc > self.hi_t) | (qc < self.lo_t)

    def scale(self, st: SaturationState, viol: np.ndarray) -> tuple[float, int]:
        """Largest ``s`` in ``[0, 1]`` keeping the joints in the box (-1 if none), and the most
        critical violated joint (smallest upper end of its interval).

        Per joint ``i``: ``lo_i <= s a_i + b_i <= hi_i`` gives ``s`` between
        ``(lo_i - b_i)/a_i`` and ``(hi_i - b_i)/a_i``; with ``a_i = 0`` these are
        ``(-inf, inf)`` when ``b_i`` is in the box (no constraint, saturated joints included) and
        an empty interval when it is not.
        """
        a, b = st.a, st.b
        with np.errstate(divide="ignore", invalid="ignore"):
            r_lo = (self.lo_t - b) / a
            r_hi = (self.hi_t - b) / a
        up = np.fmax(r_lo, r_hi)  # lo_t < hi_t: the larger end is the upper one for any a_i
        s_max = min(float(up.min()), 1.0)
        s_min = float(np.fmin(r_lo, r_hi).max())
        scale = s_max if (s_max >= 0.0 and s_max >= s_min) else -1.0
        up[~viol] = np.inf
        j = int(up.argmin())
        if not viol[j]:  # every violated joint has an a_i = 0, b_i < lo_i: take the first
            j = int(viol.argmax())
        return scale, j

    def saturable(self, st: SaturationState, j: int) -> bool:
        """Whether the task can still move joint ``j`` (else saturating it cannot hold)."""
        if st.B is None:
            return True
        row = st.B[j]
        return float(row @ row) > SATURABLE_TOL**2
