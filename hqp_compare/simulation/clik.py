"""The CLIK simulator: ``v_k = sigma_dot_des,k + lambda_k e_k``, strategy, explicit Euler."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import SimulationError
from ..kernels import backend, planar_clik
from ..kinematics.tasks import Orientation, PointPosition, Posture
from ..problem import StepProblem
from ..strategies.base import Strategy
from .case import Case

try:
    from threadpoolctl import threadpool_limits
except ImportError:  # pragma: no cover - threadpoolctl is a dependency; stay usable without it
    threadpool_limits = None

#: BLAS threads during a run (``None``: leave the BLAS alone). One thread is fastest on the
#: small matrices of a step, and keeps parallel worker processes from oversubscribing cores.
BLAS_THREADS: int | None = 1


@dataclass
class Trace:
    """Time history of one run; ``N`` steps, ``n`` joints, ``p`` tasks.

    Attributes
    ----------
    t
        Sample times [s], shape ``(N + 1,)``.
    q
        Configurations [rad], shape ``(N + 1, n)``.
    qdot
        Commands [rad/s] applied over ``[t_i, t_i+1)``, shape ``(N, n)``.
    error_norm
        ``||e_k(t_i)||``, shape ``(N + 1, p)``.
    error_rate
        Continuous-time ``d||e_k||/dt = e_k' (sigma_dot_des,k - J_k qdot) / ||e_k||`` under the
        applied command, shape ``(N, p)`` (0 where ``e_k = 0``).
    task_velocity_norm
        ``||v_k||`` requested at each step, shape ``(N, p)``.
    direction_error
        Angle [rad] between ``J_k qdot`` and ``v_k``, shape ``(N, p)``; NaN where either is 0.
    scales
        Strategy scale factors, shape ``(N, p)``; NaN when the strategy has none.
    step_time
        Wall time [s] of ``strategy.solve`` alone, shape ``(N,)``.
    total_time
        Wall time [s] of the whole simulated step (task evaluation, problem, strategy,
        bookkeeping, integration), shape ``(N,)``.
    failed
        Steps where the strategy used its fallback, shape ``(N,)``.
    messages
        Distinct failure messages.
    """

    case_id: str
    strategy: str
    task_names: list[str]
    tolerances: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    error_norm: np.ndarray
    error_rate: np.ndarray
    task_velocity_norm: np.ndarray
    direction_error: np.ndarray
    scales: np.ndarray
    step_time: np.ndarray
    total_time: np.ndarray
    failed: np.ndarray
    messages: list[str]


def _angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise angle [rad] between ``a`` and ``b`` (shape ``(N, m)``), accurate near 0; NaN
    where either row is ~0 (``|a| <= 1e-12 max(1, |b|)`` or ``b = 0``)."""
    na = np.sqrt(np.einsum("ij,ij->i", a, a))
    nb = np.sqrt(np.einsum("ij,ij->i", b, b))
    undefined = (na <= 1e-12 * np.maximum(1.0, nb)) | (nb == 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ua = a / na[:, None]
        ub = b / nb[:, None]
        d, s = ua - ub, ua + ub
        angle = 2.0 * np.arctan2(np.sqrt(np.einsum("ij,ij->i", d, d)),
                                 np.sqrt(np.einsum("ij,ij->i", s, s)))  # fmt: skip
    angle[undefined] = np.nan
    return angle


class _Layout:
    """Columns of the run's history ``H`` (one row per sample ``t_i``): ``q`` (n), ``qdot``
    (n), stacked errors ``e`` (M), task velocities ``v`` (M) and ``J qdot`` (M)."""

    def __init__(self, n: int, starts: np.ndarray) -> None:
        M = int(starts[-1])
        self.n, self.M, self.starts = n, M, starts
        self.q = slice(0, n)
        self.qdot = slice(n, 2 * n)
        self.e = slice(2 * n, 2 * n + M)
        self.v = slice(2 * n + M, 2 * n + 2 * M)
        self.ju = slice(2 * n + 2 * M, 2 * n + 3 * M)
        self.width = 2 * n + 3 * M


def _fused_parameters(case: Case, layout: _Layout, N: int) -> tuple[np.ndarray, np.ndarray] | None:
    """``(fpar, ipar)`` of :func:`.planar_clik.clik_step`, or None when a task is not one
    of the built-in kinds on the case's arm (then every task is evaluated through its methods)."""
    n, p = layout.n, len(case.tasks)
    kinds, links = [], []
    for task in case.tasks:
        kind = {PointPosition: planar_clik.POSITION, Orientation: planar_clik.ORIENTATION,
                Posture: planar_clik.POSTURE}.get(type(task))  # fmt: skip
        arm = getattr(task, "arm", None)
        if kind is None or arm is None or arm.n != n:
            return None
        if arm is not case.arm and not np.array_equal(arm.link_lengths, case.arm.link_lengths):
            return None
        kinds.append(kind)
        links.append(getattr(task, "link", 0))
    target = np.concatenate([t.target for t in case.tasks]) if p else np.zeros(0)
    rate = np.concatenate([t.target_velocity for t in case.tasks]) if p else np.zeros(0)
    fpar = np.concatenate(([case.dt], case.arm.link_lengths, target, rate,
                           [t.gain for t in case.tasks])).astype(float)  # fmt: skip
    ipar = np.array([n, p, layout.M, N, *kinds, *links, *layout.starts], dtype=np.int64)
    return fpar, ipar


def _python_step(case: Case, layout: _Layout, N: int) -> Callable[..., bool]:
    """The task evaluation of :func:`.planar_clik.clik_step` through the tasks' own
    methods (``Task.error``, ``Task.jacobian``): any task, and the numpy backend."""
    n, dt = layout.n, case.dt
    cq, cu, ce, cv, cj = layout.q, layout.qdot, layout.e.start, layout.v.start, layout.ju
    blocks = [(task, int(a), int(b)) for task, a, b in
              zip(case.tasks, layout.starts[:-1], layout.starts[1:], strict=True)]  # fmt: skip

    def step(i: int, H: np.ndarray, Jprev: np.ndarray, Jnew: np.ndarray, u: np.ndarray,
             fpar: None = None, ipar: None = None) -> bool:  # fmt: skip
        if i > 0:
            if not np.all(np.isfinite(u)):
                return False
            H[i - 1, cu] = u
            H[i - 1, cj] = Jprev @ u
            H[i, cq] = H[i - 1, cq] + dt * u
        q = H[i, :n]
        t = i * dt
        for task, a, b in blocks:
            e = task.error(q, t)
            H[i, ce + a : ce + b] = e
            if i < N:
                Jnew[a:b] = task.jacobian(q)
                H[i, cv + a : cv + b] = task.target_velocity + task.gain * e
        return True

    return step


def _blas_limits() -> contextlib.AbstractContextManager:
    if BLAS_THREADS is None or threadpool_limits is None:
        return contextlib.nullcontext()
    return threadpool_limits(limits=BLAS_THREADS, user_api="blas")


def simulate(case: Case, strategy: Strategy, label: str | None = None) -> Trace:
    """Run ``strategy`` on ``case`` from ``q0`` for ``case.steps`` steps.

    At step ``i`` (time ``t_i = i T``): evaluate every task, build the :class:`StepProblem` with
    ``v_k = sigma_dot_des,k(t_i) + lambda_k e_k``, time ``strategy.solve`` alone, then
    ``q_{i+1} = q_i + T qdot_i``.

    The problem is a :meth:`StepProblem.from_stacked` one (per-task views made on demand). The
    loop keeps only what the next step needs; the per-step metrics of the trace (error rates,
    task-velocity norms, direction errors) are computed afterwards, vectorised, from the
    recorded errors, velocities and ``J_k qdot``. With the numba backend and built-in tasks the
    task evaluation of step ``i`` and the bookkeeping and Euler update of step ``i - 1`` are one
    compiled call (:func:`.planar_clik.clik_step`); other tasks go through their
    ``error``/``jacobian`` methods. ``total_time`` holds the intervals between consecutive step
    ends, so each step's integration is counted in the next step's interval. BLAS runs on
    :data:`BLAS_THREADS` threads (oversubscribed BLAS threads on tiny matrices cost 10-100x
    when worker processes share the cores).

    Raises
    ------
    SimulationError
        If the strategy raises or returns a command of the wrong shape or with NaN.
    """
    label = label or strategy.name
    N, n, p = case.steps, case.arm.n, len(case.tasks)
    dt = case.dt
    tasks = case.tasks
    starts = np.zeros(p + 1, dtype=np.int64)
    np.cumsum([task.dim for task in tasks], out=starts[1:])
    lay = _Layout(n, starts)
    M = lay.M
    H = np.zeros((N + 1, lay.width))
    H[0, :n] = case.q0
    scales = np.full((N, p), np.nan)
    step_time = np.empty(N)
    total_time = np.empty(N)
    failed = np.zeros(N, dtype=bool)
    messages: list[str] = []
    gains = [task.gain for task in tasks]
    names = [task.name for task in tasks]
    fused = _fused_parameters(case, lay, N) if backend.get_backend() == "numba" else None
    if fused is not None:
        advance, (fpar, ipar) = planar_clik.clik_step, fused
    else:
        advance, fpar, ipar = _python_step(case, lay, N), None, None
    lower = np.ascontiguousarray(case.lower, dtype=float)
    upper = np.ascontiguousarray(case.upper, dtype=float)
    make = StepProblem.stacked_factory(starts, lower, upper, lay.q, lay.e, dt=dt, gains=gains,
                                       names=names)  # fmt: skip
    cv = lay.v
    shape = (n,)
    f64 = np.dtype(np.float64)
    solve = strategy.solve
    clock = time.perf_counter
    strategy.reset()
    with _blas_limits():
        Jprev = np.zeros((M, n))
        u = np.zeros(n)
        step_start = clock()
        for i in range(N + 1):
            Jnew = np.empty((M, n))
            if not advance(i, H, Jprev, Jnew, u, fpar, ipar):
                raise SimulationError(
                    f"strategy {label!r} returned qdot={u!r} at step {i - 1} of case "
                    f"{case.id!r}: expected {n} finite values"
                )
            if i == N:
                break
            row = H[i]
            problem = make(Jnew, row[cv], row)
            start = clock()
            try:
                result = solve(problem)
            except Exception as exc:
                raise SimulationError(
                    f"strategy {label!r} raised at step {i} (t={i * dt:.4f} s) of case "
                    f"{case.id!r}: {type(exc).__name__}: {exc}"
                ) from exc
            step_time[i] = clock() - start
            u = result.qdot
            if type(u) is not np.ndarray or u.dtype is not f64 or not u.flags.c_contiguous:
                u = np.ascontiguousarray(u, dtype=float)
            if u.shape != shape:
                raise SimulationError(
                    f"strategy {label!r} returned qdot={u!r} at step {i} of case {case.id!r}: "
                    f"expected {n} finite values"
                )
            if result.scales is not None:
                scales[i] = result.scales
            if result.failed:
                failed[i] = True
                if result.message and result.message not in messages:
                    messages.append(result.message)
            Jprev = Jnew
            now = clock()
            total_time[i] = now - step_start
            step_start = now
    return _trace(case, label, lay, H, scales, step_time, total_time, failed, messages)


def _trace(case, label, lay, H, scales, step_time, total_time, failed, messages) -> Trace:
    """The trace of a run from its history ``H`` (vectorised per-step metrics)."""
    N, p = H.shape[0] - 1, len(case.tasks)
    E, V, JU = H[:, lay.e], H[:N, lay.v], H[:N, lay.ju]
    error_norm = np.empty((N + 1, p))
    error_rate = np.zeros((N, p))
    vnorm = np.empty((N, p))
    direction = np.empty((N, p))
    for k, task in enumerate(case.tasks):
        a, b = int(lay.starts[k]), int(lay.starts[k + 1])
        e, v, ju = E[:, a:b], V[:, a:b], JU[:, a:b]
        error_norm[:, k] = np.sqrt(np.einsum("ij,ij->i", e, e))
        vnorm[:, k] = np.sqrt(np.einsum("ij,ij->i", v, v))
        en = error_norm[:N, k]
        moving = en > 0
        rate = np.einsum("ij,ij->i", e[:N], task.target_velocity - ju)
        error_rate[moving, k] = rate[moving] / en[moving]
        direction[:, k] = _angles(ju, v)
    return Trace(
        case_id=case.id,
        strategy=label,
        task_names=[task.name for task in case.tasks],
        tolerances=np.array([task.tolerance for task in case.tasks]),
        lower=case.lower,
        upper=case.upper,
        t=case.dt * np.arange(N + 1),
        q=H[:, lay.q].copy(),
        qdot=H[:N, lay.qdot].copy(),
        error_norm=error_norm,
        error_rate=error_rate,
        task_velocity_norm=vnorm,
        direction_error=direction,
        scales=scales,
        step_time=step_time,
        total_time=total_time,
        failed=failed,
        messages=messages,
    )
