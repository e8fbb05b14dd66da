"""The per-step problem every strategy solves, and the answer it gives.

A step problem is the stack of prioritized tasks at one control instant: task ``k``
(highest priority first) asks for the task velocity ``v_k`` through its Jacobian ``J_k``,
and the joint velocity must stay in the box ``lower <= qdot <= upper``.

One representation is kept: the stacked Jacobian ``J`` (``M x n``, C order), the stacked
velocities ``v`` (``M``) and the row starts (task ``k`` owns rows ``starts[k]:starts[k+1]``).
The per-task sequences :attr:`StepProblem.jacobians` and :attr:`StepProblem.velocities` are
read-only views of them, made on first access.

A level may also hold inequality rows ``lo_k <= C_k qdot <= hi_k``, stacked the same way
(:attr:`StepProblem.stacked_inequality`, :attr:`StepProblem.inequality_starts`); a problem
without any has none stored, and the strategies' paths for it are unchanged.
"""

from __future__ import annotations

import numbers
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from .errors import ProblemError
from .kernels.box import finite_bound_scale

__all__ = ["ProblemError", "StepProblem", "StepResult", "bound_scale"]


def _as_array(name: str, value: object, ndim: int, allow_inf: bool = False) -> np.ndarray:
    """``value`` as a float array of ``ndim`` dimensions (a scalar is one entry when
    ``ndim == 1``); NaN is refused, and infinities unless ``allow_inf``. Complex, boolean and
    string values are refused too: numpy would silently drop an imaginary part, and turn
    ``True`` or ``"1.5"`` into numbers."""
    if value is None:
        raise ProblemError(f"{name} is missing: give a numeric array")
    try:
        raw = np.asarray(value)
        kind = raw.dtype.kind
        if kind == "O":  # Python objects (huge ints, Fractions, nested ragged lists, ...)
            flat = raw.ravel()
            if any(isinstance(x, (complex, np.complexfloating)) for x in flat):
                kind = "c"
            elif any(isinstance(x, (bool, np.bool_, str, bytes)) for x in flat):
                kind = "U"
        if kind == "c":
            raise ProblemError(f"{name} must be real, got complex values: {_short(value)}")
        if kind == "b":
            raise ProblemError(f"{name} must be numeric, got booleans: {_short(value)}")
        if kind in "USV":
            raise ProblemError(f"{name} must be numeric, got {_short(value)}")
        arr = np.array(raw, dtype=float)
    except ProblemError:
        raise
    except (TypeError, ValueError, OverflowError) as exc:
        raise ProblemError(
            f"{name} must be a numeric array, got {_short(value)} ({_one_line(exc)})"
        ) from None
    if ndim == 1 and arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != ndim:
        raise ProblemError(f"{name} must be {ndim}-D, got shape {arr.shape}")
    bad = np.isnan(arr) if allow_inf else ~np.isfinite(arr)
    if np.any(bad):
        what = "NaN" if allow_inf else "NaN or infinite values"
        where = np.argwhere(bad)[:3].tolist()
        raise ProblemError(f"{name} contains {what} (at {where}, shape {arr.shape})")
    return arr


def _short(value: object, limit: int = 80) -> str:
    """``repr(value)`` on one line, cut to ``limit`` characters."""
    text = _one_line(repr(value))
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def bound_scale(lower: np.ndarray, upper: np.ndarray) -> float:
    """``max |bound|`` over the finite bounds (0 when there is none): the size of the box that
    relative tolerances refer to; an infinite bound (an unbounded joint) has no size. (A
    compiled loop: it runs at every step of every strategy.)"""
    return float(finite_bound_scale(lower, upper))


def _bounds(name: str, value: object, n: int) -> np.ndarray:
    """A bound of shape ``(n,)``: scalars are broadcast, ``+-inf`` means unbounded."""
    b = _as_array(name, value, 1, allow_inf=True)
    if b.shape == (1,):
        b = np.full(n, b[0])
    if b.shape != (n,):
        raise ProblemError(f"{name} has shape {b.shape}, expected ({n},) or a scalar")
    return np.ascontiguousarray(b)


def _row_starts(sizes: Sequence[int]) -> np.ndarray:
    starts = np.zeros(len(sizes) + 1, dtype=np.int64)
    np.cumsum(sizes, out=starts[1:])
    return starts


class StepProblem:
    """One control step of prioritized inverse kinematics.

    Parameters
    ----------
    jacobians
        Task Jacobians ``J_k``, each of shape ``(m_k, n)``, highest priority first; any
        iterable. ``m_k = 0`` (a task with nothing to ask this step) is allowed.
    velocities
        Desired task velocities ``v_k`` of shape ``(m_k,)`` (task units per second).
    lower, upper
        Joint-velocity bounds of shape ``(n,)`` [rad/s or m/s]; scalars are broadcast;
        ``-inf``/``+inf`` leave a joint unbounded (a floating base). ``lower <= upper``.
    q
        Optional configuration, shape ``(nq,)`` with ``nq >= n`` (a free-flyer base or a
        continuous joint has more configuration than velocity coordinates).
    dt
        Optional sampling time [s].
    errors, gains
        Optional task errors ``e_k`` (shape ``(m_k,)``) and CLIK gains ``lambda_k``, for
        strategies that want them (``v_k = lambda_k e_k`` in regulation).
    names
        Optional task names, for messages.
    inequalities
        Optional, one entry per level: None, or ``(C_k, lo_k, hi_k)`` with ``C_k`` of shape
        ``(r_k, n)`` and ``lo_k``, ``hi_k`` of shape ``(r_k,)`` (scalars broadcast), the rows
        ``lo_k <= C_k qdot <= hi_k`` (task units per second). One side of a row may be
        infinite, not both; ``lo_k <= hi_k``. A level may hold equality rows, inequality rows
        or both (``m_k = 0`` with inequality rows only).

    The stacked arrays are :attr:`stacked_jacobian` (``M x n``), :attr:`stacked_velocity`
    (``M``) and :attr:`row_starts` (int64, ``p + 1``); the inequality rows are
    :attr:`stacked_inequality` (``R x n``), :attr:`inequality_lower`, :attr:`inequality_upper`
    (``R``) and :attr:`inequality_starts` (int64, ``p + 1``). Strategies must not modify any
    array.
    """

    __slots__ = ("stacked_jacobian", "stacked_velocity", "row_starts", "lower", "upper", "q",
                 "dt", "gains", "names", "_stacked_error", "_views",
                 "_ineq", "_ineq_views")  # fmt: skip

    stacked_jacobian: np.ndarray
    stacked_velocity: np.ndarray
    row_starts: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    q: np.ndarray | None
    dt: float | None
    gains: tuple[float, ...] | None
    names: tuple[str, ...] | None
    _stacked_error: np.ndarray | None
    _views: tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...], tuple[np.ndarray, ...]] | None
    _ineq: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None
    _ineq_views: tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...] | None

    def __init__(
        self,
        jacobians: Iterable[object],
        velocities: Iterable[object],
        lower: object,
        upper: object,
        q: object | None = None,
        dt: float | None = None,
        errors: Iterable[object] | None = None,
        gains: Iterable[float] | None = None,
        names: Iterable[str] | None = None,
        inequalities: Iterable[object] | None = None,
    ) -> None:
        jacs = [
            _as_array(f"jacobians[{k}]", J, 2)
            for k, J in enumerate(_listed("jacobians", jacobians))
        ]
        vel_list = _listed("velocities", velocities)
        if not jacs:
            raise ProblemError("a step problem needs at least one task")
        if len(vel_list) != len(jacs):
            raise ProblemError(
                f"{len(jacs)} Jacobians but {len(vel_list)} velocities: "
                "give one desired velocity per task"
            )
        n = jacs[0].shape[1]
        if n == 0:
            raise ProblemError("jacobians[0] has no columns: the robot needs at least one joint")
        vels = []
        for k, (J, v) in enumerate(zip(jacs, vel_list, strict=True)):
            if J.shape[1] != n:
                raise ProblemError(
                    f"jacobians[{k}] has {J.shape[1]} columns but jacobians[0] has {n}: "
                    "all tasks must act on the same joints"
                )
            v = _as_array(f"velocities[{k}]", v, 1)
            if v.shape != (J.shape[0],):
                raise ProblemError(
                    f"velocities[{k}] has shape {v.shape} but jacobians[{k}] has "
                    f"{J.shape[0]} rows: expected shape ({J.shape[0]},)"
                )
            vels.append(v)
        lo, hi = _bounds("lower", lower, n), _bounds("upper", upper, n)
        for name, b, value in (("lower", lo, np.inf), ("upper", hi, -np.inf)):
            bad = np.flatnonzero(b == value)
            if bad.size:
                raise ProblemError(
                    f"{name} = {value} for joints {bad.tolist()} leaves no admissible velocity"
                )
        bad = np.flatnonzero(lo > hi)
        if bad.size:
            raise ProblemError(
                f"lower > upper for joints {bad.tolist()} "
                f"(lower={lo[bad].tolist()}, upper={hi[bad].tolist()}): swap or fix them"
            )
        p = len(jacs)
        err = None
        if errors is not None:
            err_list = _listed("errors", errors)
            if len(err_list) != p:
                raise ProblemError(f"errors has {len(err_list)} entries for {p} tasks")
            errs = [_as_array(f"errors[{k}]", e, 1) for k, e in enumerate(err_list)]
            for k, (e, J) in enumerate(zip(errs, jacs, strict=True)):
                if e.shape != (J.shape[0],):
                    raise ProblemError(
                        f"errors[{k}] has shape {e.shape}, expected ({J.shape[0]},) like "
                        f"jacobians[{k}]"
                    )
            err = np.concatenate(errs)
        if q is not None:
            q = _as_array("q", q, 1)
            if q.size < n:
                raise ProblemError(
                    f"q has shape {q.shape}, expected at least ({n},): a configuration has as "
                    "many coordinates as velocities or more"
                )
        if dt is not None:
            dt = _positive_seconds(dt)
        gains_t = None
        if gains is not None:
            gains_t = tuple(_real(f"gains[{k}]", g) for k, g in enumerate(_listed("gains", gains)))
            if len(gains_t) != p:
                raise ProblemError(f"gains has {len(gains_t)} entries for {p} tasks")
        names_t = None
        if names is not None:
            if isinstance(names, (str, bytes)):
                raise ProblemError(f"names must be a sequence of task names, got {names!r}")
            names_t = tuple(_name(f"names[{k}]", s) for k, s in enumerate(_listed("names", names)))
            if len(names_t) != p:
                raise ProblemError(f"names has {len(names_t)} entries for {p} tasks")
        ineq = None if inequalities is None else _inequality_rows(inequalities, p, n)
        self._set(
            np.ascontiguousarray(np.vstack(jacs)),
            np.ascontiguousarray(np.concatenate(vels)),
            _row_starts([J.shape[0] for J in jacs]),
            lo, hi, q, dt, err, gains_t, names_t,
            *(ineq or (None, None, None, None)),
        )  # fmt: skip

    def _set(self, J, v, starts, lower, upper, q, dt, error, gains, names,
             C=None, c_lower=None, c_upper=None, c_starts=None) -> None:  # fmt: skip
        self.stacked_jacobian = J
        self.stacked_velocity = v
        self.row_starts = starts
        self.lower = lower
        self.upper = upper
        self.q = q
        self.dt = dt
        self._stacked_error = error
        self.gains = gains
        self.names = names
        self._views = None
        self._ineq = None if C is None else (C, c_lower, c_upper, c_starts)
        self._ineq_views = None

    @classmethod
    def _from_stacked(
        cls,
        jacobian: np.ndarray,
        velocity: np.ndarray,
        starts: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        q: np.ndarray | None = None,
        dt: float | None = None,
        error: np.ndarray | None = None,
        gains: tuple[float, ...] | None = None,
        names: tuple[str, ...] | None = None,
        inequality: np.ndarray | None = None,
        inequality_lower: np.ndarray | None = None,
        inequality_upper: np.ndarray | None = None,
        inequality_starts: np.ndarray | None = None,
    ) -> StepProblem:
        """The fast path, without validation: the caller guarantees float64 C-ordered arrays of
        consistent shapes (the simulator's hot loop and the kernels' tests). The inequality
        rows are all four given (``R >= 1`` rows) or all None (no inequality)."""
        self = object.__new__(cls)
        self._set(jacobian, velocity, starts, lower, upper, q, dt, error, gains, names,
                  inequality, inequality_lower, inequality_upper, inequality_starts)  # fmt: skip
        return self

    def _blocks(
        self,
    ) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
        """``(jacobians, velocities, errors)`` as views of the stacked arrays (cached)."""
        if self._views is None:
            b = self.row_starts.tolist()
            spans = list(zip(b[:-1], b[1:], strict=True))
            J, v, e = self.stacked_jacobian, self.stacked_velocity, self._stacked_error
            self._views = (
                tuple(J[i:j] for i, j in spans),
                tuple(v[i:j] for i, j in spans),
                () if e is None else tuple(e[i:j] for i, j in spans),
            )
        return self._views

    @property
    def jacobians(self) -> tuple[np.ndarray, ...]:
        """Task Jacobians ``J_k``, shape ``(m_k, n)`` each (views of the stacked one)."""
        return self._blocks()[0]

    @property
    def velocities(self) -> tuple[np.ndarray, ...]:
        """Desired task velocities ``v_k``, shape ``(m_k,)`` each."""
        return self._blocks()[1]

    @property
    def errors(self) -> tuple[np.ndarray, ...] | None:
        """Task errors ``e_k``, shape ``(m_k,)`` each, or None when not given."""
        return None if self._stacked_error is None else self._blocks()[2]

    @property
    def has_inequalities(self) -> bool:
        """True when some level holds inequality rows."""
        return self._ineq is not None

    @property
    def stacked_inequality(self) -> np.ndarray:
        """Stacked inequality rows ``C`` (``R x n``, float64, C order; ``(0, n)`` when none)."""
        return np.zeros((0, self.n)) if self._ineq is None else self._ineq[0]

    @property
    def inequality_lower(self) -> np.ndarray:
        """Lower sides ``lo`` of the inequality rows, shape ``(R,)`` (``-inf``: none)."""
        return np.zeros(0) if self._ineq is None else self._ineq[1]

    @property
    def inequality_upper(self) -> np.ndarray:
        """Upper sides ``hi`` of the inequality rows, shape ``(R,)`` (``+inf``: none)."""
        return np.zeros(0) if self._ineq is None else self._ineq[2]

    @property
    def inequality_starts(self) -> np.ndarray:
        """Row starts of the inequality rows (int64, ``p + 1``): level ``k`` owns rows
        ``inequality_starts[k]:inequality_starts[k+1]`` (all zeros when none)."""
        if self._ineq is None:
            return np.zeros(self.num_tasks + 1, dtype=np.int64)
        return self._ineq[3]

    @property
    def inequalities(self) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...]:
        """Per level ``(C_k, lo_k, hi_k)``, views of the stacked arrays (``(0, n)`` and
        ``(0,)`` arrays for a level without inequality rows)."""
        if self._ineq_views is None:
            C, lo, hi = self.stacked_inequality, self.inequality_lower, self.inequality_upper
            b = self.inequality_starts.tolist()
            self._ineq_views = tuple(
                (C[i:j], lo[i:j], hi[i:j]) for i, j in zip(b[:-1], b[1:], strict=True)
            )
        return self._ineq_views

    @property
    def n(self) -> int:
        """Number of velocity coordinates (columns of every Jacobian)."""
        return self.stacked_jacobian.shape[1]

    @property
    def num_tasks(self) -> int:
        """Number of priority levels."""
        return self.row_starts.size - 1

    def task_name(self, k: int) -> str:
        """Name of task ``k`` (its index where no names were given)."""
        return self.names[k] if self.names is not None else f"task{k + 1}"

    def __repr__(self) -> str:
        sizes = np.diff(self.row_starts).tolist()
        if self._ineq is None:
            return f"StepProblem(n={self.n}, task rows={sizes})"
        rows = np.diff(self._ineq[3]).tolist()
        return f"StepProblem(n={self.n}, task rows={sizes}, inequality rows={rows})"


def _inequality_rows(
    entries: Iterable[object], p: int, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """The validated, stacked ``(C, lo, hi, starts)`` of one ``inequalities`` entry per level
    (None for a level without rows); None when no level has a row."""
    items = _listed("inequalities", entries)
    if len(items) != p:
        raise ProblemError(
            f"inequalities has {len(items)} entries for {p} levels: give one per level (or None)"
        )
    Cs, los, his = [], [], []
    for k, item in enumerate(items):
        if item is None:
            Cs.append(np.zeros((0, n)))
            los.append(np.zeros(0))
            his.append(np.zeros(0))
            continue
        if not isinstance(item, (tuple, list)) or len(item) != 3:
            raise ProblemError(
                f"inequalities[{k}] must be None or a tuple (C, lower, upper), got {_short(item)}"
            )
        C = _as_array(f"inequalities[{k}] C", item[0], 2)
        if C.shape[1] != n:
            raise ProblemError(
                f"inequalities[{k}] C has {C.shape[1]} columns, expected {n} like the Jacobians"
            )
        r = C.shape[0]
        sides = []
        for side, value in (("lower", item[1]), ("upper", item[2])):
            b = _as_array(f"inequalities[{k}] {side}", value, 1, allow_inf=True)
            if b.shape == (1,) and r != 1:
                b = np.full(r, b[0])
            if b.shape != (r,):
                raise ProblemError(
                    f"inequalities[{k}] {side} has shape {b.shape}, expected ({r},) or a scalar"
                )
            sides.append(b)
        lo, hi = sides
        bad = np.flatnonzero((lo == np.inf) | (hi == -np.inf) | (np.isinf(lo) & np.isinf(hi)))
        if bad.size:
            raise ProblemError(
                f"inequalities[{k}] rows {bad.tolist()} have no finite side (or lower = +inf, "
                "upper = -inf): a row needs one finite bound"
            )
        bad = np.flatnonzero(lo > hi)
        if bad.size:
            raise ProblemError(
                f"inequalities[{k}] has lower > upper in rows {bad.tolist()} "
                f"(lower={lo[bad].tolist()}, upper={hi[bad].tolist()})"
            )
        Cs.append(C)
        los.append(lo)
        his.append(hi)
    starts = _row_starts([C.shape[0] for C in Cs])
    if starts[-1] == 0:
        return None
    return (
        np.ascontiguousarray(np.vstack(Cs)),
        np.ascontiguousarray(np.concatenate(los)),
        np.ascontiguousarray(np.concatenate(his)),
        starts,
    )


def _listed(name: str, items: object) -> list[object]:
    """A list of an iterable's items (any iterable: a list, a generator, ...); a numpy array is
    iterated along its first axis."""
    if items is None:
        raise ProblemError(f"{name} is missing: give one entry per task")
    if isinstance(items, (str, bytes)):
        raise ProblemError(f"{name} must be a sequence with one entry per task, got {items!r}")
    try:
        return list(items)  # type: ignore[call-overload]
    except TypeError:
        raise ProblemError(
            f"{name} must be a sequence with one entry per task, got {_short(items)}"
        ) from None


def _real(name: str, value: object) -> float:
    """``value`` as a finite float; booleans, strings and complex numbers are refused."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ProblemError(f"{name} must be a real number, got {_short(value)}")
    try:
        out = float(value)
    except (TypeError, ValueError, OverflowError):
        out = np.nan
    if not np.isfinite(out):
        raise ProblemError(f"{name} must be a finite number, got {_short(value)}")
    return out


def _positive_seconds(dt: object) -> float:
    """The sampling time ``dt`` as a positive finite float, else a ProblemError naming it."""
    if isinstance(dt, (bool, np.bool_)) or not isinstance(dt, numbers.Real):
        raise ProblemError(f"dt must be a positive number of seconds, got {_short(dt)}")
    try:
        out = float(dt)
    except (TypeError, ValueError, OverflowError):
        out = np.nan
    if not (np.isfinite(out) and out > 0):
        raise ProblemError(f"dt must be a positive number of seconds, got {_short(dt)}")
    return out


def _name(name: str, value: object) -> str:
    """A task name: a string (numbers are accepted and written as text)."""
    if isinstance(value, str):
        return value
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (numbers.Number, np.generic)):
        raise ProblemError(f"{name} must be a string, got {_short(value)}")
    return str(value)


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
        Why it failed; on a step not failed, the documented answer it gave instead of its usual
        one (the run's ``noted_steps`` and ``notes``); empty otherwise.
    """

    qdot: np.ndarray
    scales: np.ndarray | None = None
    failed: bool = False
    message: str = ""
