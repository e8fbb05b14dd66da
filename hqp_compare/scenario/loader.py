"""Read and validate scenario files (TOML).

A scenario file holds either one case (sections ``[robot]``, ``[limits]``, ``[[tasks]]``) or a
random suite (section ``[random]``: of planar arms, see :mod:`.random_suite`, or of URDF robots
when ``[random.robot]`` has ``models``, see :mod:`.random_robots`), plus the strategies to
compare::

    [scenario]            name, description
    [simulation]          dt [s], horizon [s], tolerance (default task tolerance),
                          priority_check (default true: the counterfactual check of each step)
    [robot]               link_lengths [m], q0 [rad]
    [limits]              lower, upper [rad/s]: a number or one per joint
    [[tasks]]             kind, name, link, target, gain, tolerance, target_velocity
    [[strategies]]        name, label, params = { ... }

Every error names the file and the key, e.g. ``paper.toml: [[tasks]][2].target: ...``.
"""

from __future__ import annotations

import functools
import hashlib
import inspect
import json
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import ScenarioError, StrategyError
from ..fingerprint import digest
from ..nesting import nesting_depth
from ..simulation.case import Case, uneven_horizon
from ..simulation.diagnostics import case_warnings
from ..tasks.regions import regions
from .case_set import CaseSet
from .limits_section import parse_limits
from .random_robots import build_robot_cases, is_robot_suite
from .random_suite import build_random_cases
from .robot_section import parse_robot
from .section import Section
from .sweep import Point, Sweep, apply_point, describe, parse_sweep, task_names
from .task_section import parse_tasks

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


@dataclass(frozen=True)
class StrategySpec:
    """A strategy to run: registry ``name`` (or ad hoc spec), parameters, and a unique label."""

    label: str
    name: str
    params: dict[str, object] = field(default_factory=dict)

    def build(self):
        """Instantiate the strategy."""
        from ..strategies.registry import get_strategy

        return get_strategy(self.name, **self.params)

    def identity(self) -> str:
        """16 hex digits of SHA-256 over ``name``, ``params`` (canonical JSON) and the bytes of
        the file that defines the strategy when it is not a built-in (:func:`_code_digest`): a
        saved run is resumed only by the spec it was computed with (a strategy given on the
        command line with other parameters under the same label, or an edited plugin, is run
        again)."""
        file = _code_digest(self.name)
        return digest({"name": _movable(self.name) if file else self.name,
                       "params": self.params, "file": file})  # fmt: skip


def _movable(name: str) -> str:
    """A plugin file's spec without its folder (its bytes stand for it): a project moved or
    cloned elsewhere resumes its runs."""
    from ..strategies.registry import spec_file

    path = spec_file(name)
    return name if path is None else f"{path.name}:{name.rpartition(':')[2]}"


def _code_digest(name: str) -> str | None:
    """SHA-256 of the file that defines the strategy ``name``: an ad hoc
    ``path/to/file.py:Class``'s file (the one the registry reads), or the module file of the
    class of a ``module:Class`` spec, of an installed plugin or of a class registered by hand.
    None for a built-in (hqp_compare's version covers it), an unknown name or a file that
    cannot be read. Only that file: a plugin's other modules are not read."""
    from ..strategies import contained
    from ..strategies.registry import spec_file, strategy_class

    path = spec_file(name)
    if path is None and contained.was_loaded(name):  # found without importing it here
        source = contained.source_of(name)
        path = None if source is None else Path(source)
    elif path is None:
        try:
            cls = strategy_class(name)
        except StrategyError:
            return None
        if cls.__module__.partition(".")[0] == "hqp_compare":
            return None
        try:
            source = inspect.getsourcefile(cls)
        except TypeError:  # a class without a file (defined in an interpreter)
            return None
        path = None if source is None else Path(source)
    try:
        return None if path is None else hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None


@dataclass
class SweepPoint:
    """The scenario at one point of its sweep's scenario axes (the whole scenario without a
    sweep).

    Attributes
    ----------
    values
        The values of the scenario axes at this point (empty without a sweep).
    cases
        The cases at this point; case ``i`` has the same id (and random draws) at every point.
    specs
        Per strategy label with axes of its own: ``(values of its axes, the strategy at them)``
        for every combination occurring with this point.
    """

    values: Point
    cases: CaseSet
    settings: dict[str, object]
    specs: dict[str, list[tuple[Point, StrategySpec]]] = field(default_factory=dict)

    def variants(self, spec: StrategySpec) -> list[tuple[Point, StrategySpec]]:
        """The runs ``spec`` has at this point: one per combination of its own axes."""
        return self.specs.get(spec.label, [({}, spec)])


@dataclass
class Scenario:
    """A validated scenario.

    Attributes
    ----------
    source
        Where it came from, as errors name it (the file name, or ``<python>``).
    data
        The scenario as TOML data; :attr:`sha256` hashes its canonical form.
    cases, settings
        The cases (one for a case file; ``count`` generated ones for a random suite; both
        for a file with both) and settings at the first point of a sweep.
    strategies
        What to compare on every case.
    seed
        Random seed of a suite (None for a case file).
    sweep, points
        The ``[sweep]`` (None without one) and the scenario at each point of its scenario
        axes (one point without a sweep).
    """

    name: str
    description: str
    source: str
    data: dict
    strategies: list[StrategySpec]
    cases: CaseSet
    seed: int | None = None
    settings: dict[str, object] = field(default_factory=dict)
    path: Path | None = None
    sweep: Sweep | None = None
    points: list[SweepPoint] = field(default_factory=list)
    own_cases: int = 0

    def values_for(self, values: Point, index: int) -> Point:
        """The scenario-axis ``values`` that apply to case ``index``: ``limits.*`` and
        ``tasks.*`` to the file's own case (:attr:`own_cases`: 0 or 1, the first), and
        ``random.*`` to the random suite's cases. A zipped axis applies to every case: the
        zip advances as one axis, so its position identifies the point of every case."""
        if self.sweep is None:
            return values
        other = ("random",) if index < self.own_cases else ("limits", "tasks")
        dropped = {a.key for a in self.sweep.axes if a.path[0] in other and not a.zipped}
        return {k: v for k, v in values.items() if k not in dropped}

    def run_count(self) -> int:
        """The number of (point, case, strategy variant) runs of the whole scenario, no case
        built: a case counts once for the point values that apply to it (:meth:`values_for`,
        alike for the cases of the random suite)."""
        total, seen = 0, set()
        for at in self.points:
            variants = sum(len(at.variants(s)) for s in self.strategies)
            own = min(self.own_cases, len(at.cases))
            for first, size in ((0, own), (own, len(at.cases) - own)):
                key = (first, tuple(sorted(self.values_for(at.values, first).items())))
                if size and key not in seen:
                    seen.add(key)
                    total += size * variants
        return total

    @property
    def sha256(self) -> str:
        """Hash of the canonical form of :attr:`data` (recorded in manifests and records): a
        file and the same scenario built in Python hash alike; comments do not count."""
        return hashlib.sha256(canonical_text(self.data).encode()).hexdigest()


def canonical_text(data: Mapping) -> str:
    """The canonical form of scenario data: JSON with sorted keys and no spaces (an infinite
    limit, TOML's ``inf``, as ``Infinity``; whether a value may be infinite or NaN is for the
    sections to check)."""
    return json.dumps(data, sort_keys=True, separators=(",", ":"), ensure_ascii=False)


def parse_strategies(root: Section, folder: Path) -> list[StrategySpec]:
    """The ``[[strategies]]`` entries, with unique labels and checked names and parameters; a
    plugin file's path is taken from ``folder`` (the scenario file's) when it is there, else
    from the working directory, and kept absolute (the label keeps it as written)."""
    from ..strategies.contained import check_strategies
    from ..strategies.registry import StrategyError, absolute_spec

    entries = []
    for entry in root.tables("strategies"):
        entry.only("name", "label", "params")
        label = entry.string("label", default=entry.string("name"))
        if len(label) > MAX_LABEL:
            entry.fail(f"a label of {len(label):,} characters is longer than the {MAX_LABEL:,} "
                       "a table shows: give a shorter `label`", "label")  # fmt: skip
        name = absolute_spec(entry.string("name"), folder)
        params = entry.table.get("params", {})
        if not isinstance(params, Mapping):
            entry.fail(f"must be a table, got {params!r}", "params")
        entries.append((entry, StrategySpec(label=label, name=name, params=dict(params))))
    # built, plugins in a process of their own (a crash or a hang there is one line)
    errors = check_strategies([(spec.name, spec.params) for _, spec in entries])
    for (entry, spec), exc in zip(entries, errors, strict=True):
        if isinstance(exc, (StrategyError, ValueError, TypeError)):
            about_name = not spec.params or str(exc).startswith("unknown strategy")
            entry.fail(str(exc), "name" if about_name else "params")
        elif exc is not None:
            raise exc
    specs = [spec for _, spec in entries]
    labels = [s.label for s in specs]
    duplicated = sorted({x for x in labels if labels.count(x) > 1})
    if duplicated:
        root.fail(f"duplicate strategy labels {duplicated}: give each entry a distinct `label`",
                  "strategies")  # fmt: skip
    return specs


#: The longest strategy label or case id (the file names of runs are hashed past 120
#: characters, so any length would do; this many already make an unreadable table).
MAX_LABEL = 1000

#: The deepest nesting of tables and arrays in a scenario (a file nests a few levels).
MAX_DEPTH = 32


#: The most control steps (``horizon / dt``) a run may have: a trace of 10^6 steps of a humanoid
#: already takes about 1 GB of memory.
MAX_STEPS = 1_000_000


def read_scenario_text(path: Path) -> str:
    """The text of the scenario file ``path``; one-line errors for what is not a readable
    non-empty UTF-8 file."""
    if not path.exists():
        raise ScenarioError(f"{path}: no such scenario file")
    if not path.is_file():
        raise ScenarioError(f"{path}: is not a file: give a scenario file (TOML)")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            f"{path}: is not UTF-8 text (byte {exc.start}): save it as UTF-8"
        ) from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if not text.strip():
        raise ScenarioError(f"{path}: is empty: a scenario needs [simulation] and [[strategies]]")
    return text


def load_scenario(path: str | Path, cases: int | None = None, seed: int | None = None) -> Scenario:
    """Read, validate and expand a scenario file.

    Parameters
    ----------
    path
        The TOML file.
    cases, seed
        For a random suite: number of cases and seed, overriding the file's values.

    Raises
    ------
    ScenarioError
        With the file and key of the first problem found.
    """
    path = Path(path)
    text = read_scenario_text(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ScenarioError(f"{path}: not valid TOML: arrays or tables nested too deeply (a "
                            f"scenario nests at most {MAX_DEPTH} levels)") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    scenario = scenario_from_data(data, source=path.name, folder=path.parent, cases=cases,
                                  seed=seed, default_name=path.stem)  # fmt: skip
    scenario.path = path
    return scenario


def scenario_from_data(
    data: Mapping,
    *,
    source: str = "<python>",
    folder: Path = Path("."),
    cases: int | None = None,
    seed: int | None = None,
    default_name: str = "scenario",
) -> Scenario:
    """Validate and expand scenario ``data`` (the TOML grammar as plain Python values: tables
    as dicts, arrays as lists); relative paths (URDF files) are taken from ``folder``."""
    root = Section(source, "", data)
    if nesting_depth(data, MAX_DEPTH) > MAX_DEPTH:
        raise ScenarioError(f"{source}: arrays or tables nested more than {MAX_DEPTH} levels "
                            "deep")  # fmt: skip
    has_random, has_case = root.has("random"), root.has("robot") or root.has("tasks")
    root.only("scenario", "simulation", "strategies", "sweep",
              *(("random",) if has_random or not has_case else ()),
              *(("robot", "limits", "tasks") if has_case or not has_random else ()))  # fmt: skip
    meta = root.sub("scenario", required=False) or Section(source, "[scenario]", {})
    meta.only("name", "description", "case")
    name = meta.string("name", default=default_name)
    description = meta.table.get("description", "")
    if not isinstance(description, str):
        meta.fail(f"must be a string, got {description!r}", "description")
    case_id = meta.string("case", default=name)
    if len(case_id) > MAX_LABEL:
        meta.fail(f"a case id of {len(case_id):,} characters is longer than the {MAX_LABEL:,} a "
                  "table shows: give a shorter `case` (or `name`)", "case")  # fmt: skip
    if not has_random and (cases is not None or seed is not None):
        raise ScenarioError(f"{source}: a number of cases and a seed (--cases, --seed) "
                            "apply to random suites only (this scenario has no [random] "
                            "section)")  # fmt: skip
    sweep = None
    if root.has("sweep"):  # the strategies are parsed at every point below
        labels = [s.label for s in parse_strategies(root, folder)]
        entries = root.table.get("tasks")
        sweep = parse_sweep(root.sub("sweep"), labels, task_names(entries), has_random, has_case)
    full_points = sweep.points if sweep is not None else ({},)
    points: dict[str, SweepPoint] = {}
    strategies: list[StrategySpec] = []
    suite_seed = None
    for full in full_points:
        where = f" (at sweep point {describe(full)})" if sweep is not None else ""
        part = sweep.scenario_part(full) if sweep is not None else {}
        try:
            at = apply_point(data, full, sweep) if sweep is not None else dict(data)
            point_root = Section(source, "", at)
            specs = parse_strategies(point_root, folder)
            key = describe(part)
            if key not in points:
                case_set, suite_seed, settings = _parse_cases(point_root, folder, case_id,
                                                              cases, seed)  # fmt: skip
                points[key] = SweepPoint(part, case_set, settings)
        except ScenarioError as exc:
            raise ScenarioError(f"{exc}{where}") from None
        if not strategies:
            strategies = specs
        if sweep is not None:
            for spec in specs:
                own = sweep.strategy_part(full, spec.label)
                variants = points[key].specs.setdefault(spec.label, [])
                if own and own not in [v for v, _ in variants]:
                    variants.append((own, spec))
            points[key].specs = {k: v for k, v in points[key].specs.items() if v}
    first = next(iter(points.values()))
    return Scenario(name=name, description=description,
                    source=source, data=_plain(data), strategies=strategies, cases=first.cases,
                    seed=suite_seed, settings=first.settings, sweep=sweep,
                    points=list(points.values()), own_cases=int(has_case))  # fmt: skip


def _plain(data: Mapping) -> dict:
    """``data`` as plain JSON values (a TOML date becomes its ISO string)."""
    return json.loads(json.dumps(data, default=str))


def _parse_cases(root: Section, folder: Path, case_id: str, cases: int | None,
                 seed: int | None) -> tuple[CaseSet, int | None, dict[str, object]]:  # fmt: skip
    """The cases of ``root`` (its case, its random suite, or both: the case first), the
    suite's seed and the settings for the manifest."""
    sim = root.sub("simulation")
    sim.only("dt", "horizon", "tolerance", "priority_check")
    dt = sim.number("dt", positive=True)
    horizon = sim.number("horizon", positive=True)
    if horizon < dt:
        sim.fail(f"must be at least one step (dt={dt}), got {horizon}", "horizon")
    if horizon / dt > MAX_STEPS:  # (first: an infinite ratio has no whole number of steps)
        sim.fail(f"horizon / dt = {horizon / dt:.3g} steps is above the cap of {MAX_STEPS:,}: "
                 "shorten the horizon or lengthen dt", "horizon")  # fmt: skip
    uneven = uneven_horizon(horizon, dt)
    if uneven:
        sim.fail(uneven, "horizon")
    tol = sim.number("tolerance", default=1e-3, positive=True)
    check = sim.table.get("priority_check", True)
    if not isinstance(check, bool):
        sim.fail(f"must be true or false, got {check!r}", "priority_check")
    settings: dict[str, object] = {"dt": dt, "horizon": horizon, "tolerance": tol,
                                   "priority_check": check}  # fmt: skip
    parts: list[CaseSet] = []
    suite_seed = None
    if root.has("robot") or root.has("tasks") or not root.has("random"):
        case = parse_case(root, case_id, dt, horizon, tol, folder)
        parts.append(CaseSet([case.id], lambda i: case))
    if root.has("random"):
        section = root.sub("random")
        build = (functools.partial(build_robot_cases, folder=folder) if is_robot_suite(section)
                 else build_random_cases)  # fmt: skip
        suite, suite_seed, extra = build(section, dt=dt, horizon=horizon, tolerance=tol,
                                         cases=cases, seed=seed)  # fmt: skip
        settings.update(extra)
        parts.append(suite)
    return CaseSet.joined(parts, root.file), suite_seed, settings


def parse_case(root: Section, name: str, dt: float, horizon: float, tol: float,
               folder: Path) -> Case:  # fmt: skip
    """The one case of a case file: ``[robot]``, ``[limits]`` and ``[[tasks]]``."""
    robot, q0 = parse_robot(root.sub("robot"), folder)
    limits = parse_limits(root.sub("limits"), robot)
    tasks, priorities = parse_tasks(root, robot, q0, tol)
    return Case(id=name, robot=robot, q0=q0, tasks=tasks, lower=limits.lower, upper=limits.upper,
                dt=dt, horizon=horizon, priorities=priorities, step_box=limits.step_box,
                limits=limits.record)  # fmt: skip


def case_record(case: Case) -> dict[str, object]:
    """What a single-case report shows of its case: the robot (its spec, to rebuild it, and
    its description), the limits used per coordinate, the frame targets [m] at t = 0 and the
    case's warnings (:func:`~hqp_compare.simulation.diagnostics.case_warnings`, when any) and
    the shapes of its inequality tasks (:func:`~hqp_compare.tasks.regions.regions`, when any)."""
    robot = case.robot
    describe = getattr(robot, "describe", None)
    targets = [
        t.target[:3].tolist() for t in case.tasks if t.kind in ("frame_position", "frame_pose")
    ]
    warnings = case_warnings(case)
    return {
        "robot": {"spec": robot.spec(), **(describe() if describe else {})},
        "q0": case.q0.tolist(),
        "limits": case.limits,
        "targets": targets,
        "frames": [t.frame for t in case.tasks if hasattr(t, "frame")],
        **({"warnings": warnings} if warnings else {}),
        **({"regions": shapes} if (shapes := regions(case.tasks)) else {}),
    }


def scenario_summary(scenario: Scenario) -> dict[str, object]:
    """JSON-ready description of a scenario for manifests."""
    return json.loads(
        json.dumps(
            {
                "name": scenario.name,
                "file": str(scenario.path) if scenario.path is not None else scenario.source,
                "sha256": scenario.sha256,
                "seed": scenario.seed,
                "settings": scenario.settings,
                "strategies": [vars(s) for s in scenario.strategies],
                "cases": len(scenario.cases),
                **({"sweep": scenario.sweep.summary()} if scenario.sweep is not None else {}),
                **({"case": case_record(scenario.cases[0])} if len(scenario.cases) == 1 else {}),
            },
            default=str,
        )
    )
