"""Property-based fuzzing (hypothesis) of :class:`~hqp_compare.StepProblem` and of every
built-in strategy.

- ``StepProblem``: arguments of random shapes and contents (NaN, infinities, complex, boolean,
  string, huge and tiny values, missing or mismatched entries, generators): either a valid problem
  or a :class:`~hqp_compare.ProblemError` with a one-line message, never another exception.
- every built-in strategy: random valid problems with infinite bounds, zero-row tasks,
  rank-deficient, zero, huge (1e160-1e300) and tiny (1e-160) Jacobians, pinned joints, boxes such
  as ``[-1e-9, 1e9]`` and boxes excluding zero: never an exception other than the package's
  named errors, never NaN, scales in ``[0, 1]``, and the box held by every strategy with
  ``respects_bounds``.

Profiles (``tests/conftest.py``): ``ci`` by default (:data:`CI_EXAMPLES` problems per strategy,
derandomized), ``long`` for the tests marked ``slow`` (``pytest -m slow tests/test_fuzz.py``).
Figures of both are in ``docs/reliability.md``.
"""

from __future__ import annotations

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from hqp_compare import ProblemError, StepProblem  # noqa: E402
from hqp_compare.errors import HqpCompareError  # noqa: E402
from hqp_compare.problem import bound_scale  # noqa: E402
from hqp_compare.strategies import get_strategy, strategy_class  # noqa: E402

STRATEGIES = ["unconstrained", "clip", "uniform", "alpha", "sns", "sns-optimal", "hqp",
              "hqp-daqp", "weighted", "hqp-cvxpy"]  # fmt: skip
#: Problems per strategy in the ci profile (the oracle is ~20x slower than the rest).
CI_EXAMPLES = {"hqp-cvxpy": 15}
#: ... and in the long profile.
LONG_EXAMPLES = {"hqp-cvxpy": 300}
#: Box violation tolerated, relative to ``1 + max |finite bound|`` (the contract's BOUND_TOL).
BOUND_TOL = 1e-9

# -- random valid step problems ---------------------------------------------------------------

MAGNITUDES = (1e-160, 1e-12, 1.0, 1.0, 1.0, 1.0, 1e3, 1e12, 1e160, 1e200, 1e300)
TASK_KINDS = ("generic", "generic", "generic", "rank_deficient", "zero", "posture", "empty")
BOX_KINDS = ("symmetric", "symmetric", "asymmetric", "unbounded", "lower_only", "upper_only",
             "lopsided", "pinned", "excludes_zero")  # fmt: skip


@st.composite
def step_problems(draw) -> StepProblem:
    """A valid step problem: the structure drawn by hypothesis (so it shrinks), the entries from
    a numpy generator seeded by it."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n = draw(st.integers(1, 8))
    p = draw(st.integers(1, 4))
    jacobians, velocities = [], []
    for _ in range(p):
        kind = draw(st.sampled_from(TASK_KINDS))
        m = 0 if kind == "empty" else (n if kind == "posture" else draw(st.integers(1, 4)))
        if kind == "posture":
            J = np.eye(n)
        elif kind == "zero":
            J = np.zeros((m, n))
        elif kind == "rank_deficient":
            J = rng.normal(size=(m, 1)) @ rng.normal(size=(1, n))
        else:
            J = rng.normal(size=(m, n))
        if m and kind != "posture" and draw(st.booleans()):  # joints the task does not use
            J[:, rng.random(n) < 0.3] = 0.0
        J = J * draw(st.sampled_from(MAGNITUDES))
        speed = 10.0 ** draw(st.sampled_from((-10, -1, 0, 1, 2, 3, 6)))
        v = rng.normal(size=m) * speed
        if draw(st.booleans()) and m:
            v = v * np.abs(J).max()  # a velocity of the Jacobian's magnitude
        jacobians.append(J)
        velocities.append(v)
    lower, upper = np.empty(n), np.empty(n)
    for j in range(n):
        kind = draw(st.sampled_from(BOX_KINDS))
        b = 10.0 ** rng.uniform(-1, 1.5)
        lo, hi = {
            "symmetric": (-b, b),
            "asymmetric": (-b * rng.uniform(0.1, 1), b),
            "unbounded": (-np.inf, np.inf),
            "lower_only": (-b, np.inf),
            "upper_only": (-np.inf, b),
            "lopsided": (-1e-9, 1e9),
            "pinned": (rng.uniform(-b, b),) * 2,
            "excludes_zero": (b, 2 * b) if rng.random() < 0.5 else (-2 * b, -b),
        }[kind]
        lower[j], upper[j] = lo, hi
    return StepProblem(jacobians, velocities, lower, upper)


def check_strategy_on(name: str, strategy, problem: StepProblem) -> None:
    try:
        result = strategy.solve(problem)
    except HqpCompareError:
        return  # a named, documented refusal
    qdot = np.asarray(result.qdot, dtype=float)
    assert qdot.shape == (problem.n,), (name, qdot.shape)
    assert np.all(np.isfinite(qdot)), (name, qdot, problem)
    if result.scales is not None:
        scales = np.asarray(result.scales, dtype=float)
        assert scales.shape == (problem.num_tasks,), name
        assert np.all(np.isfinite(scales)) and np.all((scales >= -1e-12) & (scales <= 1 + 1e-12))
    if strategy_class(name).respects_bounds:
        tol = BOUND_TOL * (1.0 + bound_scale(problem.lower, problem.upper))
        excess = float(np.max(np.maximum(problem.lower - qdot, qdot - problem.upper)))
        assert excess <= tol, (name, excess, qdot, problem.lower, problem.upper)


_INSTANCES: dict[str, object] = {}


def instance(name: str):
    """One instance per strategy for the whole run, as in a simulation (warm starts and caches
    see problems of every shape one after the other)."""
    if name not in _INSTANCES:
        _INSTANCES[name] = get_strategy(name)
    return _INSTANCES[name]


#: Problems solved per (strategy, profile) in this process, for docs/reliability.md.
SOLVED: dict[tuple[str, str], int] = {}


def fuzz(name: str, examples: int, profile: str):
    SOLVED[name, profile] = 0

    @settings(settings.get_profile(profile), max_examples=examples)
    @given(problem=step_problems())
    def run(problem):
        SOLVED[name, profile] += 1
        check_strategy_on(name, instance(name), problem)

    run()
    # the budget was spent on distinct problems (hypothesis stops early only on an exhausted
    # search space, which would mean the generator lost its variety)
    assert SOLVED[name, profile] >= examples, (name, SOLVED[name, profile])


@pytest.mark.parametrize("name", STRATEGIES)
def test_fuzz_strategy(name):
    fuzz(name, CI_EXAMPLES.get(name, settings.get_profile("ci").max_examples), "ci")


@pytest.mark.slow
@pytest.mark.parametrize("name", STRATEGIES)
def test_fuzz_strategy_long(name):
    fuzz(name, LONG_EXAMPLES.get(name, settings.get_profile("long").max_examples), "long")


# -- StepProblem on anything ------------------------------------------------------------------

ODD_SCALARS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(
        [
            0.0,
            -0.0,
            1e308,
            -1e308,
            5e-324,
            1e-300,
            10**400,
            -(10**400),
            True,
            False,
            1j,
            1 + 2j,
            "1.5",
            "x",
            b"1",
            None,
        ]
    ),  # fmt: skip
    st.integers(-5, 5),
)


@st.composite
def odd_arrays(draw, ndim: int | None = None, n: int | None = None):
    """Mostly well-shaped float arrays with odd entries, sometimes odd shapes or odd objects."""
    choice = draw(st.integers(0, 9))
    if choice == 0:
        return draw(ODD_SCALARS)
    if choice == 1:
        return draw(st.lists(ODD_SCALARS, max_size=4))
    rows = draw(st.integers(0, 3))
    cols = n if (n is not None and draw(st.integers(0, 4))) else draw(st.integers(0, 4))
    shape = (cols,) if ndim == 1 else (rows, cols)
    if draw(st.integers(0, 3)) == 0:
        shape = tuple(draw(st.lists(st.integers(0, 3), max_size=3)))
    values = np.array(
        draw(st.lists(st.floats(-1e3, 1e3), min_size=int(np.prod(shape)),
                      max_size=int(np.prod(shape)))),
        dtype=float,
    ).reshape(shape)  # fmt: skip
    if values.size and draw(st.booleans()):
        flat = values.reshape(-1).astype(object)
        flat[draw(st.integers(0, flat.size - 1))] = draw(ODD_SCALARS)
        try:
            values = np.array(flat.tolist()).reshape(shape)
        except (ValueError, TypeError, OverflowError):
            values = flat.tolist()
    if draw(st.integers(0, 4)) == 0 and isinstance(values, np.ndarray) and values.dtype == float:
        with np.errstate(all="ignore"):  # overflow to inf and 0 * inf = NaN are wanted here
            values = values * draw(st.sampled_from([1e300, 1e-300, np.inf, 1j]))
    if isinstance(values, np.ndarray) and draw(st.booleans()):
        return values.tolist()
    return values


@st.composite
def problem_arguments(draw) -> dict:
    n = draw(st.integers(0, 4))
    p = draw(st.integers(0, 3))
    sizes = [draw(st.integers(0, 3)) for _ in range(p)]

    def tasks(ndim):
        items = [
            draw(odd_arrays(ndim, n)) if draw(st.integers(0, 2)) == 0
            else (np.ones((m, n)) if ndim == 2 else np.zeros(m))
            for m in sizes
        ]  # fmt: skip
        if draw(st.integers(0, 5)) == 0:
            items = items[: max(0, len(items) - 1)]  # one missing
        form = draw(st.integers(0, 3))
        return iter(items) if form == 0 else (tuple(items) if form == 1 else items)

    args = {
        "jacobians": tasks(2) if draw(st.integers(0, 9)) else draw(ODD_SCALARS),
        "velocities": tasks(1) if draw(st.integers(0, 9)) else draw(ODD_SCALARS),
        "lower": draw(st.one_of(odd_arrays(1, n), st.just(-1.0), st.just(-np.inf))),
        "upper": draw(st.one_of(odd_arrays(1, n), st.just(1.0), st.just(np.inf))),
    }
    if draw(st.booleans()):
        args["q"] = draw(st.one_of(odd_arrays(1, n + 1), st.just(np.zeros(n + 1))))
    if draw(st.booleans()):
        args["dt"] = draw(st.one_of(ODD_SCALARS, st.just(0.01), st.just(np.float32(0.001))))
    if draw(st.booleans()):
        args["errors"] = tasks(1)
    if draw(st.booleans()):
        args["gains"] = draw(st.one_of(st.lists(ODD_SCALARS, max_size=4), ODD_SCALARS,
                                       st.just([1.0] * p)))  # fmt: skip
    if draw(st.booleans()):
        names = st.lists(st.one_of(st.text(max_size=3), ODD_SCALARS), max_size=4)
        good = st.just([f"t{k}" for k in range(p)])
        args["names"] = draw(st.one_of(names, st.text(max_size=3), good))
    return args


def check_problem(args: dict) -> None:
    try:
        problem = StepProblem(**args)
    except ProblemError as exc:
        message = str(exc)
        assert message and "\n" not in message, message
        return
    J, v = problem.stacked_jacobian, problem.stacked_velocity
    assert J.dtype == float and J.ndim == 2 and J.shape[1] == problem.n >= 1
    assert v.shape == (J.shape[0],) and problem.row_starts[-1] == J.shape[0]
    assert np.all(np.isfinite(J)) and np.all(np.isfinite(v))
    assert problem.lower.shape == problem.upper.shape == (problem.n,)
    assert not np.any(np.isnan(problem.lower)) and not np.any(np.isnan(problem.upper))
    assert np.all(problem.lower <= problem.upper)
    assert not np.any(problem.lower == np.inf) and not np.any(problem.upper == -np.inf)
    if problem.dt is not None:
        assert isinstance(problem.dt, float) and np.isfinite(problem.dt) and problem.dt > 0
    if problem.gains is not None:
        assert len(problem.gains) == problem.num_tasks
        assert all(isinstance(g, float) and np.isfinite(g) for g in problem.gains)
    if problem.names is not None:
        assert len(problem.names) == problem.num_tasks
        assert all(isinstance(s, str) for s in problem.names)


@given(args=problem_arguments())
def test_fuzz_step_problem(args):
    check_problem(args)


@pytest.mark.slow
@settings(settings.get_profile("long"), max_examples=20_000)
@given(args=problem_arguments())
def test_fuzz_step_problem_long(args):
    check_problem(args)
