"""Contract tests any strategy can run against itself (built-ins and plugins alike).

A strategy is a promise about what it returns for every :class:`~hqp_compare.StepProblem`; the
contract checks that promise on seeded random problems and on a fixed set of degenerate ones::

    from hqp_compare.testing import check_strategy

    check_strategy(MyStrategy)                  # a class (called with the parameters below)
    check_strategy("alpha", damping=0.05)       # a registry name or 'file.py:Class' spec
    check_strategy(lambda: MyStrategy(gain=2))  # any factory returning a fresh instance

:func:`check_strategy` runs every check and raises :class:`ContractError` (an AssertionError,
so pytest shows it as a plain failure) listing each broken promise with the problem that
broke it; without failures it returns a :class:`ContractReport`. For one pytest test per check::

    import pytest
    from hqp_compare.testing import contract_cases

    @pytest.mark.parametrize("case", contract_cases(), ids=str)
    def test_contract(case):
        case.run(MyStrategy)

The checks (see :func:`contract_cases` for what each one means) are

==================  ===========================================================================
``interface``       class attributes have the right types, ``params()`` is a dict, repr works
``outputs``         a StepResult with ``qdot`` of shape ``(n,)``, finite, ``scales`` None or
                    ``(p,)`` in ``[0, 1]``, and the problem's arrays left unmodified
``bounds``          ``lower <= qdot <= upper`` (only for ``respects_bounds = True``)
``deterministic``   the same problem solved twice, or by a fresh instance, gives the same qdot
``reset``           after ``reset()`` a sequence of steps gives the same commands again
``priority``        adding lower tasks never worsens a higher task's residual
                    (only for ``strict_priority = True``)
``standing-still``  with every ``v_k = 0``, every task stays still: ``J_k qdot = 0``
``degenerate``      rank-deficient Jacobians, zero columns, tiny and huge velocities, more rows
                    than joints: no exception, and the ``outputs`` and ``bounds`` checks hold
``params``          ``type(s)(**s.params())`` rebuilds an equivalent strategy (manifests rely
                    on it to describe a run)
==================  ===========================================================================

Problems are generated from a seed, so a failure names a problem that
``contract_problems(budget, seed)`` rebuilds exactly. ``budget`` is the number of random
problems (degenerate ones are always all used): lower it for slow strategies.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .errors import ContractError, StrategyError, UsageError
from .problem import StepProblem, StepResult
from .problem_generators import (
    degenerate_problems,
    mixed_problem,
    random_problems,
    regulation_problem,
)
from .strategies.base import Strategy
from .strategies.registry import isolated_registry

__all__ = [
    "DEFAULT_BUDGET",
    "DEFAULT_SEED",
    "ContractCase",
    "ContractError",
    "ContractProblem",
    "ContractReport",
    "check_strategy",
    "contract_cases",
    "contract_problems",
    "degenerate_problems",
    "isolated_registry",
    "random_problems",
    "run_contract",
]

#: Random problems per check unless told otherwise.
DEFAULT_BUDGET = 20
#: Seed of the random problems.
DEFAULT_SEED = 20090512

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
#: At most this many failures are listed per check.
MAX_LISTED = 5


# -- problems --------------------------------------------------------------------------------


@dataclass(frozen=True)
class ContractProblem:
    """A named step problem of the contract suite.

    Attributes
    ----------
    id
        Stable name, e.g. ``"random-7"`` or ``"zero-columns"``, used in failure messages.
    problem
        The problem (validated, with ``q``, ``dt``, ``errors``, ``gains`` and ``names`` set).
    note
        What is special about it.
    """

    id: str
    problem: StepProblem
    note: str = ""

    @property
    def still(self) -> bool:
        """True when every task asks for zero velocity."""
        return all(not np.any(v) for v in self.problem.velocities)

    def describe(self) -> str:
        dims = [J.shape[0] for J in self.problem.jacobians]
        note = f", {self.note}" if self.note else ""
        return f"problem {self.id!r} (n={self.problem.n}, task rows {dims}{note})"


def contract_problems(
    budget: int = DEFAULT_BUDGET, seed: int = DEFAULT_SEED
) -> list[ContractProblem]:
    """All the problems the suite solves: ``budget`` random ones, then the degenerate cases.

    Random problem ``random-i`` is :func:`~hqp_compare.problem_generators.mixed_problem` drawn
    from ``default_rng([seed, i])``: it depends only on ``(seed, i)``, so a smaller budget gives
    a prefix of the same list. The degenerate cases are
    :func:`~hqp_compare.problem_generators.degenerate_problems` of ``seed``.
    """
    out = []
    for i in range(budget):
        problem, note = mixed_problem(np.random.default_rng([seed, i]))
        out.append(ContractProblem(f"random-{i}", problem, note))
    out.extend(ContractProblem(c.name, c.problem, c.note) for c in degenerate_problems(seed))
    return out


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


# -- running a strategy ----------------------------------------------------------------------


class _Failure(Exception):
    """One broken promise (internal)."""


@dataclass
class _Subject:
    """The strategy under test: a factory of fresh instances."""

    label: str
    factory: Callable[[], Strategy]
    single_instance: bool = False

    def make(self) -> Strategy:
        try:
            strategy = self.factory()
        except Exception as exc:
            raise _Failure(f"creating the strategy raised {type(exc).__name__}: {exc}") from exc
        if not isinstance(strategy, Strategy):
            raise _Failure(
                f"the factory returned {strategy!r}, not an hqp_compare.Strategy instance"
            )
        return strategy


def _subject(strategy: object, params: dict[str, object]) -> _Subject:
    """Turn a name, spec, class, instance or factory into a :class:`_Subject`."""
    if isinstance(strategy, str):
        from .strategies.registry import get_strategy

        get_strategy(strategy, **params)  # fail here, with the registry's message
        return _Subject(strategy, lambda: get_strategy(strategy, **params))
    if inspect.isclass(strategy):
        if not issubclass(strategy, Strategy):
            raise StrategyError(f"{strategy!r} is not a subclass of hqp_compare.Strategy")
        label = strategy.name or strategy.__qualname__
        return _Subject(label, lambda: strategy(**params))
    if params:
        raise StrategyError(
            "parameters are only accepted with a name, spec or class; "
            f"put them in the factory instead (got {sorted(params)})"
        )
    if isinstance(strategy, Strategy):
        return _Subject(strategy.name or type(strategy).__qualname__, lambda: strategy, True)
    if callable(strategy):
        return _Subject(getattr(strategy, "__name__", repr(strategy)), strategy)
    raise StrategyError(
        "strategy must be a registry name or spec, a Strategy subclass, a Strategy instance or "
        f"a callable returning one; got {strategy!r}"
    )


def _solve(strategy: Strategy, cp: ContractProblem, problem: StepProblem | None = None):
    problem = cp.problem if problem is None else problem
    try:
        return strategy.solve(problem)
    except Exception as exc:
        raise _Failure(
            f"solve() raised {type(exc).__name__}: {exc} on {cp.describe()}; a strategy must "
            "return a command (flag failed=True and fall back) instead of raising"
        ) from exc


def _qdot(result: object, cp: ContractProblem) -> np.ndarray:
    """``result.qdot`` as a float array, with a clear failure if unusable."""
    if not isinstance(result, StepResult):
        raise _Failure(f"solve() returned {result!r}, not a StepResult, on {cp.describe()}")
    try:
        qdot = np.asarray(result.qdot, dtype=float)
    except (TypeError, ValueError) as exc:
        raise _Failure(f"qdot={result.qdot!r} is not numeric on {cp.describe()}") from exc
    n = cp.problem.n
    if qdot.shape != (n,):
        raise _Failure(f"qdot has shape {qdot.shape}, expected ({n},), on {cp.describe()}")
    if not np.all(np.isfinite(qdot)):
        raise _Failure(f"qdot is not finite ({qdot}) on {cp.describe()}")
    return qdot


def _box_scale(problem: StepProblem) -> float:
    return float(np.max(np.abs(np.concatenate((problem.lower, problem.upper)))))


def _fresh(strategy: Strategy) -> Strategy:
    strategy.reset()
    return strategy


# -- the checks ------------------------------------------------------------------------------


def _check_interface(subject: _Subject, problems: list[ContractProblem]) -> list[str]:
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


def _output_failures(result: object, cp: ContractProblem, before: list[np.ndarray]) -> list[str]:
    fails = []
    try:
        _qdot(result, cp)
    except _Failure as exc:
        return [str(exc)]
    p = cp.problem.num_tasks
    if result.scales is not None:
        try:
            scales = np.asarray(result.scales, dtype=float)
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


def _arrays(problem: StepProblem) -> list[np.ndarray]:
    arrays = [*problem.jacobians, *problem.velocities, problem.lower, problem.upper]
    if problem.q is not None:
        arrays.append(problem.q)
    if problem.errors is not None:
        arrays.extend(problem.errors)
    return [np.array(a, copy=True) for a in arrays]


def _check_outputs(subject: _Subject, problems: list[ContractProblem]) -> list[str]:
    s = subject.make()
    fails = []
    for cp in problems:
        before = _arrays(cp.problem)
        try:
            result = _solve(_fresh(s), cp)
        except _Failure as exc:
            fails.append(str(exc))
            continue
        fails.extend(_output_failures(result, cp, before))
    return fails


def _bound_failure(qdot: np.ndarray, cp: ContractProblem) -> str | None:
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


def _check_bounds(subject: _Subject, problems: list[ContractProblem]) -> list[str]:
    s = subject.make()
    fails = []
    for cp in problems:
        try:
            qdot = _qdot(_solve(_fresh(s), cp), cp)
        except _Failure as exc:
            fails.append(str(exc))
            continue
        if (msg := _bound_failure(qdot, cp)) is not None:
            fails.append(msg)
    return fails


def _differ(a: np.ndarray, b: np.ndarray, tol: float) -> float | None:
    """The largest difference if it exceeds ``tol * (1 + max |a|)``, else None."""
    diff = float(np.max(np.abs(a - b)))
    return diff if diff > tol * (1.0 + float(np.max(np.abs(a)))) else None


def _check_deterministic(subject: _Subject, problems: list[ContractProblem]) -> list[str]:
    s = subject.make()
    other = s if subject.single_instance else subject.make()
    fails = []
    for cp in problems:
        try:
            first = _qdot(_solve(_fresh(s), cp), cp)
            again = _qdot(_solve(s, cp), cp)  # no reset: warm starts may help, not change it
            fresh = _qdot(_solve(_fresh(other), cp), cp)
        except _Failure as exc:
            fails.append(str(exc))
            continue
        if (d := _differ(first, again, DETERMINISM_TOL)) is not None:
            fails.append(
                f"solving {cp.describe()} twice gave commands {d:.3g} apart "
                f"({first} then {again}): solve() must be a function of the problem"
            )
        elif (d := _differ(first, fresh, DETERMINISM_TOL)) is not None:
            fails.append(
                f"a second instance solved {cp.describe()} {d:.3g} away from the first "
                f"({first} vs {fresh}): no randomness or global state, please"
            )
    return fails


def _check_reset(subject: _Subject, problems: list[ContractProblem]) -> list[str]:
    s = subject.make()
    fails = []
    rng = np.random.default_rng(DEFAULT_SEED)
    starts = [cp for cp in problems if cp.id.startswith("random-")][:4] or problems[:2]
    for cp in starts:
        steps = _trajectory(cp.problem, 5, rng)
        try:
            s.reset()
            first = [_qdot(_solve(s, cp, P), cp) for P in steps]
            _solve(s, problems[-1])  # disturb any state with an unrelated problem
            s.reset()
            second = [_qdot(_solve(s, cp, P), cp) for P in steps]
        except _Failure as exc:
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


def _residual(J: np.ndarray, v: np.ndarray, qdot: np.ndarray) -> float:
    return float(np.linalg.norm(J @ qdot - v))


def _check_priority(subject: _Subject, problems: list[ContractProblem]) -> list[str]:
    s = subject.make()
    fails = []
    for cp in problems:
        P = cp.problem
        if P.num_tasks < 2:
            continue
        try:
            full = _qdot(_solve(_fresh(s), cp), cp)
            for k in range(P.num_tasks - 1):
                top = StepProblem(P.jacobians[: k + 1], P.velocities[: k + 1], P.lower, P.upper,
                                  q=P.q, dt=P.dt, errors=P.errors[: k + 1] if P.errors else None,
                                  gains=P.gains[: k + 1] if P.gains else None,
                                  names=P.names[: k + 1] if P.names else None)  # fmt: skip
                alone = _qdot(_solve(_fresh(s), cp, top), cp)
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
        except _Failure as exc:
            fails.append(str(exc))
    return fails


def _check_standing_still(subject: _Subject, problems: list[ContractProblem]) -> list[str]:
    s = subject.make()
    fails = []
    still = [cp for cp in problems if cp.still]
    for cp in still:
        P = cp.problem
        try:
            qdot = _qdot(_solve(_fresh(s), cp), cp)
        except _Failure as exc:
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


def _check_degenerate(subject: _Subject, problems: list[ContractProblem]) -> list[str]:
    s = subject.make()
    bounded = bool(getattr(s, "respects_bounds", True))
    fails = []
    for cp in problems:
        if cp.id.startswith("random-"):
            continue
        before = _arrays(cp.problem)
        try:
            result = _solve(_fresh(s), cp)
        except _Failure as exc:
            fails.append(str(exc))
            continue
        problems_here = _output_failures(result, cp, before)
        if not problems_here and bounded:
            msg = _bound_failure(_qdot(result, cp), cp)
            problems_here = [msg] if msg else []
        fails.extend(problems_here)
    return fails


def _check_params(subject: _Subject, problems: list[ContractProblem]) -> list[str]:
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
            a = _qdot(_solve(_fresh(s), cp), cp)
            b = _qdot(_solve(_fresh(twin), cp), cp)
        except _Failure as exc:
            fails.append(str(exc))
            continue
        if (d := _differ(a, b, DETERMINISM_TOL)) is not None:
            fails.append(
                f"{cls.__qualname__}(**params()) solved {cp.describe()} {d:.3g} away from the "
                f"original: params() = {params!r} does not describe the instance"
            )
    return fails


# -- the cases -------------------------------------------------------------------------------


def _applies_bounds(s: Strategy) -> str | None:
    return None if s.respects_bounds else "respects_bounds = False"


def _applies_priority(s: Strategy) -> str | None:
    return None if s.strict_priority else "strict_priority = False"


@dataclass(frozen=True)
class ContractCase:
    """One check of the contract; ``str(case)`` is its name (handy as a pytest id).

    Attributes
    ----------
    name
        Short name, e.g. ``"bounds"``.
    description
        What the check means.
    """

    name: str
    description: str
    _check: Callable[[_Subject, list[ContractProblem]], list[str]] = field(repr=False)
    _applies: Callable[[Strategy], str | None] | None = field(default=None, repr=False)

    def __str__(self) -> str:
        return self.name

    def evaluate(
        self,
        strategy: object,
        *,
        budget: int = DEFAULT_BUDGET,
        seed: int = DEFAULT_SEED,
        **params: object,
    ) -> tuple[list[str], str | None]:
        """Run the check; returns ``(failures, skip_reason)`` instead of raising."""
        subject = strategy if isinstance(strategy, _Subject) else _subject(strategy, params)
        return self._evaluate(subject, contract_problems(budget, seed))

    def _evaluate(
        self, subject: _Subject, problems: list[ContractProblem]
    ) -> tuple[list[str], str | None]:
        try:
            if self._applies is not None:
                reason = self._applies(subject.make())
                if reason is not None:
                    return [], reason
            return self._check(subject, problems), None
        except _Failure as exc:
            return [str(exc)], None

    def run(
        self,
        strategy: object,
        *,
        budget: int = DEFAULT_BUDGET,
        seed: int = DEFAULT_SEED,
        **params: object,
    ) -> None:
        """Run the check; raise :class:`ContractError` if it fails (a no-op when it does not
        apply, e.g. ``bounds`` for a strategy that does not claim to respect them)."""
        subject = strategy if isinstance(strategy, _Subject) else _subject(strategy, params)
        fails, _ = self._evaluate(subject, contract_problems(budget, seed))
        if fails:
            raise ContractError(_format(subject.label, {self.name: fails}))


_CASES = (
    ContractCase(
        "interface",
        "name and description are non-empty str, strict_priority and respects_bounds are bool, "
        "params() is a dict with str keys, reset() and repr() work",
        _check_interface,
    ),
    ContractCase(
        "outputs",
        "on every problem solve() returns a StepResult whose qdot has shape (n,) and is finite, "
        "whose scales are None or one value in [0, 1] per task, with a bool `failed` and a str "
        "`message`, and leaves the problem's arrays unchanged",
        _check_outputs,
    ),
    ContractCase(
        "bounds",
        "lower <= qdot <= upper on every problem (relative tolerance BOUND_TOL); checked only "
        "for respects_bounds = True",
        _check_bounds,
        _applies_bounds,
    ),
    ContractCase(
        "deterministic",
        "solving the same problem twice (without reset) gives the same qdot, and so does a "
        "second, fresh instance",
        _check_deterministic,
    ),
    ContractCase(
        "reset",
        "a 5-step sequence of slowly varying problems gives the same commands after reset(), "
        "even when other problems were solved in between",
        _check_reset,
    ),
    ContractCase(
        "priority",
        "for every task k, ||J_k qdot - v_k|| with the whole stack is no larger than with "
        "tasks 1..k alone (relative tolerance PRIORITY_TOL); checked only for "
        "strict_priority = True",
        _check_priority,
        _applies_priority,
    ),
    ContractCase(
        "standing-still",
        "when every task asks for zero velocity, J_k qdot = 0 for every task (qdot = 0 or a "
        "pure null-space motion)",
        _check_standing_still,
    ),
    ContractCase(
        "degenerate",
        "rank-deficient and zero Jacobians, joints that move nothing, 1e-10 and 1e6 velocities, "
        "near-singular and overdetermined tasks, a 1e-6 box: no exception, valid outputs and, "
        "for respects_bounds = True, the box holds",
        _check_degenerate,
    ),
    ContractCase(
        "params",
        "type(s)(**s.params()) builds an equivalent strategy: same params(), same commands",
        _check_params,
    ),
)


def contract_cases(names: Iterable[str] | None = None) -> list[ContractCase]:
    """The checks of the contract (all, or those called ``names``), in a stable order."""
    if names is None:
        return list(_CASES)
    by_name = {c.name: c for c in _CASES}
    wanted = list(names)
    unknown = [n for n in wanted if n not in by_name]
    if unknown:
        raise UsageError(f"unknown contract checks {unknown}; known: {', '.join(by_name)}")
    return [by_name[n] for n in wanted]


# -- reports ---------------------------------------------------------------------------------


@dataclass
class ContractReport:
    """Outcome of :func:`check_strategy`.

    Attributes
    ----------
    strategy
        Label of the strategy checked.
    passed
        Names of the checks that passed.
    skipped
        Checks that do not apply, with the reason (e.g. ``"strict_priority = False"``).
    failures
        Failed checks, each with its failure messages.
    problems
        Number of problems solved per check.
    """

    strategy: str
    passed: list[str] = field(default_factory=list)
    skipped: dict[str, str] = field(default_factory=dict)
    failures: dict[str, list[str]] = field(default_factory=dict)
    problems: int = 0

    @property
    def ok(self) -> bool:
        """True when no check failed."""
        return not self.failures

    def __str__(self) -> str:
        if self.failures:
            return _format(self.strategy, self.failures, self.passed, self.skipped)
        skipped = "".join(f"; skipped {k} ({v})" for k, v in self.skipped.items())
        return (
            f"strategy {self.strategy!r} passes the contract on {self.problems} problems: "
            f"{', '.join(self.passed)}{skipped}"
        )


def _format(
    label: str,
    failures: dict[str, list[str]],
    passed: Sequence[str] = (),
    skipped: dict[str, str] | None = None,
) -> str:
    lines = [f"strategy {label!r} breaks the contract ({', '.join(failures)}):"]
    for name, msgs in failures.items():
        case = next((c for c in _CASES if c.name == name), None)
        meaning = f" -- {case.description}" if case else ""
        lines.append(f"  [{name}]{meaning}")
        lines.extend(f"    - {m}" for m in msgs[:MAX_LISTED])
        if len(msgs) > MAX_LISTED:
            lines.append(f"    ... and {len(msgs) - MAX_LISTED} more")
    if passed:
        lines.append(f"  passed: {', '.join(passed)}")
    if skipped:
        lines.append("  skipped: " + ", ".join(f"{k} ({v})" for k, v in skipped.items()))
    return "\n".join(lines)


def check_strategy(
    strategy: object,
    *,
    budget: int = DEFAULT_BUDGET,
    seed: int = DEFAULT_SEED,
    checks: Iterable[str] | None = None,
    raise_on_failure: bool = True,
    **params: object,
) -> ContractReport:
    """Run the whole contract (or the ``checks`` named) against a strategy.

    Parameters
    ----------
    strategy
        A registry name or ad hoc ``'file.py:Class'`` spec, a Strategy subclass, a zero-argument
        callable returning a fresh instance, or an instance (then reused for every check, so
        the ``deterministic`` check cannot compare two instances).
    budget
        Number of random problems per check (all degenerate problems are always used); lower
        it for slow strategies.
    seed
        Seed of the random problems.
    checks
        Names of the checks to run (default: all, see :func:`contract_cases`).
    raise_on_failure
        Raise :class:`ContractError` listing every failure (default) rather than return a
        report with ``ok = False``.
    **params
        Keyword parameters of the strategy, for a name, spec or class.

    Raises
    ------
    ContractError
        If a check fails and ``raise_on_failure`` is true.
    """
    if budget < 0:
        raise UsageError(f"budget must be >= 0, got {budget}")
    subject = _subject(strategy, params)
    problems = contract_problems(budget, seed)
    report = ContractReport(subject.label, problems=len(problems))
    for case in contract_cases(checks):
        fails, skip = case._evaluate(subject, problems)
        if skip is not None:
            report.skipped[case.name] = skip
        elif fails:
            report.failures[case.name] = fails
        else:
            report.passed.append(case.name)
    if raise_on_failure and not report.ok:
        raise ContractError(str(report))
    return report


def run_contract(
    strategy: object,
    case: ContractCase | str | None = None,
    *,
    budget: int = DEFAULT_BUDGET,
    seed: int = DEFAULT_SEED,
    **params: object,
) -> ContractReport:
    """Run one check (a :class:`ContractCase` or its name) or, with ``case=None``, all of them;
    raise :class:`ContractError` on failure. For pytest::

        @pytest.mark.parametrize("case", contract_cases(), ids=str)
        def test_contract(case):
            run_contract(MyStrategy, case)
    """
    names = None if case is None else [case.name if isinstance(case, ContractCase) else case]
    return check_strategy(strategy, budget=budget, seed=seed, checks=names, **params)
