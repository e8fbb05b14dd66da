"""The CLIK simulator: ``v_k = sigma_dot_des,k + lambda_k e_k``, strategy, explicit Euler."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..problem import StepProblem
from ..strategies.base import Strategy
from .case import Case


class SimulationError(RuntimeError):
    """A strategy returned something unusable (wrong shape, NaN) or raised during a run."""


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
    failed: np.ndarray
    messages: list[str]


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    """Angle [rad] between two vectors, accurate near 0 (NaN if either is ~0)."""
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    if na <= 1e-12 * max(1.0, nb) or nb == 0.0:
        return np.nan
    a, b = a / na, b / nb
    return float(2.0 * np.arctan2(np.linalg.norm(a - b), np.linalg.norm(a + b)))


def simulate(case: Case, strategy: Strategy, label: str | None = None) -> Trace:
    """Run ``strategy`` on ``case`` from ``q0`` for ``case.steps`` steps.

    At step ``i`` (time ``t_i = i T``): evaluate every task, build the :class:`StepProblem` with
    ``v_k = sigma_dot_des,k(t_i) + lambda_k e_k``, time ``strategy.solve`` alone, then
    ``q_{i+1} = q_i + T qdot_i``.

    Raises
    ------
    SimulationError
        If the strategy raises or returns a command of the wrong shape or with NaN.
    """
    label = label or strategy.name
    N, n, p = case.steps, case.arm.n, len(case.tasks)
    dt = case.dt
    q = np.empty((N + 1, n))
    q[0] = case.q0
    qdot = np.empty((N, n))
    error_norm = np.empty((N + 1, p))
    error_rate = np.zeros((N, p))
    vnorm = np.empty((N, p))
    direction = np.full((N, p), np.nan)
    scales = np.full((N, p), np.nan)
    step_time = np.empty(N)
    failed = np.zeros(N, dtype=bool)
    messages: list[str] = []
    gains = [task.gain for task in case.tasks]
    names = [task.name for task in case.tasks]
    strategy.reset()
    for i in range(N + 1):
        t = i * dt
        errors = [task.error(q[i], t) for task in case.tasks]
        error_norm[i] = [np.linalg.norm(e) for e in errors]
        if i == N:
            break
        jacobians = [task.jacobian(q[i]) for task in case.tasks]
        velocities = [
            task.target_velocity + task.gain * e for task, e in zip(case.tasks, errors, strict=True)
        ]
        problem = StepProblem.unchecked(
            jacobians, velocities, case.lower, case.upper,
            q=q[i], dt=dt, errors=errors, gains=gains, names=names,
        )  # fmt: skip
        start = time.perf_counter()
        try:
            result = strategy.solve(problem)
        except Exception as exc:
            raise SimulationError(
                f"strategy {label!r} raised at step {i} (t={t:.4f} s) of case {case.id!r}: "
                f"{type(exc).__name__}: {exc}"
            ) from exc
        step_time[i] = time.perf_counter() - start
        u = np.asarray(result.qdot, dtype=float)
        if u.shape != (n,) or not np.all(np.isfinite(u)):
            raise SimulationError(
                f"strategy {label!r} returned qdot={u!r} at step {i} of case {case.id!r}: "
                f"expected {n} finite values"
            )
        qdot[i] = u
        if result.scales is not None:
            scales[i] = result.scales
        if result.failed:
            failed[i] = True
            if result.message and result.message not in messages:
                messages.append(result.message)
        for k, (task, J, v, e) in enumerate(
            zip(case.tasks, jacobians, velocities, errors, strict=True)
        ):
            Ju = J @ u
            vnorm[i, k] = np.linalg.norm(v)
            if error_norm[i, k] > 0:
                error_rate[i, k] = e @ (task.target_velocity - Ju) / error_norm[i, k]
            direction[i, k] = _angle(Ju, v)
        q[i + 1] = q[i] + dt * u
    return Trace(
        case_id=case.id,
        strategy=label,
        task_names=names,
        tolerances=np.array([task.tolerance for task in case.tasks]),
        lower=case.lower,
        upper=case.upper,
        t=dt * np.arange(N + 1),
        q=q,
        qdot=qdot,
        error_norm=error_norm,
        error_rate=error_rate,
        task_velocity_norm=vnorm,
        direction_error=direction,
        scales=scales,
        step_time=step_time,
        failed=failed,
        messages=messages,
    )
