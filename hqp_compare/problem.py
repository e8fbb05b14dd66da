"""The per-step problem every strategy solves, and the answer it gives.

A step problem is the stack of prioritized tasks at one control instant: task ``k``
(highest priority first) asks for the task velocity ``v_k`` through its Jacobian ``J_k``,
and the joint velocity must stay in the box ``lower <= qdot <= upper``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .errors import ProblemError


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

    @classmethod
    def from_stacked(
        cls,
        jacobian: np.ndarray,
        velocity: np.ndarray,
        starts: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        error: np.ndarray | None = None,
        **context: object,
    ) -> StepProblem:
        """Build without validation from the stacked task arrays.

        ``jacobian`` (``M x n``, float, C order), ``velocity`` and ``error`` (``M``) stack the
        tasks, task ``k`` on rows ``starts[k]:starts[k+1]`` (``starts``: int64, ``p + 1``
        entries). The per-task ``jacobians``, ``velocities`` and ``errors`` are views of them,
        made on first access; :attr:`stacked_jacobian`, :attr:`stacked_velocity` and
        :attr:`row_starts` are these arrays themselves. ``context``: ``q``, ``dt``, ``gains``,
        ``names``.
        """
        self = object.__new__(_StackedStepProblem)
        d = self.__dict__
        d.update(_STACKED_DEFAULTS)
        d.update(context)
        d.update(stacked_jacobian=jacobian, stacked_velocity=velocity, row_starts=starts,
                 lower=lower, upper=upper, _stacked_error=error)  # fmt: skip
        return self

    @staticmethod
    def stacked_factory(
        starts: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        q_columns: slice,
        error_columns: slice,
        **context: object,
    ) -> Callable[[np.ndarray, np.ndarray, np.ndarray], StepProblem]:
        """``make(jacobian, velocity, row)``: :meth:`from_stacked` for the simulator's hot loop,
        with what does not change between steps bound once; ``q`` and the stacked errors are
        ``row[q_columns]`` and ``row[error_columns]``, sliced when first read."""
        template = {**_STACKED_DEFAULTS, **context, "row_starts": starts, "lower": lower,
                    "upper": upper, "_q_columns": q_columns,
                    "_error_columns": error_columns}  # fmt: skip
        template.pop("q")
        new = object.__new__

        def make(jacobian: np.ndarray, velocity: np.ndarray, row: np.ndarray) -> StepProblem:
            self = new(_StackedStepProblem)
            d = self.__dict__
            d.update(template)
            d["stacked_jacobian"] = jacobian
            d["stacked_velocity"] = velocity
            d["_row"] = row
            return self

        return make

    @cached_property
    def row_starts(self) -> np.ndarray:
        """Row offsets of the tasks in :attr:`stacked_jacobian`, int64, shape ``(p + 1,)``."""
        starts = np.zeros(len(self.jacobians) + 1, dtype=np.int64)
        np.cumsum([J.shape[0] for J in self.jacobians], out=starts[1:])
        return starts

    @cached_property
    def stacked_jacobian(self) -> np.ndarray:
        """All task Jacobians stacked, highest priority first, shape ``(M, n)`` (C order)."""
        return np.ascontiguousarray(np.vstack(self.jacobians), dtype=float)

    @cached_property
    def stacked_velocity(self) -> np.ndarray:
        """All desired task velocities stacked, shape ``(M,)``."""
        return np.ascontiguousarray(np.concatenate(self.velocities), dtype=float)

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


_STACKED_DEFAULTS = {"q": None, "dt": None, "gains": None, "names": None}


def _blocks(stacked: np.ndarray, starts: np.ndarray) -> tuple[np.ndarray, ...]:
    bounds = starts.tolist()
    return tuple(stacked[a:b] for a, b in zip(bounds[:-1], bounds[1:], strict=True))


class _StackedStepProblem(StepProblem):
    """A :class:`StepProblem` made by :meth:`StepProblem.from_stacked`: the per-task sequences
    are views of the stacked arrays, created when first read (strategies that work on the
    stacked arrays never pay for them)."""

    @property
    def jacobians(self) -> tuple[np.ndarray, ...]:
        d = self.__dict__
        if "_jacobians" not in d:
            d["_jacobians"] = _blocks(d["stacked_jacobian"], d["row_starts"])
        return d["_jacobians"]

    @jacobians.setter
    def jacobians(self, value) -> None:  # dataclasses.replace() goes through __init__
        self.__dict__["_jacobians"] = value
        self.__dict__.pop("stacked_jacobian", None)
        self.__dict__.pop("row_starts", None)

    @property
    def velocities(self) -> tuple[np.ndarray, ...]:
        d = self.__dict__
        if "_velocities" not in d:
            d["_velocities"] = _blocks(d["stacked_velocity"], d["row_starts"])
        return d["_velocities"]

    @velocities.setter
    def velocities(self, value) -> None:
        self.__dict__["_velocities"] = value
        self.__dict__.pop("stacked_velocity", None)

    @property
    def errors(self) -> tuple[np.ndarray, ...] | None:
        d = self.__dict__
        if "_errors" not in d:
            e = d.get("_stacked_error")
            if e is None and "_row" in d:
                e = d["_row"][d["_error_columns"]]
            d["_errors"] = None if e is None else _blocks(e, d["row_starts"])
        return d["_errors"]

    @errors.setter
    def errors(self, value) -> None:
        self.__dict__["_errors"] = value

    @property
    def q(self) -> np.ndarray | None:
        d = self.__dict__
        if "q" not in d:
            d["q"] = d["_row"][d["_q_columns"]] if "_row" in d else None
        return d["q"]

    @q.setter
    def q(self, value) -> None:
        self.__dict__["q"] = value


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
