"""The time history of one run, and its table form (``traces.parquet``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pandas is imported by to_frame: a worker process needs none
    import pandas as pd


@dataclass
class Trace:
    """Time history of one run; ``N`` steps, ``nq``/``nv`` coordinates, ``p`` tasks.

    Attributes
    ----------
    priorities
        Priority level of each task (1 = highest; tasks of one level share it).
    lower, upper
        The joint-velocity box: shape ``(nv,)`` when constant, ``(N, nv)`` when it changes at
        every step (position limits folded in).
    t
        Sample times [s], shape ``(N + 1,)``.
    q
        Configurations, shape ``(N + 1, nq)`` (the model's configuration order).
    qdot
        Commands [rad/s or m/s] applied over ``[t_i, t_i+1)``, shape ``(N, nv)``.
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
        Strategy scale factors of each task's level, shape ``(N, p)``; NaN when the strategy
        has none.
    part_norms, part_tolerances
        Per task, the norms (``(N + 1,)``) and tolerances of the parts of its error judged
        separately (a pose's position and orientation); empty dicts for other tasks.
    limit_margin
        Smallest distance of ``q(t_i)`` to a position limit, shape ``(N + 1,)``: negative
        outside the limits, ``inf`` for a robot without position limits.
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
    priorities: list[int]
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
    part_norms: list[dict[str, np.ndarray]]
    part_tolerances: list[dict[str, float]]
    limit_margin: np.ndarray
    step_time: np.ndarray
    total_time: np.ndarray
    failed: np.ndarray
    messages: list[str]

    def to_frame(self) -> pd.DataFrame:
        """The trace as a table: one row per sample ``t_0..t_N`` (``qdot`` and rates NaN at
        ``t_N``)."""
        import pandas as pd

        N = self.qdot.shape[0]

        def padded(a: np.ndarray) -> np.ndarray:
            return np.vstack((a, np.full((1, a.shape[1]), np.nan)))

        cols: dict[str, object] = {
            "case": self.case_id,
            "strategy": self.strategy,
            "step": np.arange(N + 1),
            "t": self.t,
        }
        nq, nv = self.q.shape[1], self.qdot.shape[1]
        qdot = padded(self.qdot)
        for j in range(max(nq, nv)):  # q_j beside qdot_j; a free-flyer's extra q_j comes last
            if j < nq:
                cols[f"q_{j + 1}"] = self.q[:, j]
            if j < nv:
                cols[f"qdot_{j + 1}"] = qdot[:, j]
        for k in range(len(self.task_names)):
            cols[f"error_{k + 1}"] = self.error_norm[:, k]
            cols[f"scale_{k + 1}"] = padded(self.scales)[:, k]
        if self.lower.ndim == 2:  # a box that changes at every step
            for j in range(nv):
                cols[f"qdot_min_{j + 1}"] = padded(self.lower)[:, j]
                cols[f"qdot_max_{j + 1}"] = padded(self.upper)[:, j]
        cols["step_time_us"] = np.append(self.step_time * 1e6, np.nan)
        cols["failed"] = np.append(self.failed, False)
        return pd.DataFrame(cols)
