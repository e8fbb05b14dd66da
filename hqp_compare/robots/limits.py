"""One grammar for every robot's limits: the velocity box, and position limits folded into it.

Velocity limits (:func:`velocity_limits`), per velocity coordinate ``j`` [rad/s or m/s]:

1. the model's value ``robot.velocity_limit[j]`` by default;
2. overrides: ``velocity = v`` (every joint; a floating base keeps its own) or
   ``velocity = {joint = v, ...}`` (by joint name, which covers all of a multi-DoF joint's
   coordinates, or by coordinate name such as ``root_joint:x``), each in the joint's own unit;
3. ``velocity_scale = s > 0`` multiplies every finite limit, last.

Model values are handled explicitly, never silently: ``inf`` (or ``>= 1e20``, e.g. a
free-flyer's ``1.8e308``) means unlimited (``inf``); ``0`` is an error (a locked joint must be
locked: ``locked_joints``, or given a limit); values ``>= 1000`` are kept but flagged as
likely placeholders in the report.

Position limits become a per-step velocity box (:func:`step_box`): on the
``position_limited`` coordinates,
``gain (q_min (-) q) / dt <= qdot <= gain (q_max (-) q) / dt``, intersected with the velocity
box. For these 1-DoF vector-space joints ``(-)`` is the plain difference; continuous joints and
free-flyer bases have no position limit. One Euler step ``q + dt qdot`` then closes at most the
fraction ``gain`` of the gap to a limit, so with ``gain <= 1`` no joint crosses a limit.

Default gain 0.5 (:data:`POSITION_GAIN`): the gap halves at most each step, so a solver that
meets the box only to a tolerance ``eps`` still stays inside while ``eps dt`` is below half the
gap, and the box narrows smoothly (over a band of ``2 v_max dt``, 4 mm for 2 rad/s at 1 ms)
rather than dropping from ``v_max`` to 0 in one step, which would make limit-saturation
strategies chatter; the approach costs nothing measurable in reach at these step sizes.

Outside its limits (``q < q_min`` or ``q > q_max``) a coordinate may only move back toward the
interval or stay: its bound on the violated side is clipped to 0, so the box always contains 0
and is never empty.
"""

from __future__ import annotations

import difflib
import weakref
from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..errors import RobotError
from ..kernels import backend
from ..kernels import box as box_kernels
from .base import Robot

#: Default position-limit gain (see the module doc).
POSITION_GAIN = 0.5
#: Model velocity limits at or above this are flagged as placeholders [rad/s or m/s].
PLACEHOLDER = 1000.0
#: Magnitudes at or above this mean "unlimited" (URDF and pinocchio placeholders, 1.8e308).
UNLIMITED = 1e20


@dataclass(frozen=True)
class LimitRow:
    """The limit used for one velocity coordinate and where it came from.

    ``source`` is ``"model"``, ``"override"`` or ``"unlimited"``; ``scale`` the factor applied
    last (1 when none); ``note`` flags a suspicious model value (``""`` when none).
    """

    name: str
    value: float
    source: str
    model_value: float
    scale: float
    note: str

    @property
    def origin(self) -> str:
        """``source``, with ``", scaled xS"`` when scaled."""
        scaled = self.scale != 1.0 and np.isfinite(self.value)
        return f"{self.source}, scaled x{self.scale:g}" if scaled else self.source


@dataclass(frozen=True)
class VelocityLimits:
    """Per-coordinate velocity limits: ``|qdot_j| <= limit[j]`` (``inf``: unlimited)."""

    rows: tuple[LimitRow, ...]

    @property
    def limit(self) -> np.ndarray:
        """The limits, ``(nv,)``."""
        return np.array([row.value for row in self.rows])

    @property
    def flags(self) -> tuple[str, ...]:
        """One line per flagged coordinate."""
        return tuple(f"{row.name}: {row.note}" for row in self.rows if row.note)

    def report(self) -> str:
        """A plain-text table: coordinate, limit, origin, model value, note."""
        width = max([len(row.name) for row in self.rows] + [10])
        lines = [f"{'coordinate':<{width}}  {'limit':>10}  {'model':>10}  origin"]
        for row in self.rows:
            note = f"  [{row.note}]" if row.note else ""
            lines.append(f"{row.name:<{width}}  {row.value:>10.4g}  {row.model_value:>10.4g}  "
                         f"{row.origin}{note}")  # fmt: skip
        return "\n".join(lines)

    def to_dict(self) -> list[dict[str, object]]:
        """JSON-ready rows (``None`` for ``inf``)."""

        def num(x: float) -> float | None:
            return float(x) if np.isfinite(x) else None

        return [{"name": r.name, "limit": num(r.value), "origin": r.origin,
                 "model": num(r.model_value), "note": r.note} for r in self.rows]  # fmt: skip


def _coordinates(robot: Robot) -> dict[str, list[int]]:
    """Override keys: each coordinate name, and each multi-DoF joint's name (all its
    coordinates)."""
    keys: dict[str, list[int]] = {}
    for j, name in enumerate(robot.joint_names):
        keys.setdefault(name, []).append(j)
        if ":" in name:
            keys.setdefault(name.split(":", 1)[0], []).append(j)
    return keys


def overridden(robot: Robot, model: np.ndarray, source: list[str], given: object,
               what: str) -> tuple[np.ndarray, list[str]]:  # fmt: skip
    """``model`` (one limit per velocity coordinate, ``source`` naming each) with the user's
    ``given`` limit applied: ``{joint: value}`` to those joints, a number to every joint but a
    floating base, None to none; overridden entries' source is ``"override"``. Returns copies."""
    value, source = model.copy(), list(source)
    if isinstance(given, Mapping):
        keys = _coordinates(robot)
        for key, v in given.items():
            if key not in keys:
                close = difflib.get_close_matches(str(key), list(keys), n=5, cutoff=0.5)
                raise RobotError(f"{what} limit for unknown joint {key!r}; close matches: "
                                 f"{close or 'none'}")  # fmt: skip
            for j in keys[key]:
                value[j], source[j] = _positive(v, f"{what} limit of {key!r}"), "override"
    elif given is not None:
        base = int(getattr(robot, "base_nv", 0))
        value[base:] = _positive(given, f"{what} limit")
        source[base:] = ["override"] * (robot.nv - base)
    return value, source


def _positive(value: object, where: str) -> float:
    try:
        v = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise RobotError(f"{where} must be a number, got {value!r}") from None
    if v == 0:
        raise RobotError(f"{where} is 0: lock the joint (locked_joints) instead of a zero limit")
    if not v > 0:
        raise RobotError(f"{where} must be > 0 (or inf), got {value!r}")
    return v


def velocity_limits(
    robot: Robot,
    velocity: float | Mapping[str, float] | None = None,
    velocity_scale: float = 1.0,
) -> VelocityLimits:
    """Resolve the velocity limits of ``robot`` (see the module doc for the grammar).

    Raises
    ------
    RobotError
        Unknown joint name (with close matches), a non-positive override or scale, or a model
        limit of 0 on a coordinate left without an override.
    """
    model = np.asarray(robot.velocity_limit, dtype=float)
    value, source = overridden(robot, model, ["model"] * robot.nv, velocity, "velocity")
    scale = _positive(velocity_scale, "velocity_scale")
    rows = []
    for j, name in enumerate(robot.joint_names):
        v, note = value[j], ""
        if v >= UNLIMITED or np.isinf(v):
            v, src = np.inf, "unlimited"
            if source[j] == "model" and ":" not in name:
                note = "the model gives no velocity limit"
        elif v <= 0 or not np.isfinite(v):
            raise RobotError(
                f"joint {name!r} has velocity limit {v:g} in the model: lock it (locked_joints) "
                f"or give one (velocity = {{{name} = ...}})"
            )
        else:
            src = source[j]
            if src == "model" and v >= PLACEHOLDER:
                note = f"model value {v:g} looks like a placeholder: override it"
            v = v * scale
        rows.append(LimitRow(name, float(v), src, float(model[j]), scale, note))
    return VelocityLimits(tuple(rows))


_INDEX: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _index(a: np.ndarray) -> slice | np.ndarray:
    """``a`` as a slice when it is a contiguous range (views instead of copies)."""
    a = np.asarray(a, dtype=int)
    if a.size and np.all(np.diff(a) == 1):
        return slice(int(a[0]), int(a[-1]) + 1)
    return a


def _limited(robot: Robot) -> tuple[slice | np.ndarray, slice | np.ndarray, np.ndarray,
                                    np.ndarray]:  # fmt: skip
    """``(v_index, q_index, q_min, q_max)`` of the position-limited coordinates (aligned),
    cached per robot."""
    cached = _INDEX.get(robot)
    if cached is None:
        v, i = robot.limited_v_index, robot.limited_q_index
        if v is None or i is None:
            v = i = np.flatnonzero(robot.position_limited)
            if v.size and robot.nq != robot.nv:
                raise RobotError(f"{type(robot).__name__}: position limits with nq != nv need "
                                 "limited_v_index and limited_q_index")  # fmt: skip
        lower = np.asarray(robot.position_lower, dtype=float)[i]
        upper = np.asarray(robot.position_upper, dtype=float)[i]
        cached = _index(v), _index(i), lower, upper
        _INDEX[robot] = cached
    return cached


def position_box(
    robot: Robot, q: np.ndarray, dt: float, gain: float = POSITION_GAIN
) -> tuple[np.ndarray, np.ndarray]:
    """Velocity bounds ``(lower, upper)`` [per coordinate unit/s], ``(nv,)``, keeping the next
    Euler step inside the position limits: ``gain (q_min - q) / dt`` and
    ``gain (q_max - q) / dt`` on limited coordinates (``-inf``/``inf`` elsewhere), the violated
    side clipped to 0 when ``q`` is outside (the box always contains 0)."""
    if not dt > 0:
        raise RobotError(f"position box: dt must be > 0 s, got {dt!r}")
    if not 0 < gain <= 1:
        raise RobotError(f"position-limit gain must be in (0, 1], got {gain!r}")
    v, i, q_min, q_max = _limited(robot)
    lower = np.full(robot.nv, -np.inf)
    upper = np.full(robot.nv, np.inf)
    k = gain / dt
    qi = q[i]
    gap = q_min - qi
    gap *= k
    lower[v] = np.minimum(gap, 0.0, out=gap)
    gap = q_max - qi
    gap *= k
    upper[v] = np.maximum(gap, 0.0, out=gap)
    return lower, upper


def step_box(
    robot: Robot,
    q: np.ndarray,
    dt: float,
    velocity_limit: np.ndarray,
    gain: float = POSITION_GAIN,
) -> tuple[np.ndarray, np.ndarray]:
    """The step's velocity box: ``[-velocity_limit, velocity_limit]`` intersected with
    :func:`position_box`; ``(lower, upper)``, ``(nv,)``, ``lower <= 0 <= upper``."""
    lower, upper = position_box(robot, q, dt, gain)
    np.maximum(lower, -velocity_limit, out=lower)
    np.minimum(upper, velocity_limit, out=upper)
    return lower, upper


def _gaps(robot: Robot, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    _, i, q_min, q_max = _limited(robot)
    qi = np.asarray(q, dtype=float)[i]
    return qi - q_min, q_max - qi


def min_limit_margin(robot: Robot, q: np.ndarray) -> float:
    """Smallest distance [rad or m] from ``q`` to a position limit over the limited
    coordinates: positive inside, negative outside, ``inf`` without position limits."""
    below, above = _gaps(robot, q)
    return float(min(below.min(), above.min())) if below.size else np.inf


def position_limit_violation(robot: Robot, q: np.ndarray) -> float:
    """How far [rad or m] ``q`` is outside its position limits, the maximum over the limited
    coordinates; 0 inside."""
    return max(0.0, -min_limit_margin(robot, q))


@dataclass(frozen=True)
class PositionLimitBox:
    """A case's per-step box: ``[lower, upper]`` intersected with :func:`position_box` at the
    step's ``q`` (called as ``box(q, lower, upper, dt)``; picklable, for worker processes)."""

    robot: Robot
    gain: float = POSITION_GAIN

    def __post_init__(self) -> None:
        if not 0 < self.gain <= 1:
            raise RobotError(f"position-limit gain must be in (0, 1], got {self.gain!r}")

    def __call__(
        self, q: np.ndarray, lower: np.ndarray, upper: np.ndarray, dt: float
    ) -> tuple[np.ndarray, np.ndarray]:
        return self.box(q, None, lower, upper, dt)

    def box(
        self,
        q: np.ndarray,
        previous_qdot: np.ndarray | None,
        lower: np.ndarray,
        upper: np.ndarray,
        dt: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The :class:`~hqp_compare.simulation.case.StepBox` form of ``self(q, lower, upper,
        dt)``: ``(lo, hi)``, new arrays (the previous command does not matter)."""
        # position_box, then the intersection, in a few numpy calls (the simulator's hot loop):
        # the same operations on the same operands whichever path, so the same bits; the
        # scalars gain / dt and 0 as arrays of them (a Python scalar costs numpy more per call)
        if not dt > 0:
            raise RobotError(f"position box: dt must be > 0 s, got {dt!r}")
        _, v, i, q_min, q_max, k, zero, whole, indices = self._planned(dt)
        if (backend.get_backend() == "numba" and type(q) is np.ndarray and q.dtype is _F64
                and lower.dtype is _F64 and upper.dtype is _F64):  # fmt: skip
            # the same operations in one compiled call (the numpy calls below cost ~3 us)
            lo, hi = lower.copy(), upper.copy()
            box_kernels.fold_position_limits.compiled(q, indices[0], indices[1], q_min, q_max, k,
                                                      lo, hi)  # fmt: skip
            return lo, hi
        qi = q[i]
        lo = _side(q_min, qi, k, zero, np.minimum, np.maximum, lower, v, whole)
        hi = _side(q_max, qi, k, zero, np.maximum, np.minimum, upper, v, whole)
        return lo, hi

    def _planned(self, dt: float) -> tuple:
        """``(dt, v_index, q_index, q_min, q_max, k, zero, whole, indices)``: :func:`_limited`,
        the gain over ``dt`` and 0 repeated once per limited coordinate, ``whole`` when the
        limited coordinates are all of them in order, and ``indices`` the ``(q, v)`` indices
        as int64 arrays (the compiled path); kept on this box (not pickled), made again for
        another ``dt``."""
        plan = self.__dict__.get("_plan")
        if plan is not None and plan[0] == dt:
            return plan
        v, i, q_min, q_max = _limited(self.robot)
        nv = self.robot.nv
        whole = type(v) is slice and v == slice(0, nv) and q_min.shape == (nv,)
        k = np.full(q_min.shape, self.gain / dt)
        indices = tuple(np.ascontiguousarray(np.arange(self.robot.nq if a is i else nv)[a],
                                             dtype=np.int64) for a in (i, v))  # fmt: skip
        plan = (dt, v, i, q_min, q_max, k, np.zeros(q_min.shape), whole, indices)
        object.__setattr__(self, "_plan", plan)
        return plan

    def limit_arrays(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                               np.ndarray]:  # fmt: skip
        """``(q_index, v_index, q_min, q_max, k)`` of the limited coordinates (int64, int64,
        and floats, aligned), ``k = gain / dt`` repeated: what the compiled box reads."""
        _, _, _, q_min, q_max, k, _, _, (q_index, v_index) = self._planned(dt)
        return q_index, v_index, q_min, q_max, k

    def __getstate__(self) -> dict:
        return {key: value for key, value in self.__dict__.items() if key != "_plan"}

    #: Stateless: the simulator applies a strategy's command as it is (no projection), and
    #: nothing is ever given up.
    project: ClassVar[bool] = False
    given_up: ClassVar[None] = None

    def reset(self) -> None:
        """Stateless: nothing to reset."""


_F64 = np.dtype(np.float64)


def _side(
    q_limit: np.ndarray,
    qi: np.ndarray,
    k: np.ndarray,
    zero: np.ndarray,
    toward: np.ufunc,
    meet: np.ufunc,
    bound: np.ndarray,
    v: slice | np.ndarray,
    whole: bool,
) -> np.ndarray:
    """One side of :meth:`PositionLimitBox.box`: ``meet(bound, toward((q_limit - q) k, 0))`` on
    the limited coordinates ``v`` (``toward``/``meet``: ``np.minimum``/``np.maximum`` for the
    lower side, the other way round for the upper), ``bound`` elsewhere; a new array. With
    ``whole`` (every coordinate limited, in order) no copy of ``bound`` is made."""
    gap = np.subtract(q_limit, qi)
    np.multiply(gap, k, out=gap)
    toward(gap, zero, out=gap)
    if whole:
        meet(bound, gap, out=gap)
        return gap
    out = bound.copy()
    if type(v) is slice:  # in place on a view of the copy
        part = out[v]
        meet(part, gap, out=part)
    else:
        out[v] = meet(out[v], gap)
    return out


def limit_margins(robot: Robot, Q: np.ndarray) -> np.ndarray:
    """:func:`min_limit_margin` of every row of ``Q`` (``(N, nq)``), shape ``(N,)``: positive
    inside the limits, negative outside, ``inf`` without position limits."""
    _, i, q_min, q_max = _limited(robot)
    Qi = np.asarray(Q, dtype=float)[:, i]
    if Qi.shape[1] == 0:
        return np.full(Qi.shape[0], np.inf)
    return np.minimum((Qi - q_min).min(axis=1), (q_max - Qi).min(axis=1))
