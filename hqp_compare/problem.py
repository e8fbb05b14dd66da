"""The per-step problem every strategy solves, and the answer it gives.

A step problem is the stack of prioritized tasks at one control instant: task ``k``
(highest priority first) asks for the task velocity ``v_k`` through its Jacobian ``J_k``,
and the joint velocity must stay in the box ``lower <= qdot <= upper``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np


class ProblemError(ValueError):
    """A step problem is malformed (shapes, non-finite values, inverted bounds)."""


def _as_finite(name: str, value: object, ndim: int) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ProblemError(f"{name} must be a numeric array, got {value!r} ({exc})") from None
    if ndim == 1 and arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != ndim:
        raise ProblemError(f"{name} must be {ndim}-D, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ProblemError(f"{name} contains NaN or infinite values: {arr}")
    return arr


@dataclass(frozen=True, eq=False)
class StepProblem:
    """One control step of prioritized inverse kinematics.

    Parameters
    ----------
    jacobians
        Task Jacobians ``J_k``, each of shape ``(m_k, n)``, highest priority first.
    velocities
        Desired task velocities ``v_k`` of shape ``(m_k,)`` (task units per second).
    lower, upper
        Joint-velocity bounds of shape ``(n,)`` [rad/s]; scalars are broadcast.
        ``lower <= upper`` is required.
    q
        Optional joint configuration, shape ``(n,)`` [rad].
    dt
        Optional sampling time [s].
    errors, gains
        Optional task errors ``e_k`` (shape ``(m_k,)``) and CLIK gains ``lambda_k``, for
        strategies that want them (``v_k = lambda_k e_k`` in regulation).
    names
        Optional task names, for messages.
    """

    jacobians: Sequence[np.ndarray]
    velocities: Sequence[np.ndarray]
    lower: np.ndarray
    upper: np.ndarray
    q: np.ndarray | None = None
    dt: float | None = None
    errors: Sequence[np.ndarray] | None = None
    gains: Sequence[float] | None = None
    names: Sequence[str] | None = field(default=None)

    def __post_init__(self) -> None:
        if len(self.jacobians) == 0:
            raise ProblemError("a step problem needs at least one task")
        if len(self.velocities) != len(self.jacobians):
            raise ProblemError(
                f"{len(self.jacobians)} Jacobians but {len(self.velocities)} velocities: "
                "give one desired velocity per task"
            )
        jacs = tuple(_as_finite(f"jacobians[{k}]", J, 2) for k, J in enumerate(self.jacobians))
        n = jacs[0].shape[1]
        if n == 0:
            raise ProblemError("jacobians[0] has no columns: the robot needs at least one joint")
        vels = []
        for k, (J, v) in enumerate(zip(jacs, self.velocities, strict=True)):
            if J.shape[1] != n:
                raise ProblemError(
                    f"jacobians[{k}] has {J.shape[1]} columns but jacobians[0] has {n}: "
                    "all tasks must act on the same joints"
                )
            v = _as_finite(f"velocities[{k}]", v, 1)
            if v.shape != (J.shape[0],):
                raise ProblemError(
                    f"velocities[{k}] has shape {v.shape} but jacobians[{k}] has "
                    f"{J.shape[0]} rows: expected shape ({J.shape[0]},)"
                )
            vels.append(v)
        lower = _as_finite("lower", self.lower, 1)
        upper = _as_finite("upper", self.upper, 1)
        lower = np.broadcast_to(lower, (n,)).copy() if lower.shape == (1,) else lower
        upper = np.broadcast_to(upper, (n,)).copy() if upper.shape == (1,) else upper
        for name, b in (("lower", lower), ("upper", upper)):
            if b.shape != (n,):
                raise ProblemError(f"{name} has shape {b.shape}, expected ({n},) or a scalar")
        bad = np.flatnonzero(lower > upper)
        if bad.size:
            raise ProblemError(
                f"lower > upper for joints {bad.tolist()} "
                f"(lower={lower[bad].tolist()}, upper={upper[bad].tolist()}): swap or fix them"
            )
        object.__setattr__(self, "jacobians", jacs)
        object.__setattr__(self, "velocities", tuple(vels))
        object.__setattr__(self, "lower", lower)
        object.__setattr__(self, "upper", upper)
        if self.q is not None:
            q = _as_finite("q", self.q, 1)
            if q.shape != (n,):
                raise ProblemError(f"q has shape {q.shape}, expected ({n},)")
            object.__setattr__(self, "q", q)
        if self.dt is not None and not (np.isfinite(self.dt) and self.dt > 0):
            raise ProblemError(f"dt must be a positive number of seconds, got {self.dt!r}")
        if self.errors is not None:
            if len(self.errors) != len(jacs):
                raise ProblemError(f"{len(self.errors)} errors for {len(jacs)} tasks")
            errs = tuple(_as_finite(f"errors[{k}]", e, 1) for k, e in enumerate(self.errors))
            object.__setattr__(self, "errors", errs)
        if self.gains is not None and len(self.gains) != len(jacs):
            raise ProblemError(f"{len(self.gains)} gains for {len(jacs)} tasks")
        if self.names is not None and len(self.names) != len(jacs):
            raise ProblemError(f"{len(self.names)} names for {len(jacs)} tasks")

    @classmethod
    def unchecked(
        cls,
        jacobians: Sequence[np.ndarray],
        velocities: Sequence[np.ndarray],
        lower: np.ndarray,
        upper: np.ndarray,
        **context: object,
    ) -> StepProblem:
        """Build without validation, for callers that construct well-formed float arrays.

        The simulator uses it in its hot loop; everything else should call the constructor.
        """
        self = object.__new__(cls)
        for key, value in (
            ("jacobians", tuple(jacobians)),
            ("velocities", tuple(velocities)),
            ("lower", lower),
            ("upper", upper),
            ("q", None),
            ("dt", None),
            ("errors", None),
            ("gains", None),
            ("names", None),
            *context.items(),
        ):
            object.__setattr__(self, key, value)
        return self

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.jacobians[0].shape[1]

    @property
    def num_tasks(self) -> int:
        """Number of priority levels."""
        return len(self.jacobians)

    def task_name(self, k: int) -> str:
        """Name of task ``k`` (its index where no names were given)."""
        return self.names[k] if self.names is not None else f"task{k + 1}"


@dataclass
class StepResult:
    """What a strategy returns for one step.

    Attributes
    ----------
    qdot
        Joint-velocity command, shape ``(n,)`` [rad/s].
    scales
        Per-task scale factors in ``[0, 1]`` (shape ``(p,)``) for strategies that scale tasks
        (alpha, sns), else ``None``.
    failed
        True when the strategy could not solve the step and used its documented fallback.
    message
        Why it failed (empty when it did not).
    """

    qdot: np.ndarray
    scales: np.ndarray | None = None
    failed: bool = False
    message: str = ""
