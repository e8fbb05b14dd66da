"""Seeded step problems: what the tests, the contract kit and ``hqp-compare verify`` solve.

Every generated problem is a :class:`~hqp_compare.StepProblem` (``J_k`` of shape ``(m_k, n)``,
``v_k`` of shape ``(m_k,)``, box ``lower <= qdot <= upper`` [rad/s]) drawn from a
``numpy.random.Generator``, so a seed rebuilds it exactly. The vocabulary:

=========================  ===================================================================
:data:`KINDS`              kinds of random problems: ``generic`` and its degenerate variants,
                           and ``paper`` (the planar arm); :func:`random_problem` draws one,
                           :func:`random_problems` draws ``count`` of them, kinds in turn
:data:`DEGENERATE_CASES`   fixed hard cases by name (rank-deficient, zero, tiny, huge, ...),
                           all built by :func:`degenerate_problems`
:func:`mixed_problem`      a small stack with CLIK context, optionally with a posture task
                           (the contract kit's random problems)
:func:`random_stack`       a stack of the shape asked for, violating the box (for unit tests)
=========================  ===================================================================

:func:`paper_problem` is the paper's step problem at a given configuration, and
:func:`regulation_problem` adds the context the simulator would give (``q``, ``dt``, errors,
gains, names) to bare Jacobians and velocities.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from ..errors import ProblemError
from ..problem import StepProblem
from ..robots import PlanarArm
from ..tasks import make_task

#: Kinds of random problems, in the order :func:`random_problems` takes them by default.
KINDS = (
    "generic",
    "paper",
    "rank_deficient",
    "dependent",
    "determined",
    "zero_columns",
    "zero_task",
    "saturated",
    "pinned",
    "all_pinned",
    "tiny",
    "huge",
    "shifted_box",
)

#: Kinds of random problems with inequality rows (:func:`random_inequality_problem`); not in
#: the default :data:`KINDS`, as most strategies take no inequality.
INEQUALITY_KINDS = ("inequality", "inequality_infeasible", "inequality_degenerate")

#: Every kind :func:`random_problem` draws.
ALL_KINDS = KINDS + INEQUALITY_KINDS

#: The fixed hard cases of :func:`degenerate_problems`, by name, with what is special about them.
DEGENERATE_CASES = {
    "zero-velocity": "every v_k = 0",
    "zero-velocity-one-task": "one task, v = 0",
    "zero-velocity-posture": "v = 0 with a posture task",
    "rank-deficient-primary": "J_1 has two equal rows, v_1 inconsistent",
    "dependent-tasks": "J_2 lies in the row space of J_1 and asks for something else",
    "zero-jacobian-secondary": "J_2 = 0 with v_2 != 0",
    "zero-jacobian-primary": "J_1 = 0 with v_1 != 0",
    "zero-columns": "joints 1 and 4 move no task",
    "tiny-velocity": "|v| ~ 1e-10",
    "huge-velocity": "|v| ~ 1e6",
    "huge-velocity-rank-deficient": "|v| ~ 1e6, J_1 with equal rows",
    "near-singular": "rows of J_1 parallel to 1e-7",
    "square-singular": "2 joints, J_1 = [[1, 1], [1, 1]]",
    "one-joint": "n = 1, a task 10x faster than the box",
    "more-rows-than-joints": "J_1 is 4 x 3",
    "tight-box": "|bound| = 1e-6",
}


class DegenerateCase(NamedTuple):
    """One of :data:`DEGENERATE_CASES`: its name, what is special about it, and the problem."""

    name: str
    note: str
    problem: StepProblem


# -- context ---------------------------------------------------------------------------------


def regulation_problem(
    jacobians: Sequence[np.ndarray],
    velocities: Sequence[np.ndarray],
    lower: np.ndarray | float,
    upper: np.ndarray | float,
    rng: np.random.Generator,
) -> StepProblem:
    """The problem with the context of a regulation step: ``v_k = gain_k e_k``.

    Draws the gains ``gain_k ~ U(1, 100)`` [1/s] (one per task), then ``q ~ U(-pi, pi)^n``
    [rad]; ``dt = 1e-3`` s, ``e_k = v_k / gain_k``, tasks named ``task1, task2, ...``.
    """
    n = np.shape(jacobians[0])[1]
    gains = [float(g) for g in rng.uniform(1.0, 100.0, size=len(jacobians))]
    velocities = [np.asarray(v, dtype=float) for v in velocities]
    return StepProblem(
        jacobians=[np.asarray(J, dtype=float) for J in jacobians],
        velocities=velocities,
        lower=lower,
        upper=upper,
        q=rng.uniform(-np.pi, np.pi, size=n),
        dt=1e-3,
        errors=[v / g for v, g in zip(velocities, gains, strict=True)],
        gains=gains,
        names=[f"task{k + 1}" for k in range(len(jacobians))],
    )


# -- the paper's arm -------------------------------------------------------------------------


def paper_problem(q: np.ndarray, bound: float = 10.0) -> StepProblem:
    """The paper's step problem at configuration ``q`` [rad], shape ``(n,)`` (the paper: n = 6).

    A planar arm of ``n`` links of 1 m with three regulation tasks, ``v_k = gain_k e_k``:
    end-effector position to ``[3, 2]`` m (gain 50), end-effector orientation to ``pi/6`` rad
    (gain 200, the shorter way round), end of link 2 to ``[1, 1]`` m (gain 100); box
    ``|qdot_j| <= bound`` [rad/s].
    """
    q = np.asarray(q, dtype=float)
    arm = PlanarArm(np.ones(q.size))
    tasks = [
        make_task(arm, "position", name="EE position", target=[3.0, 2.0], gain=50.0),
        make_task(arm, "orientation", name="EE orientation", target=np.pi / 6, gain=200.0),
        make_task(arm, "position", name="link-2 position", link=2, target=[1.0, 1.0], gain=100.0),
    ]
    config = arm.configuration(q)
    return StepProblem(
        jacobians=[task.jacobian(config) for task in tasks],
        velocities=[task.gain * task.error(config, 0.0) for task in tasks],
        lower=np.full(q.size, -bound),
        upper=np.full(q.size, bound),
        q=q,
        names=[task.name for task in tasks],
    )


# -- random kinds ----------------------------------------------------------------------------


def random_problem(rng: np.random.Generator, kind: str = "generic") -> StepProblem:
    """One random step problem of the given ``kind`` (one of :data:`KINDS`).

    ``generic``: ``n`` in 3..8 joints, 1..4 tasks of 1..3 rows, Gaussian Jacobians, velocities of
    log-uniform size 1..300, bounds ``-U(0.5, 10) <= qdot <= U(0.5, 10)``: most problems saturate.
    The other kinds modify it: ``paper`` (:func:`paper_problem` at ``q ~ U(-pi, pi)^6``),
    ``rank_deficient`` (a task with linearly dependent rows), ``dependent`` (a task whose rows
    combine higher tasks' rows), ``determined`` (the first tasks already have rank ``n``),
    ``zero_columns`` (joints no task uses), ``zero_task`` (a task with ``J = 0``), ``saturated``
    (velocities 1e3..1e4 times larger: every joint saturates), ``pinned`` (some joints with
    ``lower == upper``), ``all_pinned`` (every joint), ``tiny`` (velocities ~1e-10), ``huge``
    (~1e6), ``shifted_box`` (boxes that exclude zero).

    A kind of :data:`INEQUALITY_KINDS` is drawn by :func:`random_inequality_problem`.

    Raises
    ------
    ProblemError
        If ``kind`` is not one of :data:`ALL_KINDS`.
    """
    if kind not in ALL_KINDS:
        raise ProblemError(f"unknown problem kind {kind!r}; choose from {', '.join(ALL_KINDS)}")
    if kind in INEQUALITY_KINDS:
        return random_inequality_problem(rng, kind)
    if kind == "paper":
        return paper_problem(rng.uniform(-np.pi, np.pi, 6))
    n = int(rng.integers(3, 9))
    p = int(rng.integers(1, 5))
    rows = [int(rng.integers(1, 4)) for _ in range(p)]
    J = [rng.normal(size=(m, n)) * 10 ** rng.uniform(-0.5, 0.5) for m in rows]
    v = [rng.normal(size=m) * 10 ** rng.uniform(0, 2.5) for m in rows]
    lo = -rng.uniform(0.5, 10, n)
    hi = rng.uniform(0.5, 10, n)
    if kind == "rank_deficient":
        k = int(rng.integers(p))
        base = rng.normal(size=(1, n))
        J[k] = rng.normal(size=(rows[k] + 1, 1)) @ base
        v[k] = rng.normal(size=rows[k] + 1) * 50
    elif kind == "dependent":
        if p == 1:
            J.append(rng.normal(size=(2, 1)) @ J[0][:1])
            v.append(rng.normal(size=2) * 50)
        else:
            k = int(rng.integers(1, p))
            J[k] = rng.normal(size=(J[k].shape[0], J[0].shape[0])) @ J[0]
    elif kind == "determined":
        J.insert(0, rng.normal(size=(n, n)))
        v.insert(0, rng.normal(size=n) * 20)
        J.append(rng.normal(size=(2, n)))
        v.append(rng.normal(size=2) * 20)
    elif kind == "zero_columns":
        cols = rng.choice(n, size=int(rng.integers(1, n)), replace=False)
        for Jk in J:
            Jk[:, cols] = 0.0
    elif kind == "zero_task":
        k = int(rng.integers(len(J)))
        J[k] = np.zeros_like(J[k])
    elif kind == "saturated":
        v = [vk * 10 ** rng.uniform(3, 4) for vk in v]
    elif kind in ("pinned", "all_pinned"):
        pinned = np.ones(n, bool) if kind == "all_pinned" else rng.random(n) < 0.4
        value = rng.uniform(-2, 2, n)
        lo = np.where(pinned, value, lo)
        hi = np.where(pinned, value, hi)
    elif kind == "tiny":
        v = [rng.normal(size=vk.shape) * 1e-10 for vk in v]
    elif kind == "huge":
        v = [rng.normal(size=vk.shape) * 1e6 for vk in v]
    elif kind == "shifted_box":
        shift = rng.uniform(-8, 8, n) * (rng.random(n) < 0.5)
        width = rng.uniform(0.5, 5, n)
        lo = np.where(shift != 0, shift, lo)
        hi = np.where(shift != 0, shift + width, hi)
    return StepProblem(jacobians=J, velocities=v, lower=lo, upper=hi)


def random_inequality_problem(rng: np.random.Generator, kind: str = "inequality") -> StepProblem:
    """One random problem with equality and inequality rows per level (``kind`` one of
    :data:`INEQUALITY_KINDS`).

    ``inequality``: ``n`` in 3..8 joints, 1..4 levels, each with 0..2 equality rows (velocities
    ``~ N(0, 1) 10^U(0, 1.5)``) and 0..3 inequality rows (at least one row of either kind),
    Gaussian rows, intervals ``[c - U(0, 2), c + U(0, 2)]`` around ``c ~ 5 N(0, 1)`` with one
    side infinite for 30% of the rows, box ``-U(0.5, 5) <= qdot <= U(0.5, 5)``: some sets are
    feasible, some not. ``inequality_infeasible`` adds to a random level a row pair
    ``c x >= 1``, ``-c x >= 1`` (infeasible together) and gives the top level a row out of the
    box's reach. ``inequality_degenerate`` adds a duplicated row, a zero row (its interval
    holding 0 or not), a row equal to a higher level's equality row, a row with ``lo == hi``,
    and pins some joints (``lower == upper``).
    """
    if kind not in INEQUALITY_KINDS:
        raise ProblemError(
            f"unknown inequality kind {kind!r}; choose from {', '.join(INEQUALITY_KINDS)}"
        )
    n = int(rng.integers(3, 9))
    p = int(rng.integers(1, 5))
    J, v, C, lo, hi = [], [], [], [], []
    for _ in range(p):
        m, r = int(rng.integers(0, 3)), int(rng.integers(0, 4))
        if m + r == 0:
            r = 1
        J.append(rng.normal(size=(m, n)))
        v.append(rng.normal(size=m) * 10 ** rng.uniform(0, 1.5))
        c = 5.0 * rng.normal(size=r)
        lo_k, hi_k = c - rng.uniform(0, 2, r), c + rng.uniform(0, 2, r)
        one_sided = rng.random(r) < 0.3
        upper_only = rng.random(r) < 0.5
        lo_k[one_sided & upper_only] = -np.inf
        hi_k[one_sided & ~upper_only] = np.inf
        C.append(rng.normal(size=(r, n)))
        lo.append(lo_k)
        hi.append(hi_k)
    box_lo, box_hi = -rng.uniform(0.5, 5, n), rng.uniform(0.5, 5, n)

    def add(k: int, row: np.ndarray, low: float, high: float) -> None:
        C[k] = np.vstack((C[k], row))
        lo[k] = np.append(lo[k], low)
        hi[k] = np.append(hi[k], high)

    if kind == "inequality_infeasible":
        k = int(rng.integers(p))
        row = rng.normal(size=n)
        add(k, row, 1.0, np.inf)
        add(k, -row, 1.0, np.inf)
        row = rng.normal(size=n)
        reach = float(np.abs(row) @ np.maximum(-box_lo, box_hi))
        add(0, row, reach + rng.uniform(1, 5), np.inf)
    elif kind == "inequality_degenerate":
        k = int(rng.integers(p))
        if C[k].shape[0]:
            add(k, C[k][0], lo[k][0], hi[k][0])
        gap = rng.uniform(-1, 1)
        add(int(rng.integers(p)), np.zeros(n), gap, gap + 1.0)
        with_rows = [j for j in range(p) if J[j].shape[0]]
        if with_rows and with_rows[0] + 1 < p:
            j = with_rows[0]
            add(int(rng.integers(j + 1, p)), J[j][0], v[j][0] - 1.0, v[j][0] + 1.0)
        value = rng.normal()
        add(int(rng.integers(p)), rng.normal(size=n), value, value)
        pinned = rng.random(n) < 0.3
        box_lo = np.where(pinned, rng.uniform(-1, 1, n), box_lo)
        box_hi = np.where(pinned, box_lo, box_hi)
    inequalities = list(zip(C, lo, hi, strict=True))
    return StepProblem(J, v, box_lo, box_hi, inequalities=inequalities)


def random_problems(
    count: int, seed: int = 0, kinds: Sequence[str] = KINDS
) -> list[tuple[str, StepProblem]]:
    """``count`` problems ``(kind, problem)`` drawn from one generator seeded with ``seed``.

    The kinds are taken in turn (problem ``i`` is of kind ``kinds[i % len(kinds)]``), so a
    smaller ``count`` gives a prefix of the same list.

    Raises
    ------
    ProblemError
        If ``count < 1`` or a kind is not one of :data:`ALL_KINDS`.
    """
    if count < 1:
        raise ProblemError(f"count must be >= 1, got {count}")
    rng = np.random.default_rng(seed)
    chosen = [kinds[i % len(kinds)] for i in range(count)]
    return [(kind, random_problem(rng, kind)) for kind in chosen]


# -- other samplers --------------------------------------------------------------------------


def _box(
    rng: np.random.Generator, n: int, limit: float, asymmetric: bool
) -> tuple[np.ndarray, np.ndarray]:
    """``-limit <= qdot <= limit``, or with each bound scaled by ``U(0.2, 1)`` if asymmetric."""
    if asymmetric:
        return -limit * rng.uniform(0.2, 1.0, size=n), limit * rng.uniform(0.2, 1.0, size=n)
    return -limit * np.ones(n), limit * np.ones(n)


def mixed_problem(rng: np.random.Generator) -> tuple[StepProblem, str]:
    """A small random stack with context, and a note on what is special about it.

    2-8 joints, 1-3 tasks of 1-3 rows (with 2 tasks or more, a posture task ``J = I`` last one
    time in four, as in the scenarios), task velocities of size ``~ 10^U(-1, 2)`` and a box of
    size ``~ 10^U(-0.5, 1.5)`` [rad/s], asymmetric half of the time: most problems violate the
    box unconstrained and many stacks have more rows than joints. The context is that of
    :func:`regulation_problem`.
    """
    n = int(rng.integers(2, 9))
    p = int(rng.integers(1, 4))
    dims = [int(rng.integers(1, min(3, n) + 1)) for _ in range(p)]
    jacobians = [rng.normal(size=(m, n)) for m in dims]
    notes = []
    if p >= 2 and rng.uniform() < 0.25:
        jacobians[-1] = np.eye(n)
        dims[-1] = n
        notes.append("posture task last")
    speed = 10.0 ** rng.uniform(-1.0, 2.0)
    velocities = [speed * rng.normal(size=m) for m in dims]
    limit = 10.0 ** rng.uniform(-0.5, 1.5)
    asymmetric = bool(rng.uniform() < 0.5)
    lower, upper = _box(rng, n, limit, asymmetric)
    if asymmetric:
        notes.append("asymmetric box")
    notes.append(f"|v| ~ {speed:.3g}, |bound| ~ {limit:.3g}")
    return regulation_problem(jacobians, velocities, lower, upper, rng), ", ".join(notes)


def random_stack(
    rng: np.random.Generator,
    n: int | None = None,
    dims: Sequence[int] | None = None,
    speed: float = 30.0,
    limit: float = 10.0,
    asymmetric: bool = False,
) -> StepProblem:
    """A random stack whose unconstrained solution usually violates the box.

    ``n`` joints (default 4..9), tasks of ``dims`` rows (default 2..3 tasks of 1..2 rows) with
    Gaussian Jacobians and velocities ``speed * N(0, 1)``; box ``|qdot| <= limit`` [rad/s], each
    bound scaled by ``U(0.2, 1)`` if ``asymmetric``.
    """
    n = n or int(rng.integers(4, 10))
    dims = dims or [int(d) for d in rng.integers(1, 3, size=int(rng.integers(2, 4)))]
    jacobians = [rng.normal(size=(m, n)) for m in dims]
    velocities = [speed * rng.normal(size=m) for m in dims]
    return StepProblem(jacobians, velocities, *_box(rng, n, limit, asymmetric))


# -- degenerate cases ------------------------------------------------------------------------


def degenerate_problems(seed: int = 0) -> list[DegenerateCase]:
    """Every case of :data:`DEGENERATE_CASES`, in its order, with the context of
    :func:`regulation_problem`; the random entries are drawn from ``default_rng([seed, 10**6])``.
    """
    rng = np.random.default_rng([seed, 10**6])
    out: list[DegenerateCase] = []

    def add(name: str, jacobians, velocities, lower=-10.0, upper=10.0) -> None:
        problem = regulation_problem(jacobians, velocities, lower, upper, rng)
        out.append(DegenerateCase(name, DEGENERATE_CASES[name], problem))

    n = 6
    J1, J2, J3 = rng.normal(size=(2, n)), rng.normal(size=(1, n)), rng.normal(size=(2, n))
    add("zero-velocity", [J1, J2, J3], [np.zeros(2), np.zeros(1), np.zeros(2)])
    add("zero-velocity-one-task", [J1], [np.zeros(2)])
    add(
        "zero-velocity-posture",
        [J1, np.eye(n)],
        [np.zeros(2), np.zeros(n)],
        lower=-rng.uniform(0.5, 2, n),
        upper=rng.uniform(0.5, 2, n),
    )
    dup = np.vstack((J1[0], J1[0]))
    add("rank-deficient-primary", [dup, J3], [np.array([30.0, -20.0]), 30 * rng.normal(size=2)])
    add(
        "dependent-tasks",
        [J1, np.array([[1.0, -2.0]]) @ J1],
        [30 * rng.normal(size=2), np.array([50.0])],
    )
    add(
        "zero-jacobian-secondary",
        [J1, np.zeros((2, n))],
        [30 * rng.normal(size=2), np.array([5.0, -5.0])],
    )
    add(
        "zero-jacobian-primary",
        [np.zeros((2, n)), J3],
        [np.array([5.0, -5.0]), 30 * rng.normal(size=2)],
    )
    cols = [J.copy() for J in (J1, J2, J3)]
    for J in cols:
        J[:, [1, 4]] = 0.0
    add("zero-columns", cols, [30 * rng.normal(size=J.shape[0]) for J in cols])
    add("tiny-velocity", [J1, J2, J3], [1e-10 * rng.normal(size=m) for m in (2, 1, 2)])
    add("huge-velocity", [J1, J2, J3], [1e6 * rng.normal(size=m) for m in (2, 1, 2)])
    add("huge-velocity-rank-deficient", [dup, J2], [np.array([1e6, -1e6]), np.array([1e6])])
    near = np.vstack((J1[0], J1[0] + 1e-7 * rng.normal(size=n)))
    add("near-singular", [near, J3], [30 * rng.normal(size=2), 30 * rng.normal(size=2)])
    add(
        "square-singular",
        [np.ones((2, 2)), np.eye(2)],
        [np.array([3.0, 1.0]), np.array([1.0, -1.0])],
        lower=-1.0,
        upper=1.0,
    )
    add("one-joint", [np.array([[2.0]])], [np.array([100.0])], lower=-5.0, upper=5.0)
    add(
        "more-rows-than-joints",
        [rng.normal(size=(4, 3)), rng.normal(size=(1, 3))],
        [30 * rng.normal(size=4), np.array([10.0])],
    )
    add(
        "tight-box",
        [J1, J2],
        [30 * rng.normal(size=2), np.array([10.0])],
        lower=-1e-6,
        upper=1e-6,
    )
    return out
