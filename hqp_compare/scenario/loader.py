"""Read and validate scenario files (TOML).

A scenario file holds either one case (sections ``[robot]``, ``[limits]``, ``[[tasks]]``) or a
random suite (section ``[random]``, see :mod:`.random_suite`), plus the strategies to compare::

    [scenario]            name, description
    [simulation]          dt [s], horizon [s], tolerance (default task tolerance)
    [robot]               link_lengths [m], q0 [rad]
    [limits]              lower, upper [rad/s]: a number or one per joint
    [[tasks]]             kind, name, link, target, gain, tolerance, target_velocity
    [[strategies]]        name, label, params = { ... }

Every error names the file and the key, e.g. ``paper.toml: [[tasks]][2].target: ...``.
"""

from __future__ import annotations

import hashlib
import json
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..robots import PlanarArm
from ..simulation.case import Case
from ..tasks import TASK_KINDS, make_task
from .case_set import CaseSet
from .errors import ScenarioError
from .random_suite import build_random_cases
from .section import Section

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


@dataclass
class Scenario:
    """A validated scenario file.

    Attributes
    ----------
    cases
        The cases to run (one for a case file; ``count`` generated ones for a random suite).
    strategies
        What to compare on every case.
    seed
        Random seed of a suite (None for a case file).
    """

    name: str
    description: str
    path: Path
    text: str
    strategies: list[StrategySpec]
    cases: CaseSet
    seed: int | None = None
    settings: dict[str, object] = field(default_factory=dict)

    @property
    def sha256(self) -> str:
        """Hash of the file's content (recorded in manifests)."""
        return hashlib.sha256(self.text.encode()).hexdigest()


def parse_strategies(root: Section) -> list[StrategySpec]:
    """The ``[[strategies]]`` entries, with unique labels and checked names and parameters."""
    from ..strategies.registry import StrategyError, get_strategy

    specs = []
    for entry in root.tables("strategies"):
        entry.only("name", "label", "params")
        name = entry.string("name")
        label = entry.string("label", default=name)
        params = entry.table.get("params", {})
        if not isinstance(params, Mapping):
            entry.fail(f"must be a table, got {params!r}", "params")
        try:
            get_strategy(name, **params)
        except (StrategyError, ValueError, TypeError) as exc:
            entry.fail(str(exc), "name")
        specs.append(StrategySpec(label=label, name=name, params=dict(params)))
    labels = [s.label for s in specs]
    duplicated = sorted({x for x in labels if labels.count(x) > 1})
    if duplicated:
        root.fail(f"duplicate strategy labels {duplicated}: give each entry a distinct `label`",
                  "strategies")  # fmt: skip
    return specs


def parse_tasks(root: Section, arm: PlanarArm, default_tol: float) -> list:
    """The ``[[tasks]]`` entries, built on ``arm``; target sizes are read from each task."""
    tasks = []
    names = set()
    for i, entry in enumerate(root.tables("tasks")):
        entry.only("kind", "name", "link", "target", "gain", "tolerance", "target_velocity")
        kind = entry.string("kind", choices=TASK_KINDS)
        params: dict[str, object] = {}
        if kind != "posture":
            link = entry.number("link", default=arm.n, integer=True)
            if not 1 <= link <= arm.n:
                entry.fail(f"must be in 1..{arm.n} (the arm has {arm.n} links), got {link}",
                           "link")  # fmt: skip
            params["link"] = link
        elif entry.has("link"):
            entry.fail("posture tasks act on all joints: remove `link`", "link")
        name = entry.string("name", default=f"{kind}{i + 1}")
        if name in names:
            entry.fail(f"duplicate task name {name!r}", "name")
        names.add(name)
        gain = entry.number("gain", positive=True)
        tol = entry.number("tolerance", default=default_tol, positive=True)
        task = make_task(arm, kind, name=name, gain=gain, tolerance=tol, **params)
        size, dim = task.target_size, task.dim
        target = entry.vector("target", size=size, allow_scalar=size == 1)
        rate = entry.vector("target_velocity", size=dim, default=[0.0] * dim, allow_scalar=dim == 1)
        task.set_target(target, rate)
        tasks.append(task)
    return tasks


def parse_limits(section: Section, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``lower``/``upper`` joint-velocity bounds; ``lower < 0 < upper`` is required."""
    section.only("lower", "upper")
    lower = section.vector("lower", size=n, allow_scalar=True)
    upper = section.vector("upper", size=n, allow_scalar=True)
    if np.any(lower >= 0):
        section.fail(f"must be negative for every joint (got {lower.tolist()})", "lower")
    if np.any(upper <= 0):
        section.fail(f"must be positive for every joint (got {upper.tolist()})", "upper")
    return lower, upper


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
    root = Section(path.name, "", data)
    is_random = root.has("random")
    root.only("scenario", "simulation", "strategies",
              *(("random",) if is_random else ("robot", "limits", "tasks")))  # fmt: skip
    meta = root.sub("scenario", required=False) or Section(path.name, "[scenario]", {})
    meta.only("name", "description")
    name = meta.string("name", default=path.stem)
    sim = root.sub("simulation")
    sim.only("dt", "horizon", "tolerance")
    dt = sim.number("dt", positive=True)
    horizon = sim.number("horizon", positive=True)
    if horizon < dt:
        sim.fail(f"must be at least one step (dt={dt}), got {horizon}", "horizon")
    if horizon / dt > MAX_STEPS:
        sim.fail(f"horizon / dt = {horizon / dt:.3g} steps is above the cap of {MAX_STEPS:,}: "
                 "shorten the horizon or lengthen dt", "horizon")  # fmt: skip
    tol = sim.number("tolerance", default=1e-3, positive=True)
    strategies = parse_strategies(root)
    settings: dict[str, object] = {"dt": dt, "horizon": horizon, "tolerance": tol}
    suite_seed = None
    if is_random:
        case_set, suite_seed, extra = build_random_cases(
            root.sub("random"), dt=dt, horizon=horizon, tolerance=tol, cases=cases, seed=seed
        )
        settings.update(extra)
    else:
        if cases is not None or seed is not None:
            raise ScenarioError(f"{path.name}: --cases and --seed apply to random suites only "
                                "(this file has no [random] section)")  # fmt: skip
        case = parse_case(root, name, dt, horizon, tol)
        case_set = CaseSet([case.id], lambda i: case)
    return Scenario(name=name, description=str(meta.table.get("description", "")), path=path,
                    text=text, strategies=strategies, cases=case_set, seed=suite_seed,
                    settings=settings)  # fmt: skip


def parse_case(root: Section, name: str, dt: float, horizon: float, tol: float) -> Case:
    """The one case of a case file: ``[robot]``, ``[limits]`` and ``[[tasks]]``."""
    robot = root.sub("robot")
    robot.only("link_lengths", "q0")
    lengths = robot.vector("link_lengths", positive=True)
    arm = PlanarArm(lengths)
    q0 = robot.vector("q0", size=arm.n)
    lower, upper = parse_limits(root.sub("limits"), arm.n)
    tasks = parse_tasks(root, arm, tol)
    return Case(id=name, robot=arm, q0=q0, tasks=tasks, lower=lower, upper=upper, dt=dt,
                horizon=horizon)  # fmt: skip


def scenario_summary(scenario: Scenario) -> dict[str, object]:
    """JSON-ready description of a scenario for manifests."""
    return json.loads(
        json.dumps(
            {
                "name": scenario.name,
                "file": str(scenario.path),
                "sha256": scenario.sha256,
                "seed": scenario.seed,
                "settings": scenario.settings,
                "strategies": [vars(s) for s in scenario.strategies],
                "cases": len(scenario.cases),
            },
            default=str,
        )
    )
