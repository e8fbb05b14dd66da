"""The nine checks of the contract and their tolerances.

Each check takes the :class:`~.subject.Subject` under test and the problems of the suite and
returns its failure messages (empty when the promise holds); a :class:`~.subject.Failure`
raised while checking one problem is one message. What each check means is in
:mod:`.cases`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..problem import StepProblem, bound_scale
from ..strategies.base import Strategy
from .problem_generators import regulation_problem
from .problem_set import DEFAULT_SEED, ContractProblem
from .subject import Failure, Subject, fresh, qdot_of, solve, solved_qdot

#: Box violation tolerated, relative to ``1 + max |bound|``.
BOUND_TOL = 1e-9
#: Scale factors may leave ``[0, 1]`` by this much (round-off).
SCALE_TOL = 1e-12
#: ``deterministic`` and ``reset``: commands may differ by this much, relative to
#: ``1 + max |qdot|``: warm starts and cached factorizations may move an iterative solver's
#: answer within its precision, never more.
DETERMINISM_TOL = 1e-7
#: ``priority``: growth of a task residual tolerated, relative to ``1 + ||v_k|| + ||J_k|| b``
#: with ``b = max |bound|`` (the size of what the task can achieve).
PRIORITY_TOL = 1e-6
#: ``standing-still``: ``||J_k qdot||`` tolerated, relative to ``1 + ||J_k|| b``.
STILL_TOL = 1e-9


# -- helpers ---------------------------------------------------------------------------------


def _box_scale(problem: StepProblem) -> float:
    """``max |bound|`` over the finite bounds [rad/s] (an unbounded joint has no size)."""
    return bound_scale(problem.lower, problem.upper)


def _arrays(problem: StepProblem) -> list[np.ndarray]:
    """Copies of every array of ``problem``, to detect a strategy writing into them."""
    arrays = [*problem.jacobians, *problem.velocities, problem.lower, problem.upper]
    if problem.q is not None:
        arrays.append(problem.q)
    if problem.errors is not None:
        arrays.extend(problem.errors)
    return [np.array(a, copy=True) for a in arrays]


def _differ(a: np.ndarray, b: np.ndarray, tol: float) -> float | None:
    """The largest difference if it exceeds ``tol * (1 + max |a|)``, else None."""
    diff = float(np.max(np.abs(a - b)))
    return diff if diff > tol * (1.0 + float(np.max(np.abs(a)))) else None


def _residual(J: np.ndarray, v: np.ndarray, qdot: np.ndarray) -> float:
    """``||J qdot - v||_2``."""
    return float(np.linalg.norm(J @ qdot - v))


def _trajectory(problem: StepProblem, steps: int, rng: np.random.Generator) -> list[StepProblem]:
    """Slowly varying copies of ``problem``, as consecutive control steps would be."""
    dJ = [rng.normal(size=J.shape) for J in problem.jacobians]
    out = []
    for i in range(steps):
        shrink = 1.0 - 0.15 * i
        jac = [J + 0.02 * i * d for J, d in zip(problem.jacobians, dJ, strict=True)]
        vel = [shrink * v for v in problem.velocities]
        out.append(regulation_problem(jac, vel, problem.lower, problem.upper, rng))
    return out


def _top(problem: StepProblem, levels: int) -> StepProblem:
    """``problem`` with its first ``levels`` tasks only."""
    P, k = problem, levels
    return StepProblem(P.jacobians[:k], P.velocities[:k], P.lower, P.upper, q=P.q, dt=P.dt,
                       errors=P.errors[:k] if P.errors else None,
                       gains=P.gains[:k] if P.gains else None,
                       names=P.names[:k] if P.names else None)  # fmt: skip


def _output_failures(result: Any, cp: ContractProblem, before: list[np.ndarray]) -> list[str]:
    """What is wrong with ``result`` for ``cp`` (``before``: :func:`_arrays` before solving)."""
    fails = []
    try:
        qdot_of(result, cp)
    except Failure as exc:
        return [str(exc)]
    p = cp.problem.num_tasks
    if result.scales is not None:
        try:
            scales = np.asarray(result.scales, dtype=np.float64)
        except (TypeError, ValueError):
            scales = None
        if scales is None or scales.shape != (p,):
            fails.append(
                f"scales={result.scales!r} must be None or an array of shape ({p},) (one per "
                f"task) on {cp.describe()}"
            )
        elif (
            not np.all(np.isfinite(scales))
            or np.any(scales < -SCALE_TOL)
            or np.any(scales > 1 + SCALE_TOL)
        ):
            fails.append(f"scales={scales} must be finite and in [0, 1] on {cp.describe()}")
    if not isinstance(result.failed, (bool, np.bool_)):
        fails.append(f"failed={result.failed!r} must be a bool on {cp.describe()}")
    if not isinstance(result.message, str):
        fails.append(f"message={result.message!r} must be a str on {cp.describe()}")
    after = _arrays(cp.problem)
    pairs = zip(before, after, strict=True)
    if any(a.shape != b.shape or not np.array_equal(a, b) for a, b in pairs):
        fails.append(
            f"solve() modified the problem's arrays in place on {cp.describe()}: the "
            "simulator reuses them (copy before changing)"
        )
    return fails


def _bound_failure(qdot: np.ndarray, cp: ContractProblem) -> str | None:
    """The worst box violation of ``qdot`` beyond :data:`BOUND_TOL`, or None."""
    lo, hi = cp.problem.lower, cp.problem.upper
    tol = BOUND_TOL * (1.0 + _box_scale(cp.problem))
    excess = np.maximum(qdot - hi, lo - qdot)
    j = int(np.argmax(excess))
    if excess[j] <= tol:
        return None
    return (
        f"qdot[{j}] = {qdot[j]:.6g} is outside [{lo[j]:.6g}, {hi[j]:.6g}] by {excess[j]:.3g} "
        f"(tolerance {tol:.2g}) on {cp.describe()}"
    )


# -- applicability ---------------------------------------------------------------------------


def applies_bounds(s: Strategy) -> str | None:
    """None when ``s`` claims to respect the box, else why ``bounds`` is skipped."""
    return None if s.respects_bounds else "respects_bounds = False"


def applies_priority(s: Strategy) -> str | None:
    """None when ``s`` claims strict priorities, else why ``priority`` is skipped."""
    return None if s.strict_priority else "strict_priority = False"


# -- the checks ------------------------------------------------------------------------------


def check_interface(subject: Subject, problems: list[ContractProblem]) -> list[str]:
    """Class attributes, ``params()``, ``reset()`` and ``repr()``."""
    s = subject.make()
    cls = type(s)
    fails = []
    for attr, kind in (("name", str), ("description", str), ("strict_priority", bool),
                       ("respects_bounds", bool)):  # fmt: skip
        value = getattr(s, attr, None)
        if not isinstance(value, kind):
            fails.append(f"{cls.__qualname__}.{attr} = {value!r} must be a {kind.__name__}")
    if isinstance(s.name, str) and not s.name:
        fails.append(f"{cls.__qualname__}.name is empty: set the class attribute `name`")
    if isinstance(s.description, str) and not s.description:
        fails.append(f"{cls.__qualname__}.description is empty (hqp-compare strategies shows it)")
    try:
        params = s.params()
    except Exception as exc:
        fails.append(f"params() raised {type(exc).__name__}: {exc}")
    else:
        if not isinstance(params, dict) or not all(isinstance(k, str) for k in params):
            fails.append(f"params() returned {params!r}, not a dict with str keys")
    try:
        s.reset()
    except Exception as exc:
        fails.append(f"reset() raised {type(exc).__name__}: {exc}")
    try:
        repr(s)
    except Exception as exc:
        fails.append(f"repr() raised {type(exc).__name__}: {exc}")
    return fails


def check_outputs(subject: Subject, problems: list[ContractProblem]) -> list[str]:
    """A valid StepResult on every problem, whose arrays stay unmodified."""
    s = subject.make()
    fails = []
    for cp in problems:
        before = _arrays(cp.problem)
        try:
            result = solve(fresh(s), cp)
        except Failure as exc:
            fails.append(str(exc))
            continue
        fails.extend(_output_failures(result, cp, before))
    return fails


def check_bounds(subject: Subject, problems: list[ContractProblem]) -> list[str]:
    """``lower <= qdot <= upper`` on every problem."""
    s = subject.make()
    fails = []
    for cp in problems:
        try:
            qdot = solved_qdot(fresh(s), cp)
        except Failure as exc:
            fails.append(str(exc))
            continue
        if (msg := _bound_failure(qdot, cp)) is not None:
            fails.append(msg)
    return fails


def check_deterministic(subject: Subject, problems: list[ContractProblem]) -> list[str]:
    """The same command when solving twice, and from a second instance."""
    s = subject.make()
    other = s if subject.single_instance else subject.make()
    fails = []
    for cp in problems:
        try:
            first = solved_qdot(fresh(s), cp)
            again = solved_qdot(s, cp)  # no reset: warm starts may help, not change it
            second = solved_qdot(fresh(other), cp)
        except Failure as exc:
            fails.append(str(exc))
            continue
        if (d := _differ(first, again, DETERMINISM_TOL)) is not None:
            fails.append(
                f"solving {cp.describe()} twice gave commands {d:.3g} apart "
                f"({first} then {again}): solve() must be a function of the problem"
            )
        elif (d := _differ(first, second, DETERMINISM_TOL)) is not None:
            fails.append(
                f"a second instance solved {cp.describe()} {d:.3g} away from the first "
                f"({first} vs {second}): no randomness or global state, please"
            )
    return fails


def check_reset(subject: Subject, problems: list[ContractProblem]) -> list[str]:
    """The same commands on a 5-step sequence after ``reset()``, whatever was solved before."""
    s = subject.make()
    fails = []
    rng = np.random.default_rng(DEFAULT_SEED)
    starts = [cp for cp in problems if cp.random][:4] or problems[:2]
    for cp in starts:
        steps = _trajectory(cp.problem, 5, rng)
        try:
            s.reset()
            first = [solved_qdot(s, cp, P) for P in steps]
            solve(s, problems[-1])  # disturb any state with an unrelated problem
            s.reset()
            second = [solved_qdot(s, cp, P) for P in steps]
        except Failure as exc:
            fails.append(str(exc))
            continue
        for i, (a, b) in enumerate(zip(first, second, strict=True)):
            if (d := _differ(a, b, DETERMINISM_TOL)) is not None:
                fails.append(
                    f"after reset(), step {i} of a 5-step sequence built from {cp.describe()} "
                    f"gave a command {d:.3g} away from the first pass ({a} vs {b}): reset() "
                    "must forget every state kept between steps"
                )
                break
    return fails


def check_priority(subject: Subject, problems: list[ContractProblem]) -> list[str]:
    """Adding lower tasks never worsens a higher task's residual."""
    s = subject.make()
    fails = []
    for cp in problems:
        P = cp.problem
        if P.num_tasks < 2:
            continue
        try:
            full = solved_qdot(fresh(s), cp)
            for k in range(P.num_tasks - 1):
                alone = solved_qdot(fresh(s), cp, _top(P, k + 1))
                J, v = P.jacobians[k], P.velocities[k]
                r_full, r_alone = _residual(J, v, full), _residual(J, v, alone)
                tol = PRIORITY_TOL * (
                    1.0 + float(np.linalg.norm(v)) + float(np.linalg.norm(J, 2)) * _box_scale(P)
                )
                if r_full > r_alone + tol:
                    fails.append(
                        f"task {k + 1} residual ||J_{k + 1} qdot - v_{k + 1}|| is {r_full:.6g} "
                        f"with the whole stack but {r_alone:.6g} with tasks 1..{k + 1} only "
                        f"(tolerance {tol:.2g}) on {cp.describe()}: strict_priority = True "
                        "promises that lower tasks never degrade higher ones"
                    )
                    break
        except Failure as exc:
            fails.append(str(exc))
    return fails


def check_standing_still(subject: Subject, problems: list[ContractProblem]) -> list[str]:
    """``J_k qdot = 0`` for every task when every ``v_k = 0``."""
    s = subject.make()
    fails = []
    for cp in (cp for cp in problems if cp.still):
        P = cp.problem
        try:
            qdot = solved_qdot(fresh(s), cp)
        except Failure as exc:
            fails.append(str(exc))
            continue
        for k, J in enumerate(P.jacobians):
            moved = float(np.linalg.norm(J @ qdot))
            tol = STILL_TOL * (1.0 + float(np.linalg.norm(J, 2)) * _box_scale(P))
            if moved > tol:
                fails.append(
                    f"every task asks for zero velocity but ||J_{k + 1} qdot|| = {moved:.3g} "
                    f"(tolerance {tol:.2g}, qdot = {qdot}) on {cp.describe()}"
                )
                break
    return fails


def check_degenerate(subject: Subject, problems: list[ContractProblem]) -> list[str]:
    """No exception, valid outputs and (if claimed) the box on every degenerate case."""
    s = subject.make()
    bounded = bool(getattr(s, "respects_bounds", True))
    fails = []
    for cp in problems:
        if cp.random:
            continue
        before = _arrays(cp.problem)
        try:
            result = solve(fresh(s), cp)
        except Failure as exc:
            fails.append(str(exc))
            continue
        problems_here = _output_failures(result, cp, before)
        if not problems_here and bounded:
            msg = _bound_failure(qdot_of(result, cp), cp)
            problems_here = [msg] if msg else []
        fails.extend(problems_here)
    return fails


def check_params(subject: Subject, problems: list[ContractProblem]) -> list[str]:
    """``type(s)(**s.params())`` rebuilds an equivalent strategy."""
    s = subject.make()
    cls = type(s)
    params = s.params()
    try:
        twin = cls(**params)
    except Exception as exc:
        return [
            f"{cls.__qualname__}(**params()) raised {type(exc).__name__}: {exc} with params() = "
            f"{params!r}: params() must return the constructor's keyword arguments"
        ]
    fails = []
    if twin.params() != params:
        fails.append(f"{cls.__qualname__}(**{params!r}).params() = {twin.params()!r} differs")
    for cp in problems[:3]:
        try:
            a = solved_qdot(fresh(s), cp)
            b = solved_qdot(fresh(twin), cp)
        except Failure as exc:
            fails.append(str(exc))
            continue
        if (d := _differ(a, b, DETERMINISM_TOL)) is not None:
            fails.append(
                f"{cls.__qualname__}(**params()) solved {cp.describe()} {d:.3g} away from the "
                f"original: params() = {params!r} does not describe the instance"
            )
    return fails
