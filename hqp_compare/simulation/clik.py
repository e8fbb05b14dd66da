"""The CLIK simulator: ``v_k = sigma_dot_des,k + lambda_k e_k``, strategy, explicit Euler."""

from __future__ import annotations

import contextlib
import functools
import math
import time
from collections.abc import Callable

import numpy as np

from ..errors import SimulationError
from ..interrupts import contained
from ..kernels import backend, planar_clik
from ..problem import StepProblem, StepResult
from ..robots.limits import limit_margins
from ..robots.planar_arm import PlanarArm
from ..strategies.base import Strategy
from ..tasks.base import Task
from ..tasks.inequality import InequalityTask
from ..tasks.planar import Orientation, PointPosition
from ..tasks.posture import Posture
from .case import Case
from .inequality_rows import InequalityRows
from .priority import PriorityCheck, twin_of
from .robot_step import robot_step
from .trace import Trace

try:
    from threadpoolctl import ThreadpoolController
except ImportError:  # pragma: no cover - threadpoolctl is a dependency; stay usable without it
    ThreadpoolController = None

#: BLAS threads during a run (``None``: leave the BLAS alone). One thread is fastest on the
#: small matrices of a step, and keeps parallel worker processes from oversubscribing cores.
BLAS_THREADS: int | None = 1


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
    """Columns of the run's history ``H`` (one row per sample ``t_i``): ``q`` (nq), ``qdot``
    (nv), stacked errors ``e`` (M), task velocities ``v`` (M) and ``J qdot`` (M)."""

    def __init__(self, nq: int, nv: int, starts: np.ndarray) -> None:
        M = int(starts[-1])
        self.n, self.M, self.starts = nv, M, starts
        self.q = slice(0, nq)
        self.qdot = slice(nq, nq + nv)
        self.e = slice(nq + nv, nq + nv + M)
        self.v = slice(nq + nv + M, nq + nv + 2 * M)
        self.ju = slice(nq + nv + 2 * M, nq + nv + 3 * M)
        self.width = nq + nv + 3 * M


def _fused_parameters(case: Case, layout: _Layout, N: int) -> tuple[np.ndarray, np.ndarray] | None:
    """``(fpar, ipar)`` of the compiled planar step
    (:func:`~hqp_compare.kernels.planar_clik.clik_step`), or None when the robot is not a
    :class:`PlanarArm` or a task is not one of its built-in kinds (then every task is evaluated
    through its methods)."""
    robot = case.robot
    if not isinstance(robot, PlanarArm):
        return None
    n, p = layout.n, len(case.tasks)
    kinds, links = [], []
    for task in case.tasks:
        kind = {PointPosition: planar_clik.POSITION, Orientation: planar_clik.ORIENTATION,
                Posture: planar_clik.POSTURE}.get(type(task))  # fmt: skip
        arm = task.robot
        if kind is None or not isinstance(arm, PlanarArm) or arm.n != n:
            return None
        if arm is not robot and not np.array_equal(arm.link_lengths, robot.link_lengths):
            return None
        kinds.append(kind)
        links.append(getattr(task, "link", 0))
    target = np.concatenate([t.target for t in case.tasks]) if p else np.zeros(0)
    rate = np.concatenate([t.target_velocity for t in case.tasks]) if p else np.zeros(0)
    fpar = np.concatenate(([case.dt], robot.link_lengths, target, rate,
                           [t.gain for t in case.tasks])).astype(float)  # fmt: skip
    ipar = np.array([n, p, layout.M, N, *kinds, *links, *layout.starts], dtype=np.int64)
    return fpar, ipar


def all_finite(u: np.ndarray) -> bool:
    """Whether every entry of ``u`` (float64, 1-D) is finite: a finite ``u . u`` says so at once
    (an inf or a NaN would make it inf or NaN; the dot product is the cheapest reduction numpy
    has), and only one that overflowed is looked at entry by entry."""
    return math.isfinite(u.dot(u)) or bool(np.isfinite(u).all())


def _python_step(case: Case, layout: _Layout, N: int,
                 rows: InequalityRows | None = None) -> Callable[..., bool]:  # fmt: skip
    """The task evaluation of :func:`~hqp_compare.kernels.planar_clik.clik_step` through the
    robot and the tasks' own methods: ``q_i = q_{i-1} (+) T u`` by ``robot.integrate``, one
    :class:`~hqp_compare.robots.Configuration` per step, ``Task.error`` and ``Task.jacobian``
    on it (any robot and task, and the numpy backend). An inequality task writes its
    velocity-damper sides into ``rows.bounds`` and ``clip(0, lo, hi)`` as its velocity
    (:mod:`~hqp_compare.simulation.inequality_rows`)."""
    dt, robot = case.dt, case.robot
    cq, cu, ce, cv, cj = layout.q, layout.qdot, layout.e.start, layout.v.start, layout.ju
    blocks = [(task, int(a), int(b)) for task, a, b in
              zip(case.tasks, layout.starts[:-1], layout.starts[1:], strict=True)]  # fmt: skip
    bounds = None if rows is None else rows.bounds
    # with a constant feed-forward everywhere (no trajectory, no inequality task), every row's
    # velocity sigma_dot_des + lambda e in two calls: lambda e, then + sigma_dot_des (the same
    # products and sums, in the order of the per-task expression, so the same bits)
    constant = rows is None and bool(case.tasks) and all(map(_constant_feed, case.tasks))
    if constant:
        rates = [task.desired_velocity(0.0) for task in case.tasks]
        feed = np.concatenate(rates)
        row_gains = np.repeat([task.gain for task in case.tasks], [task.dim for task in case.tasks])
        errors, velocities, tasks = layout.e, layout.v, list(case.tasks)

    def step(i: int, H: np.ndarray, Jprev: np.ndarray, Jnew: np.ndarray, u: np.ndarray,
             fpar: None = None, ipar: None = None) -> bool:  # fmt: skip
        if i > 0:
            if not all_finite(u):
                return False
            H[i - 1, cu] = u
            H[i - 1, cj] = Jprev.dot(u)  # (the BLAS call of @, with less dispatch)
            H[i, cq] = robot.integrate(H[i - 1, cq], u, dt)
        config = robot.configuration(H[i, cq])
        t = i * dt
        if constant:  # every error, then every Jacobian, in one copy each
            e = H[i, errors]
            _concatenate([task.error(config, t) for task in tasks], out=e)
            if i < N:
                _concatenate([task.jacobian(config) for task in tasks], out=Jnew)
                v = H[i, velocities]
                _multiply(row_gains, e, out=v)
                v += feed
            return True
        for task, a, b in blocks:
            e = task.error(config, t)
            H[i, ce + a : ce + b] = e
            if i < N:
                Jnew[a:b] = task.jacobian(config)
                if bounds is not None and isinstance(task, InequalityTask):
                    lo, hi = task.bounds(config, t)
                    bounds[0, a:b], bounds[1, a:b] = lo, hi
                    H[i, cv + a : cv + b] = np.clip(0.0, lo, hi)
                else:
                    H[i, cv + a : cv + b] = task.desired_velocity(t) + task.gain * e
        return True

    return step


_concatenate, _multiply = np.concatenate, np.multiply  # bound once (the hot loop)


def _constant_feed(task: Task) -> bool:
    """Whether ``task``'s feed-forward ``sigma_dot_des(t)`` is one constant vector: no
    trajectory, an equality task, :meth:`Task.desired_velocity` not overridden."""
    return (task.trajectory is None and not isinstance(task, InequalityTask)
            and type(task).desired_velocity is Task.desired_velocity)  # fmt: skip


@functools.cache
def _threadpools() -> ThreadpoolController:
    """The process's thread pools, found once (scanning the loaded libraries costs ~2 ms)."""
    return ThreadpoolController()


def blas_limits() -> contextlib.AbstractContextManager:
    """A context in which BLAS runs on :data:`BLAS_THREADS` threads (the simulator's loop; a
    no-op without threadpoolctl or a limit)."""
    if BLAS_THREADS is None or ThreadpoolController is None:
        return contextlib.nullcontext()
    return _threadpools().limit(limits=BLAS_THREADS, user_api="blas")


def simulate(
    case: Case,
    strategy: Strategy,
    label: str | None = None,
    on_step: Callable[[int], None] | None = None,
    twin: Callable[[], Strategy] | None = None,
    check_priority: bool = True,
) -> Trace:
    """Run ``strategy`` on ``case`` from ``q0`` for ``case.steps`` steps.

    At step ``i`` (time ``t_i = i T``): evaluate every task, build the :class:`StepProblem` with
    ``v_k = sigma_dot_des,k(t_i) + lambda_k e_k``, time ``strategy.solve`` alone, then
    ``q_{i+1} = q_i (+) T qdot_i`` (``robot.integrate``).

    The problem is built by the unchecked fast path of :class:`StepProblem` (per-task views made
    on demand). The loop keeps only what the next step needs; the per-step metrics of the trace
    (error rates, task-velocity norms, direction errors) are computed afterwards, vectorised,
    from the recorded errors, velocities and ``J_k qdot``. With the numba backend and built-in
    tasks the task evaluation of step ``i`` and the bookkeeping and Euler update of step ``i -
    1`` are one compiled call (:func:`~hqp_compare.kernels.planar_clik.clik_step`); other tasks
    go through their ``error``/``jacobian`` methods. ``total_time`` holds the intervals between
    consecutive step ends, so each step's integration is counted in the next step's interval.
    BLAS runs on :data:`BLAS_THREADS` threads (oversubscribed BLAS threads on tiny matrices cost
    10-100x when worker processes share the cores).

    ``on_step(i)``, when given, is called before each step's solve (a worker's heartbeat).

    With ``check_priority`` (and more than one level), every step is also solved with the
    levels below each level removed, by twins of the strategy made by ``twin()`` (default:
    :func:`~hqp_compare.simulation.priority.twin_of`), and the trace records which levels the
    lower ones disturbed (:mod:`~hqp_compare.simulation.priority`); those solves are not timed.
    When no twin can be made the run is left unchecked.

    Raises
    ------
    SimulationError
        If the strategy raises or returns a command of the wrong shape or with NaN.
    """
    label = label or strategy.name
    robot = case.robot
    N, n, p = case.steps, robot.nv, len(case.tasks)
    dt = case.dt
    tasks = case.tasks
    starts = np.zeros(p + 1, dtype=np.int64)
    np.cumsum([task.dim for task in tasks], out=starts[1:])
    lay = _Layout(robot.nq, n, starts)
    levels = case.levels()
    level_of_task = np.repeat(np.arange(len(levels)), [len(ks) for ks in levels])
    level_starts = starts[[ks[0] for ks in levels] + [p]]
    M = lay.M
    H = np.full((N + 1, lay.width), 0.0)  # written here: its pages fault in before the steps
    H[0, lay.q] = case.q0
    scales = np.full((N, len(levels)), np.nan)
    step_time = np.empty(N)
    total_time = np.empty(N)
    failed = np.zeros(N, dtype=bool)
    messages: list[str] = []
    noted = np.zeros(N, dtype=bool)  # not failed, with a message
    notes: list[str] = []
    names = tuple("+".join(tasks[k].name for k in ks) for ks in levels)
    level_gains = [{tasks[k].gain for k in ks} for ks in levels]
    gains = tuple(g.pop() for g in level_gains) if all(len(g) == 1 for g in level_gains) else None
    rows = InequalityRows.of(tasks, starts, levels)  # None without inequality tasks
    lower = np.ascontiguousarray(case.lower, dtype=float)
    upper = np.ascontiguousarray(case.upper, dtype=float)
    step_box = case.step_box
    boxes = np.empty((2, N, n)) if step_box is not None else None
    compiled = backend.get_backend() == "numba"
    fused = _fused_parameters(case, lay, N) if compiled else None
    on_robot = None
    if compiled and fused is None and rows is None:
        on_robot = robot_step(case, starts, N, boxes)
    boxed = False  # the step writes the box into boxes itself
    if fused is not None:  # typed once: every step passes arrays like these
        fpar, ipar = fused
        advance = planar_clik.clik_step.typed_for(0, H, np.zeros((M, n)), np.zeros((M, n)),
                                                  np.zeros(n), fpar, ipar)  # fmt: skip
    elif on_robot is not None:
        (advance, boxed), fpar, ipar = on_robot, None, None
    else:
        advance, fpar, ipar = _python_step(case, lay, N, rows), None, None
    # a stateful box: reset, bounded commands clipped into it (their distance recorded)
    project = step_box is not None and step_box.project and strategy.respects_bounds
    projection = np.full(N, np.nan) if project else None
    if step_box is not None:
        step_box.reset()
    given_up = (np.zeros((N, n), dtype=np.int8)
                if step_box is not None and step_box.given_up is not None else None)  # fmt: skip
    new_problem = StepProblem._from_stacked
    # each step's q, v and e as views of H's rows (one index a step instead of a row and three
    # slices)
    Hq, Hv, He = H[:, lay.q], H[:, lay.v], H[:, lay.e]
    shape, scale_shape = (n,), (len(levels),)
    f64 = np.dtype(np.float64)
    solve = strategy.solve
    clock = time.perf_counter
    strategy.reset()
    disturbed = np.zeros((N, len(levels)), dtype=bool)
    checked = np.zeros(N, dtype=bool)
    check = None
    if check_priority and len(levels) > 1:
        try:
            check = PriorityCheck(twin or (lambda: twin_of(strategy)),
                                  starts if rows is None else rows.task_starts, levels)  # fmt: skip
        except Exception:  # no twin can be made (a plugin that cannot be copied): unchecked
            check = None
    with blas_limits():
        Jprev = np.zeros((M, n))
        u = np.zeros(n)
        step_start = clock()
        for i in range(N + 1):
            Jnew = np.empty((M, n))
            if not advance(i, H, Jprev, Jnew, u, fpar, ipar):
                raise SimulationError(
                    f"strategy {label!r} returned qdot={u!r} at step {i - 1} of case "
                    f"{case.id!r}: expected {n} finite values",
                    step=i - 1,
                )
            if i == N:
                break
            lo, hi = lower, upper
            if boxed and boxes is not None:
                lo, hi = boxes[0, i], boxes[1, i]
            elif step_box is not None and boxes is not None:
                lo, hi = step_box.box(Hq[i], u, lower, upper, dt)
                boxes[0, i], boxes[1, i] = lo, hi
                if step_box.given_up is not None and given_up is not None:
                    given_up[i] = step_box.given_up
            if rows is None:
                problem = new_problem(Jnew, Hv[i], level_starts, lo, hi, Hq[i], dt, He[i], gains,
                                      names)  # fmt: skip
            else:
                problem = rows.problem(Jnew, Hv[i], He[i], lo, hi, Hq[i], dt, gains, names)
            if on_step is not None:
                on_step(i)
            start = clock()
            try:
                result = solve(problem)
                if not isinstance(result, StepResult):
                    raise TypeError(f"returned {type(result).__name__}, not a StepResult")
            except BaseException as exc:
                if not contained(exc):
                    raise
                raise SimulationError(
                    f"strategy {label!r} raised at step {i} (t={i * dt:.4f} s) of case "
                    f"{case.id!r}: {type(exc).__name__}: {exc}",
                    step=i,
                ) from exc
            step_time[i] = clock() - start
            u = result.qdot
            if type(u) is not np.ndarray or u.dtype is not f64 or not u.flags.c_contiguous:
                u = np.ascontiguousarray(u, dtype=float)
            if u.shape != shape:
                raise SimulationError(
                    f"strategy {label!r} returned qdot={u!r} at step {i} of case {case.id!r}: "
                    f"expected {n} finite values",
                    step=i,
                )
            if projection is not None:
                clipped = np.minimum(np.maximum(u, lo), hi)
                projection[i] = np.abs(clipped - u).max(initial=0.0)
                u = clipped
            if result.scales is not None:
                if np.shape(result.scales) != scale_shape:
                    raise SimulationError(
                        f"strategy {label!r} returned scales={result.scales!r} at step {i} of "
                        f"case {case.id!r}: expected {scale_shape[0]} values in [0, 1], one "
                        "per priority level",
                        step=i,
                    )
                scales[i] = result.scales
            if result.failed:
                failed[i] = True
                if result.message and result.message not in messages:
                    messages.append(result.message)
            elif result.message:
                noted[i] = True
                if result.message not in notes:
                    notes.append(result.message)
            Jprev = Jnew
            now = clock()
            total_time[i] = now - step_start
            step_start = now
            if check is not None and all_finite(u):  # untimed
                checked[i] = check.disturbed(problem, u, disturbed[i])
                step_start = clock()
    _check_scales(scales, label, case.id)
    box = (lower, upper) if boxes is None else (boxes[0], boxes[1])
    trace = _trace(case, label, lay, H, scales[:, level_of_task], box, step_time, total_time,
                   failed, messages, disturbed, checked)  # fmt: skip
    trace.projection, trace.given_up = projection, given_up
    trace.noted, trace.notes = noted, notes
    trace.acceleration_limit = getattr(step_box, "acceleration", None)
    trace.jerk_limit = getattr(step_box, "jerk", None)
    return trace


def _check_scales(scales: np.ndarray, label: str, case_id: str) -> None:
    """SimulationError at the first step whose scales (``(N, levels)``; NaN where a strategy
    gave none) leave ``[0, 1]``: checked once per run, after its steps."""
    bad = (scales < 0) | (scales > 1)
    if bad.any():
        i, level = (int(k) for k in np.argwhere(bad)[0])
        raise SimulationError(
            f"strategy {label!r} returned the scale {float(scales[i, level])!r} for priority level "
            f"{level + 1} at step {i} of case {case_id!r}: scales must be in [0, 1]",
            step=i,
        )


def _trace(case, label, lay, H, scales, box, step_time, total_time, failed, messages,
           disturbed, checked) -> Trace:  # fmt: skip
    """The trace of a run from its history ``H`` (vectorised per-step metrics); ``scales``
    per task, ``box`` the constant ``(lower, upper)`` or the per-step ``(N, nv)`` ones;
    ``disturbed`` (``(N, L)``) and ``checked`` (``(N,)``) from the priority check."""
    N, p = H.shape[0] - 1, len(case.tasks)
    E, V, JU = H[:, lay.e], H[:N, lay.v], H[:N, lay.ju]
    error_norm = np.empty((N + 1, p))
    error_rate = np.zeros((N, p))
    vnorm = np.empty((N, p))
    direction = np.empty((N, p))
    jump = np.full((N, p), np.nan)
    parts: list[dict[str, np.ndarray]] = []
    for k, task in enumerate(case.tasks):
        a, b = int(lay.starts[k]), int(lay.starts[k + 1])
        e, v, ju = E[:, a:b], V[:, a:b], JU[:, a:b]
        error_norm[:, k] = np.sqrt(np.einsum("ij,ij->i", e, e))
        vnorm[:, k] = np.sqrt(np.einsum("ij,ij->i", v, v))
        en = error_norm[:N, k]
        moving = en > 0
        feed = task.target_velocity if task.trajectory is None else v - task.gain * e[:N]
        rate = np.einsum("ij,ij->i", e[:N], feed - ju)
        error_rate[moving, k] = rate[moving] / en[moving]
        direction[:, k] = _angles(ju, v)
        if N > 1:
            step = np.diff(ju, axis=0)
            jump[1:, k] = np.sqrt(np.einsum("ij,ij->i", step, step)) / case.dt
        parts.append({name: np.linalg.norm(e[:, rows], axis=1)
                      for name, (rows, _) in task.parts.items()})  # fmt: skip
    Q = H[:, lay.q]
    margin = limit_margins(case.robot, Q) if case.robot.position_limited.any() else None
    return Trace(
        case_id=case.id,
        strategy=label,
        task_names=[task.name for task in case.tasks],
        tolerances=np.array([task.tolerance for task in case.tasks]),
        priorities=list(case.priorities),
        joint_names=list(case.robot.joint_names),
        coordinate_names=list(case.robot.coordinate_names),
        lower=box[0],
        upper=box[1],
        t=case.dt * np.arange(N + 1),
        q=Q.copy(),
        qdot=H[:N, lay.qdot].copy(),
        error_norm=error_norm,
        error_rate=error_rate,
        task_velocity_norm=vnorm,
        direction_error=direction,
        scales=scales,
        part_norms=parts,
        part_tolerances=[{n: tol for n, (_, tol) in t.parts.items()} for t in case.tasks],
        limit_margin=np.full(N + 1, np.inf) if margin is None else margin,
        step_time=step_time,
        total_time=total_time,
        failed=failed,
        messages=messages,
        task_acceleration=jump,
        disturbed=disturbed,
        priority_checked=checked,
    )
