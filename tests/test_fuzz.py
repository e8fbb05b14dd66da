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


# -- file names, scenario values, results folders and command lines (issue 26) ---------------

from pathlib import Path  # noqa: E402

from hqp_compare.storage.file_names import MAX_NAME, safe_name  # noqa: E402

LABELS = st.text(st.characters(codec="utf-8"), max_size=160)


def _variants(label: str) -> set[str]:
    """The labels a case-insensitive or normalising file system may confuse with ``label``."""
    import unicodedata

    forms = ("NFC", "NFD", "NFKC", "NFKD")
    return {label, label.upper(), label.lower(), label.casefold(),
            *(unicodedata.normalize(form, label) for form in forms)}  # fmt: skip


def check_file_name(name: str) -> None:
    assert name and len(name) <= MAX_NAME and name.isascii(), name
    assert name == name.lower() and name not in (".", "..") and not name.startswith(".")
    assert "/" not in name and "\0" not in name


@given(labels=st.lists(LABELS, min_size=2, max_size=6, unique=True))
def test_fuzz_file_names_are_injective_on_any_file_system(labels):
    """Distinct labels give distinct names, also after the case folding and Unicode
    normalisation of a file system (the names are lower-case ASCII, which both leave as they
    are), and every name is a plain file name of at most MAX_NAME characters."""
    import unicodedata

    names = [safe_name(label) for label in labels]
    for name in names:
        check_file_name(name)
        assert unicodedata.normalize("NFD", name).casefold() == name
    assert len({n.casefold() for n in names}) == len(labels)
    for label in labels:
        variants = _variants(label)
        assert len({safe_name(v) for v in variants}) == len(variants)  # each its own file


@given(label=LABELS)
def test_fuzz_file_names_decode_to_their_labels(label):
    name = safe_name(label)
    if "~" in name:  # hashed: long
        assert len(label.encode("utf-8", "surrogatepass")) * 3 > MAX_NAME - 33 or not label
        return
    out, i = bytearray(), 0
    while i < len(name):
        if name[i] == "%":
            out.append(int(name[i + 1 : i + 3], 16))
            i += 3
        else:
            out += name[i].encode()
            i += 1
    assert bytes(out).decode("utf-8", "surrogatepass") == label


#: Odd values a scenario file or Python data may hold where a number, a list or a table goes.
ODD_VALUES = st.one_of(
    st.sampled_from([10**400, -(10**400), 10**30, 2**63, 1e308, 5e-324, float("inf"),
                     float("nan"), -0.0, 0, -1, True, "", "x" * 300, [], {}, [[]], [[[1]]],
                     [10**400, 1.0], [1e300, 1e300], [100_000, 100_000], {"a": {"b": {}}}]),
    st.integers(), st.floats(), st.text(max_size=5),
    st.lists(st.one_of(st.integers(), st.floats()), max_size=8),
    st.recursive(st.integers(0, 3), lambda inner: st.lists(inner, max_size=2), max_leaves=40),
)  # fmt: skip


def _leaves(data, path=()):
    """The paths of the values in ``data`` (tables and arrays walked into)."""
    if isinstance(data, dict):
        for key, value in data.items():
            yield path + (key,)
            yield from _leaves(value, path + (key,))
    elif isinstance(data, list):
        for i, value in enumerate(data):
            yield path + (i,)
            yield from _leaves(value, path + (i,))


def _replaced(data, path, value):
    import copy

    data = copy.deepcopy(data)
    where = data
    for key in path[:-1]:
        where = where[key]
    where[path[-1]] = value
    return data


@st.composite
def odd_scenarios(draw):
    """A scenario of ``scenarios/`` (a case, a planar suite) with one value replaced by an odd
    one (a key of the file or a key of its own: ``count``, ``links``, ``dt``, ``gain``...)."""
    import tomllib

    root = Path(__file__).resolve().parents[1] / "scenarios"
    data = tomllib.loads((root / draw(st.sampled_from(["paper.toml", "random.toml"]))).read_text())
    paths = list(_leaves(data))
    path = draw(st.sampled_from(paths))
    return _replaced(data, path, draw(ODD_VALUES))


def check_scenario(data) -> None:
    from hqp_compare.scenario.loader import scenario_from_data

    try:
        scenario = scenario_from_data(data)
    except HqpCompareError as exc:
        assert str(exc) and "\n" not in str(exc), str(exc)
        assert len(str(exc)) < 2000, str(exc)[:200]
        return
    assert len(scenario.cases) <= 10**12
    scenario.cases[0]  # the first case builds, or fails with the package's error


@given(data=odd_scenarios())
def test_fuzz_scenario_values(data):
    """An odd value anywhere in a scenario (a number no float holds, a count or arm size no
    machine holds, a nested array, a string, a table) loads or is one line of the package's
    errors; a loaded suite is within the cap."""
    try:
        check_scenario(data)
    except HqpCompareError as exc:  # building the first case may fail too, with one line
        assert str(exc) and "\n" not in str(exc)


#: Bytes a run record or manifest may hold after an edit, a crash or a colleague's hand.
ODD_JSON = st.one_of(
    st.binary(max_size=40),
    st.recursive(st.one_of(st.none(), st.booleans(), st.integers(), st.floats(),
                           st.text(max_size=4)),
                 lambda inner: st.one_of(st.lists(inner, max_size=3),
                                         st.dictionaries(st.sampled_from(
                                             ["case", "strategy", "run", "tasks", "point",
                                              "scenario", "settings", "pending", "format_version",
                                              "complete", "strategies", "cases", "sweep", "axes",
                                              "label", "sha256", "records"]), inner,
                                             max_size=4)),
                 max_leaves=20).map(lambda v: __import__("json").dumps(v).encode()),
    st.integers(1, 400).map(lambda n: b"[" * n + b"]" * n),
)  # fmt: skip


@given(content=ODD_JSON, which=st.sampled_from(["record", "manifest", "cases"]))
def test_fuzz_results_folder_files(tmp_path_factory, content, which):
    """A run record, a manifest or a cases.jsonl of any content reads as the folder's, or is
    the package's one-line error (a broken record named, never another exception)."""
    from hqp_compare.errors import ResultsError
    from hqp_compare.storage import ResultStore

    out = tmp_path_factory.mktemp("folder")
    store = ResultStore(out)
    if which == "record":
        path = store.run_path("paper", "alpha")
        path.parent.mkdir(parents=True)
        path.write_bytes(content)
        good, broken = store.records()
        assert len(good) + len(broken) == 1
        assert all("\n" not in message for message in broken)
        return
    (out / ("manifest.json" if which == "manifest" else "cases.jsonl")).write_bytes(content)
    try:
        if which == "manifest":
            manifest = store.manifest()
            from hqp_compare.metrics.sweep import axes_from_manifest
            from hqp_compare.reporting.markdown import header_lines, strategy_labels

            strategy_labels(manifest)
            header_lines(manifest, out, "run", [])
            axes_from_manifest(manifest)
        else:
            store.case_specs()
            store.case_params()
    except ResultsError as exc:
        assert "\n" not in str(exc)


@given(pairs=st.lists(st.tuples(st.sampled_from(["solver", "gain", "opts", "k"]),
                                st.sampled_from(["osqp", "2", "1e400", '{"a":[1]}', "'v w'",
                                                 "[[[[1]]]]", "NaN", '"x"'])),
                      max_size=4),
       noise=st.text(max_size=12))  # fmt: skip
def test_fuzz_strategy_arguments(pairs, noise):
    """``--strategy`` text: a spec holding each parameter once, as given, or a one-line
    UsageError; a parameter given twice is refused, never silently the last one."""
    from hqp_compare.api.strategies import parse_strategy_arg
    from hqp_compare.errors import UsageError

    keys = [k for k, _ in pairs]
    text = " ".join(["hqp", *(f"{k}={v}" for k, v in pairs)])
    try:
        spec = parse_strategy_arg(text)
    except UsageError as exc:
        assert "\n" not in str(exc) and len(set(keys)) < len(keys), str(exc)
    else:
        assert len(set(keys)) == len(keys) and sorted(spec.params) == sorted(keys)
    try:
        parse_strategy_arg(f"hqp {noise}")
    except UsageError as exc:
        assert "\n" not in str(exc)


@given(value=st.one_of(st.integers(), st.floats(), st.sampled_from([10**400, 2**63])),
       option=st.sampled_from(["jobs", "cases", "shift-ms", "tolerance", "steps", "sizes"]))
def test_fuzz_numeric_options(tmp_path_factory, value, option):
    """A number of any size or kind for a numeric option: accepted within its range, else a
    one-line error, exit 2 (checked before any work: no run, bench or verify starts)."""
    import contextlib
    import io

    from hqp_compare.api.running import check_options
    from hqp_compare.errors import UsageError
    from hqp_compare.runner.process_pool import max_jobs

    if option == "jobs":
        if not isinstance(value, int):
            return
        try:
            check_options(jobs=value, run_timeout=None, step_timeout=None, executor="local",
                          scheduler=None)  # fmt: skip
        except UsageError as exc:
            assert "\n" not in str(exc) and not 1 <= value <= max_jobs()
        else:
            assert 1 <= value <= max_jobs()
        return
    if option == "cases":
        from hqp_compare.scenario import load_scenario
        from hqp_compare.scenario.random_common import MAX_COUNT

        root = Path(__file__).resolve().parents[1] / "scenarios"
        try:
            scenario = load_scenario(root / "random.toml", cases=value)
        except HqpCompareError as exc:
            assert "\n" not in str(exc)
        else:
            assert isinstance(value, int) and 1 <= value <= MAX_COUNT
            assert len(scenario.cases) == value
        return
    from hqp_compare.cli import main

    folder = tmp_path_factory.mktemp("o")
    argv = {"shift-ms": ["report", str(folder), "--shift-ms", repr(value)],
            "tolerance": ["verify", "--tolerance", repr(value), "--seed", "-1"],
            "steps": ["bench", "--steps", repr(value), "--sizes", "2"],
            "sizes": ["bench", "--sizes", repr(value), "--robots", "nosuch"]}[option]  # fmt: skip
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.suppress(SystemExit):
        code = main(argv)  # each argv is wrong somewhere, so that nothing starts
        assert code == 2
    lines = err.getvalue().strip().splitlines()
    assert len(lines) == 1 and "internal error" not in lines[0], lines


def _paper_tables():
    from hqp_compare.schema import RUN_SCHEMA, TASK_SCHEMA, read_table

    root = Path(__file__).resolve().parents[1] / "results" / "paper"
    return read_table(root / "tasks.csv", TASK_SCHEMA), read_table(root / "runs.csv", RUN_SCHEMA)


@st.composite
def odd_manifests(draw):
    """The manifest of ``results/paper`` or ``results/random`` with one field (at any depth)
    replaced by an odd value or removed."""
    import json

    root = Path(__file__).resolve().parents[1] / "results"
    name = draw(st.sampled_from(["paper", "random"]))
    manifest = json.loads((root / name / "manifest.json").read_text())
    path = draw(st.sampled_from(list(_leaves(manifest))))
    if draw(st.integers(0, 5)) == 0:
        parent = manifest
        for key in path[:-1]:
            parent = parent[key]
        del parent[path[-1]]
        return manifest
    value = draw(st.one_of(ODD_VALUES, st.none(), st.booleans(), st.just([{"label": 1}])))
    return json.loads(json.dumps(_replaced(manifest, path, value), default=str))


@given(manifest=odd_manifests())
def test_fuzz_manifest_fields(tmp_path_factory, manifest):
    """A manifest with any field of another type, or missing: the folder's one-line
    ResultsError, or every reader of the manifest (a resume's checks, the report's header,
    its strategies and axes, its warnings, `Results`) works on it."""
    import json

    from hqp_compare.api.running import _pending
    from hqp_compare.errors import ResultsError
    from hqp_compare.metrics.sweep import axes_from_manifest
    from hqp_compare.reporting.markdown import header_lines, strategy_labels
    from hqp_compare.simulation.diagnostics import folder_warnings
    from hqp_compare.storage import ResultStore

    out = tmp_path_factory.mktemp("manifest")
    (out / "manifest.json").write_text(json.dumps(manifest))
    store = ResultStore(out)
    try:
        read = store.manifest()
        assert read is not None
        store.check_resume(read.get("scenario") or {})
        _pending(read)
        strategy_labels(read)
        header_lines(read, out, "run", [])
        axes_from_manifest(read)
        folder_warnings(read, [], *_paper_tables())
    except ResultsError as exc:
        assert "\n" not in str(exc)
